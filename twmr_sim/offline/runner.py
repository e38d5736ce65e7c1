# Copyright 2026 twmr developers
# Licensed under the Apache License, Version 2.0 (see LICENSE).
"""The offline runner: plant at its rate, controller sampled at its rate with zero-order hold.

The loop calls ``Plant.advance``, ``Trajectory.sample`` and ``control_step``; the ROS graph
(plant, path and controller nodes) calls the very same ones, so a lockstep ROS run
reproduces this one.

With odometry faults (``Scenario.odometry.active``) the controller sees what an
``OdometryChannel`` publishes instead of the truth and the plant runs under its
``CommandWatchdog``; that path is chosen once per run, so the nominal loop is untouched.
"""
from __future__ import annotations

from dataclasses import dataclass
import time
from typing import Any, Dict, List, Optional, Tuple

import numpy as np

from twmr_control.core.controller import ControllerState, ControlOutput, control_step
from twmr_control.core.tracking import tracking_error
from twmr_sim.offline.metrics import compute_metrics
from twmr_sim.plant.odometry import OdometryChannel
from twmr_sim.plant.watchdog import CommandWatchdog
from twmr_sim.plant.simulator import Plant
from twmr_sim.offline.scenario import Scenario

TIMESERIES_COLUMNS = ('t', 'x', 'y', 'phi', 'v', 'omega', 'x_r', 'y_r', 'phi_r', 'v_r',
                      'omega_r', 'e1', 'e2', 'e3', 's1', 's2', 'tau_r', 'tau_l')


def timeseries_row(t: float, state: Tuple[float, ...], reference: Tuple[float, ...],
                   output: ControlOutput) -> Tuple[float, ...]:
    """One ``timeseries.csv`` row: true state, reference, errors of the true state, S and τ."""
    x, y, phi, v, omega = state[:5]
    e1, e2, e3 = tracking_error(x, y, phi, reference[0], reference[1], reference[2])
    return (t, x, y, phi, v, omega, *reference, e1, e2, e3, output.s1, output.s2,
            output.tau_r, output.tau_l)


@dataclass
class RunResult:
    """A finished run: samples at the controller rate (columns of TIMESERIES_COLUMNS).

    Attributes:
        timeseries: one row per control instant, on the true state.
        wall_s: wall-clock time of the simulation [s].
        faults: for runs with odometry faults, counts of what happened (``run_offline``);
            None for nominal runs.
    """

    timeseries: np.ndarray
    wall_s: float
    faults: Optional[Dict[str, Any]] = None

    def column(self, name: str) -> np.ndarray:
        return self.timeseries[:, TIMESERIES_COLUMNS.index(name)]

    def metrics(self) -> Dict[str, Any]:
        """``compute_metrics`` of the true state, plus ``faults`` when there were any."""
        c = self.column
        metrics = compute_metrics(c('t'), c('x'), c('y'), c('phi'), c('v'), c('x_r'),
                                  c('y_r'), c('phi_r'), c('tau_r'), c('tau_l'),
                                  wall_s=self.wall_s)
        if self.faults is not None:
            metrics['faults'] = dict(self.faults)
        return metrics


def run_offline(scenario: Scenario) -> RunResult:
    """Simulate ``scenario`` without ROS and return its time series."""
    if scenario.odometry.active:
        return _run_with_faulty_odometry(scenario)
    plant = Plant(scenario.plant)
    state = ControllerState()
    config = scenario.controller
    sample = scenario.trajectory.sample
    period = scenario.control_period_ns
    steps = scenario.steps
    rows: List[Tuple[float, ...]] = []
    started = time.perf_counter()
    for k in range(steps + 1):
        t = plant.t
        x, y, phi, v, omega = plant.state[:5]
        reference = sample(t)
        output = control_step(state, config, t, x, y, phi, v, omega, *reference)
        rows.append(timeseries_row(t, plant.state, reference, output))
        if k < steps:
            plant.advance(output.tau_r, output.tau_l, period)
    wall = time.perf_counter() - started
    return RunResult(np.array(rows, dtype=float), wall)


def _run_with_faulty_odometry(scenario: Scenario) -> RunResult:
    """``run_offline`` when the controller sees faulty odometry (module docstring).

    At each control instant t_k the channel publishes a measurement stamped t_m <= t_k, or
    nothing. On a measurement the controller steps with t = t_m and the reference sampled at
    t_m (a stamped message is treated as of its stamp, so latency acts as a pure loop delay,
    not as an along-track offset v_r·L), and its torque becomes the watchdog's command. On
    nothing the controller does not step: the plant holds the last command until it is
    ``command_timeout_s`` old, then applies the timeout action. Rows stay on the true state
    and the reference at t_k; τ is the torque in force from t_k (the held command, or the
    timeout action's), S the last one computed (NaN before the controller's first step).
    """
    plant = Plant(scenario.plant)
    watchdog = CommandWatchdog(plant, scenario.watchdog)
    channel = OdometryChannel(scenario.odometry, scenario.control_period_ns,
                              scenario.plant.robot)
    state = ControllerState()
    config = scenario.controller
    sample = scenario.trajectory.sample
    period = scenario.control_period_ns
    steps = scenario.steps
    rows: List[Tuple[float, ...]] = []
    nan = float('nan')
    s1 = s2 = nan
    controller_steps = 0
    started = time.perf_counter()
    for k in range(steps + 1):
        t = plant.t
        true_state = plant.state
        measurement = channel.measure(plant.t_ns, true_state)
        if measurement is not None:
            stamp_ns, (x, y, phi, v, omega) = measurement[0], measurement[1][:5]
            stamp = stamp_ns * 1e-9
            output = control_step(state, config, stamp, x, y, phi, v, omega, *sample(stamp))
            watchdog.command(output.tau_r, output.tau_l)
            s1, s2 = output.s1, output.s2
            controller_steps += 1
        tau_r, tau_l = watchdog.torque()
        reference = sample(t)
        x, y, phi, v, omega = true_state[:5]
        e1, e2, e3 = tracking_error(x, y, phi, reference[0], reference[1], reference[2])
        rows.append((t, x, y, phi, v, omega, *reference, e1, e2, e3, s1, s2, tau_r, tau_l))
        if k < steps:
            watchdog.advance(period)
    wall = time.perf_counter() - started
    faults = {'odometry_published': channel.published, 'odometry_dropped': channel.dropped,
              'odometry_latency_s': channel.latency_ns * 1e-9,
              'controller_steps': controller_steps,
              'command_timeout_periods': watchdog.timeout_periods}
    return RunResult(np.array(rows, dtype=float), wall, faults)
