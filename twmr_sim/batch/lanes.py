# Copyright 2026 twmr developers
# Licensed under the Apache License, Version 2.0 (see LICENSE).
"""The chunk kernel's source: every variant of a chunk through control periods, one by one.

``simulate_lane`` is the loop of ``run_offline`` for one variant: sample, ``control_step``,
failure check, ``fold_sample``, then the plant's ``rk4_hold`` under the held command;
``simulate_lanes`` runs it for each variant in turn. Both are written for numba:
``twmr_sim.batch.kernels`` compiles them with the names ``control_step``, ``fold_sample``,
``rk4_hold`` bound to compiled copies of those very functions (not second copies of the
math), ``LANE_MATH`` to a namespace of compiled scalar functions (``ScalarMath``'s own
``sign``, ``clip``, ``where``; libm's ``cos``, ``sin``, ``tanh``, ``hypot``) and
``lane_range`` to ``numba.prange`` (variants spread over the cores) or ``range``. Every
variant runs alone on floats, so its outcome does not depend on its chunk, and equals its
single run to the last bit when the plant takes the single run's steps.
"""
from __future__ import annotations

import math
from typing import Any, NamedTuple, Tuple

import numpy as np

from twmr_control.core.controller import control_step, ControllerState, Measurement
from twmr_control.core.dynamics import TorqueMap
from twmr_control.core.trajectory import ReferencePoint
from twmr_sim.batch.online_metrics import fold_sample, METRICS_SCALAR
from twmr_sim.plant.dynamics import PlantCoefficients
from twmr_sim.plant.integrator import CodedDisturbance, rk4_hold

# Bound by twmr_sim.batch.kernels (module docstring); as here, the loop runs in Python (on
# recarrays, whose records take attribute assignment as numba's records do).
lane_range = range
LANE_MATH: Any = METRICS_SCALAR

# The controller's state of one variant as a record: ``ControllerState``'s attributes, all
# float64. A fresh state (prev_t None) is prev_t = the first sample time with e_v = 0: the
# first step then adds 0·0 = 0 to the integral, exactly what no previous step adds.
CONTROLLER_STATE_DTYPE = np.dtype([(name, np.float64) for name in ControllerState.__slots__])
# Rows of the (17, N) array of the variants' gains and torque maps that ``simulate_lanes``
# takes, in this order.
CONTROLLER_ROWS = ('C1', 'C2', 'C3', 'Q1', 'Q2', 'P1', 'P2', 'K_v1', 'K_v2',
                   'G11', 'G12', 'G21', 'G22', 'H11', 'H12', 'H21', 'H22')
# Failure codes: -1 none, else the index of the first non-finite quantity in this order.
WATCHED = ('x', 'y', 'phi', 'v', 'omega', 'tau_r', 'tau_l')


class LaneCoefficients(NamedTuple):
    """The variants' ``PlantCoefficients`` packed as the lane loops take them.

    Attributes:
        A: (4, N) float64, the entries of the 2×2 ``A`` row-major as rows.
        C: (4, N) float64, ``C`` likewise.
        F: (4, N) float64, ``F`` likewise.
        b: (N,) float64 [m].
        r: (N,) float64 [m].
    """

    A: np.ndarray
    C: np.ndarray
    F: np.ndarray
    b: np.ndarray
    r: np.ndarray


class LaneDisturbance(NamedTuple):
    """The variants' ``CodedDisturbance`` of one kind packed as the lane loops take it.

    Attributes:
        code: ``integrator.DISTURBANCE_CODES`` of the shared kind.
        offset: (2, N) float64 [m/s², rad/s²].
        amplitude: (2, N) float64 [m/s², rad/s²].
        frequency_hz: (N,) float64 [Hz].
        phase_rad: (N,) float64 [rad].
        step: (2, N) float64 [m/s², rad/s²].
        step_time_s: (N,) float64 [s].
    """

    code: int
    offset: np.ndarray
    amplitude: np.ndarray
    frequency_hz: np.ndarray
    phase_rad: np.ndarray
    step: np.ndarray
    step_time_s: np.ndarray


