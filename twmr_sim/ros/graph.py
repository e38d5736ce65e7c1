# Copyright 2026 twmr developers
# Licensed under the Apache License, Version 2.0 (see LICENSE).
"""``twmr run`` through ROS: the nodes in one process on one executor, lockstep on sim time.

The nodes: plant, path and controller (and a recorder). They are the classes ``ros2 run``
starts and exchange real DDS messages. The time series comes from the nodes' in-process
observers (true state from the plant, S from the controller) through the offline runner's
``timeseries_row`` and metrics.
"""
from __future__ import annotations

from contextlib import ExitStack
import functools
import math
import os
from pathlib import Path
import shutil
import time
from typing import Any, Callable, Dict, List, Optional, Tuple

import numpy as np
import rclpy
from rclpy.context import Context
from rclpy.node import Node
from rclpy.parameter import Parameter

from twmr_control.core.controller import ControlOutput
from twmr_control.core.errors import TwmrError
from twmr_control.core.parameters import node_parameters
from twmr_control.core.trajectory import ReferencePoint
from twmr_control.ros import EXECUTORS
from twmr_control.ros.controller_node import ControllerNode
from twmr_control.ros.node import make_executor, SPIN_TIMEOUT_S
from twmr_control.ros.path_node import PathNode
from twmr_sim.offline.metrics import GoalWatch
from twmr_sim.offline.outputs import staged_output, write_run_files
from twmr_sim.offline.runner import fault_counts, RunResult
from twmr_sim.offline.scenario import Scenario
from twmr_sim.offline.timeseries import timeseries_row
from twmr_sim.plant.dynamics import State
from twmr_sim.ros.plant_node import PlantNode

STALL_TIMEOUT_S = 30.0
ODOM_TIMEOUT_OFF_S = 3600.0  # the controller's odometry timeout in lockstep (its maximum)
REFERENCE_TIMEOUT_OFF_S = 60.0  # its exact-sync wait for a reference (its maximum)


def _overrides(scenario: Scenario, node: str, extra: Dict[str, Any]) -> List[Parameter]:
    """The parameters of ``node`` in ``scenario``, with ``extra`` on top, as rclpy overrides."""
    flat = node_parameters(scenario.parameters, node)
    flat.update(extra)
    return [Parameter(name, value=value) for name, value in flat.items()]


class RunMonitor:
    """The time-series rows of a graph run, built in-process as the offline runner's.

    One row per control period, when the plant decides the torque in force from t_k: the
    true state, the reference at t_k, the errors of the true state and the last S the
    controller computed.

    Args:
        path: The path node, whose reference in force at t_k goes in the row (its trajectory
            changes with a plan).
    """

    def __init__(self, path: PathNode) -> None:
        self.rows: List[Tuple[float, ...]] = []
        self._reference = path.current_reference
        self._surfaces = (math.nan, math.nan)
        self.first_output_at: Optional[float] = None  # perf_counter at t = 0 [s]
        self.first_output_cpu: Optional[float] = None

    def on_output(self, t_ns: int, measured: Tuple[float, ...], reference: ReferencePoint,
                  output: ControlOutput) -> None:
        """The controller's output listener: keep S of its last step."""
        self._surfaces = (output.s1, output.s2)

    def on_step(self, t_ns: int, state: State, torque: Tuple[float, float]) -> None:
        """The plant's step listener: one row at t_k = ``t_ns`` [ns] with ``torque`` [N·m]."""
        if self.first_output_at is None:
            self.first_output_at, self.first_output_cpu = time.perf_counter(), time.process_time()
        t = t_ns * 1e-9
        self.rows.append(timeseries_row(t, state, self._reference(t_ns), self._surfaces,
                                        torque))

    @property
    def t(self) -> float:
        """Time of the last row [s] (0 before the first)."""
        return self.rows[-1][0] if self.rows else 0.0


