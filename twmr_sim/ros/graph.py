# Copyright 2026 twmr developers
# Licensed under the Apache License, Version 2.0 (see LICENSE).
"""``twmr run`` through ROS: plant, path and controller nodes (and a recorder) in one process
on one executor, lockstep on sim time.

The nodes are the same classes ``ros2 run`` starts; they exchange real DDS messages. The
time series is taken from the nodes' in-process observers at each step (true state from the
plant, reference and output from the controller) and run through the same ``timeseries_row``
and metrics as the offline runner.
"""
from __future__ import annotations

from contextlib import ExitStack
import functools
import math
import os
from pathlib import Path
import shutil
import time
from typing import Any, Dict, List, Optional, Tuple

import numpy as np
import rclpy
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter

from twmr_control.core.controller import ControlOutput
from twmr_control.ros.controller_node import ControllerNode
from twmr_control.ros.path_node import PathNode
from twmr_control.core.tracking import tracking_error
from twmr_control.core.trajectory import ReferencePoint, Trajectory
from twmr_sim.plant.dynamics import State
from twmr_control.core.errors import TwmrError
from twmr_sim.offline.outputs import staged_output
from twmr_control.core.parameters import node_parameters
from twmr_sim.ros.plant_node import PlantNode
from twmr_sim.offline.runner import RunResult
from twmr_sim.offline.scenario import Scenario

STALL_TIMEOUT_S = 30.0
ODOM_TIMEOUT_OFF_S = 3600.0  # the controller's odometry timeout in lockstep (its maximum)


def _overrides(scenario: Scenario, node: str, extra: Dict[str, Any]) -> List[Parameter]:
    flat = node_parameters(scenario.parameters, node)
    flat.update(extra)
    return [Parameter(name, value=value) for name, value in flat.items()]


class RunMonitor:
    """Builds the time-series rows in-process: one per control period, when the plant
    decides the torque in force from t_k, with the true state, the reference at t_k, the
    errors of the true state and the last S the controller computed (as the offline runner's
    rows)."""

    def __init__(self, trajectory: Trajectory) -> None:
        self.rows: List[Tuple[float, ...]] = []
        self._sample = trajectory.sample
        self._surfaces = (math.nan, math.nan)
        self.first_output_at: Optional[float] = None  # perf_counter at t = 0 [s]
        self.first_output_cpu: Optional[float] = None

    def on_output(self, t_ns: int, measured: Tuple[float, ...], reference: ReferencePoint,
                  output: ControlOutput) -> None:
        self._surfaces = (output.s1, output.s2)

    def on_step(self, t_ns: int, state: State, torque: Tuple[float, float]) -> None:
        if self.first_output_at is None:
            self.first_output_at, self.first_output_cpu = time.perf_counter(), time.process_time()
        t = t_ns * 1e-9
        x, y, phi, v, omega = state[:5]
        reference = self._sample(t)
        e1, e2, e3 = tracking_error(x, y, phi, reference[0], reference[1], reference[2])
        self.rows.append((t, x, y, phi, v, omega, *reference, e1, e2, e3, *self._surfaces,
                          *torque))

    @property
    def t(self) -> float:
        return self.rows[-1][0] if self.rows else 0.0


