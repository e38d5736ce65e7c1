# Copyright 2026 twmr developers
# Licensed under the Apache License, Version 2.0 (see LICENSE).
"""Tracking metrics of a batch of runs, folded in a window of samples at a time."""
from __future__ import annotations

import math
from typing import Any, cast, Dict, List, Optional, Tuple

import numpy as np

from twmr_control.core.array_math import NUMPY
from twmr_control.core.goal import at_goal, GoalTolerance
from twmr_control.core.tracking import tracking_error
from twmr_sim.offline.metrics import SETTLING_BANDS, STEADY_AFTER_S


def _running_sum(values: np.ndarray, axis: int = 0) -> np.ndarray:
    """Return the sum over ``axis``, added strictly in order (``add.accumulate``).

    numpy's ``sum`` may pair terms differently for different batch sizes; this never does.

    Args:
        values: the terms.
        axis: the axis summed over.

    Returns:
        ``values`` summed over ``axis``.
    """
    return cast(np.ndarray, np.take(np.add.accumulate(values, axis=axis), -1, axis=axis))


def _or_none(value: float) -> Optional[float]:
    """Return ``value`` as a float, or None when it is not finite."""
    return float(value) if math.isfinite(value) else None


class OnlineMetrics:
    """``compute_metrics`` for a batch of runs, fed a window of samples at a time.

    Keeps O(batch) numbers: counts, running sums of squares, maxima, a pairwise-combined
    mean and variance of v (Chan et al., shifted by the first steady v), total variation
    with the last torques, and per settling band the time after the last violation.
    Samples must come in time order; the steady window is t > ``STEADY_AFTER_S``, as in
    ``compute_metrics``.
    """

    def __init__(self, size: int, goal: GoalTolerance = GoalTolerance()) -> None:
        """Start empty.

        Args:
            size: number of runs in the batch.
            goal: the goal tolerances (``metrics.time_to_goal``).
        """
        self.size = size
        self.goal = goal
        self.goal_at = np.full(size, np.nan)    # since the reference's last move
        self.resting_from: Optional[int] = None  # row of the block its rest began (0: before)
        self.last_pose: Optional[Tuple[float, float, float]] = None
        zeros = np.zeros(size)
        self.samples = 0
        self.t_first: Optional[float] = None
        self.t_last = math.nan
        self.v_peak = zeros.copy()
        self.torque_peak = np.zeros((2, size))
        self.torque_square_sum = np.zeros((2, size))
        self.settled_at = {name: np.full(size, np.nan) for name in SETTLING_BANDS}
        self.pending = {name: np.zeros(size, dtype=bool) for name in SETTLING_BANDS}
        self.steady_samples = 0
        self.steady_t_first = math.nan
        self.steady_t_last = math.nan
        self.distance_square_sum = zeros.copy()
        self.distance_max = np.full(size, -np.inf)
        self.heading_square_sum = zeros.copy()
        self.v_sum = zeros.copy()
        # Running mean and sum of squared deviations of v − v_shift, v_shift the first steady
        # v: v is ~5e6 times its std with a boundary layer, and unshifted block means would
        # carry rounding errors of that order relative to the std.
        self.v_shift: Optional[np.ndarray] = None
        self.v_mean = zeros.copy()
        self.v_m2 = zeros.copy()
        self.torque_variation = np.zeros((2, size))
        self.last_torque: Optional[np.ndarray] = None

    def update(self, t: Any, x: Any, y: Any, phi: Any, v: Any, x_r: Any, y_r: Any,
               phi_r: Any, tau_r: Any, tau_l: Any,
               errors: Optional[Tuple[Any, Any, Any]] = None, omega: Any = None,
               v_r: Any = None, omega_r: Any = None) -> None:
        """Fold in a window of samples, in time order.

        Args:
            t: sample times [s], shape (rows,), shared by the batch.
            x: true x of M, odom frame [m], shape (rows, batch).
            y: true y of M, odom frame [m], shape (rows, batch).
            phi: true heading [rad], shape (rows, batch).
            v: true forward speed [m/s], shape (rows, batch).
            x_r: reference x [m], shape (rows,) or (rows, batch).
            y_r: reference y [m], shape (rows,) or (rows, batch).
            phi_r: reference heading [rad], shape (rows,) or (rows, batch).
            tau_r: commanded right wheel torque [N·m], shape (rows, batch).
            tau_l: commanded left wheel torque [N·m], shape (rows, batch).
            errors: (e1, e2, e3) [m, m, rad] of these poses when already known (from
                ``control_step``), shape (rows, batch); None: ``tracking_error`` of the
                poses.
            omega: true angular speed [rad/s], shape (rows, batch); with ``v_r`` and
                ``omega_r`` (shape (rows,)) for the time to goal, else it stays None.
            v_r: reference speed [m/s], shape (rows,).
            omega_r: reference angular speed [rad/s], shape (rows,).
        """
        t = np.asarray(t, dtype=float)
        if t.size == 0:
            return

        def column(values: Any) -> np.ndarray:
            return np.asarray(values, dtype=float).reshape(t.size, -1)

        v, tau_r, tau_l = column(v), column(tau_r), column(tau_l)
        if errors is None:
            e1, e2, e3 = tracking_error(column(x), column(y), column(phi), column(x_r),
                                        column(y_r), column(phi_r), NUMPY)
        else:
            e1, e2, e3 = (column(error) for error in errors)
        torques = np.stack([tau_r, tau_l])                 # (wheel, row, variant)
        if self.t_first is None:
            self.t_first = float(t[0])
            for settled in self.settled_at.values():
                settled[:] = t[0]
        self.t_last = float(t[-1])
        self.samples += t.size
        self.v_peak = np.maximum(self.v_peak, np.max(np.abs(v), axis=0))
        self.torque_peak = np.maximum(self.torque_peak, np.max(np.abs(torques), axis=1))
        self.torque_square_sum += _running_sum(torques ** 2, axis=1)

        last_row = t.size - 1
        for name, (position_band, heading_band) in SETTLING_BANDS.items():
            outside = ~((np.abs(e1) < position_band) & (np.abs(e2) < position_band)
                        & (np.abs(e3) < heading_band))
            violated = outside.any(axis=0)
            last = last_row - np.argmax(outside[::-1], axis=0)
            after_last = t[np.minimum(last + 1, last_row)]
            pending = self.pending[name]
            # the settling time is the sample after the last violation, which may be the
            # first sample of the next window
            self.settled_at[name] = np.where(violated, after_last,
                                             np.where(pending, t[0], self.settled_at[name]))
            self.pending[name] = violated & (last == last_row)

        if omega is not None and v_r is not None and omega_r is not None:
            self._update_goal(t, column(x), column(y), column(phi), v, column(omega),
                              np.asarray(x_r, dtype=float), np.asarray(y_r, dtype=float),
                              np.asarray(phi_r, dtype=float), np.asarray(v_r, dtype=float),
                              np.asarray(omega_r, dtype=float))

        steady = t > STEADY_AFTER_S
        if not steady.any():
            return
        start = int(np.argmax(steady))   # t increases, so the steady rows are a suffix
        count = t.size - start
        distance = np.hypot(e1[start:], e2[start:])
        self.distance_square_sum += _running_sum(distance ** 2)
        self.distance_max = np.maximum(self.distance_max, np.max(distance, axis=0))
        self.heading_square_sum += _running_sum(e3[start:] ** 2)
        v_steady = v[start:]
        self.v_sum += _running_sum(v_steady)
        if self.v_shift is None:
            self.v_shift = v_steady[0].copy()
        deviation = v_steady - self.v_shift
        block_mean = _running_sum(deviation) / count
        block_m2 = _running_sum((deviation - block_mean) ** 2)
        total = self.steady_samples + count
        delta = block_mean - self.v_mean
        self.v_mean = self.v_mean + delta * (count / total)
        self.v_m2 = self.v_m2 + block_m2 + delta ** 2 * (self.steady_samples * count / total)
        steady_torques = torques[:, start:]
        if self.last_torque is not None:
            self.torque_variation += np.abs(steady_torques[:, 0] - self.last_torque)
        if count > 1:
            self.torque_variation += _running_sum(np.abs(np.diff(steady_torques, axis=1)),
                                                  axis=1)
        self.last_torque = steady_torques[:, -1].copy()
        if self.steady_samples == 0:
            self.steady_t_first = float(t[start])
        self.steady_t_last = float(t[-1])
        self.steady_samples = total

    def _update_goal(self, t: np.ndarray, x: np.ndarray, y: np.ndarray, phi: np.ndarray,
                     v: np.ndarray, omega: np.ndarray, x_r: np.ndarray, y_r: np.ndarray,
                     phi_r: np.ndarray, v_r: np.ndarray, omega_r: np.ndarray) -> None:
        """``metrics.time_to_goal`` online: the goal time resets when the reference moves."""
        moving = (v_r != 0.0) | (omega_r != 0.0)
        previous = np.concatenate([[np.nan] * 3 if self.last_pose is None else self.last_pose])
        before_x = np.concatenate([[previous[0]], x_r[:-1]])
        before_y = np.concatenate([[previous[1]], y_r[:-1]])
        before_phi = np.concatenate([[previous[2]], phi_r[:-1]])
        changed = (x_r != before_x) | (y_r != before_y) | (phi_r != before_phi)
        if self.last_pose is None:
            changed[0] = False
        moving |= changed
        self.last_pose = (float(x_r[-1]), float(y_r[-1]), float(phi_r[-1]))
        rows = np.flatnonzero(moving)
        start = 0
        if rows.size:
            self.goal_at[:] = np.nan
            start = int(rows[-1]) + 1
        if start >= t.size:
            return
        inside = at_goal(x[start:], y[start:], phi[start:], v[start:], omega[start:],
                         x_r[start:, None], y_r[start:, None], phi_r[start:, None],
                         v_r[start:, None], omega_r[start:, None], self.goal)
        reached = inside.any(axis=0) & np.isnan(self.goal_at)
        first = np.argmax(inside, axis=0)
        self.goal_at = np.where(reached, t[start + first], self.goal_at)

    def results(self) -> List[Dict[str, Any]]:
        """Return the metrics of each run.

        Returns:
            One dict per run, with the keys and conventions of ``compute_metrics``;
            ``wall_s`` and ``real_time_factor`` are None.
        """
        n = self.samples
        steady = self.steady_samples
        span = self.steady_t_last - self.steady_t_first if steady > 1 else 0.0
        duration = self.t_last - self.t_first if self.t_first is not None else 0.0
        with np.errstate(all='ignore'):
            torque_rms = np.sqrt(self.torque_square_sum / n)
            if steady:
                error_rms = 1e3 * np.sqrt(self.distance_square_sum / steady)
                error_max = 1e3 * self.distance_max
                heading_rms = np.degrees(np.sqrt(self.heading_square_sum / steady))
                v_mean = 1e3 * (self.v_sum / steady)
                v_std = 1e3 * np.sqrt(self.v_m2 / steady)
            tv = (self.torque_variation / span if span > 0
                  else np.full((2, self.size), np.nan))
            v_peak = 1e3 * self.v_peak
        results = []
        for i in range(self.size):
            settling = {name: (None if self.pending[name][i]
                               else float(self.settled_at[name][i]))
                        for name in SETTLING_BANDS}
            results.append({
                'settling_time_s': settling,
                'error_rms_mm': _or_none(error_rms[i]) if steady else None,
                'error_max_mm': _or_none(error_max[i]) if steady else None,
                'heading_error_rms_deg': _or_none(heading_rms[i]) if steady else None,
                'v_mean_mm_s': _or_none(v_mean[i]) if steady else None,
                'v_std_mm_s': _or_none(v_std[i]) if steady else None,
                'v_peak_mm_s': _or_none(v_peak[i]) if n else None,
                'torque_peak_nm': [float(self.torque_peak[0, i]),
                                   float(self.torque_peak[1, i])],
                'torque_rms_nm': [float(torque_rms[0, i]), float(torque_rms[1, i])],
                'torque_tv_nm_s': [_or_none(tv[0, i]), _or_none(tv[1, i])],
                'time_to_goal_s': _or_none(self.goal_at[i]),
                'duration_s': float(duration),
                'wall_s': None,
                'real_time_factor': None,
            })
        return results
