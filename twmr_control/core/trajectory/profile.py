# Copyright 2026 twmr developers
# Licensed under the Apache License, Version 2.0 (see LICENSE).
"""The time parametrisation s(t) of a path: speed, acceleration and jerk limited.

Speed limit at curvature κ (``speed_limit``): the smallest of ``max_speed``, the lateral
acceleration's √(a_lat/|κ|) and the wheels' r·ω_max/(1 + b|κ|) (each wheel turns at
(v ± bω)/r, ω = κv). Without an acceleration limit the speed is constant
(``ConstantSpeed``): ``max_speed`` lowered to what the tightest curve allows. With one
(``LimitedProfile``):

1. the limit on a grid of s (nodes and cell midpoints), eroded by a running minimum over
   the distance ``max_speed``·T that step 3 averages over;
2. forward and backward passes in v² (v_(i+1)² ≤ v_i² + 2 a_max Δs, and back), v² linear
   in s within a cell: |a| ≤ a_max, constant per cell, so s_a(t) is piecewise quadratic;
3. with a jerk limit, a moving average of s_a(t) over T = 2 a_max / j_max:
   s(t) = (1/T)∫ s_a over [t − T/2, t + T/2], so ṡ = (s_a(t+T/2) − s_a(t−T/2))/T,
   s̈ is the mean of s̈_a (|s̈| ≤ a_max) and |s⃛| ≤ 2 a_max/T = j_max; ṡ is a mean of speeds
   within the eroded limit of every point of the window, so within the limit at s(t).

A profile starts at rest, or at a given speed v0 (the paper's instant start: the limit at
the start; a new plan: the reference's current speed), and ends at rest (``rest_to_rest``)
or at its speed limit. A start or end in motion is held at that speed for v·T/2, so the
average of step 3 starts and ends on it exactly. Times [s] count from the profile's start;
before it the path rests at its start, after its end at its end.
"""
from __future__ import annotations

from dataclasses import dataclass
import math
from typing import Any, Callable, Optional, Tuple

import numpy as np

from twmr_control.core.errors import ParameterError, PathError

Curvature = Callable[[np.ndarray], np.ndarray]  # κ [1/m] at arc lengths s [m]
GRID_CELLS = 8000
MIN_CELL_M, MAX_CELL_M = 1e-4, 5e-3


@dataclass(frozen=True)
class Limits:
    """What the reference may ask of the robot (0 = no limit).

    Attributes:
        max_speed: Cruise speed, the largest v_r [m/s] (> 0).
        max_accel: Largest |v̇_r| [m/s²]; 0: constant speed.
        max_jerk: Largest |v̈_r| [m/s³]; needs ``max_accel``.
        max_lateral_accel: Largest v_r²|κ| [m/s²].
        max_wheel_speed: Largest wheel speed |v ± bω|/r [rad/s].
        wheel_radius: r [m].
        half_track: b [m].
        rest_to_rest: Start and end at rest (needs ``max_accel``); False: start at the speed
            limit at t = 0 and stop at the end, as the paper's path.
    """

    max_speed: float
    max_accel: float = 0.0
    max_jerk: float = 0.0
    max_lateral_accel: float = 0.0
    max_wheel_speed: float = 0.0
    wheel_radius: float = 0.16
    half_track: float = 0.39
    rest_to_rest: bool = False


def check_limits(limits: Limits, prefix: str = 'path_node') -> Limits:
    """``limits`` if they can be met together, else ParameterError with the reason.

    The one cross-field check of the speed profile: the path node calls it at start and on
    every live change, the offline runner through ``trajectory_from_parameters``.

    Raises:
        ParameterError: ``max_speed`` not > 0, a negative limit, a jerk limit without an
            acceleration limit, or ``rest_to_rest`` without an acceleration limit.
    """
    if not (math.isfinite(limits.max_speed) and limits.max_speed > 0.0):
        raise ParameterError(f'{prefix}.speed_mps: expected a value > 0, got '
                             f'{limits.max_speed:g}')
    for name, value in (('max_accel_mps2', limits.max_accel), ('max_jerk_mps3', limits.max_jerk),
                        ('max_lateral_accel_mps2', limits.max_lateral_accel),
                        ('max_wheel_speed_radps', limits.max_wheel_speed)):
        if not (math.isfinite(value) and value >= 0.0):
            raise ParameterError(f'{prefix}.{name}: expected a value >= 0, got {value:g}')
    if limits.max_jerk > 0.0 and limits.max_accel == 0.0:
        raise ParameterError(f'{prefix}.max_jerk_mps3: expected 0 without an acceleration '
                             f'limit (max_accel_mps2 = 0), got {limits.max_jerk:g}')
    if limits.rest_to_rest and limits.max_accel == 0.0:
        raise ParameterError(f'{prefix}.rest_to_rest: expected false without an acceleration '
                             'limit (max_accel_mps2 = 0: a start from rest would take no time), '
                             'got true')
    return limits


