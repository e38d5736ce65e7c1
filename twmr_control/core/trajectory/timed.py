# Copyright 2026 twmr developers
# Licensed under the Apache License, Version 2.0 (see LICENSE).
"""A path travelled along a speed profile: the reference R and its accelerations.

With s(t), ṡ, s̈ from the profile and x, y, φ, κ, κ' of the path at s:

    R = (x, y, φ),  v_r = ṡ,  ω_r = κ ṡ,  v̇_r = s̈,  ω̇_r = κ' ṡ² + κ s̈

so R moves as a unicycle would (ẋ_r = v_r cos φ_r, …, Eq. 2 and 5), and the accelerations
are exact derivatives of (v_r, ω_r), which the controller's ż_d uses (NOTES §3).
"""
from __future__ import annotations

from dataclasses import dataclass, field
import math
from typing import Any, List, Optional, Tuple

import numpy as np

from twmr_control.core.errors import PathError
from twmr_control.core.trajectory.paths import GeometricPath, ParametricPath, project
from twmr_control.core.trajectory.points import ReferenceAccel, ReferencePoint
from twmr_control.core.trajectory.profile import build_profile, Limits


def _reference(p: Any, v: float, dv: float) -> Tuple[ReferencePoint, ReferenceAccel]:
    """R and its accelerations at path point ``p``, moving at v [m/s] with v̇ [m/s²].

    ω_r = κ v and ω̇_r = κ' v² + κ v̇ (κ' = dκ/ds).
    """
    kappa, dkappa = float(p.kappa), float(p.dkappa)
    return (ReferencePoint(float(p.x), float(p.y), float(p.phi), v, kappa * v),
            ReferenceAccel(dv, dkappa * v * v + kappa * dv))


class _Sampled:
    """What a trajectory with accelerations derives from its ``sample_with_accel``."""

    has_accel = True
    profile: Any

    def sample_with_accel(self, t: float) -> Tuple[ReferencePoint, ReferenceAccel]:
        """R and its accelerations at t [s]."""
        raise NotImplementedError

    @property
    def duration(self) -> float:
        """Time from the start to the end of the profile [s]."""
        return float(self.profile.duration)

    def sample(self, t: float) -> ReferencePoint:
        """R at t [s]: pose in odom [m, m, rad], v_r [m/s], ω_r [rad/s]."""
        return self.sample_with_accel(t)[0]

    def accel(self, t: float) -> ReferenceAccel:
        """(v̇_r [m/s²], ω̇_r [rad/s²]) at t [s]."""
        return self.sample_with_accel(t)[1]


@dataclass(frozen=True)
class TimedTrajectory(_Sampled):
    """``path`` from arc length ``start_s`` along the profile of ``limits``.

    Attributes:
        path: The geometric path (``paths``).
        limits: The speed profile's limits (``profile.check_limits``).
        start_s: Where R starts on the path [m].
        start_speed: Speed of R at t = 0 [m/s]; None: the profile's (``LimitedProfile``).

    Raises:
        PathError: The profile cannot start at ``start_speed`` (``LimitedProfile``).
    """

    path: GeometricPath
    limits: Limits
    start_s: float = 0.0
    start_speed: Optional[float] = None
    profile: Any = field(init=False, compare=False, repr=False)
    _last: List[Any] = field(init=False, compare=False, repr=False)

    def __post_init__(self) -> None:
        object.__setattr__(self, 'profile', build_profile(
            self.limits, lambda s: np.asarray(self.path.at(s).kappa), self.start_s,
            self.path.length, self.start_speed))
        object.__setattr__(self, '_last', [None, None, None])

    @property
    def length(self) -> float:
        """Length of the path from ``start_s`` to its end [m]."""
        return self.path.length - self.start_s

    def arc_length(self, t: float) -> float:
        """Arc length s of R on the path at t [s] [m]."""
        return float(self.profile.state(t)[0])

    def sample_with_accel(self, t: float) -> Tuple[ReferencePoint, ReferenceAccel]:
        """R and its accelerations at t [s] (module docstring); at rest outside the profile."""
        last = self._last
        if last[0] == t:
            return last[1], last[2]
        s, ds, dds = self.profile.state(t)
        point, accel = _reference(self.path.at(s), ds, dds)
        last[:] = (t, point, accel)
        return point, accel

    def poses(self, spacing: float = 0.05) -> List[Tuple[float, float, float]]:
        """Poses every ``spacing`` [m] from ``start_s`` and at the end, for nav_msgs/Path."""
        count = max(1, math.ceil(self.length / spacing))
        p = self.path.at(np.linspace(self.start_s, self.path.length, count + 1))
        return list(zip(p.x.tolist(), p.y.tolist(), p.phi.tolist()))


