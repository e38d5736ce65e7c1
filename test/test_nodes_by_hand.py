# Copyright 2026 twmr developers
# Licensed under the Apache License, Version 2.0 (see LICENSE).
"""The three nodes started by hand, each in its own process, as the README runs them.

    python -m twmr_sim.plant_node --ros-args --params-file config/paper.yaml
    python -m twmr_control.path_node --ros-args --params-file config/paper.yaml
    python -m twmr_control.controller_node --ros-args --params-file config/paper.yaml

Lockstep on sim time: an observer in the test process joins ``ground_truth`` and
``reference`` by stamp and checks the tracking error; SIGINT then ends every process with
exit code 0. A bad parameter at start ends the process with exit code 1 and one line on
stderr naming the parameter, no traceback.

Note on ``-p``: a plain ``-p NAME:=VALUE`` is a ``/**`` rule, and rcl lets a node's own
section of a ``--params-file`` win over ``/**`` whatever the order on the command line, so
with config/paper.yaml an override has to be node-qualified (``-p controller_node:NAME:=V``).
And rcl keeps the file's value when a node-qualified ``-p`` gives a string for a parameter
the file has as a number, so a non-number is tried without the file.
"""
from __future__ import annotations

from contextlib import contextmanager, ExitStack
import math
import os
from pathlib import Path
import signal
import subprocess
import sys
import time
from typing import Dict, Iterator, List, Sequence

import pytest

from twmr_control.core.tracking import tracking_error
from twmr_control.ros.conversions import read_odometry

PROJECT_ROOT = Path(__file__).resolve().parents[1]
PAPER = ['--params-file', 'config/paper.yaml']
NODES = ('twmr_sim.ros.plant_node', 'twmr_control.ros.path_node',
         'twmr_control.ros.controller_node')
STOP_TIMEOUT_S = 30.0
BAD_START_TIMEOUT_S = 60.0
RUN_TIMEOUT_S = 300.0
SIM_END_NS = 20_000_000_000
SETTLED_NS = 5_000_000_000
PERIOD_NS = 10_000_000


def child_env(log_dir: Path) -> Dict[str, str]:
    env = os.environ.copy()  # ROS_DOMAIN_ID and localhost discovery from conftest
    env['ROS_LOG_DIR'] = str(log_dir)
    env['PYTHONPATH'] = os.pathsep.join(
        [str(PROJECT_ROOT)] + [p for p in env.get('PYTHONPATH', '').split(os.pathsep) if p])
    env['PYTHONUNBUFFERED'] = '1'
    return env


class Child:
    """One node process; stdout and stderr go to files (a full pipe would block it)."""

    def __init__(self, module: str, args: Sequence[str], folder: Path,
                 options: Sequence[str] = ()) -> None:
        folder.mkdir(parents=True, exist_ok=True)
        self.name = module
        self._out = open(folder / f'{module}.stdout', 'w+')
        self._err = open(folder / f'{module}.stderr', 'w+')
        self.process = subprocess.Popen(
            [sys.executable, '-m', module, *options, '--ros-args', *args], cwd=PROJECT_ROOT,
            env=child_env(folder / 'log'), stdout=self._out, stderr=self._err, text=True)

    @property
    def stderr(self) -> str:
        self._err.flush()
        return Path(self._err.name).read_text()

    def stop(self) -> None:
        """SIGINT, then a bounded wait, then SIGKILL; never leaves the process behind."""
        process = self.process
        try:
            if process.poll() is None:
                process.send_signal(signal.SIGINT)
                try:
                    process.wait(timeout=STOP_TIMEOUT_S)
                except subprocess.TimeoutExpired:
                    process.kill()
                    process.wait(timeout=STOP_TIMEOUT_S)
        finally:
            self._out.close()
            self._err.close()

    def wait_for_exit(self, timeout_s: float) -> int:
        try:
            return self.process.wait(timeout=timeout_s)
        except subprocess.TimeoutExpired:
            pytest.fail(f'{self.name} still running after {timeout_s:g} s; stderr:\n'
                        f'{self.stderr}')


@contextmanager
def children(specs: Sequence[Sequence], folder: Path) -> Iterator[List[Child]]:
    started: List[Child] = []
    try:
        for module, args in specs:
            started.append(Child(module, args, folder))
        yield started
    finally:
        for child in started:
            if child.process.poll() is None:
                child.process.send_signal(signal.SIGINT)
        for child in started:
            child.stop()


# --- lockstep: three processes --------------------------------------------------------------