class InProcessGraph:
    """The three nodes of a scenario on one executor in one rclpy context.

    Args:
        scenario: The set-up; the nodes get its parameters, on sim time, the plant in lockstep.
        context: The rclpy context of the nodes and the executor.
        executor: ``single`` (SingleThreadedExecutor) or ``events`` (EventsExecutor).
        namespace: Namespace of the three nodes.
    """

    def __init__(self, scenario: Scenario, context: Context, executor: str = EXECUTORS[0],
                 namespace: str = '') -> None:
        self.scenario = scenario
        sim = {'use_sim_time': True}
        duration = scenario.steps * scenario.control_period_ns * 1e-9
        common = dict(context=context, namespace=namespace, qos_event_warnings=False)
        self.plant = PlantNode(parameter_overrides=_overrides(
            scenario, 'plant_node', {**sim, 'lockstep': True, 'duration_s': duration}), **common)
        self.path = PathNode(parameter_overrides=_overrides(scenario, 'path_node', sim), **common)
        # Lockstep time moves only when the controller answers, so no odometry can be late;
        # a stall of the machine (or a path node busy with a new plan) must not end in an
        # odometry or reference timeout and change the run.
        self.controller = ControllerNode(parameter_overrides=_overrides(
            scenario, 'controller_node', {**sim, 'odom_timeout_s': ODOM_TIMEOUT_OFF_S,
                                          'reference_timeout_s': REFERENCE_TIMEOUT_OFF_S}),
            **common)
        self.nodes: List[Node] = [self.plant, self.path, self.controller]
        self.kind = executor
        self.executor: Any = make_executor(executor, context)
        self.monitor = RunMonitor(self.path)
        self.plant.step_listeners.append(self.monitor.on_step)
        self.controller.output_listeners.append(self.monitor.on_output)

    def add_recorder(self, recorder: Any) -> None:
        """Add a RecorderNode and wait until it has matched every publisher it records.

        Raises:
            TwmrError: It did not match them, or receive the latched messages, in
                ``STALL_TIMEOUT_S``.
        """
        self.nodes.append(recorder)
        for node in (self.path, self.controller, recorder):  # the plant starts once added
            self.executor.add_node(node)
        if not recorder.wait_until_ready(self.executor, timeout_sec=STALL_TIMEOUT_S,
                                         topics=self.recorded_topics()):
            raise TwmrError(f'recorder: expected a match with every publisher within '
                            f'{STALL_TIMEOUT_S:g} s, got none for '
                            + ', '.join(recorder.missing_topics() or self.recorded_topics()))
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
                raise TwmrError(f'recorder: expected every message published {when}, got '
                                + ', '.join(f'{name} {got}/{count}'
                                            for name, (got, count) in short.items()))
            self.executor.spin_once(timeout_sec=0.05)

    def recorded_topics(self) -> List[str]:
        """The fully qualified names of the topics a recorder must hold."""
        return [self.plant.resolve_topic_name(name) for name in self.expected_counts()]

    def expected_counts(self) -> Dict[str, int]:
        """Messages each contract topic carried, counted at the publishers."""
        states = self.plant.published
        return {'/clock': states, 'odom': self.plant.published_odom, 'ground_truth': states,
                'joint_states': states, 'reference': self.path.published,
                'path': self.path.published_paths, 'reference_accel': self.path.published_accel,
                'path_node/goal': self.path.published_goals,
                **({'cmd_vel': self.controller.published_twists} if self.controller.twist_output
                   else {'wheel_torques': self.controller.published_torques}),
                'controller_node/state': self.controller.published_states,
                'controller_node/active': self.controller.published_active,
                'controller_node/goal_reached': self.controller.published_goal_reached}

    def drain(self, recorder: Any) -> None:
        """Spin until the recorder holds every message the nodes published, then close it."""
        self._wait_until_recorded(recorder, 'after the run')
        recorder.close()

    def run(self, until_goal: bool = False) -> float:
        """Spin until the controller has answered the last stamp (or the goal, if asked).

        Also sets ``cpu_s``, the process CPU time (all threads, DDS included) over the same
        span [s], and ``startup_s``, the time before t = 0 [s].

        Returns:
            The wall time of the loop from the first step (t = 0) to the last [s], without
            discovery and start-up.

        Raises:
            TwmrError: The plant did not advance for ``STALL_TIMEOUT_S``.
        """
        for node in self.nodes[:3]:
            if node not in self.executor.get_nodes():
                self.executor.add_node(node)
        started = last_progress = time.perf_counter()
        last_t = -1.0
        monitor = self.monitor
        spin_once = self.executor.spin_once
        if self.kind == 'events':  # it can miss a wake-up for a message already queued
            spin_once = functools.partial(spin_once, timeout_sec=SPIN_TIMEOUT_S)
        plant = self.plant
        watch = GoalWatch(self.scenario.trajectory.duration, self.scenario.controller.goal) \
            if until_goal else None
        watched = 0
        while not plant.done:
            # No timeout: rclpy builds a timer per timed wait. The plant's 1 s steady timer
            # wakes the executor often enough for the stall check.
            spin_once()
            if watch is not None and self._watch_rows(watch, watched):
                break
            watched = len(monitor.rows)
            now = time.perf_counter()
            if monitor.t != last_t:
                last_t, last_progress = monitor.t, now
            elif now - last_progress > STALL_TIMEOUT_S:
                raise TwmrError(f'ROS graph: expected the plant to advance within '
                                f'{STALL_TIMEOUT_S:g} s, got a stall at t = {monitor.t:.2f} s')
        end, end_cpu = time.perf_counter(), time.process_time()
        self.startup_s = (monitor.first_output_at or end) - started
        self.cpu_s = end_cpu - (monitor.first_output_cpu or end_cpu)
        return end - (monitor.first_output_at or end)

    def _watch_rows(self, watch: GoalWatch, start: int) -> bool:
        """Whether a row from ``start`` on is at the goal; the rows after it are dropped."""
        rows = self.monitor.rows
        for index in range(start, len(rows)):
            if watch.reached(rows[index]):
                del rows[index + 1:]  # the plant may have stepped on: the offline run stops
                return True
        return False

    def result(self, wall_s: float) -> RunResult:
        """The run's rows with ``wall_s`` [s], and the fault counts under odometry faults."""
        faults = None
        if self.scenario.odometry.active:
            faults = fault_counts(self.plant.channel, self.plant.watchdog,
                                  self.controller.published_states)
        return RunResult(np.array(self.monitor.rows, dtype=float), wall_s, faults,
                         odometry_drift=self.plant.plant.odometry_drift(),
                         goal=self.scenario.controller.goal)

    def close(self) -> None:
        """Shut the executor down and destroy the nodes."""
        self.executor.shutdown()
        for node in reversed(self.nodes):
            node.destroy_node()


