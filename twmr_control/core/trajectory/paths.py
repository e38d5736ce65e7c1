# Copyright 2026 twmr developers
# Licensed under the Apache License, Version 2.0 (see LICENSE).
"""Geometric paths by arc length s [m]: pose, curvature κ [1/m] and κ' = dκ/ds [1/m²].

A path knows nothing of time (``profile`` does). Every path here is placed in the odom
frame and answers ``at(s)`` for an array of arc lengths, clamped to [0, length]:

- ``ParametricPath``: a curve p(u) with analytic derivatives, reparametrised by arc length
  (Gauss-Legendre quadrature of |p'(u)| on a table 8× finer than the knots, Newton's
  method for u(s) from it), so its
  heading is the tangent's, φ = atan2(y', x'), unwrapped, and
  κ = (x'y'' − y'x'')/|p'|³, κ' = (dκ/du)/|p'|.
- the shapes of the tracking literature on it: ``circle``, ``figure_eight`` (the lemniscate
  of Gerono) and ``sinusoid``, each in a frame of its own whose origin is the shape's first
  point and whose x axis lies along ``origin.phi``;
- ``SegmentPath`` (``segment_path``) and the waypoint spline (``spline``).
"""
from __future__ import annotations

from dataclasses import dataclass, field
import math
from typing import Any, Callable, NamedTuple, Protocol, Tuple

import numpy as np

from twmr_control.core.pose import Pose2D
from twmr_control.core.validation import positive

# 10-point Gauss-Legendre nodes on [0, 1] and their weights
_GL_X, _GL_W = np.polynomial.legendre.leggauss(10)
GL_NODES = 0.5 * (_GL_X + 1.0)
GL_WEIGHTS = 0.5 * _GL_W
NEWTON_STEPS = 3   # from a table 8× finer than the knots: quadratic convergence to rounding
TABLE_REFINE = 8


class PathPoint(NamedTuple):
    """A path at arc lengths s: x, y [m], heading φ [rad] (odom), κ [1/m], κ' [1/m²]."""

    x: Any
    y: Any
    phi: Any
    kappa: Any
    dkappa: Any


class GeometricPath(Protocol):
    """What a trajectory needs of a path: its length and ``at(s)`` (module docstring)."""

    @property
    def length(self) -> float: ...  # noqa: D102 (total arc length [m])

    def at(self, s: Any) -> PathPoint: ...  # noqa: D102 (the path at arc lengths s [m])


# derivatives of a curve at parameters u: (x, y, x', y', x'', y'', x''', y''')
Curve = Callable[[np.ndarray], Tuple[np.ndarray, ...]]