def test_three_processes_track_the_path_in_lockstep(ros_context, tmp_path):
    """The tracking error is checked first; the exits on SIGINT after it."""
    from nav_msgs.msg import Odometry
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.node import Node
    from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

    truth: Dict[int, tuple] = {}
    reference: Dict[int, tuple] = {}

    def keep(store: Dict[int, tuple]):
        def callback(msg: Odometry) -> None:
            t_ns, x, y, phi, _, _ = read_odometry(msg)
            store[t_ns] = (x, y, phi)
        return callback

    observer = Node('by_hand_observer', context=ros_context)
    executor = SingleThreadedExecutor(context=ros_context)
    try:
        deep = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=5000,
                          reliability=ReliabilityPolicy.RELIABLE)
        latched = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=5000,
                             reliability=ReliabilityPolicy.RELIABLE,
                             durability=DurabilityPolicy.TRANSIENT_LOCAL)
        subscriptions = [
            observer.create_subscription(Odometry, '/ground_truth', keep(truth), deep),
            observer.create_subscription(Odometry, '/reference', keep(reference), latched)]
        executor.add_node(observer)
        # plant and path first, and the controller (without which the plant cannot step)
        # only once this observer is matched with them, so it sees the run from t = 0
        with children([(module, PAPER) for module in NODES[:2]], tmp_path) as nodes, \
                ExitStack() as later:
            deadline = time.monotonic() + RUN_TIMEOUT_S
            while not all(sub.get_publisher_count() for sub in subscriptions):
                executor.spin_once(timeout_sec=0.1)
                assert time.monotonic() < deadline, 'observer never matched plant and path'
            nodes += later.enter_context(children([(NODES[2], PAPER)], tmp_path))
            while not truth or max(truth) < SIM_END_NS:
                executor.spin_once(timeout_sec=0.1)
                for child in nodes:
                    assert child.process.poll() is None, \
                        f'{child.name} exited early ({child.process.returncode}):\n{child.stderr}'
                assert time.monotonic() < deadline, (
                    f'sim time only reached {max(truth, default=0) * 1e-9:.2f} s of 20 s in '
                    f'{RUN_TIMEOUT_S:g} s')
            for child in nodes:
                child.process.send_signal(signal.SIGINT)
            exits = {child.name: (child.wait_for_exit(STOP_TIMEOUT_S), child.stderr)
                     for child in nodes}
    finally:
        executor.shutdown()
        observer.destroy_node()

    # every 10 ms stamp seen on ground_truth is one the plant really stepped to
    assert all(stamp % PERIOD_NS == 0 for stamp in truth)
    settled = [stamp for stamp in sorted(set(truth) & set(reference))
               if SETTLED_NS < stamp <= SIM_END_NS]
    grid = (SIM_END_NS - SETTLED_NS) // PERIOD_NS
    assert len(settled) >= 0.9 * grid, \
        f'only {len(settled)} of {grid} stamps in (5, 20] s had both truth and reference'
    errors = {}
    for stamp in settled:
        e1, e2, _ = tracking_error(*truth[stamp], *reference[stamp])
        errors[stamp] = math.hypot(e1, e2)
    worst = max(errors, key=errors.get)
    assert errors[worst] < 0.01, \
        f'tracking error {errors[worst] * 1e3:.2f} mm at t = {worst * 1e-9:.2f} s'

    # then: SIGINT ended every process cleanly
    assert {name: code for name, (code, _) in exits.items()} == {name: 0 for name in NODES}, \
        {name: stderr[-2000:] for name, (_, stderr) in exits.items()}
    for name, (_, stderr) in exits.items():
        assert 'Traceback' not in stderr, f'{name} stderr:\n{stderr}'


# --- a bad parameter at start ---------------------------------------------------------------

BAD_STARTS = [
    pytest.param('twmr_control.ros.controller_node', ['-p', 'gains.C1:=-1.0'], 'gains.C1',
                 id='controller-C1-negative'),
    pytest.param('twmr_control.ros.controller_node',
                 PAPER + ['-p', 'controller_node:gains.C1:=-1.0'],
                 'gains.C1', id='controller-C1-negative-over-paper'),
    pytest.param('twmr_control.ros.controller_node',
                 PAPER + ['-p', 'controller_node:gains.C3:=0.0'],
                 'gains.C3', id='controller-C3-zero'),
    pytest.param('twmr_control.ros.controller_node', PAPER + ['-p', 'gains.CC1:=3.0'], 'gains.CC1',
                 id='controller-typo'),
    pytest.param('twmr_control.ros.controller_node',
                 PAPER + ['-p', 'controller_node:switching:=bang'],
                 'switching', id='controller-switching-unknown'),
    pytest.param('twmr_sim.ros.plant_node', ['-p', 'rate_hz:=0.0'], 'rate_hz',
                 id='plant-rate-zero'),
    pytest.param('twmr_sim.ros.plant_node', PAPER + ['-p', 'plant_node:rate_hz:=0.0'], 'rate_hz',
                 id='plant-rate-zero-over-paper'),
    pytest.param('twmr_sim.ros.plant_node', ['-p', 'rate_hz:=fast'], 'rate_hz',
                 id='plant-rate-not-a-number'),
    pytest.param('twmr_sim.ros.plant_node', PAPER + ['-p', 'plant_node:rate_hz:=500'], 'rate_hz',
                 id='plant-rate-an-integer'),
    pytest.param('twmr_sim.ros.plant_node', PAPER + ['-p', 'rate_hzz:=1000.0'], 'rate_hzz',
                 id='plant-typo'),
    pytest.param('twmr_control.ros.path_node', PAPER + ['-p', 'path_node:speed_mps:=-1.0'],
                 'speed_mps', id='path-speed-negative'),
]


