# Copyright 2026 twmr developers
# Licensed under the Apache License, Version 2.0 (see LICENSE).
"""A curvature-continuous path through waypoints: a C² cubic spline.

x(u) and y(u) are cubic splines of the chord-length parameter u (u_0 = 0, u_(i+1) − u_i =
|P_(i+1) − P_i|) through the points, so p, p' and p'' are continuous and so are φ and κ
(p' ≠ 0); κ' steps at the knots. The ends are natural (p'' = 0: κ = 0, R starts and ends on
a straight) unless a heading is given there: then p' = (cos h, sin h) (clamped). Headings at
interior points are not used: a C² spline through the points has no freedom left for them.
The second derivatives come from the spline's tridiagonal system (Thomas algorithm).
"""
from __future__ import annotations

import math
from typing import Optional, Sequence, Tuple

import numpy as np

from twmr_control.core.errors import PathError
from twmr_control.core.trajectory.paths import ParametricPath

MIN_SPACING_M = 1e-6  # closer consecutive points are "repeated"


def check_points(points: Sequence[Tuple[float, float]], name: str) -> np.ndarray:
    """The waypoints as an (n, 2) array, or PathError naming the problem.

    Raises:
        PathError: Fewer than two points, a non-finite value, or a point repeated (closer
            than ``MIN_SPACING_M`` to the one before).
    """
    array = np.asarray(points, dtype=float).reshape(-1, 2)
    if len(array) < 2:
        raise PathError(f'{name}: expected at least 2 points, got {len(array)}')
    bad = np.flatnonzero(~np.isfinite(array).all(axis=1))
    if bad.size:
        raise PathError(f'{name}[{bad[0]}]: expected finite x and y, got '
                        f'{tuple(array[bad[0]].tolist())}')
    steps = np.hypot(*np.diff(array, axis=0).T)
    repeated = np.flatnonzero(steps < MIN_SPACING_M)
    if repeated.size:
        i = int(repeated[0]) + 1
        raise PathError(f'{name}[{i}]: expected a point apart from the one before, got a '
                        f'repeated point {tuple(array[i].tolist())}')
    return array


def _second_derivatives(u: np.ndarray, values: np.ndarray,
                        slopes: Tuple[Optional[float], Optional[float]]) -> np.ndarray:
    """The spline's second derivatives at the knots (natural or clamped ends)."""
    n = u.size
    h = np.diff(u)
    lower, diag, upper, rhs = np.zeros(n), np.zeros(n), np.zeros(n), np.zeros(n)
    diag[0] = diag[-1] = 1.0
    dv = np.diff(values) / h
    lower[1:-1], diag[1:-1], upper[1:-1] = h[:-1], 2.0 * (h[:-1] + h[1:]), h[1:]
    rhs[1:-1] = 6.0 * (dv[1:] - dv[:-1])
    if slopes[0] is not None:
        diag[0], upper[0], rhs[0] = 2.0 * h[0], h[0], 6.0 * (dv[0] - slopes[0])
    if slopes[1] is not None:
        lower[-1], diag[-1], rhs[-1] = h[-1], 2.0 * h[-1], 6.0 * (slopes[1] - dv[-1])
    for i in range(1, n):  # Thomas algorithm
        w = lower[i] / diag[i - 1]
        diag[i] -= w * upper[i - 1]
        rhs[i] -= w * rhs[i - 1]
    m = np.zeros(n)
    m[-1] = rhs[-1] / diag[-1]
    for i in range(n - 2, -1, -1):
        m[i] = (rhs[i] - upper[i] * m[i + 1]) / diag[i]
    return m


def waypoint_spline(points: Sequence[Tuple[float, float]],
                    start_heading: Optional[float] = None,
                    end_heading: Optional[float] = None,
                    name: str = 'waypoints') -> ParametricPath:
    """The C² spline through ``points`` [m] in odom (module docstring).

    Args:
        points: (x, y) of each waypoint [m].
        start_heading: Heading at the first point [rad]; None: a natural end.
        end_heading: Heading at the last point [rad]; None: a natural end.
        name: What errors call the points.

    Raises:
        PathError: ``check_points``.
    """
    array = check_points(points, name)
    u = np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(array, axis=0).T))])
    coefficients = []
    for axis, (trig) in enumerate((math.cos, math.sin)):
        slopes = (None if start_heading is None else trig(start_heading),
                  None if end_heading is None else trig(end_heading))
        values = array[:, axis]
        m = _second_derivatives(u, values, slopes)
        h = np.diff(u)
        # on [u_i, u_(i+1)], t = u − u_i: a + b t + c t² + d t³
        c = m[:-1] / 2.0
        d = (m[1:] - m[:-1]) / (6.0 * h)
        b = np.diff(values) / h - h * (2.0 * m[:-1] + m[1:]) / 6.0
        coefficients.append((values[:-1].copy(), b, c, d))
    knots = u

    def curve(par: np.ndarray) -> Tuple[np.ndarray, ...]:
        i = np.clip(np.searchsorted(knots, par, side='right') - 1, 0, knots.size - 2)
        t = par - knots[i]
        out = []
        for a, b, c, d in coefficients:
            ai, bi, ci, di = a[i], b[i], c[i], d[i]
            out.append((ai + t * (bi + t * (ci + t * di)), bi + t * (2.0 * ci + 3.0 * t * di),
                        2.0 * ci + 6.0 * t * di, 6.0 * di + 0.0 * t))
        (x, dx, ddx, dddx), (y, dy, ddy, dddy) = out
        return x, y, dx, dy, ddx, ddy, dddx, dddy

    # refine the knots so that the heading turns less than π within an interval
    fine = np.unique(np.concatenate([u, np.linspace(0.0, u[-1], 8 * u.size + 1)]))
    key = ('spline', tuple(map(tuple, array.tolist())), start_heading, end_heading)
    return ParametricPath(key, curve, tuple(fine.tolist()))
