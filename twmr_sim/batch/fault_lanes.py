# Copyright 2026 twmr developers
# Licensed under the Apache License, Version 2.0 (see LICENSE).
"""The chunk kernel's source for variants with odometry faults, one by one.

``simulate_faulty_lanes`` is the loop of ``run_offline`` with faulty odometry: at each
control instant t_k the measurement ``OdometryChannel`` publishes (the true state of
t_{k−n}, n the latency in periods, plus the noise of the variant's random stream; nothing
before t_n or when the sample is lost), the controller's step at its stamp, the torque of
the ``CommandWatchdog`` (the last command, or the timeout action's once it is too old), the
sample folded into the metrics (true state against the reference at t_k), then the plant
under the watchdog: the command until its deadline, the timeout action (``zero``, or the
brake recomputed every plant step) after it. As ``lanes.simulate_lanes`` it is compiled by
``twmr_sim.batch.kernels`` with its names bound to compiled copies of the single run's
functions (``brake_torque`` is ``Plant.timeout_torque``'s). The random numbers are drawn
beforehand by Python's ``random.Random`` of each seed, in the channel's order
(``compiled.fault_streams``); latency, noise gains, timeout and brake gain come from the
channel's, watchdog's and plant's own objects (``compiled.pack_faults``).
"""
from __future__ import annotations

import math

import numpy as np

from twmr_control.core.controller import control_step, Measurement
from twmr_control.core.tracking import tracking_error
from twmr_control.core.trajectory import ReferencePoint
from twmr_sim.batch.lanes import (
    first_non_finite,
    lane_controller,
    LANE_MATH,
    lane_plant,
    lane_range,
    LaneCoefficients,
    LaneDisturbance,
    LaneStructure,
)
from twmr_sim.batch.online_metrics import fold_sample
from twmr_sim.plant.integrator import rk4_hold
from twmr_sim.plant.simulator import brake_torque

# Rows of the (7, N) float64 fault parameters.
FAULT_VALUES = ('dropout', 'position_sigma_m', 'heading_sigma_rad', 'v_gain', 'w_gain',
                'brake_gain', 'brake_torque_nm')
# Rows of the (4, N) int64 fault codes: latency [periods], row of the random stream, command
# timeout [ns] (-1: none), timeout action (``TIMEOUT_CODES``).
FAULT_CODES = ('latency_periods', 'stream', 'timeout_ns', 'action')
TIMEOUT_CODES = {'zero': 0, 'brake': 1}
# Rows of the (3, N) int64 counts: published and dropped samples, periods with the timeout
# action (``runner.fault_counts``).
FAULT_COUNTS = ('published', 'dropped', 'timeout_periods')
# Per variant between calls (3, N) float64: the command in force [N·m] and its sample k.
WATCH_ROWS = ('command_r', 'command_l', 'command_k')
S_PER_NS = 1e-9   # as Plant.t


