# Copyright 2026 twmr developers
# Licensed under the Apache License, Version 2.0 (see LICENSE).
"""Line and arc segments travelled at constant speed from an instant start (paper Fig. 3).

A path is written as segment strings, ``"line LENGTH_M"`` or ``"arc RADIUS_M ANGLE_DEG"``
(angle signed: positive turns left). Sampling by time gives the reference point R:
pose (x_r, y_r, φ_r) in the odom frame and its velocities (v_r, ω_r).

Before t = 0 the reference rests at the start; after the end it rests at the end pose
(v_r = ω_r = 0). At a joint the new segment applies, so ω_r steps there. This is the
paper's trajectory, kept as it was (the paper's run stays bit-identical); smoothed joints and
speed profiles are ``SegmentPath`` and ``TimedTrajectory``.
"""
from __future__ import annotations

import bisect
from dataclasses import dataclass
import math
from typing import List, NamedTuple, Sequence, Tuple

from twmr_control.core.errors import ParameterError
from twmr_control.core.pose import Pose2D
from twmr_control.core.trajectory.points import AT_REST, ReferenceAccel, ReferencePoint
from twmr_control.core.validation import positive


class Segment(NamedTuple):
    """One piece of path. ``curvature`` [1/m] is 0 for a line, ±1/R for a left/right arc."""

    length: float
    curvature: float

    @classmethod
    def parse(cls, text: str, name: str) -> 'Segment':
        """Parse ``"line 2.0"`` or ``"arc 2.0 90"``; errors name ``name`` (e.g. segments[1])."""
        words = str(text).split()
        if words and words[0] == 'line' and len(words) == 2:
            return cls(positive(f'{name} length', _number(words[1], name)), 0.0)
        if words and words[0] == 'arc' and len(words) == 3:
            radius = positive(f'{name} radius', _number(words[1], name))
            angle = math.radians(_number(words[2], name))
            if angle == 0.0 or not math.isfinite(angle):
                raise ParameterError(f'{name}: expected a non-zero finite arc angle, got {text!r}')
            return cls(radius * abs(angle), math.copysign(1.0 / radius, angle))
        raise ParameterError(f'{name}: expected "line LENGTH_M" or "arc RADIUS_M ANGLE_DEG", '
                             f'got {text!r}')


def _number(word: str, name: str) -> float:
    try:
        return float(word)
    except ValueError:
        raise ParameterError(f'{name}: expected a number, got {word!r}') from None


@dataclass(frozen=True)
class Trajectory:
    """A path of segments from ``start``, travelled at ``speed`` [m/s]."""

    start: Pose2D
    speed: float
    segments: Tuple[Segment, ...]

    def __post_init__(self) -> None:
        positive('Trajectory.speed', self.speed)
        if not self.segments:
            raise ParameterError('Trajectory.segments: expected at least one segment, got none')
        starts: List[Tuple[float, float, float]] = []
        arc_starts: List[float] = []
        x, y, phi, s = self.start.x, self.start.y, self.start.phi, 0.0
        for segment in self.segments:
            starts.append((x, y, phi))
            arc_starts.append(s)
            x, y, phi = _advance(x, y, phi, segment.curvature, segment.length)
            s += segment.length
        object.__setattr__(self, '_starts', tuple(starts))
        object.__setattr__(self, '_arc_starts', tuple(arc_starts))
        object.__setattr__(self, '_end', ReferencePoint(x, y, phi, 0.0, 0.0))

    @classmethod
    def from_strings(cls, start: Pose2D, speed: float, segments: Sequence[str],
                     name: str = 'segments') -> 'Trajectory':
        """From segment strings; ``name`` is what a bad one is reported as (``NAME[i]``)."""
        return cls(start, speed, tuple(Segment.parse(text, f'{name}[{i}]')
                                       for i, text in enumerate(segments)))

    @property
    def length(self) -> float:
        """Total path length [m]."""
        return sum(segment.length for segment in self.segments)

    @property
    def duration(self) -> float:
        """Time to travel the path [s]."""
        return self.length / self.speed

    def sample(self, t: float) -> ReferencePoint:
        """The reference at time t [s] (module docstring for t outside the path)."""
        s = self.speed * t
        if s <= 0.0:
            start = self.start
            if s == 0.0:
                return ReferencePoint(start.x, start.y, start.phi, self.speed,
                                      self.speed * self.segments[0].curvature)
            return ReferencePoint(start.x, start.y, start.phi, 0.0, 0.0)
        index = bisect.bisect_right(self._arc_starts, s) - 1  # type: ignore[attr-defined]
        segment = self.segments[index]
        travelled = s - self._arc_starts[index]  # type: ignore[attr-defined]
        if travelled > segment.length and index == len(self.segments) - 1:
            return self._end  # type: ignore[attr-defined,no-any-return]
        start = self._starts[index]  # type: ignore[attr-defined]
        x, y, phi = _advance(start[0], start[1], start[2], segment.curvature, travelled)
        return ReferencePoint(x, y, phi, self.speed, self.speed * segment.curvature)

    has_accel = False  # v̇_r = 0; the steps of ω_r at the joints are not representable

    def accel(self, t: float) -> ReferenceAccel:
        """(v̇_r, ω̇_r) at t [s]: zero (constant speed; the joints' Diracs are left out)."""
        return AT_REST

    def arc_length(self, t: float) -> float:
        """The distance travelled along the path at t [s] [m]."""
        return min(max(self.speed * t, 0.0), self.length)

    def poses(self, spacing: float = 0.05) -> List[Tuple[float, float, float]]:
        """Poses every ``spacing`` [m] along the path and at its end, for nav_msgs/Path."""
        count = max(1, math.ceil(self.length / spacing))
        points = [self.sample(i * self.length / count / self.speed) for i in range(count)]
        points.append(self._end)  # type: ignore[attr-defined]
        return [(p.x, p.y, p.phi) for p in points]


def _advance(x: float, y: float, phi: float, curvature: float,
             distance: float) -> Tuple[float, float, float]:
    """Move ``distance`` [m] along a line (curvature 0) or an arc from pose (x, y, φ)."""
    if curvature == 0.0:
        return x + distance * math.cos(phi), y + distance * math.sin(phi), phi
    end_phi = phi + curvature * distance
    return (x + (math.sin(end_phi) - math.sin(phi)) / curvature,
            y - (math.cos(end_phi) - math.cos(phi)) / curvature,
            end_phi)
