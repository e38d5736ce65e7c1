# Copyright 2026 twmr developers
# Licensed under the Apache License, Version 2.0 (see LICENSE).
"""The ROS graph in one process reproduces the offline run (STYLE.md, One code path).

Plant, path and controller nodes exchange real DDS messages on one executor, lockstep on sim
time; the offline runner calls the same step functions without ROS. Every column of the
time series agrees to 1e-9 and so do the metrics (except wall time and real-time factor).
The full paper run (245.66 s of sim time) takes one to three minutes here.
"""
from __future__ import annotations

import json
import math
import os
from pathlib import Path
import signal
import subprocess
import sys
from typing import Any, List

import numpy as np
import pytest

from twmr_sim.cli import main as cli
from twmr_sim.offline.runner import run_offline, RunResult, TIMESERIES_COLUMNS
from twmr_sim.offline.scenario import Scenario
from twmr_sim.ros.graph import run_graph

PROJECT_ROOT = Path(__file__).resolve().parents[1]
TOLERANCE = 1e-9
WALL_CLOCK_METRICS = {'wall_s', 'real_time_factor'}


def assert_same_value(ros: Any, offline: Any, where: str) -> None:
    """Recursive equality of metric values: numbers to 1e-9, None and structure exactly."""
    if isinstance(offline, dict):
        assert isinstance(ros, dict) and set(ros) == set(offline), where
        for key in offline:
            assert_same_value(ros[key], offline[key], f'{where}.{key}')
    elif isinstance(offline, (list, tuple)):
        assert isinstance(ros, (list, tuple)) and len(ros) == len(offline), where
        for index, (a, b) in enumerate(zip(ros, offline)):
            assert_same_value(a, b, f'{where}[{index}]')
    elif offline is None or isinstance(offline, (bool, str)):
        assert ros == offline, f'{where}: ROS {ros!r}, offline {offline!r}'
    else:
        assert ros is not None and math.isclose(ros, offline, rel_tol=TOLERANCE,
                                                abs_tol=TOLERANCE), \
            f'{where}: ROS {ros!r}, offline {offline!r}'


def assert_same_metrics(ros: dict, offline: dict) -> None:
    assert set(ros) == set(offline)
    for key in set(offline) - WALL_CLOCK_METRICS:
        assert_same_value(ros[key], offline[key], key)


def assert_same_run(ros: RunResult, offline: RunResult, steps: int) -> None:
    assert ros.timeseries.shape == offline.timeseries.shape == (steps + 1,
                                                                 len(TIMESERIES_COLUMNS))
    for index, name in enumerate(TIMESERIES_COLUMNS):
        np.testing.assert_allclose(ros.timeseries[:, index], offline.timeseries[:, index],
                                   rtol=0.0, atol=TOLERANCE, err_msg=f'column {name}')
    assert_same_metrics(ros.metrics(), offline.metrics())


def test_full_paper_run_through_ros_equals_offline():
    """The whole 245.66 s paper run, sign() switching, single-threaded executor."""
    scenario = Scenario.load()
    assert scenario.steps == 24566
    assert_same_run(run_graph(scenario, 'single'), run_offline(scenario), scenario.steps)



# The EventsExecutor run goes in a child process: when it stalls, it cannot be interrupted
# in-process, and the test must end.
EVENTS_RUN = """
import sys
import numpy as np
from twmr_sim.ros.graph import run_graph
from twmr_sim.offline.scenario import Scenario
scenario = Scenario.load(overrides=sys.argv[2:], duration_s=float(sys.argv[1]))
np.save('events_timeseries.npy', run_graph(scenario, 'events').timeseries)
"""
EVENTS_TIMEOUT_S = 120.0


def run_graph_on_events_executor(scenario_overrides: List[str], duration_s: float,
                                 folder: Path) -> RunResult:
    """``run_graph(scenario, 'events')`` in a child process, bounded by EVENTS_TIMEOUT_S."""
    env = os.environ.copy()  # ROS_DOMAIN_ID and localhost discovery from conftest
    env['ROS_LOG_DIR'] = str(folder / 'log')
    env['PYTHONPATH'] = os.pathsep.join([str(PROJECT_ROOT)] + [
        p for p in env.get('PYTHONPATH', '').split(os.pathsep) if p])
    process = subprocess.Popen(
        [sys.executable, '-c', EVENTS_RUN, str(duration_s), *scenario_overrides],
        cwd=folder, env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    try:
        try:
            output, _ = process.communicate(timeout=EVENTS_TIMEOUT_S)
        except subprocess.TimeoutExpired:
            pytest.fail(
                f'run_graph(..., "events") of {duration_s:g} s still running after '
                f'{EVENTS_TIMEOUT_S:g} s')
        assert process.returncode == 0, output
    finally:
        if process.poll() is None:
            process.send_signal(signal.SIGINT)
            try:
                process.wait(timeout=10.0)
            except subprocess.TimeoutExpired:
                process.kill()
                process.wait(timeout=10.0)
    return RunResult(np.load(folder / 'events_timeseries.npy'), wall_s=1.0)


def test_five_seconds_with_sat_switching_equal_offline():
    scenario = Scenario.load(overrides=['controller_node.switching=sat'], duration_s=5.0)
    assert scenario.controller.switching == 'sat'
    assert_same_run(run_graph(scenario, 'single'), run_offline(scenario), scenario.steps)


@pytest.mark.parametrize('switching', ['sign', 'sat'])
def test_five_seconds_on_the_events_executor_equal_offline(switching, tmp_path):
    """``--executor events``: the experimental EventsExecutor, the paper's sign() and sat."""
    overrides = [f'controller_node.switching={switching}']
    scenario = Scenario.load(overrides=overrides, duration_s=5.0)
    assert_same_run(run_graph_on_events_executor(overrides, 5.0, tmp_path),
                    run_offline(scenario), scenario.steps)


def test_cli_run_through_ros_writes_what_offline_writes(tmp_path):
    ros_out, offline_out = tmp_path / 'ros', tmp_path / 'offline'
    assert cli.main(['run', '--out', str(ros_out), '--duration', '3', '--no-bag']) == 0
    assert cli.main(['run', '--offline', '--out', str(offline_out), '--duration', '3']) == 0
    ros_files = sorted(p.name for p in ros_out.iterdir())
    assert ros_files == sorted(p.name for p in offline_out.iterdir())  # no bag with --no-bag
    assert {'metrics.json', 'timeseries.csv'} <= set(ros_files)

    ros_header = (ros_out / 'timeseries.csv').read_text().splitlines()[0]
    assert ros_header == (offline_out / 'timeseries.csv').read_text().splitlines()[0]
    assert tuple(ros_header.split(',')) == TIMESERIES_COLUMNS
    ros_rows = np.loadtxt(ros_out / 'timeseries.csv', delimiter=',', skiprows=1, ndmin=2)
    offline_rows = np.loadtxt(offline_out / 'timeseries.csv', delimiter=',', skiprows=1,
                              ndmin=2)
    assert ros_rows.shape == offline_rows.shape == (301, len(TIMESERIES_COLUMNS))
    for index, name in enumerate(TIMESERIES_COLUMNS):
        np.testing.assert_allclose(ros_rows[:, index], offline_rows[:, index], rtol=0.0,
                                   atol=TOLERANCE, err_msg=f'timeseries.csv column {name}')

    ros_metrics = json.loads((ros_out / 'metrics.json').read_text())
    offline_metrics = json.loads((offline_out / 'metrics.json').read_text())
    assert_same_metrics(ros_metrics, offline_metrics)
    assert ros_metrics['wall_s'] > 0.0
