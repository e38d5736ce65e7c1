# Copyright 2026 twmr developers
# Licensed under the Apache License, Version 2.0 (see LICENSE).
"""The MuJoCo plant behind ``plant_node``: the paper run through ROS, the slip run's report.

Real nodes, real DDS, the real engine; thresholds are the issue's physics figures.
"""
from __future__ import annotations

import json
import os
from pathlib import Path
import subprocess
import sys

import numpy as np
import pytest

from twmr_sim.cli import main as cli
from twmr_sim.offline.runner import run_offline, TIMESERIES_COLUMNS
from twmr_sim.offline.scenario import Scenario
from twmr_sim.ros.graph import run_graph

pytest.importorskip('mujoco')

PROJECT_ROOT = Path(__file__).resolve().parents[1]
PAPER_S = 30.0  # long enough for the steady state (metrics after 10 s)


def test_paper_run_on_mujoco_through_ros_settles_and_equals_offline():
    """Lockstep on the engine is as deterministic as on the model: ROS = offline.

    To 1e-9, as on the model plant (the odometry's heading goes through a quaternion).
    """
    scenario = Scenario.load(overrides=['plant_node.engine=mujoco'], duration_s=PAPER_S)
    ros = run_graph(scenario)
    offline = run_offline(scenario)
    assert ros.timeseries.shape == offline.timeseries.shape == (scenario.steps + 1,
                                                                len(TIMESERIES_COLUMNS))
    np.testing.assert_allclose(ros.timeseries, offline.timeseries, rtol=0.0, atol=1e-9)
    metrics = ros.metrics()
    assert metrics['odometry_drift'] == pytest.approx(offline.metrics()['odometry_drift'],
                                                      rel=1e-6, abs=1e-9)
    assert metrics['settling_time_s']['1cm_1deg'] <= 6.0
    assert metrics['error_rms_mm'] <= 1.0  # on the engine's truth (ground_truth)
    assert metrics['odometry_drift']['position_max_mm'] < 1.0  # no slip at μ = 3


def test_slip_run_through_ros_is_reported_with_its_odometry_drift(tmp_path):
    run = tmp_path / 'slip'
    assert cli.main(['run', '--scenario', 'slip', '--duration', '3', '--out', str(run)]) == 0
    recorded = json.loads((run / 'metrics.json').read_text())
    assert cli.main(['report', str(run)]) == 0
    report = run / 'report'
    metrics = json.loads((report / 'metrics.json').read_text())
    assert metrics.keys() == recorded.keys()
    drift = metrics['odometry_drift']
    assert abs(drift['heading_final_deg']) > 1.0 and drift['position_final_mm'] > 5.0
    assert drift['position_max_mm'] == pytest.approx(
        recorded['odometry_drift']['position_max_mm'], rel=1e-9)
    assert max(metrics['torque_peak_nm']) <= 20.0  # finite, within the actuators
    assert (report / 'odometry_drift.png').read_bytes()[:8] == b'\x89PNG\r\n\x1a\n'
    assert '](odometry_drift.png)' in (report / 'report.md').read_text()


def test_model_plant_report_has_no_drift(tmp_path):
    run = tmp_path / 'model'
    assert cli.main(['run', '--duration', '0.5', '--out', str(run)]) == 0
    assert cli.main(['report', str(run)]) == 0
    assert 'odometry_drift' not in json.loads((run / 'report' / 'metrics.json').read_text())
    assert not (run / 'report' / 'odometry_drift.png').exists()


def test_plant_node_refuses_a_bad_mujoco_parameter_with_one_line(tmp_path):
    env = dict(os.environ, ROS_LOG_DIR=str(tmp_path),
               PYTHONPATH=os.pathsep.join([str(PROJECT_ROOT), os.environ.get('PYTHONPATH', '')]))
    done = subprocess.run(
        [sys.executable, '-m', 'twmr_sim.ros.plant_node', '--ros-args', '--params-file',
         'config/paper.yaml', '-p', 'plant_node:engine:=mujoco',
         '-p', 'plant_node:mujoco.caster_x_m:=0.2'],
        cwd=PROJECT_ROOT, env=env, capture_output=True, text=True, timeout=60)
    lines = [line for line in done.stderr.splitlines() if line.strip()]
    assert done.returncode == 1
    assert len(lines) == 1 and 'plant_node.mujoco.caster_x_m' in lines[0], done.stderr
