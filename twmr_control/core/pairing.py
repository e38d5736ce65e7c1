# Copyright 2026 twmr developers
# Licensed under the Apache License, Version 2.0 (see LICENSE).
"""Which odometry message is computed, and with which reference: the controller's pairing rules.

``controller_node`` applies them to live messages and ``twmr replay-check`` to recorded ones,
through this one class. The rules:

- Stamps only move forward: odometry that is non-finite, or not newer than the last one
  computed, is dropped and counted. A non-finite reference is dropped.
- The reference of an odometry stamp is the one with the same stamp when there is one, else
  the latest carried forward (or back) to the stamp along its own (v_r, ω_r), never across more
  than ``max_gap_ns`` (``ReferenceBuffer.at``).
- With ``exact`` sync (a lockstep simulation) an odometry message without a reference of its
  stamp waits for it. One message waits at a time: of it and a newer one the older is dropped
  as stale, and the wait goes on from when it began, so that under a stalled reference stream
  the ``reference_timeout_s`` fallback (the latest reference carried forward) still fires.
- The reference's accelerations (``add_accel``), once any came, are part of "the reference of
  a stamp": exact sync waits for both; a carried reference takes the latest, held.
- A message still waiting when a newer one is computed, or at an odometry timeout, is dropped:
  nothing is ever computed after a newer stamp.
"""
from __future__ import annotations

import math
from typing import Callable, NamedTuple, Optional, Tuple

from twmr_control.core.reference import ReferenceBuffer
from twmr_control.core.trajectory.points import ReferenceAccel, ReferencePoint


class Odometry(NamedTuple):
    """One odometry message: stamp [ns], pose of M in odom [m, m, rad], twist [m/s, rad/s]."""

    t_ns: int
    x: float
    y: float
    phi: float
    v: float
    omega: float


class Pair(NamedTuple):
    """An odometry message to compute, with the reference valid at its stamp.

    ``accel``: the reference's accelerations, None when the reference carries none.
    """

    odometry: Odometry
    reference: ReferencePoint
    accel: Optional[ReferenceAccel] = None


# A drop notice: (kind, one-line text). Kinds: 'nonfinite', 'stale', 'reference', 'noref',
# 'refwait'; the node warns with them (throttled per kind), a replay ignores them.
Notice = Callable[[str, str], None]


def _ignore(kind: str, text: str) -> None:
    """The default notice: nothing."""