@dataclass(frozen=True)
class ParametricPath:
    """A curve p(u), u in ``knots[0]..knots[-1]``, by arc length (module docstring).

    Attributes:
        key: What the curve is, with its defining numbers (equality and hashing use it).
        curve: The curve's derivatives (``Curve``) in its own frame.
        knots: Increasing parameters; |p'| must be positive and the heading turn less than
            π within each interval.
        origin: Pose of the curve's frame in odom.
    """

    key: Tuple[Any, ...]
    curve: Curve = field(compare=False, repr=False)
    knots: Tuple[float, ...] = field(repr=False)
    origin: Pose2D = Pose2D(0.0, 0.0, 0.0)
    _u: np.ndarray = field(init=False, compare=False, repr=False)
    _phi: np.ndarray = field(init=False, compare=False, repr=False)
    _table_u: np.ndarray = field(init=False, compare=False, repr=False)
    _table_s: np.ndarray = field(init=False, compare=False, repr=False)

    def __post_init__(self) -> None:
        u = np.asarray(self.knots, dtype=float)
        steps = np.linspace(0.0, 1.0, TABLE_REFINE + 1)[:-1]
        table = np.concatenate([(u[:-1, None] + np.diff(u)[:, None] * steps).ravel(), u[-1:]])
        widths = np.diff(table)
        nodes = table[:-1, None] + widths[:, None] * GL_NODES
        speed = self._speed(nodes.ravel()).reshape(nodes.shape)
        s = np.concatenate([[0.0], np.cumsum(widths * (speed @ GL_WEIGHTS))])
        d = self.curve(u)
        phi = np.unwrap(np.arctan2(d[3], d[2])) + self.origin.phi
        object.__setattr__(self, '_u', u)
        object.__setattr__(self, '_phi', phi)
        object.__setattr__(self, '_table_u', table)
        object.__setattr__(self, '_table_s', s)

    def _speed(self, u: np.ndarray) -> np.ndarray:
        d = self.curve(u)
        return np.asarray(np.hypot(d[2], d[3]))

    @property
    def length(self) -> float:
        """Total arc length [m]."""
        return float(self._table_s[-1])

    @property
    def peak_speed(self) -> float:
        """The largest |p'(u)| over the knots and their midpoints [m per unit of u]."""
        u = self._u
        return float(np.max(self._speed(np.concatenate([u, 0.5 * (u[:-1] + u[1:])]))))

    @property
    def end_parameter(self) -> float:
        """The last u."""
        return float(self._u[-1])

    def _travelled(self, u: np.ndarray, k: np.ndarray) -> np.ndarray:
        """Arc length [m] at parameters u in table intervals k."""
        u0 = self._table_u[k]
        width = u - u0
        nodes = u0[..., None] + width[..., None] * GL_NODES
        return np.asarray(self._table_s[k] + width * (self._speed(nodes) @ GL_WEIGHTS))

    def _table_interval(self, u: np.ndarray) -> np.ndarray:
        return np.asarray(np.clip(np.searchsorted(self._table_u, u, side='right') - 1, 0,
                                  self._table_u.size - 2))

    def _interval(self, u: np.ndarray) -> np.ndarray:
        return np.asarray(np.clip(np.searchsorted(self._u, u, side='right') - 1, 0,
                                  self._u.size - 2))

    def arc_length_of(self, u: Any) -> np.ndarray:
        """The arc length s [m] at curve parameters u."""
        u = np.clip(np.asarray(u, dtype=float), self._u[0], self._u[-1])
        return self._travelled(u, self._table_interval(u))

    def parameter(self, s: Any) -> np.ndarray:
        """The curve parameter u at arc lengths s [m] (Newton's method, to rounding)."""
        s = np.clip(np.asarray(s, dtype=float), 0.0, self.length)
        table_u, table_s = self._table_u, self._table_s
        k = np.clip(np.searchsorted(table_s, s, side='right') - 1, 0, table_u.size - 2)
        u0, u1, s0, s1 = table_u[k], table_u[k + 1], table_s[k], table_s[k + 1]
        u = u0 + (u1 - u0) * (s - s0) / np.where(s1 > s0, s1 - s0, 1.0)
        for _ in range(NEWTON_STEPS):
            u = np.clip(u - (self._travelled(u, k) - s) / self._speed(u), u0, u1)
        return np.asarray(u)

    def at(self, s: Any) -> PathPoint:
        """The path at arc lengths s [m] (clamped to [0, length]), in odom."""
        return self.at_parameter(self.parameter(s))[0]

    def at_parameter(self, u: Any) -> Tuple[PathPoint, np.ndarray, np.ndarray]:
        """The path at curve parameters u, with |p'(u)| and d|p'|/du."""
        u = np.clip(np.asarray(u, dtype=float), self._u[0], self._u[-1])
        x, y, dx, dy, ddx, ddy, dddx, dddy = self.curve(u)
        speed = np.hypot(dx, dy)
        cross = dx * ddy - dy * ddx
        dcross = dx * dddy - dy * dddx
        dspeed = (dx * ddx + dy * ddy) / speed
        kappa = cross / speed ** 3
        dkappa = (dcross / speed ** 3 - 3.0 * cross * dspeed / speed ** 4) / speed
        k = self._interval(u)
        raw = np.arctan2(dy, dx) + self.origin.phi
        phi = raw + 2.0 * math.pi * np.round((self._phi[k] - raw) / (2.0 * math.pi))
        c, s_ = math.cos(self.origin.phi), math.sin(self.origin.phi)
        return (PathPoint(self.origin.x + c * x - s_ * y, self.origin.y + s_ * x + c * y, phi,
                          kappa, dkappa), speed, dspeed)