class LaneStructure(NamedTuple):
    """What the variants of a chunk share (their ``batch_key``), as numbers.

    Attributes:
        law: code of the control law (``kernels.STRUCTURE_CODES``).
        switching: code of the switching function.
        boundary_layer: Φ [units of S].
        torque_limit_nm: the controller's limit [N·m]; 0 = none.
        plant_limit_nm: the actuators' limit [N·m]; 0 = none.
        step: RK4 step [s].
        substeps: RK4 steps per control period.
    """

    law: int
    switching: int
    boundary_layer: float
    torque_limit_nm: float
    plant_limit_nm: float
    step: float
    substeps: int


class LaneGains(NamedTuple):
    """One variant's ``controller.Gains``, as the compiled ``control_step`` reads them."""

    C1: float
    C2: float
    C3: float
    Q: Tuple[float, float]
    P: Tuple[float, float]
    K_v: Tuple[float, float]


class LaneController(NamedTuple):
    """One variant's ``ControllerConfig`` with ``law`` and ``switching`` as codes.

    ``accel_feedforward`` is False: the kernels pass no reference accelerations
    (``engine.compiled_fits`` keeps the variants that would use them on the numpy path).
    """

    gains: LaneGains
    law: int
    switching: int
    boundary_layer: float
    torque_limit_nm: float
    torque_map: TorqueMap
    accel_feedforward: bool


def first_non_finite(x: float, y: float, phi: float, v: float, omega: float, tau_r: float,
                     tau_l: float) -> int:
    """Return the index in ``WATCHED`` of the first non-finite value, or -1."""
    values = (x, y, phi, v, omega, tau_r, tau_l)
    for index in range(7):
        if not math.isfinite(values[index]):
            return index
    return -1


def lane_controller(gains: np.ndarray, structure: LaneStructure, j: int) -> LaneController:
    """Return variant ``j``'s controller config from the (17, N) rows ``CONTROLLER_ROWS``."""
    return LaneController(
        LaneGains(gains[0, j], gains[1, j], gains[2, j], (gains[3, j], gains[4, j]),
                  (gains[5, j], gains[6, j]), (gains[7, j], gains[8, j])),
        structure.law, structure.switching, structure.boundary_layer,
        structure.torque_limit_nm,
        TorqueMap((gains[9, j], gains[10, j], gains[11, j], gains[12, j]),
                  (gains[13, j], gains[14, j], gains[15, j], gains[16, j])), False)


def lane_plant(coefficients: LaneCoefficients, disturbance: LaneDisturbance, j: int
               ) -> Tuple[PlantCoefficients, CodedDisturbance]:
    """Return variant ``j``'s plant coefficients and disturbance, as ``rk4_hold`` takes them."""
    a, c, f = coefficients.A, coefficients.C, coefficients.F
    offset, amplitude, step_change = disturbance.offset, disturbance.amplitude, disturbance.step
    return (PlantCoefficients((a[0, j], a[1, j], a[2, j], a[3, j]),
                              (c[0, j], c[1, j], c[2, j], c[3, j]),
                              (f[0, j], f[1, j], f[2, j], f[3, j]),
                              coefficients.b[j], coefficients.r[j]),
            CodedDisturbance(disturbance.code, (offset[0, j], offset[1, j]),
                             (amplitude[0, j], amplitude[1, j]), disturbance.frequency_hz[j],
                             disturbance.phase_rad[j], (step_change[0, j], step_change[1, j]),
                             disturbance.step_time_s[j]))