class OdometryPairing:
    """The pairing rules (module docstring) as one object; time comes in from the caller.

    Args:
        exact: Wait for the reference of each odometry stamp (``reference_sync: exact``).
        max_gap_ns: Longest carry of a reference to an odometry stamp [ns].
        reference_timeout_s: Exact sync: longest wait before the latest reference is
            carried forward [s].
        notice: Called on every drop and fallback with a kind and a one-line text.
        capacity: References kept by stamp (``ReferenceBuffer``).
    """

    def __init__(self, exact: bool, max_gap_ns: int, reference_timeout_s: float,
                 notice: Notice = _ignore, capacity: int = 256) -> None:
        self.exact = exact
        self.max_gap_ns = max_gap_ns
        self.reference_timeout_s = reference_timeout_s
        self.notice = notice
        self.references = ReferenceBuffer(capacity)
        self.pending: Optional[Tuple[Odometry, float]] = None  # (message, waiting since [s])
        self.last_stamp_ns: Optional[int] = None
        self.dropped_nonfinite = 0
        self.dropped_stale = 0

    def configure(self, exact: bool, max_gap_ns: int, reference_timeout_s: float) -> None:
        """New sync settings, from the next message on (a live parameter change)."""
        self.exact = exact
        self.max_gap_ns = max_gap_ns
        self.reference_timeout_s = reference_timeout_s

    def add_reference(self, t_ns: int, reference: ReferencePoint, now_s: float
                      ) -> Optional[Pair]:
        """A reference stamped ``t_ns``, received at ``now_s`` (a monotonic clock [s]).

        Returns:
            The waiting odometry with its reference, when it can go now.
        """
        if not all(map(math.isfinite, reference)):
            self.notice('reference', 'dropped a non-finite reference')
            return None
        self.references.add(t_ns, reference)
        if self.pending is not None and (not self.exact or (
                t_ns >= self.pending[0].t_ns and (t_ns != self.pending[0].t_ns
                                                  or self.references.has(t_ns)))):
            odometry = self.pending[0]
            self.pending = None
            return self._pair(odometry, now_s)
        return None

    def add_accel(self, t_ns: int, accel: ReferenceAccel, now_s: float) -> Optional[Pair]:
        """The accelerations of the reference stamped ``t_ns``, received at ``now_s`` [s].

        Returns:
            The waiting odometry with its reference, when it can go now.
        """
        if not all(map(math.isfinite, accel)):
            self.notice('reference', 'dropped non-finite reference accelerations')
            return None
        self.references.add_accel(t_ns, accel)
        pending = self.pending
        if pending is not None and self.exact and self.references.has(pending[0].t_ns):
            self.pending = None
            return self._pair(pending[0], now_s)
        return None

    def add_odometry(self, odometry: Odometry, now_s: float) -> Optional[Pair]:
        """``accept`` then ``match``: an odometry message received at ``now_s`` [s].

        Returns:
            The pair to compute now, or None (dropped, or waiting for its reference).
        """
        return self.match(odometry, now_s) if self.accept(odometry) else None

    def accept(self, odometry: Odometry) -> bool:
        """Whether an odometry message is finite and newer than the last one computed.

        A message that is not is dropped and counted.
        """
        t_ns = odometry.t_ns
        if not all(map(math.isfinite, odometry[1:])):
            self.dropped_nonfinite += 1
            self.notice('nonfinite', f'dropped odometry with non-finite values at t = '
                                     f'{t_ns * 1e-9:.3f} s ({self.dropped_nonfinite} so far)')
            return False
        if self.last_stamp_ns is not None and t_ns <= self.last_stamp_ns:
            self._drop_stale(t_ns, f'not newer than {self.last_stamp_ns * 1e-9:.3f} s')
            return False
        return True

    def match(self, odometry: Odometry, now_s: float) -> Optional[Pair]:
        """An accepted odometry message received at ``now_s`` (a monotonic clock [s]).

        Returns:
            The pair to compute now, or None (waiting for its reference, or dropped as
            older than the one waiting).
        """
        if self.exact and not self.references.has(odometry.t_ns):
            self._wait(odometry, now_s)
            return None
        return self._pair(odometry, now_s)

    def poll(self, now_s: float) -> Optional[Pair]:
        """Exact sync's fallback, checked at ``now_s`` [s]: the pair of the waiting message.

        A message that waited over ``reference_timeout_s`` goes with the latest reference
        carried forward.
        """
        if self.pending is None or now_s - self.pending[1] <= self.reference_timeout_s \
                or self.references.latest is None:
            return None
        odometry = self.pending[0]
        self.pending = None
        self.notice('refwait', 'no reference with the odometry stamp; carried the latest '
                               'forward')
        return self._pair(odometry, now_s)

    def drop_pending(self, why: str) -> None:
        """Drop the waiting message, if any (at an odometry timeout)."""
        if self.pending is not None:
            self._drop_stale(self.pending[0].t_ns, why)
            self.pending = None

    def _pair(self, odometry: Odometry, now_s: float) -> Optional[Pair]:
        t_ns = odometry.t_ns
        reference = self.references.at(t_ns, self.max_gap_ns)
        if reference is None:
            self._wait(odometry, now_s)
            self.notice('noref', f'no reference within {self.max_gap_ns * 1e-9:g} s of the '
                                 f'odometry stamp {t_ns * 1e-9:.3f} s; waiting (if references '
                                 'do arrive, their clock differs from the odometry\'s)')
            return None
        self.last_stamp_ns = t_ns
        if self.pending is not None and self.pending[0].t_ns <= t_ns:
            self._drop_stale(self.pending[0].t_ns, f'older than {t_ns * 1e-9:.3f} s, computed '
                                                   'while it waited')
            self.pending = None
        return Pair(odometry, reference, self.references.accel_at(t_ns))

    def _wait(self, odometry: Odometry, now_s: float) -> None:
        """Make ``odometry`` the one waiting message (module docstring)."""
        since = now_s
        if self.pending is not None:
            waiting, since = self.pending
            if waiting.t_ns == odometry.t_ns:
                return  # the same message again (a duplicate): it waits on
            if waiting.t_ns > odometry.t_ns:
                self._drop_stale(odometry.t_ns, f'not newer than {waiting.t_ns * 1e-9:.3f} s, '
                                                'which waits for its reference')
                return
            self._drop_stale(waiting.t_ns, 'replaced while waiting for its reference')
        self.pending = (odometry, since)

    def _drop_stale(self, t_ns: int, why: str) -> None:
        self.dropped_stale += 1
        self.notice('stale', f'dropped odometry stamped {t_ns * 1e-9:.3f} s: {why} '
                             f'({self.dropped_stale} so far)')
