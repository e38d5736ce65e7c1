# Copyright 2026 twmr developers
# Licensed under the Apache License, Version 2.0 (see LICENSE).
"""Tracking metrics of a batch of runs, folded in one sample at a time.

``fold_sample`` is the one definition: ``OnlineMetrics`` calls it on numpy arrays of the
batch's variants, the compiled chunk kernel (``twmr_sim.batch.kernels``) on one variant's
floats, with its sums in a record of ``SUMS_DTYPE``. ``lane_metrics`` turns the sums into
``compute_metrics``' dicts.
"""
from __future__ import annotations

import math
from typing import Any, Dict, List, Optional, Tuple

import numpy as np

from twmr_control.core.array_math import NumpyMath, ScalarMath
from twmr_control.core.goal import at_goal, GoalTolerance
from twmr_control.core.tracking import tracking_error
from twmr_sim.offline.metrics import SETTLING_BANDS, STEADY_AFTER_S

# What ``fold_sample`` keeps per run, all float64 (counts and flags too, so that one record
# holds them): counts, first and last times, peaks, running sums of squares, per settling
# band the time after the last violation and whether the last sample violated it, a
# shifted running mean and sum of squared deviations of v (Welford), the torques' total
# variation over the steady window with the last torques.
SUMS_FIELDS = (
    'samples', 't_first', 't_last', 'v_peak', 'torque_peak_r', 'torque_peak_l',
    'torque_square_r', 'torque_square_l', 'settled_at_1', 'pending_1', 'settled_at_2',
    'pending_2', 'steady_samples', 'steady_t_first', 'steady_t_last', 'distance_square',
    'distance_max', 'heading_square', 'v_sum', 'v_shift', 'v_mean', 'v_m2', 'torque_tv_r',
    'torque_tv_l', 'last_tau_r', 'last_tau_l')
SUMS_DTYPE = np.dtype([(name, np.float64) for name in SUMS_FIELDS])
# The two bands of ``SETTLING_BANDS`` as (position [m], heading [rad]) pairs, in its order.
(BAND_1, BAND_2) = tuple(SETTLING_BANDS.values())


class MetricsMath(NumpyMath):
    """``NUMPY`` with the ``hypot`` that ``fold_sample`` takes from its namespace."""

    hypot = staticmethod(np.hypot)


class ScalarMetricsMath(ScalarMath):
    """``SCALAR`` with ``hypot``: ``fold_sample`` on one run's floats."""

    hypot = staticmethod(math.hypot)


METRICS_NUMPY = MetricsMath()
METRICS_SCALAR = ScalarMetricsMath()


def empty_sums(size: int) -> np.ndarray:
    """Return ``size`` runs' sums before their first sample.

    Args:
        size: number of runs.

    Returns:
        A (size,) array of ``SUMS_DTYPE``; ``distance_max`` is −inf, everything else 0.
    """
    sums = np.zeros(size, dtype=SUMS_DTYPE)
    sums['distance_max'] = -np.inf
    return sums


def _settle(settled_at: Any, pending: Any, t: float, inside: Any, xp: Any) -> Any:
    """Return the settling time after a sample: ``t`` on entering the band after a violation."""
    return xp.where(pending * inside, t, settled_at)