def simulate_lane(j: int, start: int, stop: int, last: int, times: np.ndarray,
                  reference: np.ndarray, plant_state: np.ndarray,
                  controller_states: np.ndarray, sums: np.ndarray,
                  failure: np.ndarray, failed_at: np.ndarray, gains: np.ndarray,
                  structure: LaneStructure, coefficients: LaneCoefficients,
                  disturbance: LaneDisturbance) -> None:
    """``simulate_lanes`` for variant ``j`` (its Args), one variant per call."""
    plant_limit = structure.plant_limit_nm
    config = lane_controller(gains, structure, j)
    lane_coefficients, lane_disturbance = lane_plant(coefficients, disturbance, j)
    state = controller_states[j]
    lane_sums = sums[j]
    x, y, phi, v, omega = (plant_state[0, j], plant_state[1, j], plant_state[2, j],
                           plant_state[3, j], plant_state[4, j])
    theta_r, theta_l = plant_state[5, j], plant_state[6, j]
    for k in range(start, stop):
        t = times[k]
        # config: ControllerConfig's fields with the law and switching as codes
        output = control_step(state, config, t,  # type: ignore[arg-type]
                              Measurement(x, y, phi, v, omega),
                              ReferencePoint(reference[0, k], reference[1, k],
                                             reference[2, k], reference[3, k],
                                             reference[4, k]), None, LANE_MATH)
        tau_r, tau_l = output.tau_r, output.tau_l
        bad = first_non_finite(x, y, phi, v, omega, tau_r, tau_l)
        if bad >= 0:
            failure[j] = bad
            failed_at[j] = t
            break
        fold_sample(lane_sums, t, v, tau_r, tau_l, output.e1, output.e2, output.e3,
                    LANE_MATH)
        if k < last:
            if plant_limit > 0.0:                      # as Plant.limit
                tau_r = LANE_MATH.clip(tau_r, -plant_limit, plant_limit)
                tau_l = LANE_MATH.clip(tau_l, -plant_limit, plant_limit)
            x, y, phi, v, omega, theta_r, theta_l = rk4_hold(
                math.cos, math.sin, (x, y, phi, v, omega, theta_r, theta_l), tau_r, tau_l,
                lane_coefficients, lane_disturbance, t, structure.step, structure.substeps)
    plant_state[0, j], plant_state[1, j], plant_state[2, j] = x, y, phi
    plant_state[3, j], plant_state[4, j] = v, omega
    plant_state[5, j], plant_state[6, j] = theta_r, theta_l


def simulate_lanes(start: int, stop: int, last: int, times: np.ndarray, reference: np.ndarray,
                   plant_state: np.ndarray, controller_states: np.ndarray, sums: np.ndarray,
                   failure: np.ndarray, failed_at: np.ndarray, gains: np.ndarray,
                   structure: LaneStructure, coefficients: LaneCoefficients,
                   disturbance: LaneDisturbance) -> None:
    """Advance every variant from control sample ``start`` to ``stop``, in place.

    Sample k: the command from the state at t_k, the sample folded into the metrics, then
    (for k < ``last``) the plant holds the command, clipped to the plant's limit, for one
    period. A variant whose sample holds a non-finite value fails there and stops.

    Args:
        start: first sample k.
        stop: one past the last sample k of this call.
        last: the run's last sample (``Scenario.steps``): no hold after it.
        times: (steps + 1,) sample times [s].
        reference: (5, steps + 1) the reference at each sample: x, y, φ, v_r, ω_r.
        plant_state: (7, N) rows as ``dynamics.State``.
        controller_states: (N,) records of ``CONTROLLER_STATE_DTYPE``.
        sums: (N,) records of ``online_metrics.SUMS_DTYPE``.
        failure: (N,) int64, -1 or the ``WATCHED`` index of what went non-finite.
        failed_at: (N,) time of that sample [s].
        gains: (17, N) rows ``CONTROLLER_ROWS``.
        structure: what the variants share.
        coefficients: the variants' plant coefficients.
        disturbance: the variants' disturbance of one kind.
    """
    for j in lane_range(plant_state.shape[1]):
        if failure[j] < 0:
            simulate_lane(j, start, stop, last, times, reference, plant_state,
                          controller_states, sums, failure, failed_at, gains, structure,
                          coefficients, disturbance)
