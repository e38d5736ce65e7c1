# Copyright 2026 twmr developers
# Licensed under the Apache License, Version 2.0 (see LICENSE).
"""What a trajectory gives at one time: the reference R and its accelerations."""
from __future__ import annotations

from typing import NamedTuple


class ReferencePoint(NamedTuple):
    """The reference R at one time: pose [m, m, rad] in odom, v_r [m/s], ω_r [rad/s]."""

    x: float
    y: float
    phi: float
    v: float
    omega: float


class ReferenceAccel(NamedTuple):
    """The accelerations of R at one time: v̇_r [m/s²], ω̇_r [rad/s²].

    On a path by arc length s(t) with curvature κ(s): v̇_r = s̈ and
    ω̇_r = κ'(s) ṡ² + κ(s) s̈ (``TimedTrajectory.accel``).
    """

    dv: float
    domega: float


AT_REST = ReferenceAccel(0.0, 0.0)
