# Copyright 2026 twmr developers
# Licensed under the Apache License, Version 2.0 (see LICENSE).
"""Run metrics from a time series on the true state.

One function for the offline runner, the ROS run and ``twmr report``.
"""
from __future__ import annotations

import math
from typing import Any, Dict, List, Optional

import numpy as np

from twmr_control.core.array_math import NUMPY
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


def _pair(values: np.ndarray) -> List[float]:
    """The two wheels' values as ``[right, left]`` floats."""
    return [float(values[0]), float(values[1])]


def _or_none(value: float) -> Optional[float]:
    """``value`` as a float, or None when it is not finite (JSON has no NaN)."""
    return float(value) if math.isfinite(value) else None


def compute_metrics(t: Any, x: Any, y: Any, phi: Any, v: Any, x_r: Any, y_r: Any, phi_r: Any,
                    tau_r: Any, tau_l: Any, wall_s: float = float('nan')) -> Dict[str, Any]:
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

    Returns:
        Settling times [s] per band, error and velocity statistics over t > 10 s [mm, deg,
        mm/s], torque peak, RMS and total variation per second ``[right, left]`` [N·m,
        N·m/s], duration, wall time [s] and real-time factor; None where undefined.
    """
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
        'duration_s': duration,
        'wall_s': _or_none(wall_s),
        'real_time_factor': _or_none(duration / wall_s) if wall_s and wall_s > 0 else None,
    }
