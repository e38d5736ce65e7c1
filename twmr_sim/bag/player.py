# Copyright 2026 twmr developers
# Licensed under the Apache License, Version 2.0 (see LICENSE).
"""Playback options, timing, QoS choice and parameters of the bag player (no rclpy).

Timing: playback starts at an *origin* in bag time, the log time of the first selected
message or, with a start offset, the bag's start plus that offset. A message logged at bag
time ``t`` [ns] is due ``(t - origin) / rate`` seconds of monotonic wall time after playback
started; ``/clock`` ticks (``clock_hz`` > 0) fall at ``k / clock_hz`` seconds and carry the bag
time of that instant, ``origin + elapsed · rate``. ``schedule`` yields both in due order; the
node sleeps until each is due and publishes it.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Iterable, Iterator, Mapping, NamedTuple, Optional, Sequence

from rosbags.interfaces import Qos, QosDurability, QosReliability

from twmr_control.core.errors import ParameterError
from twmr_control.core.schema import Param, Schema
from twmr_control.core.time import NS_PER_S
from twmr_control.core.validation import finite_float, integer
from twmr_sim.bag.reader import BagMessage, BagReader

__all__ = [
    'NODE_NAME',
    'SCHEMA',
    'PlaybackQos',
    'PlayOptions',
    'Scheduled',
    'Timeline',
    'parse_remaps',
    'playback_origin',
    'playback_qos',
    'playback_start',
    'schedule',
]

#: ``twmr play --clock`` without a value publishes at this rate [Hz] (rosbag2's default).
DEFAULT_CLOCK_HZ = 40.0
#: Largest ``PlayOptions`` values (also the player node's parameter ranges).
MAX_RATE = 1000.0
MAX_START_OFFSET = 1e12  # [s]
MAX_CLOCK_HZ = 10000.0  # [Hz]
MAX_WAIT_TIMEOUT = 3600.0  # [s]
MAX_COUNT = 1_000_000  # wait_for_subscribers [subscribers], default_depth [messages]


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
                raise ParameterError(f'remap: expected OLD:=NEW, got {item!r}')
            pairs.append((old.strip(), new.strip()))
    seen = set()
    for old, new in pairs:
        if not old or not new or any(c.isspace() for c in old + new):
            pair = f'{old}:={new}'
            raise ParameterError(f'remap: expected two topic names without spaces, got {pair!r}')
        if old in seen:
            raise ParameterError(f'remap: expected one remapping per topic, got {old} '
                                 'remapped more than once')
        seen.add(old)
    return tuple(pairs)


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
        wait_for_all_acked: After the last message, wait up to this long [s] until every
            subscriber of a reliable topic has acknowledged all its messages, so that none
            misses the tail (rosbag2's ``--wait-for-all-acked``); and hold a message up to
            this long while a subscriber keeps the topic's history full before dropping it
            (``PlaybackQos.keep_all``). 0: no wait at the end, and a message that finds the
            history full (after Fast DDS's 100 ms) is dropped.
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
    wait_for_all_acked: float = 30.0

    def __post_init__(self) -> None:
        set_ = object.__setattr__
        set_(self, 'rate', finite_float('rate', self.rate, minimum=0.0, strict_minimum=True,
                                        maximum=MAX_RATE))
        set_(self, 'start_offset', finite_float('start_offset', self.start_offset, minimum=0.0,
                                                maximum=MAX_START_OFFSET))
        set_(self, 'clock_hz', finite_float('clock_hz', self.clock_hz, minimum=0.0,
                                            maximum=MAX_CLOCK_HZ))
        set_(self, 'wait_timeout', finite_float('wait_timeout', self.wait_timeout, minimum=0.0,
                                                maximum=MAX_WAIT_TIMEOUT))
        set_(self, 'wait_for_all_acked', finite_float(
            'wait_for_all_acked', self.wait_for_all_acked, minimum=0.0,
            maximum=MAX_WAIT_TIMEOUT))
        if isinstance(self.topics, str):
            raise ParameterError(f'topics: expected a list of topic names, got {self.topics!r}')
        set_(self, 'topics', tuple(str(t) for t in self.topics if str(t)))
        set_(self, 'remap', parse_remaps(self.remap))
        set_(self, 'loop', bool(self.loop))
        set_(self, 'wait_for_subscribers', integer(
            'wait_for_subscribers', self.wait_for_subscribers, minimum=0, maximum=MAX_COUNT))
        set_(self, 'default_depth', integer('default_depth', self.default_depth, minimum=1,
                                            maximum=MAX_COUNT))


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

    @property
    def keep_all(self) -> bool:
        """Whether to publish KEEP_ALL: reliable volatile topics.

        Each message is then kept until every subscriber has acknowledged it, so a burst due
        faster than the acknowledgements come back waits in the publisher instead of being
        overwritten (across processes, depth 100 lost ~45 % of a 5000-message burst).
        Transient local topics keep their last ``depth`` for late joiners; best effort ones
        have nothing to wait for.
        """
        return self.reliable and not self.transient_local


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
        return bag_start_ns + int(round(start_offset_s * NS_PER_S))
    return first_message_ns


def playback_start(reader: BagReader, topics: Sequence[str], options: PlayOptions
                   ) -> Optional[tuple['Timeline', Optional[int]]]:
    """The timeline of a pass through ``topics`` and the bag time to read from.

    Args:
        reader: The bag.
        topics: The bag topics played.
        options: ``start_offset`` and ``rate`` count.

    Returns:
        ``(timeline, start [ns] or None: from the first message)``; ``None`` when no
        message of ``topics`` plays.
    """
    if options.start_offset > 0.0:
        origin = playback_origin(0, reader.start_time_ns, options.start_offset)
        return Timeline(origin, options.rate), origin
    stream = reader.messages(topics)
    first = next(stream, None)
    getattr(stream, 'close', lambda: None)()
    if first is None:
        return None
    return Timeline(first.log_time_ns, options.rate), None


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
        return self.origin_ns + int(round(elapsed_s * self.rate * NS_PER_S))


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


#: The player node's default name.
NODE_NAME = 'player'

_PLAY_DEFAULTS = PlayOptions()

#: The player's parameters, all read-only.
SCHEMA = Schema(NODE_NAME, [
    Param('bag', 'string', '', 'Bag directory or .mcap, .db3 or ROS 1 .bag file to play',
          read_only=True),
    Param('rate', 'double', _PLAY_DEFAULTS.rate, 'Speed factor (2.0: twice as fast)',
          low=0.0, low_open=True, high=MAX_RATE, read_only=True),
    Param('loop', 'bool', _PLAY_DEFAULTS.loop,
          'Play again after the last message until stopped', read_only=True),
    Param('start_offset', 'double', _PLAY_DEFAULTS.start_offset,
          'Skip this much of the bag from its start [s]', low=0.0, high=MAX_START_OFFSET,
          read_only=True),
    Param('topics', 'string_array', [], 'Topics to play; empty: all', read_only=True),
    Param('remap', 'string_array', [], 'Topic remappings OLD:=NEW', read_only=True),
    Param('clock_hz', 'double', _PLAY_DEFAULTS.clock_hz,
          'Publish /clock at this rate [Hz] and at each message; 0: no /clock',
          low=0.0, high=MAX_CLOCK_HZ, read_only=True),
    Param('wait_for_subscribers', 'integer', _PLAY_DEFAULTS.wait_for_subscribers,
          'Wait for this many subscribers per topic before playing', low=0, high=MAX_COUNT,
          read_only=True),
    Param('wait_timeout', 'double', _PLAY_DEFAULTS.wait_timeout,
          'Longest wait for subscribers [s]', low=0.0, high=MAX_WAIT_TIMEOUT, read_only=True),
    Param('default_depth', 'integer', _PLAY_DEFAULTS.default_depth,
          'Publisher depth where the bag records none [messages]', low=1, high=MAX_COUNT,
          read_only=True),
    Param('wait_for_all_acked', 'double', _PLAY_DEFAULTS.wait_for_all_acked,
          'After the last message, wait up to this long [s] until every subscriber of a '
          'reliable topic acknowledged all of it; drop a message held back this long; '
          '0: do not wait', low=0.0,
          high=MAX_WAIT_TIMEOUT, read_only=True),
])
