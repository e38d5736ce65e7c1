# Copyright 2026 twmr developers
# Licensed under the Apache License, Version 2.0 (see LICENSE).
"""The offline runner: plant at its rate, controller sampled at its rate with zero-order hold.

``ClosedLoop`` holds the three parts and the step functions; the ROS graph (plant, path and
controller nodes) calls the very same ones, so a lockstep ROS run reproduces this one.
"""
from __future__ import annotations

from dataclasses import dataclass
import time
from typing import Any, Dict, List, Tuple

import numpy as np

from twmr_control.controller import ControllerState, ControlOutput, control_step
from twmr_control.tracking import tracking_error
from twmr_sim.metrics import compute_metrics
from twmr_sim.plant import Plant
from twmr_sim.scenario import Scenario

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
    """A finished run: samples at the controller rate (columns of TIMESERIES_COLUMNS)."""

    timeseries: np.ndarray
    wall_s: float

    def column(self, name: str) -> np.ndarray:
        return self.timeseries[:, TIMESERIES_COLUMNS.index(name)]

    def metrics(self) -> Dict[str, Any]:
        c = self.column
        return compute_metrics(c('t'), c('x'), c('y'), c('phi'), c('v'), c('x_r'), c('y_r'),
                               c('phi_r'), c('tau_r'), c('tau_l'), wall_s=self.wall_s)


def run_offline(scenario: Scenario) -> RunResult:
    """Simulate ``scenario`` without ROS and return its time series."""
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