class InProcessGraph:
    """The three nodes of a scenario on one executor in one rclpy context."""

    def __init__(self, scenario: Scenario, context: Context, executor: str = 'single',
                 namespace: str = '') -> None:
        self.scenario = scenario
        sim = {'use_sim_time': True}
        duration = scenario.steps * scenario.control_period_ns * 1e-9
        common = dict(context=context, namespace=namespace, qos_event_warnings=False)
        self.plant = PlantNode(parameter_overrides=_overrides(
            scenario, 'plant_node', {**sim, 'lockstep': True, 'duration_s': duration}), **common)
        self.path = PathNode(parameter_overrides=_overrides(scenario, 'path_node', sim), **common)
        # Lockstep time moves only when the controller answers, so no odometry can be late;
        # a stall of the machine must not end in an odometry timeout and change the run.
        self.controller = ControllerNode(parameter_overrides=_overrides(
            scenario, 'controller_node', {**sim, 'odom_timeout_s': ODOM_TIMEOUT_OFF_S}),
            **common)
        self.nodes: List[Node] = [self.plant, self.path, self.controller]
        self.kind = executor
        if executor == 'events':
            from rclpy.experimental import EventsExecutor
            self.executor: Any = EventsExecutor(context=context)
        else:
            self.executor = SingleThreadedExecutor(context=context)
        self.monitor = RunMonitor(scenario.trajectory)
        self.plant.step_listeners.append(self.monitor.on_step)
        self.controller.output_listeners.append(self.monitor.on_output)

    def add_recorder(self, recorder: Any) -> None:
        """Add a RecorderNode and wait until it has matched every publisher it records."""
        self.nodes.append(recorder)
        for node in (self.path, self.controller, recorder):  # the plant starts once added
            self.executor.add_node(node)
        if not recorder.wait_until_ready(self.executor, timeout_sec=STALL_TIMEOUT_S,
                                         topics=self.recorded_topics()):
            raise TwmrError('recorder: not matched with the publishers of '
                            + ', '.join(recorder.missing_topics() or self.recorded_topics())
                            + f' after {STALL_TIMEOUT_S:g} s')
        # The latched path and first reference were published before the recorder existed:
        # it gets them from the writers' history, which keeps only the last 10, so it must
        # have them before the plant starts and the reference stream pushes them out.
        self._wait_until_recorded(recorder, 'before the start')

    def _wait_until_recorded(self, recorder: Any, when: str) -> None:
        """Spin until the recorder holds every message the nodes have published."""
        expected = {self.controller.resolve_topic_name(name): count
                    for name, count in self.expected_counts().items()}
        deadline = time.monotonic() + STALL_TIMEOUT_S
        while True:
            received = recorder.received_counts()
            short = {name: (received.get(name, 0), count) for name, count in expected.items()
                     if received.get(name, 0) < count}
            if not short:
                return
            if time.monotonic() > deadline:
                raise TwmrError(f'recorder: messages missing {when}: ' + ', '.join(
                    f'{name} {got}/{count}' for name, (got, count) in short.items()))
            self.executor.spin_once(timeout_sec=0.05)

    def recorded_topics(self) -> List[str]:
        return [self.plant.resolve_topic_name(name) for name in self.expected_counts()]

    def expected_counts(self) -> Dict[str, int]:
        """Messages each contract topic carried, counted at the publishers."""
        states = self.plant.published
        return {'/clock': states, 'odom': self.plant.published_odom, 'ground_truth': states,
                'joint_states': states, 'reference': self.path.published, 'path': 1,
                'wheel_torques': self.controller.published_torques,
                'controller_node/state': self.controller.published_states,
                'controller_node/active': self.controller.published_active}

    def drain(self, recorder: Any) -> None:
        """Spin until the recorder holds every message the nodes published, then close it."""
        self._wait_until_recorded(recorder, 'after the run')
        recorder.close()

    def run(self) -> float:
        """Spin until the controller has answered the last stamp.

        Returns the wall time [s] of the loop from the first step (t = 0) to the last, so
        discovery and start-up are not counted; ``cpu_s`` is the process CPU time over the
        same span (all threads, DDS included), ``startup_s`` the time before t = 0.
        """
        for node in self.nodes[:3]:
            if node not in self.executor.get_nodes():
                self.executor.add_node(node)
        started = last_progress = time.perf_counter()
        last_t = -1.0
        monitor = self.monitor
        spin_once = self.executor.spin_once
        if self.kind == 'events':  # it can miss a wake-up for a message already queued
            spin_once = functools.partial(spin_once, timeout_sec=1.0)
        plant = self.plant
        while not plant.done:
            # No timeout: rclpy builds a timer per timed wait. The plant's 1 s steady timer
            # wakes the executor often enough for the stall check.
            spin_once()
            now = time.perf_counter()
            if monitor.t != last_t:
                last_t, last_progress = monitor.t, now
            elif now - last_progress > STALL_TIMEOUT_S:
                raise TwmrError(f'ROS graph stalled at t = {monitor.t:.2f} s: the plant did '
                                f'not advance for {STALL_TIMEOUT_S:g} s')
        end, end_cpu = time.perf_counter(), time.process_time()
        self.startup_s = (monitor.first_output_at or end) - started
        self.cpu_s = end_cpu - (monitor.first_output_cpu or end_cpu)
        return end - (monitor.first_output_at or end)

    def result(self, wall_s: float) -> RunResult:
        faults = None
        if self.scenario.odometry.active:  # the same counts as the offline runner's
            channel = self.plant.channel
            faults = {'odometry_published': channel.published,
                      'odometry_dropped': channel.dropped,
                      'odometry_latency_s': channel.latency_ns * 1e-9,
                      'controller_steps': self.controller.published_states,
                      'command_timeout_periods': self.plant.watchdog.timeout_periods}
        return RunResult(np.array(self.monitor.rows, dtype=float), wall_s, faults)

    def close(self) -> None:
        self.executor.shutdown()
        for node in reversed(self.nodes):
            node.destroy_node()


def run_graph(scenario: Scenario, executor: str = 'single',
              bag: Optional[Path] = None) -> RunResult:
    """Run ``scenario`` through the ROS graph in a private rclpy context.

    With ``bag``, a recorder in the same executor records every message of the run there:
    it is subscribed and matched to every publisher before the plant starts, and the run
    ends only once it holds every message the nodes published. The bag is closed (complete
    and indexed) even when the run fails.
    """
    context = Context()
    rclpy.init(context=context)
    with ExitStack() as stack:
        stack.callback(rclpy.try_shutdown, context=context)
        graph = InProcessGraph(scenario, context, executor)
        stack.callback(graph.close)
        if bag is None:
            return graph.result(graph.run())
        from twmr_sim.bag.recorder_node import RecorderNode
        recorder = RecorderNode(output=bag, context=context, qos_event_warnings=False,
                                parameter_overrides=[Parameter('use_sim_time', value=True)])
        graph.add_recorder(recorder)
        wall = graph.run()
        graph.drain(recorder)
        return graph.result(wall)


def run_ros(scenario: Scenario, out: Path, record: bool = True,
            executor: str = 'single') -> Dict[str, Any]:
    """``twmr run`` (ROS mode): run, then write metrics.json, timeseries.csv and bag/."""
    from twmr_sim.cli.run import write_run_files
    with staged_output(out) as staging:
        bag = staging / 'bag' if record else None
        try:
            result = run_graph(scenario, executor, bag)
        except TwmrError as exc:
            if bag is None or not bag.exists():
                raise
            out.mkdir(parents=True, exist_ok=True)
            shutil.rmtree(out / 'bag', ignore_errors=True)
            os.replace(bag, out / 'bag')  # what was recorded is kept
            raise TwmrError(f'{exc}; the bag recorded until then is in {out / "bag"}') \
                from None
        return write_run_files(staging, result, scenario)
