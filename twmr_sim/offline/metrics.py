# Copyright 2026 twmr developers
# Licensed under the Apache License, Version 2.0 (see LICENSE).
"""Run metrics from a time series on the true state.

One function for the offline runner, the ROS run and ``twmr report``.
"""
from __future__ import annotations

import math
from typing import Any, Dict, List, Optional, Sequence, Tuple

import numpy as np

from twmr_control.core.array_math import NUMPY
from twmr_control.core.goal import at_goal, GoalTolerance
from twmr_control.core.tracking import tracking_error

STEADY_AFTER_S = 10.0
SETTLING_BANDS = {'1cm_1deg': (0.01, math.radians(1.0)),
                  '1mm_0.5deg': (0.001, math.radians(0.5))}


def settling_time(t: np.ndarray, e1: np.ndarray, e2: np.ndarray, e3: np.ndarray,
                  position_band: float, heading_band: float) -> Optional[float]:
    """The time from which the errors stay inside the bands until the end.

    Args:
        t: Sample times [s].
        e1: Along-track error [m].
        e2: Cross-track error [m].
        e3: Heading error [rad].
        position_band: Bound on |e1| and |e2| [m].
        heading_band: Bound on |e3| [rad].

    Returns:
        The first time [s] after which |e1|, |e2| < ``position_band`` and |e3| <
        ``heading_band`` hold to the end; None if they do not hold at the end.
    """
    inside = (np.abs(e1) < position_band) & (np.abs(e2) < position_band) & (
        np.abs(e3) < heading_band)
    if t.size == 0 or not inside[-1]:
        return None
    outside = np.flatnonzero(~inside)
    return float(t[0] if outside.size == 0 else t[outside[-1] + 1])


def final_rest_start(x_r: np.ndarray, y_r: np.ndarray, phi_r: np.ndarray, v_r: np.ndarray,
                     omega_r: np.ndarray) -> int:
    """The first row of the reference's final rest: the row after the last that moves.

    A row moves when (v_r, ω_r) ≠ 0 or the pose of R differs from the row before's.
    """
    moving = (v_r != 0.0) | (omega_r != 0.0)
    moving[1:] |= (x_r[1:] != x_r[:-1]) | (y_r[1:] != y_r[:-1]) | (phi_r[1:] != phi_r[:-1])
    rows = np.flatnonzero(moving)
    return int(rows[-1]) + 1 if rows.size else 0


def time_to_goal(t: Any, x: Any, y: Any, phi: Any, v: Any, omega: Any, x_r: Any, y_r: Any,
                 phi_r: Any, v_r: Any, omega_r: Any,
                 tolerance: GoalTolerance = GoalTolerance()) -> Optional[float]:
    """When the robot reached the goal (``twmr_control.core.goal``), from a time series.

    The trajectory has ended from the start of the reference's final rest
    (``final_rest_start``); the goal time is the first row from there at the goal. The same
    rule gives ``time_to_goal_s`` offline, through ROS and in ``twmr report``, and ends
    ``twmr run --until-goal``. Arguments as ``compute_metrics``' (SI units, odom frame).

    Returns:
        The time [s]; None when not reached (or the reference never came to rest).
    """
    t, x, y, phi, v, omega, x_r, y_r, phi_r, v_r, omega_r = (
        np.asarray(a, dtype=float) for a in (t, x, y, phi, v, omega, x_r, y_r, phi_r, v_r,
                                             omega_r))
    start = final_rest_start(x_r, y_r, phi_r, v_r, omega_r)
    if start >= t.size:
        return None
    inside = np.asarray(at_goal(x[start:], y[start:], phi[start:], v[start:], omega[start:],
                                x_r[start:], y_r[start:], phi_r[start:], v_r[start:],
                                omega_r[start:], tolerance))
    return float(t[start + int(np.argmax(inside))]) if inside.any() else None


def _pair(values: np.ndarray) -> List[float]:
    """The two wheels' values as ``[right, left]`` floats."""
    return [float(values[0]), float(values[1])]


def _or_none(value: float) -> Optional[float]:
    """``value`` as a float, or None when it is not finite (JSON has no NaN)."""
    return float(value) if math.isfinite(value) else None