def replan(reference: ReferencePoint, path: GeometricPath, limits: Limits,
           max_offset: float) -> TimedTrajectory:
    """A new trajectory on ``path`` from the projection of R, at R's current speed.

    Args:
        reference: The reference in force (at rest while held: then from rest).
        path: The new path.
        limits: The profile's limits.
        max_offset: Largest distance from R to ``path`` [m]: R jumps by that much.

    Raises:
        PathError: ``path`` is farther than ``max_offset`` from R, or the limits cannot make
            it from R's speed (``LimitedProfile``).
    """
    s = project(path, reference.x, reference.y)
    point = path.at(s)
    offset = math.hypot(float(point.x) - reference.x, float(point.y) - reference.y)
    if offset > max_offset:
        raise PathError(f'expected a path within {max_offset:g} m of the reference, got '
                        f'{offset:.3g} m away: the reference would jump')
    if path.length - s < 1e-6:
        raise PathError('expected a path that goes on from the reference, got one whose end '
                        'is the nearest point to it')
    speed = reference.v if limits.max_accel > 0.0 else None
    return TimedTrajectory(path, limits, s, speed)


@dataclass(frozen=True)
class NaturalTrajectory(_Sampled):
    """A shape on its own time law: u(t) = σ(t)/max|p'|, σ along the profile of ``limits``.

    The benchmark timing of the tracking literature (u = Ω t): R is fastest where the
    curve's parameter speed |p'(u)| is largest, there at ``limits.max_speed``, and slower in
    the bends. The profile (acceleration, jerk, rest to rest) applies to σ, the parameter
    scaled to metres at that peak; v_r = |p'| u̇ ≤ σ̇ keeps the speed limit. With
    x, y, φ, κ, κ' of the curve at u:

        v_r = |p'| u̇,  ω_r = κ v_r,  v̇_r = (d|p'|/du) u̇² + |p'| ü,  ω̇_r = κ' v_r² + κ v̇_r
    """

    path: ParametricPath
    limits: Limits
    profile: Any = field(init=False, compare=False, repr=False)
    _scale: float = field(init=False, compare=False, repr=False)
    _last: List[Any] = field(init=False, compare=False, repr=False)

    def __post_init__(self) -> None:
        scale = self.path.peak_speed
        object.__setattr__(self, '_scale', scale)
        object.__setattr__(self, 'profile', build_profile(
            self.limits, np.zeros_like, 0.0, scale * self.path.end_parameter))
        object.__setattr__(self, '_last', [None, None, None])

    @property
    def length(self) -> float:
        """Length of the path [m]."""
        return self.path.length

    def arc_length(self, t: float) -> float:
        """Arc length s of R on the path at t [s] [m]."""
        sigma = self.profile.state(t)[0]
        return float(self.path.arc_length_of(sigma / self._scale))

    def sample_with_accel(self, t: float) -> Tuple[ReferencePoint, ReferenceAccel]:
        """R and its accelerations at t [s] (class docstring)."""
        last = self._last
        if last[0] == t:
            return last[1], last[2]
        scale = self._scale
        sigma, dsigma, ddsigma = self.profile.state(t)
        du, ddu = dsigma / scale, ddsigma / scale
        p, speed, dspeed = self.path.at_parameter(sigma / scale)
        v = float(speed) * du
        dv = float(dspeed) * du * du + float(speed) * ddu
        point, accel = _reference(p, v, dv)
        last[:] = (t, point, accel)
        return point, accel

    def poses(self, spacing: float = 0.05) -> List[Tuple[float, float, float]]:
        """Poses every ``spacing`` [m] and at the end, for nav_msgs/Path."""
        count = max(1, math.ceil(self.length / spacing))
        p = self.path.at(np.linspace(0.0, self.path.length, count + 1))
        return list(zip(p.x.tolist(), p.y.tolist(), p.phi.tolist()))