def simulate_faulty_lane(j: int, start: int, stop: int, last: int, period_ns: int,
                         step_ns: int, times: np.ndarray, reference: np.ndarray,
                         plant_state: np.ndarray,
                         controller_states: np.ndarray, sums: np.ndarray, failure: np.ndarray,
                         failed_at: np.ndarray, gains: np.ndarray, structure: LaneStructure,
                         coefficients: LaneCoefficients, disturbance: LaneDisturbance,
                         values: np.ndarray, codes: np.ndarray, streams: np.ndarray,
                         watch: np.ndarray, counts: np.ndarray, history: np.ndarray) -> None:
    """``simulate_faulty_lanes`` for variant ``j`` (its Args), one variant per call."""
    plant_limit, step = structure.plant_limit_nm, structure.step
    config = lane_controller(gains, structure, j)
    lane_coefficients, lane_disturbance = lane_plant(coefficients, disturbance, j)
    r, b = coefficients.r[j], coefficients.b[j]
    state = controller_states[j]
    lane_sums = sums[j]
    x, y, phi, v, omega = (plant_state[0, j], plant_state[1, j], plant_state[2, j],
                           plant_state[3, j], plant_state[4, j])
    theta_r, theta_l = plant_state[5, j], plant_state[6, j]
    dropout, sigma_p, sigma_phi, v_gain, w_gain = (values[0, j], values[1, j], values[2, j],
                                                   values[3, j], values[4, j])
    brake_gain, brake_limit = values[5, j], values[6, j]
    latency, stream, timeout_ns, brakes = codes[0, j], codes[1, j], codes[2, j], codes[3, j]
    command_r, command_l, command_k = watch[0, j], watch[1, j], int(watch[2, j])
    for k in range(start, stop):
        t = times[k]
        slot = k % (latency + 1)
        history[j, slot, 0], history[j, slot, 1], history[j, slot, 2] = x, y, phi
        history[j, slot, 3], history[j, slot, 4] = v, omega
        draws = streams[stream, k]
        if k >= latency:                 # OdometryChannel.measure
            if draws[0] < dropout:
                counts[1, j] += 1
            else:
                counts[0, j] += 1
                seen, stamp = (k - latency) % (latency + 1), k - latency
                measured = Measurement(
                    history[j, seen, 0] + sigma_p * draws[1],
                    history[j, seen, 1] + sigma_p * draws[2],
                    history[j, seen, 2] + sigma_phi * draws[3],
                    history[j, seen, 3] + v_gain * (draws[4] + draws[5]),
                    history[j, seen, 4] + w_gain * (draws[4] - draws[5]))
                output = control_step(state, config, times[stamp],  # type: ignore[arg-type]
                                      measured,
                                      ReferencePoint(reference[0, stamp], reference[1, stamp],
                                                     reference[2, stamp],
                                                     reference[3, stamp],
                                                     reference[4, stamp]), None, LANE_MATH)
                command_r, command_l, command_k = output.tau_r, output.tau_l, k
        t_ns = k * period_ns
        deadline_ns = command_k * period_ns + timeout_ns
        if timeout_ns >= 0 and t_ns >= deadline_ns:    # CommandWatchdog.torque
            tau_r, tau_l = 0.0, 0.0
            if brakes:
                tau_r, tau_l = brake_torque(v, omega, r, b, brake_gain, brake_limit,
                                            plant_limit, LANE_MATH)
        else:
            tau_r, tau_l = command_r, command_l
        bad = first_non_finite(x, y, phi, v, omega, tau_r, tau_l)
        if bad >= 0:
            failure[j] = bad
            failed_at[j] = t
            break
        e1, e2, e3 = tracking_error(x, y, phi, reference[0, k], reference[1, k],
                                    reference[2, k], LANE_MATH)
        fold_sample(lane_sums, t, v, tau_r, tau_l, e1, e2, e3, LANE_MATH)
        if k == last:
            continue
        held = period_ns                  # CommandWatchdog.advance
        if timeout_ns >= 0:
            held = max(0, min(period_ns, deadline_ns - t_ns))
        if held > 0:                      # Plant.advance: the command, limited
            hold_r, hold_l = command_r, command_l
            if plant_limit > 0.0:
                hold_r = LANE_MATH.clip(hold_r, -plant_limit, plant_limit)
                hold_l = LANE_MATH.clip(hold_l, -plant_limit, plant_limit)
            x, y, phi, v, omega, theta_r, theta_l = rk4_hold(
                math.cos, math.sin, (x, y, phi, v, omega, theta_r, theta_l), hold_r, hold_l,
                lane_coefficients, lane_disturbance, t_ns * S_PER_NS, step,
                held // step_ns)
            t_ns += held
        if held < period_ns:              # Plant.advance_without_command
            counts[2, j] += 1
            if brakes:
                for _ in range((period_ns - held) // step_ns):
                    brake_r, brake_l = brake_torque(v, omega, r, b, brake_gain, brake_limit,
                                                    plant_limit, LANE_MATH)
                    x, y, phi, v, omega, theta_r, theta_l = rk4_hold(
                        math.cos, math.sin, (x, y, phi, v, omega, theta_r, theta_l),
                        brake_r, brake_l, lane_coefficients, lane_disturbance,
                        t_ns * S_PER_NS, step, 1)
                    t_ns += step_ns
            else:
                x, y, phi, v, omega, theta_r, theta_l = rk4_hold(
                    math.cos, math.sin, (x, y, phi, v, omega, theta_r, theta_l), 0.0, 0.0,
                    lane_coefficients, lane_disturbance, t_ns * S_PER_NS, step,
                    (period_ns - held) // step_ns)
    plant_state[0, j], plant_state[1, j], plant_state[2, j] = x, y, phi
    plant_state[3, j], plant_state[4, j] = v, omega
    plant_state[5, j], plant_state[6, j] = theta_r, theta_l
    watch[0, j], watch[1, j], watch[2, j] = command_r, command_l, command_k


def simulate_faulty_lanes(start: int, stop: int, last: int, period_ns: int, step_ns: int,
                          times: np.ndarray, reference: np.ndarray, plant_state: np.ndarray,
                          controller_states: np.ndarray, sums: np.ndarray, failure: np.ndarray,
                          failed_at: np.ndarray, gains: np.ndarray, structure: LaneStructure,
                          coefficients: LaneCoefficients, disturbance: LaneDisturbance,
                          values: np.ndarray, codes: np.ndarray, streams: np.ndarray,
                          watch: np.ndarray, counts: np.ndarray, history: np.ndarray) -> None:
    """Advance every variant from control sample ``start`` to ``stop``, in place.

    Args:
        start: first sample k.
        stop: one past the last sample k of this call.
        last: the run's last sample (``Scenario.steps``): no hold after it.
        period_ns: control period [ns].
        step_ns: plant step [ns] (``structure.step`` in seconds).
        times: (steps + 1,) sample times [s].
        reference: (5, steps + 1) the reference at each sample: x, y, φ, v_r, ω_r.
        plant_state: (7, N) rows as ``dynamics.State``.
        controller_states: (N,) records of ``lanes.CONTROLLER_STATE_DTYPE``.
        sums: (N,) records of ``online_metrics.SUMS_DTYPE``.
        failure: (N,) int64, -1 or the ``lanes.WATCHED`` index of what went non-finite.
        failed_at: (N,) time of that sample [s].
        gains: (17, N) rows ``lanes.CONTROLLER_ROWS``.
        structure: what the variants share.
        coefficients: the variants' plant coefficients.
        disturbance: the variants' disturbance of one kind.
        values: (7, N) rows ``FAULT_VALUES``.
        codes: (4, N) rows ``FAULT_CODES``.
        streams: (seeds, steps + 1, 6) per sample one uniform and five normals (x, y, φ,
            right and left wheel), as the channel draws them.
        watch: (3, N) rows ``WATCH_ROWS``.
        counts: (3, N) rows ``FAULT_COUNTS``.
        history: (N, ≥ latency + 1, 5) the last true states x, y, φ, v, ω (a ring).
    """
    for j in lane_range(plant_state.shape[1]):
        if failure[j] < 0:
            simulate_faulty_lane(j, start, stop, last, period_ns, step_ns, times, reference,
                                 plant_state, controller_states, sums, failure, failed_at,
                                 gains, structure, coefficients, disturbance, values, codes,
                                 streams, watch, counts, history)
