# Copyright 2026 twmr developers
# Licensed under the Apache License, Version 2.0 (see LICENSE).
"""Which reference applies to a measurement stamped t (``OdometryPairing`` uses it).

The reference with the same stamp when there is one (lockstep simulation); otherwise the
latest reference carried forward (or back) to t along its own constant (v_r, ω_r).
The accelerations of R (``ReferenceAccel``, a stream of their own) go with the reference
used: those of the same stamp, or the latest, held, when the reference is carried.
"""
from __future__ import annotations

import math
from typing import Dict, Optional, Tuple

from twmr_control.core.time import NS_PER_S
from twmr_control.core.trajectory.points import ReferenceAccel, ReferencePoint


def carry_forward(reference: ReferencePoint, dt: float) -> ReferencePoint:
    """Move R along its own constant (v_r, ω_r) for dt [s] (dt may be negative)."""
    x, y, phi, v, omega = reference
    if abs(omega) < 1e-12:
        return ReferencePoint(x + v * dt * math.cos(phi), y + v * dt * math.sin(phi), phi,
                              v, omega)
    end = phi + omega * dt
    radius = v / omega
    return ReferencePoint(x + radius * (math.sin(end) - math.sin(phi)),
                          y - radius * (math.cos(end) - math.cos(phi)), end, v, omega)


class ReferenceBuffer:
    """Recent references by stamp [ns], bounded to ``capacity`` entries."""

    def __init__(self, capacity: int = 256) -> None:
        self._by_stamp: Dict[int, ReferencePoint] = {}
        self._accel_by_stamp: Dict[int, ReferenceAccel] = {}
        self._capacity = capacity
        self.latest: Optional[Tuple[int, ReferencePoint]] = None
        self.latest_accel: Optional[Tuple[int, ReferenceAccel]] = None

    def add(self, t_ns: int, reference: ReferencePoint) -> None:
        """Keep ``reference``, stamped ``t_ns`` [ns]; the oldest half goes when full."""
        self._by_stamp[t_ns] = reference
        if len(self._by_stamp) > self._capacity:
            for stamp in sorted(self._by_stamp)[:self._capacity // 2]:
                del self._by_stamp[stamp]
        if self.latest is None or t_ns >= self.latest[0]:
            self.latest = (t_ns, reference)

    def add_accel(self, t_ns: int, accel: ReferenceAccel) -> None:
        """Keep the accelerations of the reference stamped ``t_ns`` [ns]."""
        self._accel_by_stamp[t_ns] = accel
        if len(self._accel_by_stamp) > self._capacity:
            for stamp in sorted(self._accel_by_stamp)[:self._capacity // 2]:
                del self._accel_by_stamp[stamp]
        if self.latest_accel is None or t_ns >= self.latest_accel[0]:
            self.latest_accel = (t_ns, accel)

    def has(self, t_ns: int) -> bool:
        """Whether the reference stamped ``t_ns`` [ns] is kept (with its accelerations, if any)."""
        return t_ns in self._by_stamp and (self.latest_accel is None
                                           or t_ns in self._accel_by_stamp)

    def accel_at(self, t_ns: int) -> Optional[ReferenceAccel]:
        """The accelerations that go with the reference at ``t_ns`` [ns] (module docstring).

        None when none ever came: the reference carries none.
        """
        exact = self._accel_by_stamp.get(t_ns)
        if exact is not None:
            return exact
        return None if self.latest_accel is None else self.latest_accel[1]

    def at(self, t_ns: int, max_gap_ns: Optional[int] = None) -> Optional[ReferencePoint]:
        """The reference valid at ``t_ns`` [ns] (module docstring), or None.

        None before any reference, or when the latest is more than ``max_gap_ns`` away from
        ``t_ns``: two clocks that do not agree (sim time against wall time) are never bridged.
        """
        exact = self._by_stamp.get(t_ns)
        if exact is not None:
            return exact
        if self.latest is None:
            return None
        stamp, reference = self.latest
        if max_gap_ns is not None and abs(t_ns - stamp) > max_gap_ns:
            return None
        return carry_forward(reference, (t_ns - stamp) / NS_PER_S)