def assert_refused_at_start(module: str, args: Sequence[str], parameter: str,
                            folder: Path) -> None:
    with children([(module, args)], folder) as (child,):
        code = child.wait_for_exit(BAD_START_TIMEOUT_S)
        lines = [line for line in child.stderr.splitlines() if line.strip()]
    assert code != 0, f'{module} accepted {args}'
    assert len(lines) == 1, f'{module}: expected one line on stderr, got:\n' + '\n'.join(lines)
    assert parameter in lines[0], f'{module}: {lines[0]!r} does not name {parameter}'
    assert 'Traceback' not in lines[0]


@pytest.mark.parametrize('module, args, parameter', BAD_STARTS)
def test_bad_parameter_at_start_exits_with_one_line(module, args, parameter, tmp_path):
    assert_refused_at_start(module, args, parameter, tmp_path)


def test_typo_in_a_parameter_file_exits_with_one_line(tmp_path):
    """A parameter file with a misspelt controller gain (``Cl`` for ``C1``)."""
    typo = tmp_path / 'typo.yaml'
    typo.write_text('controller_node:\n  ros__parameters:\n    gains:\n      Cl: 12.0\n')
    assert_refused_at_start('twmr_control.ros.controller_node',
                            PAPER + ['--params-file', str(typo)], 'gains.Cl', tmp_path)


@pytest.mark.parametrize('args, parameter', [
    pytest.param(['--params-file', 'config/no_such_file.yaml'], 'no_such_file.yaml',
                 id='missing-params-file'),
    pytest.param(['-p', 'gains.C1:=[1.0'], 'gains.C1', id='unparsable-rule'),
])
def test_unreadable_arguments_exit_without_traceback(args, parameter, tmp_path):
    """The node's own message must come last and name what was wrong.

    Rcl itself logs one ``[ERROR] ... Failed to parse global arguments`` line first.
    """
    with children([('twmr_control.ros.controller_node', args)], tmp_path) as (child,):
        code = child.wait_for_exit(BAD_START_TIMEOUT_S)
        stderr = child.stderr
    lines = [line for line in stderr.splitlines() if line.strip()]
    assert code != 0
    assert 'Traceback' not in stderr, stderr
    assert lines and parameter in lines[-1], stderr


# --- executors and signals ------------------------------------------------------------------

NODE_NAMES = {'twmr_sim.ros.plant_node': 'plant_node',
              'twmr_control.ros.path_node': 'path_node',
              'twmr_control.ros.controller_node': 'controller_node'}


def wait_until_in_graph(context, name: str, child: Child) -> None:
    """Until a node called ``name`` is in the ROS graph (the process has built its node)."""
    from rclpy.node import Node
    watcher = Node('signal_test_watcher', context=context)
    try:
        deadline = time.monotonic() + BAD_START_TIMEOUT_S
        while name not in watcher.get_node_names():
            assert child.process.poll() is None, f'{name} exited early:\n{child.stderr}'
            assert time.monotonic() < deadline, f'{name} not in the graph:\n{child.stderr}'
            time.sleep(0.1)
    finally:
        watcher.destroy_node()


@pytest.mark.parametrize('executor', [
    pytest.param([], id='events-by-default'),
    pytest.param(['--executor', 'single'], id='single'),
])
@pytest.mark.parametrize('signum', [signal.SIGINT, signal.SIGTERM], ids=['SIGINT', 'SIGTERM'])
@pytest.mark.parametrize('module', NODES)
def test_every_node_exits_0_on_a_signal(module, signum, executor, ros_context, tmp_path):
    """Every executable, on either executor, ends cleanly on SIGINT and SIGTERM: exit 0."""
    child = Child(module, PAPER + ['-p', 'use_sim_time:=false'], tmp_path, executor)
    try:
        wait_until_in_graph(ros_context, NODE_NAMES[module], child)
        child.process.send_signal(signum)
        code = child.wait_for_exit(STOP_TIMEOUT_S)
        stderr = child.stderr
    finally:
        child.stop()
    assert code == 0, stderr
    assert 'Traceback' not in stderr, stderr


def test_an_unknown_executor_exits_1_with_one_line(tmp_path):
    child = Child('twmr_control.ros.controller_node', PAPER, tmp_path, ['--executor', 'fast'])
    try:
        code = child.wait_for_exit(BAD_START_TIMEOUT_S)
        lines = [line for line in child.stderr.splitlines() if line.strip()]
    finally:
        child.stop()
    assert code == 1
    assert len(lines) == 1 and '--executor' in lines[0] and "'fast'" in lines[0], lines