def fold_sample(sums: Any, t: float, v: Any, tau_r: Any, tau_l: Any, e1: Any, e2: Any,
                e3: Any, xp: Any) -> None:
    """Fold one sample into ``sums``, in time order (updates its attributes).

    The steady window is t > ``STEADY_AFTER_S``, as in ``compute_metrics``; every sum adds
    its terms strictly in time order, so a run's sums do not depend on its batch.

    Args:
        sums: attributes named ``SUMS_FIELDS``: a record of ``SUMS_DTYPE`` (one run) or an
            object of (N,) arrays (a batch; counts and times may be shared floats).
        t: sample time [s].
        v: true forward speed [m/s].
        tau_r: commanded right wheel torque [N·m].
        tau_l: commanded left wheel torque [N·m].
        e1: along-track error of the true pose [m].
        e2: cross-track error [m].
        e3: heading error [rad].
        xp: ``METRICS_SCALAR`` or ``METRICS_NUMPY`` (or their compiled namespace).
    """
    if sums.samples == 0:
        sums.t_first = t
        sums.settled_at_1 = t
        sums.settled_at_2 = t
    sums.samples = sums.samples + 1
    sums.t_last = t
    speed = xp.fabs(v)
    sums.v_peak = xp.where(speed > sums.v_peak, speed, sums.v_peak)
    torque_r, torque_l = xp.fabs(tau_r), xp.fabs(tau_l)
    sums.torque_peak_r = xp.where(torque_r > sums.torque_peak_r, torque_r, sums.torque_peak_r)
    sums.torque_peak_l = xp.where(torque_l > sums.torque_peak_l, torque_l, sums.torque_peak_l)
    sums.torque_square_r = sums.torque_square_r + tau_r * tau_r
    sums.torque_square_l = sums.torque_square_l + tau_l * tau_l
    abs_e1, abs_e2, abs_e3 = xp.fabs(e1), xp.fabs(e2), xp.fabs(e3)
    # the settling time is the sample after the last violation (compute_metrics)
    position, heading = BAND_1
    inside = (abs_e1 < position) * (abs_e2 < position) * (abs_e3 < heading)
    sums.settled_at_1 = _settle(sums.settled_at_1, sums.pending_1, t, inside, xp)
    sums.pending_1 = inside == 0
    position, heading = BAND_2
    inside = (abs_e1 < position) * (abs_e2 < position) * (abs_e3 < heading)
    sums.settled_at_2 = _settle(sums.settled_at_2, sums.pending_2, t, inside, xp)
    sums.pending_2 = inside == 0
    if t <= STEADY_AFTER_S:
        return
    if sums.steady_samples == 0:
        sums.steady_t_first = t
        # v is ~5e6 times its std with a boundary layer: deviations from the first steady v
        # keep the rounding of the mean far below the std
        sums.v_shift = v
        sums.last_tau_r, sums.last_tau_l = tau_r, tau_l
    sums.steady_samples = sums.steady_samples + 1
    sums.steady_t_last = t
    distance = xp.hypot(e1, e2)
    sums.distance_square = sums.distance_square + distance * distance
    sums.distance_max = xp.where(distance > sums.distance_max, distance, sums.distance_max)
    sums.heading_square = sums.heading_square + e3 * e3
    sums.v_sum = sums.v_sum + v
    deviation = v - sums.v_shift
    delta = deviation - sums.v_mean
    sums.v_mean = sums.v_mean + delta / sums.steady_samples
    sums.v_m2 = sums.v_m2 + delta * (deviation - sums.v_mean)
    sums.torque_tv_r = sums.torque_tv_r + xp.fabs(tau_r - sums.last_tau_r)
    sums.torque_tv_l = sums.torque_tv_l + xp.fabs(tau_l - sums.last_tau_l)
    sums.last_tau_r, sums.last_tau_l = tau_r, tau_l


def _or_none(value: float) -> Optional[float]:
    """Return ``value`` as a float, or None when it is not finite."""
    return float(value) if math.isfinite(value) else None