def speed_limit(limits: Limits, curvature: Any) -> np.ndarray:
    """The largest speed [m/s] at curvatures κ [1/m] (module docstring)."""
    kappa = np.abs(np.asarray(curvature, dtype=float))
    limit = np.full(kappa.shape, limits.max_speed)
    if limits.max_lateral_accel > 0.0:
        with np.errstate(divide='ignore'):
            limit = np.minimum(limit, np.sqrt(limits.max_lateral_accel / kappa))
    if limits.max_wheel_speed > 0.0:
        limit = np.minimum(limit, limits.wheel_radius * limits.max_wheel_speed
                           / (1.0 + limits.half_track * kappa))
    return limit


class ConstantSpeed:
    """s(t) = s0 + v t from an instant start to an instant stop (no acceleration limit)."""

    def __init__(self, limits: Limits, curvature: Curvature, start_s: float,
                 end_s: float) -> None:
        grid = np.linspace(start_s, end_s, GRID_CELLS + 1)
        self.speed = float(np.min(speed_limit(limits, curvature(grid))))
        self.start_s, self.end_s = start_s, end_s
        self.duration = (end_s - start_s) / self.speed

    def state(self, t: float) -> Tuple[float, float, float]:
        """(s [m], ṡ [m/s], s̈ [m/s²]) at t [s]."""
        if t < 0.0:
            return self.start_s, 0.0, 0.0
        if t > self.duration:
            return self.end_s, 0.0, 0.0
        return min(self.start_s + self.speed * t, self.end_s), self.speed, 0.0


def _running_min(values: np.ndarray, radius: int) -> np.ndarray:
    """min(values[i − radius .. i + radius]) for every i (van Herk / Gil-Werman)."""
    if radius <= 0:
        return values.copy()
    width = 2 * radius + 1
    n = values.size
    padded = np.concatenate([np.full(radius, np.inf), values,
                             np.full(radius + (-(n + 2 * radius)) % width, np.inf)])
    blocks = padded.reshape(-1, width)
    prefix = np.minimum.accumulate(blocks, axis=1).ravel()
    suffix = np.minimum.accumulate(blocks[:, ::-1], axis=1)[:, ::-1].ravel()
    i = np.arange(n)
    return np.minimum(suffix[i], prefix[i + width - 1])


