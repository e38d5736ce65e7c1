# Copyright 2026 twmr developers
# Licensed under the Apache License, Version 2.0 (see LICENSE).
"""Bad input is refused at the boundary with an error naming the field (STYLE.md, Bad input).

Through the core (``Scenario.load``, the parameter-file reader, ``RobotParameters``) and
through the ``twmr`` command: exit code 2, a one-line message, no traceback, and no output
folder created or touched.
"""
from __future__ import annotations

import re

import numpy as np
import pytest

from twmr_control.core.errors import ConfigFileError, ParameterError, TwmrError
from twmr_control.core.parameters import apply_overrides, read_parameter_file
from twmr_control.core.robot import RobotParameters
from twmr_sim.cli import main as cli
from twmr_sim.offline.scenario import Scenario

TABLE_1 = dict(b=0.39, r=0.16, d=0.45, l=1.2, m_c=32.67, m_w=2.75, I_c=17.85, I_w=0.0135,
               I_m=0.0068)

# (overrides, the field the message must name)
BAD_OVERRIDES = [
    pytest.param(['controller_node.switching=bang'], 'controller_node.switching',
                 id='switching-unknown'),
    pytest.param(['controller_node.law=pid'], 'controller_node.law', id='law-unknown'),
    pytest.param(['controller_node.gains.C1=-1.0'], 'controller_node.gains.C1', id='C1-negative'),
    pytest.param(['controller_node.gains.C3=0.0'], 'controller_node.gains.C3', id='C3-zero'),
    pytest.param(['controller_node.gains.Q=[15.0, -20.0]'], 'controller_node.gains.Q[1]',
                 id='Q1-negative'),
    pytest.param(['controller_node.gains.P=[-1.5, 1.7]'], 'controller_node.gains.P[0]',
                 id='P0-negative'),
    pytest.param(['controller_node.gains.K_v=[1.5, 1.5, 1.5]'], 'controller_node.gains.K_v',
                 id='Kv-three'),
    pytest.param(['controller_node.gains.C2=fast'], 'controller_node.gains.C2',
                 id='C2-not-a-number'),
    pytest.param(['plant_node.robot.m_c=.nan'], 'plant_node.robot.m_c', id='m_c-nan'),
    pytest.param(['plant_node.robot.m_c=.inf'], 'plant_node.robot.m_c', id='m_c-inf'),
    pytest.param(['plant_node.robot.m_c=-.inf'], 'plant_node.robot.m_c', id='m_c-minus-inf'),
    pytest.param(['plant_node.robot.m_c=-32.67'], 'plant_node.robot.m_c', id='m_c-negative'),
    pytest.param(['plant_node.robot.m_w=-2.75'], 'plant_node.robot.m_w', id='m_w-negative'),
    pytest.param(['plant_node.robot.r=0.0'], 'plant_node.robot.r', id='r-zero'),
    pytest.param(['/**.robot.r=0.0'], 'robot.r', id='r-zero-everywhere'),
    pytest.param(['controller_node.robot.I_c=nan'], 'controller_node.robot.I_c',
                 id='I_c-nan-string'),
    pytest.param(['controller_node.model_scale.m_c=0.0'], 'controller_node.model_scale.m_c',
                 id='model-scale-zero'),
    pytest.param(['controller_node.boundary_layer=0.0'], 'controller_node.boundary_layer',
                 id='boundary-layer-zero'),
    pytest.param(['plant_node.wheel_friction=-0.1'], 'plant_node.wheel_friction',
                 id='friction-negative'),
    pytest.param(['plant_node.torque_limit_nm=-5.0'], 'plant_node.torque_limit_nm',
                 id='torque-limit-negative'),
    pytest.param(['plant_node.initial_pose.phi_deg=.nan'], 'plant_node.initial_pose.phi_deg',
                 id='initial-heading-nan'),
    pytest.param(['plant_node.disturbance.kind=gust'], 'plant_node.disturbance.kind',
                 id='disturbance-kind'),
    pytest.param(['plant_node.disturbance.amplitude=[1.0, .inf]'],
                 'plant_node.disturbance.amplitude[1]', id='disturbance-amplitude-inf'),
    pytest.param(['path_node.segments=["line 2.0", "arc 2.0 90", "line 0.0"]'],
                 'path_node.segments[2]', id='segment-zero-length'),
    pytest.param(['path_node.segments=["line 2.0", "arc 0.0 90"]'], 'path_node.segments[1]',
                 id='arc-zero-radius'),
    pytest.param(['path_node.segments=["line 2.0", "line 1.0", "arc 2.0 0"]'],
                 'path_node.segments[2]', id='arc-zero-angle'),
    pytest.param(['path_node.segments=["line 2.0", "curve 2.0 90"]'], 'path_node.segments[1]',
                 id='segment-unknown-kind'),
    pytest.param(['path_node.segments=["line two"]'], 'path_node.segments[0]',
                 id='segment-not-a-number'),
    pytest.param(['path_node.segments=["line 2.0", "arc 2.0"]'], 'path_node.segments[1]',
                 id='arc-missing-angle'),
    pytest.param(['path_node.segments=["line 2.0 3.0"]'], 'path_node.segments[0]',
                 id='line-extra-word'),
    pytest.param(['path_node.segments=[]'], 'path_node.segments', id='segments-empty'),
    pytest.param(['path_node.segments=line 2.0'], 'path_node.segments', id='segments-string'),
    pytest.param(['path_node.speed_mps=0.0'], 'path_node.speed_mps', id='speed-zero'),
    pytest.param(['controller_node.gainz.C1=10.0'],
                 'controller_node: expected parameters of controller_node, got unknown '
                 'parameter(s) gainz.C1',
                 id='typo-node-parameter'),
    pytest.param(['plant_node.rate_hzz=1000.0'],
                 'plant_node: expected parameters of plant_node, got unknown parameter(s) '
                 'rate_hzz',
                 id='typo-plant-parameter'),
    pytest.param(['path_node.sped_mps=0.05'],
                 'path_node: expected parameters of path_node, got unknown parameter(s) '
                 'sped_mps',
                 id='typo-path-parameter'),
    pytest.param(['controller_node.gains.C4=1.0'],
                 'controller_node: expected parameters of controller_node, got unknown '
                 'parameter(s) gains.C4',
                 id='typo-gain'),
    pytest.param(['plant_node.robot.mc=1.0'],
                 'plant_node: expected parameters of plant_node, got unknown parameter(s) '
                 'robot.mc',
                 id='typo-robot-field'),
    pytest.param(['plant_node.disturbance.amplitud=[1.0, 1.0]'],
                 'plant_node: expected parameters of plant_node, got unknown parameter(s) '
                 'disturbance.amplitud', id='typo-disturbance-field'),
    pytest.param(['/**.control_rate_hz=400.0'], 'control_rate_hz',
                 id='control-period-not-whole-plant-steps'),
    pytest.param(['controller_node.control_rate_hz=50.0'], 'control_rate_hz',
                 id='control-rates-differ'),
    pytest.param(['plant_node.rate_hz=300.0'], 'plant_node.rate_hz',
                 id='plant-step-not-whole-ns'),
    pytest.param(['plant_node.rate_hz=-1000.0'], 'plant_node.rate_hz', id='plant-rate-negative'),
]

