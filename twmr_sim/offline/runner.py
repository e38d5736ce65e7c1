# Copyright 2026 twmr developers
# Licensed under the Apache License, Version 2.0 (see LICENSE).
"""The offline runner: plant at its rate, controller sampled at its rate with zero-order hold.

The loop calls ``Plant.advance``, ``Trajectory.sample`` and ``control_step`` (``twist_step``
with ``output: twist``), as the ROS graph's plant, path and controller nodes do. With
odometry faults (``Scenario.odometry.active``) the controller sees what an
``OdometryChannel`` publishes and the plant runs under its ``CommandWatchdog``.
"""
from __future__ import annotations

from dataclasses import dataclass
import time
from typing import Any, Callable, Dict, List, Optional, Tuple

import numpy as np

from twmr_control.core.controller import (
    control_step,
    ControllerConfig,
    ControllerState,
    ControlOutput,
    Measurement,
)
from twmr_control.core.goal import GoalTolerance
from twmr_control.core.trajectory.points import ReferenceAccel, ReferencePoint
from twmr_control.core.velocity_command import twist_step, VelocityLimiter
from twmr_sim.offline.metrics import compute_metrics, GoalWatch
from twmr_sim.offline.scenario import Scenario
from twmr_sim.offline.timeseries import TIMESERIES_COLUMNS, timeseries_row
from twmr_sim.plant.factory import make_plant
from twmr_sim.plant.odometry import OdometryChannel
from twmr_sim.plant.watchdog import CommandWatchdog

# Called now and then with the simulated time reached [s]; it only observes the run.
RunProgress = Callable[[float], None]
PROGRESS_STEPS = 1000  # control steps between two progress calls (10 s at 100 Hz)
# One controller step: (t [s], measured, reference, accel) -> (output, the two command numbers)
ControllerStep = Callable[[float, Measurement, ReferencePoint, Optional[ReferenceAccel]],
                          Tuple[ControlOutput, Tuple[float, float]]]


def controller_step(config: ControllerConfig, period_ns: int) -> ControllerStep:
    """The controller of ``config.output``, as ``controller_node`` runs it, with its state.

    ``torque``: ``control_step`` (KC + ISMC), the command (τ_r, τ_l) [N·m]. ``twist``:
    ``twist_step`` (Eq. 18 within the limits), the command (v, ω) [m/s, rad/s].
    """
    if config.output == 'twist':
        limiter = VelocityLimiter(config.velocity_limits, period_ns * 1e-9)

        def twist(t: float, measured: Measurement, reference: ReferencePoint,
                  accel: Optional[ReferenceAccel]) -> Tuple[ControlOutput, Tuple[float, float]]:
            output = twist_step(limiter, config, t, measured, reference, accel)
            return output, (output.v_d, output.omega_d)
        return twist
    state = ControllerState()

    def torque(t: float, measured: Measurement, reference: ReferencePoint,
               accel: Optional[ReferenceAccel]) -> Tuple[ControlOutput, Tuple[float, float]]:
        output = control_step(state, config, t, measured, reference, accel)
        return output, (output.tau_r, output.tau_l)
    return torque


def fault_counts(channel: OdometryChannel, watchdog: CommandWatchdog,
                 controller_steps: int) -> Dict[str, Any]:
    """What happened in a run with odometry faults (``RunResult.faults``).

    Args:
        channel: The odometry channel of the run.
        watchdog: The plant's command watchdog.
        controller_steps: Steps the controller computed.

    Returns:
        Samples published and dropped, the latency [s], the controller steps and the control
        periods that applied the command timeout action.
    """
    return {'odometry_published': channel.published, 'odometry_dropped': channel.dropped,
            'odometry_latency_s': channel.latency_ns * 1e-9,
            'controller_steps': controller_steps,
            'command_timeout_periods': watchdog.timeout_periods}


@dataclass
class RunResult:
    """A finished run: one row per control instant.

    Attributes:
        timeseries: Rows of ``TIMESERIES_COLUMNS``, on the true state (SI units).
        wall_s: Wall-clock time of the simulation [s].
        faults: Counts of what happened (``fault_counts``) in a run with odometry faults;
            None in a nominal run.
        odometry_drift: How far the plant's odometry drifted from the truth
            (``Plant.odometry_drift``: the MuJoCo plant's dead reckoning); None: no drift.
        goal: The goal check's tolerances (``metrics.time_to_goal``).
    """

    timeseries: np.ndarray
    wall_s: float
    faults: Optional[Dict[str, Any]] = None
    odometry_drift: Optional[Dict[str, float]] = None
    goal: GoalTolerance = GoalTolerance()

    def column(self, name: str) -> np.ndarray:
        """The column ``name`` of ``TIMESERIES_COLUMNS`` (SI units)."""
        return self.timeseries[:, TIMESERIES_COLUMNS.index(name)]

    def metrics(self) -> Dict[str, Any]:
        """``compute_metrics`` of the true state, plus ``faults`` and ``odometry_drift``."""
        c = self.column
        metrics = compute_metrics(c('t'), c('x'), c('y'), c('phi'), c('v'), c('x_r'),
                                  c('y_r'), c('phi_r'), c('tau_r'), c('tau_l'),
                                  wall_s=self.wall_s, omega=c('omega'), v_r=c('v_r'),
                                  omega_r=c('omega_r'), goal=self.goal)
        if self.faults is not None:
            metrics['faults'] = dict(self.faults)
        if self.odometry_drift is not None:
            metrics['odometry_drift'] = dict(self.odometry_drift)
        return metrics


