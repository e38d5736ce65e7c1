# Copyright 2026 twmr developers
# Licensed under the Apache License, Version 2.0 (see LICENSE).
"""Playback options, timing schedule and QoS choice of the bag player (no rclpy).

Timing: playback starts at an *origin* in bag time, the log time of the first selected
message or, with a start offset, the bag's start plus that offset. A message logged at bag
time ``t`` [ns] is due ``(t - origin) / rate`` seconds of monotonic wall time after playback
started; ``/clock`` ticks (``clock_hz`` > 0) fall at ``k / clock_hz`` seconds and carry the bag
time of that instant, ``origin + elapsed · rate``. ``schedule`` yields both in due order; the
node sleeps until each is due and publishes it.
"""
from __future__ import annotations

from dataclasses import dataclass, field
import math
from typing import Any, Iterable, Iterator, Mapping, NamedTuple, Optional, Sequence

from rosbags.interfaces import Qos, QosDurability, QosReliability

from twmr_sim.bag.reader import BagMessage
from twmr_control.core.errors import ParameterError

__all__ = [
    'PlaybackQos',
    'PlayOptions',
    'Scheduled',
    'Timeline',
    'parse_remaps',
    'playback_origin',
    'playback_qos',
    'schedule',
]

#: ``twmr play --clock`` without a value publishes at this rate [Hz] (rosbag2's default).
DEFAULT_CLOCK_HZ = 40.0


def parse_remaps(items: 'Iterable[str | tuple[str, str]] | Mapping[str, str]'
                 ) -> tuple[tuple[str, str], ...]:
    """``('old:=new', …)`` or ``{old: new}`` as validated ``((old, new), …)`` pairs.

    Raises:
        ParameterError: An item is not ``OLD:=NEW`` with both names non-empty, or a topic is
            remapped twice.
    """
    pairs = []
    if isinstance(items, Mapping):
        pairs = [(str(k), str(v)) for k, v in items.items()]
    else:
        for item in items:
            if isinstance(item, (tuple, list)) and len(item) == 2:
                pairs.append((str(item[0]), str(item[1])))
                continue
            old, separator, new = str(item).partition(':=')
            if not separator:
                raise ParameterError(f'remap {item!r} must be of the form OLD:=NEW')
            pairs.append((old.strip(), new.strip()))
    seen = set()
    for old, new in pairs:
        if not old or not new or any(c.isspace() for c in old + new):
            raise ParameterError(f'remap {old}:={new} must name two topics without spaces')
        if old in seen:
            raise ParameterError(f'topic {old} is remapped more than once')
        seen.add(old)
    return tuple(pairs)


def _finite(name: str, value: Any, low: float, high: float, *, low_open: bool = False
            ) -> float:
    try:
        number = float(value)
    except (TypeError, ValueError):
        raise ParameterError(f'{name} must be a number, found {value!r}') from None
    inside = (number > low if low_open else number >= low) and number <= high
    if isinstance(value, bool) or not math.isfinite(number) or not inside:
        bracket = '(' if low_open else '['
        raise ParameterError(f'{name} must be in {bracket}{low}, {high}], found {value!r}')
    return number


@dataclass(frozen=True)
class PlayOptions:
    """How to play a bag.

    Attributes:
        rate: Speed factor (2.0: twice as fast), in (0, 1000].
        loop: Start again after the last message, until stopped.
        start_offset: Skip this much of the bag from its start [s].
        topics: Play only these topics (bag names, with or without ``/``); empty: all.
        remap: ``(old, new)`` topic name pairs (``parse_remaps`` accepts ``old:=new``).
        clock_hz: Publish ``/clock`` with the bag's time at this rate [Hz] and at each
            message; 0: no ``/clock``.
        wait_for_subscribers: Before playing, wait until every played topic (and ``/clock``)
            has this many matched subscribers, or ``wait_timeout`` passed; 0: do not wait.
        wait_timeout: Longest wait for subscribers [s].
        default_depth: Publisher history depth where the bag records none (depth 0).
    """

    rate: float = 1.0
    loop: bool = False
    start_offset: float = 0.0
    topics: tuple[str, ...] = ()
    remap: tuple[tuple[str, str], ...] = field(default_factory=tuple)
    clock_hz: float = 0.0
    wait_for_subscribers: int = 0
    wait_timeout: float = 5.0
    default_depth: int = 100

    def __post_init__(self) -> None:
        set_ = object.__setattr__
        set_(self, 'rate', _finite('rate', self.rate, 0.0, 1000.0, low_open=True))
        set_(self, 'start_offset', _finite('start_offset', self.start_offset, 0.0, 1e12))
        set_(self, 'clock_hz', _finite('clock_hz', self.clock_hz, 0.0, 10000.0))
        set_(self, 'wait_timeout', _finite('wait_timeout', self.wait_timeout, 0.0, 3600.0))
        if isinstance(self.topics, str):
            raise ParameterError(f'topics must be a list of names, found {self.topics!r}')
        set_(self, 'topics', tuple(str(t) for t in self.topics if str(t)))
        set_(self, 'remap', parse_remaps(self.remap))
        set_(self, 'loop', bool(self.loop))
        for name in ('wait_for_subscribers', 'default_depth'):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int) or value < 0 \
                    or value > 1_000_000:
                raise ParameterError(f'{name} must be an integer in [0, 1000000], '
                                     f'found {value!r}')
        if self.default_depth < 1:
            raise ParameterError(f'default_depth must be at least 1, found {self.default_depth}')