def run_graph(scenario: Scenario, executor: str = EXECUTORS[0],
              bag: Optional[Path] = None,
              progress: Optional[Callable[[float], None]] = None,
              until_goal: bool = False) -> RunResult:
    """Run ``scenario`` through the ROS graph in a private rclpy context.

    Args:
        scenario: The set-up.
        executor: ``single`` or ``events``.
        bag: Where a recorder on the same executor records every message of the run; it is
            matched to every publisher before the plant starts, the run ends once it holds
            every message published, and the bag is closed (complete and indexed) even when
            the run fails. None: no recording.
        progress: Called at every plant step with the simulated time reached [s]; an
            observer only, it changes no message and no row. None: not called.
        until_goal: End at the goal (``GoalWatch``, as the offline runner).

    Returns:
        The time series and the wall time of the loop.

    Raises:
        TwmrError: The graph stalled, or the recorder missed messages.
    """
    context = Context()
    rclpy.init(context=context)
    with ExitStack() as stack:
        stack.callback(rclpy.try_shutdown, context=context)
        graph = InProcessGraph(scenario, context, executor)
        stack.callback(graph.close)
        if progress is not None:
            graph.plant.step_listeners.append(
                lambda t_ns, state, torque: progress(t_ns * 1e-9))
        if bag is None:
            return graph.result(graph.run(until_goal))
        from twmr_sim.bag.recorder_node import RecorderNode
        recorder = RecorderNode(output=bag, context=context, qos_event_warnings=False,
                                parameter_overrides=[Parameter('use_sim_time', value=True)])
        graph.add_recorder(recorder)
        wall = graph.run(until_goal)
        graph.drain(recorder)
        return graph.result(wall)


def run_ros(scenario: Scenario, out: Path, record: bool = True,
            executor: str = EXECUTORS[0],
            progress: Optional[Callable[[float], None]] = None,
            until_goal: bool = False) -> Dict[str, Any]:
    """``twmr run`` through ROS: run, then write the run folder (``write_run_files``, bag/).

    Args:
        scenario: The set-up.
        out: The run folder, written through a staging folder.
        record: Record the run into ``out/bag``.
        executor: ``single`` or ``events``.
        progress: As ``run_graph``'s.
        until_goal: End at the goal (``GoalWatch``).

    Returns:
        The metrics written.

    Raises:
        TwmrError: The run failed; what was recorded until then is kept in ``out/bag``.
    """
    with staged_output(out) as staging:
        bag = staging / 'bag' if record else None
        try:
            result = run_graph(scenario, executor, bag, progress=progress,
                               until_goal=until_goal)
        except TwmrError as exc:
            if bag is None or not bag.exists():
                raise
            out.mkdir(parents=True, exist_ok=True)
            shutil.rmtree(out / 'bag', ignore_errors=True)
            os.replace(bag, out / 'bag')  # what was recorded is kept
            raise TwmrError(f'{exc}; the bag recorded until then is in {out / "bag"}') \
                from None
        return write_run_files(staging, result, scenario)