BAD_SETS = [
    pytest.param('controller_node.gains.C1', id='no-equals'),
    pytest.param('controller_node=1.0', id='no-parameter'),
    pytest.param('gains.C1=1.0', id='unknown-node'),
    pytest.param('controller_node.gains.Q=[1.0, 2.0', id='value-not-yaml'),
    pytest.param('=1.0', id='empty-target'),
]


def test_paper_scenario_loads():
    """The control case: without overrides everything below would pass."""
    scenario = Scenario.load()
    assert scenario.controller.switching == 'sign'
    assert scenario.steps == 24566


@pytest.mark.parametrize('overrides, field', BAD_OVERRIDES)
def test_bad_parameter_names_the_field(overrides, field):
    with pytest.raises(ParameterError, match=re.escape(field)):
        Scenario.load(overrides=overrides)


@pytest.mark.parametrize('text', BAD_SETS)
def test_malformed_set(text):
    with pytest.raises(ParameterError, match=re.escape(f'--set {text!r}')):
        Scenario.load(overrides=[text])
    with pytest.raises(ParameterError, match=r'NODE\.PARAM=VALUE|unknown node|not valid YAML'):
        apply_overrides({}, [text])


@pytest.mark.parametrize('name, value', [('r', 0.0), ('b', -0.39), ('m_c', float('nan')),
                                         ('I_w', float('inf')), ('m_w', -1.0), ('I_m', -1e-9),
                                         ('d', float('nan')), ('l', 0.0), ('I_c', 'heavy'),
                                         ('m_c', True)])
def test_robot_parameters_name_the_field(name, value):
    with pytest.raises(ParameterError, match=re.escape(f'robot.{name}:')):
        RobotParameters(**{**TABLE_1, name: value})


def test_robot_parameters_accept_numpy_scalars_and_zero_offset():
    robot = RobotParameters(**{**TABLE_1, 'm_c': np.float64(32.67), 'd': 0.0, 'm_w': 0})
    assert robot.m_c == 32.67 and isinstance(robot.m_c, float)
    assert robot.d == 0.0 and robot.m_w == 0.0


def test_robot_missing_field_is_named():
    values = dict(TABLE_1)
    del values['I_w']
    with pytest.raises(ParameterError,
                       match=r'plant_node\.robot: expected the fields .*, got no I_w'):
        RobotParameters.from_mapping(values, 'plant_node.robot')