class PlaybackQos(NamedTuple):
    """The QoS a player offers for one topic.

    Attributes:
        reliable: Reliable (else best effort).
        transient_local: Transient local (else volatile).
        depth: Keep-last depth [messages].
        mixed: The recorded publishers disagreed; the defaults were used.
    """

    reliable: bool
    transient_local: bool
    depth: int
    mixed: bool


def playback_qos(offered: Sequence[Qos], default_depth: int = 100) -> PlaybackQos:
    """Choose the profile to publish a topic with, from what its recorded publishers offered.

    As rosbag2: where every recorded publisher agreed on reliability and durability, offer the
    same; otherwise (or with nothing recorded) reliable and volatile. Depth: the largest
    recorded depth, or ``default_depth`` where that is 0 (rosbag2 records 0 for depth).
    """
    if not offered:
        return PlaybackQos(True, False, default_depth, False)
    reliabilities = {q.reliability for q in offered}
    durabilities = {q.durability for q in offered}
    depth = max(q.depth for q in offered)
    depth = depth if depth > 0 else default_depth
    if len(reliabilities) > 1 or len(durabilities) > 1:
        return PlaybackQos(True, False, depth, True)
    return PlaybackQos(
        reliabilities.pop() != QosReliability.BEST_EFFORT,
        durabilities.pop() == QosDurability.TRANSIENT_LOCAL,
        depth, False)


def playback_origin(first_message_ns: int, bag_start_ns: int, start_offset_s: float) -> int:
    """Bag time [ns] at which playback starts (see the module docstring)."""
    if start_offset_s > 0.0:
        return bag_start_ns + int(round(start_offset_s * 1e9))
    return first_message_ns


class Timeline(NamedTuple):
    """Maps bag time to playback time and back.

    Attributes:
        origin_ns: Bag time at the start of playback [ns].
        rate: Speed factor.
    """

    origin_ns: int
    rate: float

    def due(self, bag_ns: int) -> float:
        """Seconds after the start of playback at which bag time ``bag_ns`` plays."""
        return (bag_ns - self.origin_ns) * 1e-9 / self.rate

    def bag_time(self, elapsed_s: float) -> int:
        """Bag time [ns] ``elapsed_s`` seconds after the start of playback."""
        return self.origin_ns + int(round(elapsed_s * self.rate * 1e9))


class Scheduled(NamedTuple):
    """One thing to publish.

    Attributes:
        due_s: When, in seconds after the start of playback.
        bag_ns: Bag time it stands for [ns].
        message: The message; ``None`` for a ``/clock`` tick.
    """

    due_s: float
    bag_ns: int
    message: Optional[BagMessage]


def schedule(messages: Iterable[BagMessage], timeline: Timeline, clock_hz: float = 0.0
             ) -> Iterator[Scheduled]:
    """Messages and ``/clock`` ticks in due order (ticks up to the last message only).

    Messages before the origin are dropped.
    """
    tick = 0
    for message in messages:
        if message.log_time_ns < timeline.origin_ns:
            continue
        due = timeline.due(message.log_time_ns)
        if clock_hz > 0.0:
            while tick / clock_hz < due:
                tick_due = tick / clock_hz
                yield Scheduled(tick_due, timeline.bag_time(tick_due), None)
                tick += 1
        yield Scheduled(due, message.log_time_ns, message)