def _uniform(end: float, per_unit: float) -> Tuple[float, ...]:
    """Knots from 0 to ``end``, about ``per_unit`` intervals per unit of u."""
    count = max(16, math.ceil(end * per_unit))
    return tuple(np.linspace(0.0, end, count + 1).tolist())


def circle(radius: float, laps: float, origin: Pose2D) -> ParametricPath:
    """A circle of ``radius`` [m] turning left, ``laps`` times round, from ``origin``.

    p(u) = R (sin u, 1 − cos u), u ∈ [0, 2π·laps]: R starts at the origin heading along x.
    """
    radius, laps = positive('radius', radius), positive('laps', laps)

    def curve(u: np.ndarray) -> Tuple[np.ndarray, ...]:
        sin, cos = np.sin(u), np.cos(u)
        return (radius * sin, radius * (1.0 - cos), radius * cos, radius * sin,
                -radius * sin, radius * cos, -radius * cos, -radius * sin)

    return ParametricPath(('circle', radius, laps), curve,
                          _uniform(2.0 * math.pi * laps, 64.0 / math.pi), origin)


def figure_eight(width: float, height: float, laps: float, origin: Pose2D) -> ParametricPath:
    """The lemniscate of Gerono, ``width`` × ``height`` [m], ``laps`` times round.

    p(u) = (W/2 sin u, H/2 sin 2u), u ∈ [0, 2π·laps]: it starts at its crossing, the
    origin, heading atan2(H, W/2) (45° for 4 m × 2 m), and first sweeps the lobe at x > 0.
    """
    width, height = positive('width', width), positive('height', height)
    laps = positive('laps', laps)
    a, h = 0.5 * width, 0.5 * height

    def curve(u: np.ndarray) -> Tuple[np.ndarray, ...]:
        sin, cos, sin2, cos2 = np.sin(u), np.cos(u), np.sin(2.0 * u), np.cos(2.0 * u)
        return (a * sin, h * sin2, a * cos, 2.0 * h * cos2, -a * sin, -4.0 * h * sin2,
                -a * cos, -8.0 * h * cos2)

    return ParametricPath(('figure_eight', width, height, laps), curve,
                          _uniform(2.0 * math.pi * laps, 64.0 / math.pi), origin)


def sinusoid(amplitude: float, wavelength: float, length: float,
             origin: Pose2D) -> ParametricPath:
    """A sinusoid y = A sin(2π x/λ) for x from 0 to ``length`` [m] along the origin's heading."""
    amplitude = positive('amplitude', amplitude)
    wavelength, length = positive('wavelength', wavelength), positive('length', length)
    k = 2.0 * math.pi / wavelength

    def curve(u: np.ndarray) -> Tuple[np.ndarray, ...]:
        sin, cos = np.sin(k * u), np.cos(k * u)
        zero, one = np.zeros_like(u), np.ones_like(u)
        return (u, amplitude * sin, one, amplitude * k * cos, zero, -amplitude * k * k * sin,
                zero, -amplitude * k ** 3 * cos)

    return ParametricPath(('sinusoid', amplitude, wavelength, length), curve,
                          _uniform(length, 32.0 / wavelength), origin)


def project(path: GeometricPath, x: float, y: float) -> float:
    """The arc length [m] of the point of ``path`` nearest to (x, y) [m].

    A dense search (about 1 cm apart), then golden-section refinement between the
    neighbours of the nearest sample.
    """
    count = max(64, math.ceil(path.length / 0.01))
    grid = np.linspace(0.0, path.length, count + 1)
    points = path.at(grid)
    i = int(np.argmin((points.x - x) ** 2 + (points.y - y) ** 2))
    low, high = grid[max(i - 1, 0)], grid[min(i + 1, count)]

    def distance(s: float) -> float:
        point = path.at(s)
        return float((point.x - x) ** 2 + (point.y - y) ** 2)

    ratio = (math.sqrt(5.0) - 1.0) / 2.0
    a, b = high - ratio * (high - low), low + ratio * (high - low)
    fa, fb = distance(a), distance(b)
    for _ in range(60):
        if fa <= fb:
            high, b, fb = b, a, fa
            a = high - ratio * (high - low)
            fa = distance(a)
        else:
            low, a, fa = a, b, fb
            b = low + ratio * (high - low)
            fb = distance(b)
    return float(0.5 * (low + high))