def run_offline(scenario: Scenario, progress: Optional[RunProgress] = None,
                until_goal: bool = False) -> RunResult:
    """Simulate ``scenario`` without ROS.

    Args:
        scenario: The set-up: plant, trajectory, controller and odometry faults.
        progress: Called every ``PROGRESS_STEPS`` control steps and at the end with the
            simulated time reached [s]; None: not called. It changes nothing in the result.
        until_goal: End at the first row at the goal (``metrics.GoalWatch``); the
            scenario's duration is the cap.

    Returns:
        The time series at the control rate and the wall time.
    """
    watch = GoalWatch(scenario.trajectory.duration, scenario.controller.goal) \
        if until_goal else None
    if scenario.odometry.active:
        return _run_with_faulty_odometry(scenario, progress, watch)
    plant = make_plant(scenario.plant)
    config = scenario.controller
    period = scenario.control_period_ns
    step = controller_step(config, period)
    sample = scenario.trajectory.sample
    accel = scenario.trajectory.accel if scenario.trajectory.has_accel else None
    steps = scenario.steps
    rows: List[Tuple[float, ...]] = []
    started = time.perf_counter()
    for k in range(steps + 1):
        t = plant.t
        reference = sample(t)
        output, command = step(t, Measurement(*plant.odometry[:5]), reference,
                               None if accel is None else accel(t))
        rows.append(timeseries_row(t, plant.state, reference, (output.s1, output.s2),
                                   plant.command_effort(*command)))
        if watch is not None and watch.reached(rows[-1]):
            break
        if k < steps:
            plant.advance(*command, period)
        if progress is not None and (k % PROGRESS_STEPS == 0 or k == steps):
            progress(t)
    wall = time.perf_counter() - started
    return RunResult(np.array(rows, dtype=float), wall, odometry_drift=plant.odometry_drift(),
                     goal=config.goal)


def _run_with_faulty_odometry(scenario: Scenario, progress: Optional[RunProgress] = None,
                              watch: Optional[GoalWatch] = None) -> RunResult:
    """``run_offline`` when the controller sees what an ``OdometryChannel`` publishes.

    At each control instant t_k the channel publishes a measurement stamped t_m ≤ t_k, or
    nothing. On a measurement the controller steps at t_m with the reference sampled at t_m
    and its torque becomes the watchdog's command; on nothing the plant holds the last
    command until it is ``command_timeout_s`` old, then applies the timeout action.

    Returns:
        Rows on the true state and the reference at t_k, with the torque in force from t_k
        and the last S computed (NaN before the controller's first step), and the fault
        counts.
    """
    plant = make_plant(scenario.plant)
    watchdog = CommandWatchdog(plant, scenario.watchdog)
    channel = OdometryChannel(scenario.odometry, scenario.control_period_ns,
                              scenario.plant.robot)
    config = scenario.controller
    period = scenario.control_period_ns
    step = controller_step(config, period)
    sample = scenario.trajectory.sample
    accel = scenario.trajectory.accel if scenario.trajectory.has_accel else None
    steps = scenario.steps
    rows: List[Tuple[float, ...]] = []
    nan = float('nan')
    s1 = s2 = nan
    controller_steps = 0
    started = time.perf_counter()
    for k in range(steps + 1):
        t = plant.t
        true_state = plant.state
        measurement = channel.measure(plant.t_ns, plant.odometry)
        if measurement is not None:
            stamp = measurement[0] * 1e-9
            output, command = step(stamp, Measurement(*measurement[1][:5]), sample(stamp),
                                   None if accel is None else accel(stamp))
            watchdog.command(*command)
            s1, s2 = output.s1, output.s2
            controller_steps += 1
        tau_r, tau_l = watchdog.torque()
        reference = sample(t)
        rows.append(timeseries_row(t, true_state, reference, (s1, s2), (tau_r, tau_l)))
        if watch is not None and watch.reached(rows[-1]):
            break
        if k < steps:
            watchdog.advance(period)
        if progress is not None and (k % PROGRESS_STEPS == 0 or k == steps):
            progress(t)
    wall = time.perf_counter() - started
    return RunResult(np.array(rows, dtype=float), wall,
                     fault_counts(channel, watchdog, controller_steps),
                     odometry_drift=plant.odometry_drift(), goal=config.goal)