class LimitedProfile:
    """The acceleration- (and jerk-) limited profile of the module docstring.

    Args:
        limits: The limits, checked by ``check_limits``; ``max_accel`` > 0.
        curvature: κ(s) of the path.
        start_s: Where the profile starts [m].
        end_s: Where it ends [m].
        start_speed: Speed at the start [m/s]; None: 0 with ``rest_to_rest``, else the
            speed limit there.

    Raises:
        PathError: The limits cannot slow R from ``start_speed`` for a curve (or the end)
            ahead: a corner the limits cannot make.
    """

    def __init__(self, limits: Limits, curvature: Curvature, start_s: float, end_s: float,
                 start_speed: Optional[float] = None) -> None:
        length = end_s - start_s
        if not length > 1e-9:
            raise PathError(f'expected some path ahead of R, got {length:.3g} m')
        cells = min(max(GRID_CELLS, math.ceil(length / MAX_CELL_M)),
                    max(1, math.ceil(length / MIN_CELL_M)))
        ds = length / cells
        nodes = start_s + ds * np.arange(cells + 1)
        mids = nodes[:-1] + 0.5 * ds
        node_limit = speed_limit(limits, curvature(nodes))
        mid_limit = speed_limit(limits, curvature(mids))
        limit = node_limit.copy()
        limit[:-1] = np.minimum(limit[:-1], mid_limit)
        limit[1:] = np.minimum(limit[1:], mid_limit)
        accel = limits.max_accel
        window = 2.0 * accel / limits.max_jerk if limits.max_jerk > 0.0 else 0.0
        limit = _running_min(limit, math.ceil(limits.max_speed * window / ds) + 1
                             if window else 0)
        v0 = (0.0 if limits.rest_to_rest else float(limit[0])) if start_speed is None \
            else float(start_speed)
        v_end = 0.0 if limits.rest_to_rest else float(limit[-1])
        hold0 = math.ceil(v0 * window / 2.0 / ds) if window else 0
        hold1 = math.ceil(v_end * window / 2.0 / ds) if window else 0
        if v0 > limit[0] * (1.0 + 1e-9):
            raise PathError(f'a corner the limits cannot make: R moves at {v0:.4g} m/s where '
                            f'the path allows {limit[0]:.4g} m/s')
        if hold0 + hold1 > cells:
            raise PathError(f'a corner the limits cannot make: {length:.4g} m is too short '
                            f'to change speed within the jerk limit at {v0:.4g} m/s')
        cap = limit ** 2
        cap[:hold0 + 1] = np.minimum(cap[:hold0 + 1], v0 ** 2)
        cap[cells - hold1:] = np.minimum(cap[cells - hold1:], v_end ** 2)
        v2 = cap.tolist()
        step = 2.0 * accel * ds
        v2[0] = v0 ** 2
        for i in range(cells):                     # forward: accelerate at most a_max
            v2[i + 1] = min(v2[i + 1], v2[i] + step)
        v2[-1] = min(v2[-1], v_end ** 2)
        for i in range(cells - 1, -1, -1):         # backward: brake at most a_max
            v2[i] = min(v2[i], v2[i + 1] + step)
        v = np.sqrt(np.asarray(v2))
        short = np.flatnonzero(v[:hold0 + 1] < v0 * (1.0 - 1e-9))
        if short.size:
            i = int(short[0])
            raise PathError(f'a corner the limits cannot make: R moves at {v0:.4g} m/s, the '
                            f'path needs at most {v[i]:.4g} m/s {i * ds:.4g} m on and the '
                            'limits cannot slow it down in time')
        dt = 2.0 * ds / np.maximum(v[:-1] + v[1:], 1e-300)
        self._t = np.concatenate([[0.0], np.cumsum(dt)])
        self._s = nodes
        self._v = v
        self._a = (v[1:] ** 2 - v[:-1] ** 2) / (2.0 * ds)
        pieces = self._s[:-1] * dt + self._v[:-1] * dt ** 2 / 2.0 + self._a * dt ** 3 / 6.0
        self._integral = np.concatenate([[0.0], np.cumsum(pieces)])  # ∫ s_a dt from t = 0
        self.window = window
        self.start_s, self.end_s = start_s, end_s
        self._v0, self._v_end = v0, v_end
        end_t = float(self._t[-1])
        self._offset = window / 2.0 if v0 == 0.0 else 0.0
        self.duration = end_t + self._offset + (window / 2.0 if v_end == 0.0 else 0.0)

    def _raw(self, tau: float) -> Tuple[float, float, float, float]:
        """(∫s_a, s_a, v_a, a_a) of the accelerations-limited profile at raw time τ [s]."""
        t = self._t
        if tau < 0.0:
            v0 = self._v0
            return tau * self.start_s + v0 * tau * tau / 2.0, self.start_s + v0 * tau, v0, 0.0
        if tau >= t[-1]:
            d = tau - t[-1]
            v1 = self._v_end
            return (float(self._integral[-1]) + self.end_s * d + v1 * d * d / 2.0,
                    self.end_s + v1 * d, v1, 0.0)
        k = int(np.searchsorted(t, tau, side='right')) - 1
        d = tau - t[k]
        s, v, a = float(self._s[k]), float(self._v[k]), float(self._a[k])
        return (float(self._integral[k]) + s * d + v * d * d / 2.0 + a * d ** 3 / 6.0,
                s + v * d + a * d * d / 2.0, v + a * d, a)

    def state(self, t: float) -> Tuple[float, float, float]:
        """(s [m], ṡ [m/s], s̈ [m/s²]) at t [s] from the profile's start."""
        if t < 0.0:
            return self.start_s, 0.0, 0.0
        if t >= self.duration:
            return self.end_s, 0.0, 0.0
        tau = t - self._offset
        if self.window == 0.0:
            _, s, v, a = self._raw(tau)
            return min(s, self.end_s), v, a
        half = self.window / 2.0
        i1, s1, v1, _ = self._raw(tau + half)
        i0, s0, v0, _ = self._raw(tau - half)
        width = self.window
        return min((i1 - i0) / width, self.end_s), (s1 - s0) / width, (v1 - v0) / width


SpeedProfile = Any  # ConstantSpeed | LimitedProfile: .duration, .start_s, .end_s, .state(t)


def build_profile(limits: Limits, curvature: Curvature, start_s: float, end_s: float,
                  start_speed: Optional[float] = None) -> Any:
    """``LimitedProfile`` with an acceleration limit, else ``ConstantSpeed``."""
    if limits.max_accel > 0.0:
        return LimitedProfile(limits, curvature, start_s, end_s, start_speed)
    return ConstantSpeed(limits, curvature, start_s, end_s)
