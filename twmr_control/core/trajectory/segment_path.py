# Copyright 2026 twmr developers
# Licensed under the Apache License, Version 2.0 (see LICENSE).
"""Line and arc segments as a path by arc length, with curvature-continuous joints if asked.

Without blends the curvature κ steps at each joint (as the paper's path, whose ω_r = κ v_r
steps there). With a blend length L > 0 every joint between different curvatures becomes
a transition of length L centred on the joint, along which

    κ(σ) = κ_a + (κ_b − κ_a)(3σ² − 2σ³),   σ = (s − s_joint + L/2)/L ∈ [0, 1],

so κ and κ' are continuous (κ' = 0 at both ends of the transition) and ω_r never steps.
The heading turned along the transition is L(κ_a + κ_b)/2, what the two half segments it
replaces turned, so the headings after each joint are the path's own; the positions move
by O(L² |κ_b − κ_a|). Positions along a transition are the integral of (cos φ, sin φ) by
10-point Gauss-Legendre quadrature (φ is a quartic in s there).
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, List, Tuple

import numpy as np

from twmr_control.core.errors import ParameterError
from twmr_control.core.pose import Pose2D
from twmr_control.core.trajectory.paths import GL_NODES, GL_WEIGHTS, PathPoint
from twmr_control.core.trajectory.segments import Segment


@dataclass(frozen=True)
class SegmentPath:
    """Segments from ``start`` (module docstring); ``blend`` [m] = 0 keeps the steps of κ.

    Raises:
        ParameterError: A segment is shorter than the halves of the blends at its ends.
    """

    start: Pose2D
    segments: Tuple[Segment, ...]
    blend: float = 0.0
    name: str = field(default='joint_length_m', compare=False, repr=False)
    # pieces: start s, length, κ at start, κ at end (equal: a line or an arc), start pose
    _s: np.ndarray = field(init=False, compare=False, repr=False)
    _length: float = field(init=False, compare=False, repr=False)
    _pieces: Tuple[Tuple[float, float, float, float, float, float, float], ...] = field(
        init=False, compare=False, repr=False)

    def __post_init__(self) -> None:
        if not self.segments:
            raise ParameterError('segments: expected at least one segment, got none')
        n = len(self.segments)
        half = [0.0] * (n + 1)  # half blend at joint i (between segments i-1 and i)
        for i in range(1, n):
            if self.blend > 0.0 and self.segments[i - 1].curvature != self.segments[i].curvature:
                half[i] = 0.5 * self.blend
        for i, segment in enumerate(self.segments):
            if half[i] + half[i + 1] > segment.length:
                raise ParameterError(
                    f'{self.name}: expected at most {2.0 * segment.length:g} m (a blend '
                    f'halves into segments[{i}], {segment.length:g} m long, from both ends), '
                    f'got {self.blend:g}')
        pieces: List[Tuple[float, float, float, float]] = []
        s = 0.0
        for i, segment in enumerate(self.segments):
            core = segment.length - half[i] - half[i + 1]
            if core > 0.0:
                pieces.append((s, core, segment.curvature, segment.curvature))
                s += core
            if half[i + 1] > 0.0:
                pieces.append((s, self.blend, segment.curvature, self.segments[i + 1].curvature))
                s += self.blend
        x, y, phi = self.start.x, self.start.y, self.start.phi
        posed = []
        for start_s, length, k0, k1 in pieces:
            posed.append((start_s, length, k0, k1, x, y, phi))
            end = _piece_pose(x, y, phi, k0, k1, length, np.array([length]))
            x, y, phi = float(end[0][0]), float(end[1][0]), float(end[2][0])
        object.__setattr__(self, '_pieces', tuple(posed))
        object.__setattr__(self, '_s', np.array([p[0] for p in posed]))
        object.__setattr__(self, '_length', s)

    @property
    def length(self) -> float:
        """Total arc length [m] (that of the segments: a blend is as long as it replaces)."""
        return float(self._length)

    def at(self, s: Any) -> PathPoint:
        """The path at arc lengths s [m] (clamped to [0, length]), in odom."""
        s = np.clip(np.asarray(s, dtype=float), 0.0, self.length)
        index = np.clip(np.searchsorted(self._s, s, side='right') - 1, 0, len(self._pieces) - 1)
        out = [np.empty(s.shape) for _ in range(5)]
        for i in np.unique(index):
            mask = index == i
            start_s, length, k0, k1, x, y, phi = self._pieces[int(i)]
            travelled = s[mask] - start_s
            values = _piece_pose(x, y, phi, k0, k1, length, travelled)
            for target, value in zip(out, values):
                target[mask] = value
        return PathPoint(*(o if o.ndim else o[()] for o in out))


def _piece_pose(x: float, y: float, phi: float, k0: float, k1: float, length: float,
                travelled: np.ndarray) -> Tuple[np.ndarray, ...]:
    """(x, y, φ, κ, κ') at ``travelled`` [m] along one piece from pose (x, y, φ)."""
    if k0 == k1:  # as segments._advance, on arrays
        zeros = np.zeros_like(travelled)
        if k0 == 0.0:
            return (x + travelled * np.cos(phi), y + travelled * np.sin(phi), zeros + phi,
                    zeros, zeros)
        end = phi + k0 * travelled
        return (x + (np.sin(end) - np.sin(phi)) / k0, y - (np.cos(end) - np.cos(phi)) / k0,
                end, zeros + k0, zeros)
    delta = k1 - k0

    def heading(tau: np.ndarray) -> np.ndarray:
        sigma = tau / length
        return phi + k0 * tau + delta * length * (sigma ** 3 - 0.5 * sigma ** 4)

    nodes = travelled[..., None] * GL_NODES
    angles = heading(nodes)
    xs = x + travelled * (np.cos(angles) @ GL_WEIGHTS)
    ys = y + travelled * (np.sin(angles) @ GL_WEIGHTS)
    sigma = travelled / length
    kappa = k0 + delta * (3.0 * sigma ** 2 - 2.0 * sigma ** 3)
    dkappa = delta * (6.0 * sigma - 6.0 * sigma ** 2) / length
    return xs, ys, heading(travelled), kappa, dkappa
