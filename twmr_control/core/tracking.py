# Copyright 2026 twmr developers
# Licensed under the Apache License, Version 2.0 (see LICENSE).
"""Tracking error of M with respect to the reference point R (paper Eq. 13-14, NOTES §2)."""
from __future__ import annotations

from typing import Any, Tuple

from twmr_control.core.array_math import SCALAR, wrap_angle


def tracking_error(x: Any, y: Any, phi: Any, x_r: Any, y_r: Any, phi_r: Any,
                   xp: Any = SCALAR) -> Tuple[Any, Any, Any]:
    """The tracking error [e1, e2, e3] of Eq. 13.

    e1, e2: the reference position in the robot frame [m]; e3 = φ_r − φ wrapped to (−π, π]
    [rad]. Poses of M and R in odom [m, m, rad]; ``xp`` is ``SCALAR`` or ``NUMPY``.
    """
    cos_phi, sin_phi = xp.cos(phi), xp.sin(phi)
    dx, dy = x_r - x, y_r - y
    return (cos_phi * dx + sin_phi * dy,
            -sin_phi * dx + cos_phi * dy,
            wrap_angle(phi_r - phi, xp))


def tracking_error_rate(e1: Any, e2: Any, e3: Any, v: Any, omega: Any, v_r: Any, omega_r: Any,
                        xp: Any = SCALAR) -> Tuple[Any, Any, Any]:
    """ė of Eq. 14 [m/s, m/s, rad/s] for robot velocities (v, ω) and reference (v_r, ω_r)."""
    return (-v + e2 * omega + v_r * xp.cos(e3),
            -e1 * omega + v_r * xp.sin(e3),
            omega_r - omega)