def compute_metrics(t: Any, x: Any, y: Any, phi: Any, v: Any, x_r: Any, y_r: Any, phi_r: Any,
                    tau_r: Any, tau_l: Any, wall_s: float = float('nan'), *,
                    omega: Any = None, v_r: Any = None, omega_r: Any = None,
                    goal: GoalTolerance = GoalTolerance()) -> Dict[str, Any]:
    """The metrics of a run (``metrics.json``), from controller-rate samples.

    Args:
        t: Sample times [s].
        x: x of M in the odom frame, true state [m].
        y: y of M [m].
        phi: Heading φ of M [rad].
        v: Linear velocity of M [m/s].
        x_r: x of the reference R [m].
        y_r: y of R [m].
        phi_r: Heading of R [rad].
        tau_r: Commanded right wheel torque [N·m].
        tau_l: Commanded left wheel torque [N·m].
        wall_s: Wall-clock time the simulation took [s]; NaN if not a simulation.
        omega: Angular velocity of M [rad/s]; with ``v_r``, ``omega_r`` for the time to goal.
        v_r: v_r of R [m/s].
        omega_r: ω_r of R [rad/s].
        goal: The goal tolerances (``time_to_goal``).

    Returns:
        Settling times [s] per band, error and velocity statistics over t > 10 s [mm, deg,
        mm/s], torque peak, RMS and total variation per second ``[right, left]`` [N·m,
        N·m/s], the time to goal [s] (``time_to_goal``), duration, wall time [s] and
        real-time factor; None where undefined.
    """
    goal_s = None if v_r is None or omega is None or omega_r is None else time_to_goal(
        t, x, y, phi, v, omega, x_r, y_r, phi_r, v_r, omega_r, goal)
    t, x, y, phi, v, x_r, y_r, phi_r, tau_r, tau_l = (
        np.asarray(a, dtype=float) for a in (t, x, y, phi, v, x_r, y_r, phi_r, tau_r, tau_l))
    e1, e2, e3 = tracking_error(x, y, phi, x_r, y_r, phi_r, NUMPY)
    steady = t > STEADY_AFTER_S
    distance = np.hypot(e1, e2)[steady]
    torques = np.vstack([tau_r, tau_l])
    duration = float(t[-1] - t[0]) if t.size else 0.0

    def steady_stat(fn: Any, values: np.ndarray) -> Optional[float]:
        return _or_none(fn(values)) if values.size else None

    steady_torques = torques[:, steady]
    span = float(t[steady][-1] - t[steady][0]) if steady.sum() > 1 else 0.0
    tv = (np.abs(np.diff(steady_torques, axis=1)).sum(axis=1) / span if span > 0
          else np.full(2, np.nan))
    return {
        'settling_time_s': {name: settling_time(t, e1, e2, e3, *band)
                            for name, band in SETTLING_BANDS.items()},
        'error_rms_mm': steady_stat(lambda a: 1e3 * np.sqrt(np.mean(a ** 2)), distance),
        'error_max_mm': steady_stat(lambda a: 1e3 * np.max(a), distance),
        'heading_error_rms_deg': steady_stat(
            lambda a: np.degrees(np.sqrt(np.mean(a ** 2))), e3[steady]),
        'v_mean_mm_s': steady_stat(lambda a: 1e3 * np.mean(a), v[steady]),
        'v_std_mm_s': steady_stat(lambda a: 1e3 * np.std(a), v[steady]),
        'v_peak_mm_s': _or_none(1e3 * np.max(np.abs(v))) if v.size else None,
        'torque_peak_nm': _pair(np.max(np.abs(torques), axis=1)),
        'torque_rms_nm': _pair(np.sqrt(np.mean(torques ** 2, axis=1))),
        'torque_tv_nm_s': [_or_none(tv[0]), _or_none(tv[1])],
        'time_to_goal_s': goal_s,
        'duration_s': duration,
        'wall_s': _or_none(wall_s),
        'real_time_factor': _or_none(duration / wall_s) if wall_s and wall_s > 0 else None,
    }


class GoalWatch:
    """``time_to_goal``'s rule row by row: True at the first row at the goal (``--until-goal``).

    Live, a rest of R is final once the trajectory is over: from ``end_s`` on.

    Args:
        end_s: The trajectory's duration [s] (a start from rest is a rest too).
        tolerance: The goal tolerances.
    """

    def __init__(self, end_s: float, tolerance: GoalTolerance = GoalTolerance()) -> None:
        self.end_s = end_s
        self.tolerance = tolerance
        self._pose: Optional[Tuple[float, float, float]] = None

    def reached(self, row: Sequence[float]) -> bool:
        """Whether a row (``TIMESERIES_COLUMNS``) is at the goal, R at rest since it moved."""
        t, x, y, phi, v, omega, x_r, y_r, phi_r, v_r, omega_r = row[:11]
        pose = (x_r, y_r, phi_r)
        moved = self._pose is not None and pose != self._pose
        self._pose = pose
        if moved or v_r != 0.0 or omega_r != 0.0 or t < self.end_s:
            return False
        return bool(at_goal(x, y, phi, v, omega, x_r, y_r, phi_r, v_r, omega_r,
                            self.tolerance))
