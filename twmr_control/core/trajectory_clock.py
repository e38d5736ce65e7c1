# Copyright 2026 twmr developers
# Licensed under the Apache License, Version 2.0 (see LICENSE).
"""The trajectory's own time, which can be held while the loop is broken.

A time-parametrised reference that runs on while the robot stands (the plant's watchdog
braked it, the controller lost odometry) is ahead by v_r · T when the loop comes back: after
a 3 s network cut 0.15 m, three times the paper's start-up error, and the kinematic law
(Eq. 18, v_d = v_r cos e3 + C1 e1) asks for C1 · 0.15 = 1.5 m/s to catch up. Holding the
trajectory instead (the reference waits where it was, at rest) makes the restart as gentle
as the stop was: the error is what the robot moved while its last command was held and
braked (1.7 cm in the network-partition test), plus, on wall time, what the reference ran
before the hold began (v_r · the controller's odometry timeout).

Times in integer nanoseconds, like the stamps.
"""
from __future__ import annotations

from typing import Optional

from twmr_control.core.trajectory.points import ReferencePoint


class TrajectoryClock:
    """τ = t − origin − (time spent on hold), the trajectory time at node time t [ns].

    Args:
        origin_ns: node time [ns] at which τ = 0.
    """

    def __init__(self, origin_ns: int) -> None:
        self._start_ns = origin_ns
        self.reset()

    def reset(self) -> None:
        """Back to τ = t − origin, not held (a clock that jumped back: a bag looping)."""
        self._origin_ns = self._start_ns
        self.held_at_ns: Optional[int] = None  # node time the hold began

    @property
    def held(self) -> bool:
        """Whether the trajectory's time is held."""
        return self.held_at_ns is not None

    def hold(self, now_ns: int) -> None:
        """Stop τ at its value at ``now_ns`` (no-op when already held)."""
        if self.held_at_ns is None:
            self.held_at_ns = now_ns

    def resume(self, now_ns: int) -> int:
        """Let τ run on from where it was held; return how long it was held [ns] (0: not)."""
        if self.held_at_ns is None:
            return 0
        held_ns = max(0, now_ns - self.held_at_ns)
        self._origin_ns += held_ns
        self.held_at_ns = None
        return held_ns

    def restart(self, now_ns: int) -> None:
        """τ = 0 at ``now_ns`` (a new trajectory), still held if it was (then 0 at resume)."""
        self._start_ns = self._origin_ns = now_ns
        if self.held_at_ns is not None:
            self.held_at_ns = now_ns

    def node_time_ns(self, tau_ns: int) -> int:
        """The node time [ns] at which τ = ``tau_ns`` (if not held from now until then)."""
        return tau_ns + self._origin_ns

    def time_ns(self, now_ns: int) -> int:
        """τ [ns] at node time ``now_ns``."""
        return (now_ns if self.held_at_ns is None else self.held_at_ns) - self._origin_ns


def at_rest(reference: ReferencePoint) -> ReferencePoint:
    """R held: the same pose with (v_r, ω_r) = 0, so nothing carries it forward."""
    return ReferencePoint(reference.x, reference.y, reference.phi, 0.0, 0.0)