def test_duration_must_be_positive():
    with pytest.raises(ParameterError, match='--duration'):
        Scenario.load(duration_s=-1.0)


# --- parameter files ----------------------------------------------------------------------

BAD_FILES = [
    pytest.param('plant_node:\n  ros__parameters: [rate_hz: 1000\n', id='not-yaml'),
    pytest.param('plant_node:\n  rate_hz: 1000.0\n', id='no-ros-parameters'),
    pytest.param('plant_node:\n  ros__parameters: 5\n', id='ros-parameters-not-mapping'),
    pytest.param('- plant_node\n- controller_node\n', id='not-a-mapping'),
    pytest.param('', id='empty'),
]


@pytest.mark.parametrize('text', BAD_FILES)
def test_bad_parameter_file_names_the_file(tmp_path, text):
    path = tmp_path / 'bad.yaml'
    path.write_text(text)
    with pytest.raises(ConfigFileError, match=re.escape(str(path))):
        read_parameter_file(path)
    with pytest.raises(ConfigFileError, match=re.escape(str(path))):
        Scenario.load(path)


def test_missing_parameter_file_names_the_file(tmp_path):
    path = tmp_path / 'absent.yaml'
    with pytest.raises(ConfigFileError, match=re.escape(str(path))):
        Scenario.load(path)


def test_config_file_error_is_a_twmr_error():
    assert issubclass(ConfigFileError, TwmrError)
    assert issubclass(ParameterError, TwmrError)


# --- through the CLI ------------------------------------------------------------------------

def run_cli(capsys, argv):
    code = cli.main(argv)
    captured = capsys.readouterr()
    return code, captured.out, captured.err


def assert_one_line_error(err: str, field: str) -> None:
    assert err.endswith('\n')
    lines = err.splitlines()
    assert len(lines) == 1, err
    assert lines[0].startswith('twmr run: error: ')
    assert field in lines[0]
    assert 'Traceback' not in err


CLI_CASES = [
    pytest.param(['--set', 'controller_node.switching=bang'], 'controller_node.switching',
                 id='switching'),
    pytest.param(['--set', 'controller_node.gains.Q=[15.0, -20.0]'],
                 'controller_node.gains.Q[1]', id='Q1-negative'),
    pytest.param(['--set', 'plant_node.robot.m_c=.nan'], 'plant_node.robot.m_c', id='m_c-nan'),
    pytest.param(['--set', 'plant_node.robot.r=0'], 'plant_node.robot.r', id='r-zero'),
    pytest.param(['--set', 'path_node.segments=["line 2.0", "arc 2.0 90", "line 0"]'],
                 'path_node.segments[2]', id='segment-zero-length'),
    pytest.param(['--set', 'controller_node.gainz.C1=1.0'], 'gainz.C1', id='typo'),
    pytest.param(['--set', 'controller_node.gains.C1'], '--set', id='malformed-set'),
    pytest.param(['--set', '/**.control_rate_hz=400.0'], 'control_rate_hz', id='control-rate'),
    pytest.param(['--duration=-5'], '--duration', id='duration-negative'),
]


@pytest.mark.parametrize('extra, field', CLI_CASES)
def test_cli_bad_input_exit_2_and_no_output(capsys, tmp_path, extra, field):
    out = tmp_path / 'run'
    code, stdout, err = run_cli(capsys, ['run', '--offline', '--out', str(out), *extra])
    assert code == 2
    assert_one_line_error(err, field)
    assert stdout == ''
    assert not out.exists()
    assert list(tmp_path.iterdir()) == []  # no staging folder either


@pytest.mark.parametrize('text', BAD_FILES[:2])
def test_cli_bad_config_file(capsys, tmp_path, text):
    config = tmp_path / 'bad.yaml'
    config.write_text(text)
    out = tmp_path / 'run'
    code, stdout, err = run_cli(capsys, ['run', '--offline', '--config', str(config),
                                         '--out', str(out)])
    assert code == 2
    assert_one_line_error(err, str(config))
    assert not out.exists()


@pytest.mark.parametrize('extra, field', CLI_CASES[:3] + CLI_CASES[-2:])
def test_cli_bad_input_leaves_existing_out_untouched(capsys, tmp_path, extra, field):
    out = tmp_path / 'run'
    out.mkdir()
    previous = b'{\n  "error_rms_mm": 0.1\n}\n'
    (out / 'metrics.json').write_bytes(previous)
    (out / 'notes.txt').write_bytes(b'keep me')
    code, _, err = run_cli(capsys, ['run', '--offline', '--out', str(out), *extra])
    assert code == 2
    assert_one_line_error(err, field)
    assert (out / 'metrics.json').read_bytes() == previous
    assert sorted(p.name for p in out.iterdir()) == ['metrics.json', 'notes.txt']
    assert sorted(p.name for p in tmp_path.iterdir()) == ['run']
