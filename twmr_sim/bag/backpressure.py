# Copyright 2026 twmr developers
# Licensed under the Apache License, Version 2.0 (see LICENSE).
"""Publishing into histories that subscribers hold back, and waiting for their acknowledgements.

A KEEP_ALL publisher (``player.PlaybackQos.keep_all``) keeps each message until every
subscriber has acknowledged it. When its history is full, Fast DDS blocks ``publish`` for its
max_blocking_time (100 ms) and then fails it; ``HeldPublisher`` turns that into a bounded wait
and, past it, dropped messages. ``wait_for_acknowledgements`` is the player's wait at the end.
"""
from __future__ import annotations

import time
from typing import Callable, Iterable, Optional, Protocol

from rclpy.duration import Duration
from rclpy.publisher import Publisher
from rclpy.qos import HistoryPolicy

from twmr_control.core.time import NS_PER_S
from twmr_control.ros.node import RCLError

__all__ = ['HeldPublisher', 'StopSignal', 'wait_for_acknowledgements']

# [s] a publish into a full KEEP_ALL history fails only after blocking (100 ms); one that
# fails sooner failed for another reason
FULL_HISTORY_BLOCK_S = 0.05
STALL_PROBE_S = 1.0  # [s] between tries of a stalled topic
STOP_SLICE_S = 0.05  # [s] longest wait between two looks at the stop signal


class StopSignal(Protocol):
    """Anything with ``is_set()``, such as ``threading.Event``."""

    def is_set(self) -> bool:
        """Return whether the signal is set."""
        ...


def _stopped(stop: Optional[StopSignal]) -> bool:
    return stop is not None and stop.is_set()


class HeldPublisher:
    """A publisher whose subscribers may hold it back, with a bounded wait per topic.

    ``publish`` tries a message that finds the history full again for up to ``hold_s`` (or
    until ``stop``), then drops it; the topic is then stalled: its messages are dropped at
    once, but for one try every ``STALL_PROBE_S``, until one goes out again. A subscriber
    that stops answering thus holds the topic back ``hold_s`` once, not per message.

    Args:
        publisher: the topic's publisher; only a KEEP_ALL one is held back, any other's
            failures are raised.
        hold_s: longest wait for room in the history [s]; 0: drop at the first failure.
        warn: called with one line when the topic stalls.
    """

    def __init__(self, publisher: Publisher, hold_s: float,
                 warn: Callable[[str], None]) -> None:
        self.publisher = publisher
        self.hold_s = hold_s
        self._warn = warn
        self._keep_all = publisher.qos_profile.history == HistoryPolicy.KEEP_ALL
        self._probe_at: Optional[float] = None  # stalled: when to try again [s]

    def publish(self, data: bytes, stop: Optional[StopSignal] = None) -> bool:
        """Publish serialized ``data``; return whether it went out (else it was dropped).

        Raises:
            RCLError: the publish failed other than on a full KEEP_ALL history.
        """
        now = time.monotonic()
        stalled = self._probe_at is not None
        if self._probe_at is not None and now < self._probe_at:
            return False
        deadline = now if stalled else now + self.hold_s
        while True:
            tried = time.monotonic()
            try:
                self.publisher.publish(data)
            except RCLError:
                failed = time.monotonic()
                if not self._keep_all or failed - tried < FULL_HISTORY_BLOCK_S:
                    raise
                if failed < deadline and not _stopped(stop):
                    continue
                if not stalled:
                    self._warn(f'{self.publisher.topic_name}: dropping messages: its history '
                               f'stayed full for {self.hold_s:g} s (a subscriber acknowledges '
                               f'nothing); trying again every {STALL_PROBE_S:g} s')
                self._probe_at = failed + STALL_PROBE_S
                return False
            self._probe_at = None
            return True


def wait_for_acknowledgements(publishers: Iterable[Publisher], wait_s: float,
                              stop: Optional[StopSignal] = None) -> int:
    """Wait until each publisher's subscribers have acknowledged all of it, bounded.

    Args:
        publishers: reliable publishers.
        wait_s: longest wait, for all of them together [s].
        stop: checked every ``STOP_SLICE_S``; when set, the wait ends.

    Returns:
        How many of them still had a subscriber that had not acknowledged everything.
    """
    deadline = time.monotonic() + wait_s
    unacked = 0
    for publisher in publishers:
        while publisher.get_subscription_count():
            remaining = min(deadline - time.monotonic(), STOP_SLICE_S)
            if remaining <= 0.0 or _stopped(stop):
                unacked += 1
                break
            if publisher.wait_for_all_acked(Duration(nanoseconds=round(remaining * NS_PER_S))):
                break
    return unacked