def lane_metrics(sums: np.ndarray, goal_at: Optional[np.ndarray] = None
                 ) -> List[Dict[str, Any]]:
    """Return each run's metrics from its sums.

    Args:
        sums: (N,) array of ``SUMS_DTYPE``.
        goal_at: (N,) time to goal [s], NaN where not reached; None: not reached by any
            (a reference that never comes to rest).

    Returns:
        One dict per run, with the keys and conventions of ``compute_metrics``;
        ``wall_s`` and ``real_time_factor`` are None.
    """
    samples, steady = sums['samples'], sums['steady_samples']
    with np.errstate(all='ignore'):
        torque_rms = np.sqrt(np.stack([sums['torque_square_r'], sums['torque_square_l']])
                             / samples)
        error_rms = 1e3 * np.sqrt(sums['distance_square'] / steady)
        error_max = 1e3 * sums['distance_max']
        heading_rms = np.degrees(np.sqrt(sums['heading_square'] / steady))
        v_mean = 1e3 * (sums['v_sum'] / steady)
        v_std = 1e3 * np.sqrt(sums['v_m2'] / steady)
        span = np.where(steady > 1, sums['steady_t_last'] - sums['steady_t_first'], 0.0)
        tv = np.where(span > 0, np.stack([sums['torque_tv_r'], sums['torque_tv_l']]) / span,
                      np.nan)
        v_peak = 1e3 * sums['v_peak']
    duration = np.where(samples > 0, sums['t_last'] - sums['t_first'], 0.0)
    results = []
    for i in range(sums.size):
        has_steady = bool(steady[i] > 0)
        settling = {name: (None if sums[pending][i] else float(sums[settled][i]))
                    for name, settled, pending in zip(SETTLING_BANDS,
                                                      ('settled_at_1', 'settled_at_2'),
                                                      ('pending_1', 'pending_2'))}
        results.append({
            'settling_time_s': settling,
            'error_rms_mm': _or_none(error_rms[i]) if has_steady else None,
            'error_max_mm': _or_none(error_max[i]) if has_steady else None,
            'heading_error_rms_deg': _or_none(heading_rms[i]) if has_steady else None,
            'v_mean_mm_s': _or_none(v_mean[i]) if has_steady else None,
            'v_std_mm_s': _or_none(v_std[i]) if has_steady else None,
            'v_peak_mm_s': _or_none(v_peak[i]) if samples[i] else None,
            'torque_peak_nm': [float(sums['torque_peak_r'][i]),
                               float(sums['torque_peak_l'][i])],
            'torque_rms_nm': [float(torque_rms[0, i]), float(torque_rms[1, i])],
            'torque_tv_nm_s': [_or_none(tv[0, i]), _or_none(tv[1, i])],
            'time_to_goal_s': None if goal_at is None else _or_none(goal_at[i]),
            'duration_s': float(duration[i]),
            'wall_s': None,
            'real_time_factor': None,
        })
    return results


class _BatchSums:
    """``fold_sample``'s sums of a batch: an attribute per field, (N,) arrays or floats."""

    def __init__(self, size: int) -> None:
        for name, value in zip(SUMS_FIELDS, empty_sums(1)[0]):
            setattr(self, name, float(value))
        self.size = size

    def as_array(self) -> np.ndarray:
        """Return the sums as an (N,) array of ``SUMS_DTYPE``."""
        sums = np.empty(self.size, dtype=SUMS_DTYPE)
        for name in SUMS_FIELDS:
            sums[name] = getattr(self, name)
        return sums


class OnlineMetrics:
    """``compute_metrics`` for a batch of runs, fed a window of samples at a time.

    Keeps O(batch) numbers (``SUMS_FIELDS``), folded in by ``fold_sample`` sample by
    sample. Samples must come in time order.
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
        self.last_pose: Optional[Tuple[float, float, float]] = None
        self._sums = _BatchSums(size)

    def update(self, t: Any, x: Any, y: Any, phi: Any, v: Any, x_r: Any, y_r: Any,
               phi_r: Any, tau_r: Any, tau_l: Any,
               errors: Optional[Any] = None, omega: Any = None,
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

        def column(values: Any) -> np.ndarray:
            # a copy: the sums keep some rows (the first steady v, the last torques)
            return np.array(values, dtype=float).reshape(t.size, -1)

        v, tau_r, tau_l = column(v), column(tau_r), column(tau_l)
        if errors is None:
            e1, e2, e3 = tracking_error(column(x), column(y), column(phi), column(x_r),
                                        column(y_r), column(phi_r), METRICS_NUMPY)
        else:
            e1, e2, e3 = (column(error) for error in errors)
        for row in range(t.size):
            fold_sample(self._sums, float(t[row]), v[row], tau_r[row], tau_l[row], e1[row],
                        e2[row], e3[row], METRICS_NUMPY)
        if t.size and omega is not None and v_r is not None and omega_r is not None:
            self._update_goal(t, column(x), column(y), column(phi), v, column(omega),
                              np.asarray(x_r, dtype=float), np.asarray(y_r, dtype=float),
                              np.asarray(phi_r, dtype=float), np.asarray(v_r, dtype=float),
                              np.asarray(omega_r, dtype=float))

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
        return lane_metrics(self._sums.as_array(), self.goal_at)
