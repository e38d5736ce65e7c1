# Copyright 2026 twmr developers
# Licensed under the Apache License, Version 2.0 (see LICENSE).
"""``twmr compare``: the scenario × law matrix, its files, and its refusals."""
from __future__ import annotations

import json
from pathlib import Path

import pytest

from twmr_control.core.errors import ParameterError
from twmr_sim.analysis.compare import (
    comparison_markdown,
    MARKDOWN_COLUMNS,
    parse_list,
    write_comparison,
)
from twmr_sim.cli import main as cli
from twmr_sim.offline.runner import run_offline
from twmr_sim.offline.scenario import Scenario

COMMAND = ['compare', '--scenarios', 'nominal,disturbance_constant',
           '--laws', 'ismc,computed_torque', '--duration', '30']


@pytest.fixture(scope='module')
def compared(tmp_path_factory) -> Path:
    """One 4-cell comparison through the command line, shared by the tests below."""
    out = tmp_path_factory.mktemp('compare') / 'out'
    assert cli.main(COMMAND + ['--out', str(out)]) == 0
    return out


def test_compare_writes_json_markdown_and_figure(compared):
    assert sorted(p.name for p in compared.iterdir()) == [
        'comparison.json', 'comparison.md', 'comparison.png']
    assert not list(compared.parent.glob('.out.partial-*'))  # nothing half-written left
    assert (compared / 'comparison.png').read_bytes()[:8] == b'\x89PNG\r\n\x1a\n'


def test_comparison_json_has_one_cell_per_scenario_and_law(compared):
    cells = json.loads((compared / 'comparison.json').read_text())
    assert [(c['scenario'], c['law']) for c in cells] == [
        ('nominal', 'ismc'), ('nominal', 'computed_torque'),
        ('disturbance_constant', 'ismc'), ('disturbance_constant', 'computed_torque')]
    reference = run_offline(Scenario.load(duration_s=30.0)).metrics()
    for cell in cells:
        assert set(cell) == set(reference) | {'scenario', 'law', 'plant'}
        assert cell['plant'] == 'model'  # each scenario's own plant
        assert cell['duration_s'] == pytest.approx(30.0)
    nominal_ismc = cells[0]
    for key in ('error_rms_mm', 'error_max_mm', 'v_std_mm_s', 'torque_tv_nm_s',
                'settling_time_s'):
        assert nominal_ismc[key] == reference[key]  # the same run as `twmr run`
    by_cell = {(c['scenario'], c['law']): c for c in cells}
    assert by_cell['disturbance_constant', 'ismc']['error_rms_mm'] < 1.0
    assert by_cell['disturbance_constant', 'computed_torque']['error_rms_mm'] > 100.0


def test_comparison_markdown_is_a_table_of_the_cells(compared):
    text = (compared / 'comparison.md').read_text()
    rows = [line for line in text.splitlines()
            if line.startswith('| ') and not line.startswith('| ---')]
    assert rows[0] == '| ' + ' | '.join(MARKDOWN_COLUMNS) + ' |'
    assert len(rows) == 1 + 4
    assert rows[1].startswith('| nominal | ismc | model | 3.94 |')
    assert '| disturbance_constant | computed_torque | model | — |' in text  # never settles
    assert '--scenarios nominal,disturbance_constant' in text


def test_a_short_run_has_no_steady_state_numbers_and_still_a_figure(tmp_path):
    cell = {'scenario': 'nominal', 'law': 'ismc',
            **run_offline(Scenario.load(duration_s=5.0)).metrics()}
    row = comparison_markdown([cell]).splitlines()[-1]
    assert row.startswith('| nominal | ismc | model | 3.94 | — | — | — |')
    write_comparison(tmp_path / 'out', [cell])   # no bar to put on a log scale
    assert (tmp_path / 'out' / 'comparison.png').read_bytes()[:8] == b'\x89PNG\r\n\x1a\n'


def test_compare_puts_the_plants_side_by_side(tmp_path):
    pytest.importorskip('mujoco')
    out = tmp_path / 'out'
    assert cli.main(['compare', '--scenarios', 'nominal', '--laws', 'ismc',
                     '--plants', 'model,mujoco', '--duration', '12', '--out', str(out)]) == 0
    cells = json.loads((out / 'comparison.json').read_text())
    assert [(c['scenario'], c['law'], c['plant']) for c in cells] == [
        ('nominal', 'ismc', 'model'), ('nominal', 'ismc', 'mujoco')]
    model, engine = cells
    assert 'odometry_drift' in engine and 'odometry_drift' not in model
    assert abs(engine['settling_time_s']['1cm_1deg'] - model['settling_time_s']['1cm_1deg']) \
        <= 0.05
    text = (out / 'comparison.md').read_text()
    assert '| nominal | ismc | mujoco |' in text and '--plants model,mujoco' in text


@pytest.mark.parametrize('arguments, message', [
    (['--laws', 'ismc,pid'], '--laws: unknown pid'),
    (['--scenarios', 'nominal,nowhere'], "scenario 'nowhere': no such scenario"),
    (['--scenarios', ','], '--scenarios: expected a comma-separated list'),
    (['--duration', '-1'], '--duration: expected a value > 0'),
    (['--plants', 'model,gazebo'], '--plants: unknown gazebo'),
])
def test_bad_arguments_fail_before_anything_runs(tmp_path, capsys, arguments, message):
    out = tmp_path / 'out'
    assert cli.main(['compare', *arguments, '--out', str(out)]) == 2
    assert message in capsys.readouterr().err
    assert not out.exists()


def test_parse_list():
    assert parse_list(None, ('a', 'b'), '--x') == ['a', 'b']
    assert parse_list(' b, a ', ('a', 'b'), '--x') == ['b', 'a']
    with pytest.raises(ParameterError, match='--x: unknown c'):
        parse_list('a,c', ('a', 'b'), '--x')
