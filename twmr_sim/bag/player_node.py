# Copyright 2026 twmr developers
# Licensed under the Apache License, Version 2.0 (see LICENSE).
"""``PlayerNode`` and ``play_bag``: publish a bag's messages with their original timing.

The serialized bytes from the bag are published as they are (``Publisher.publish(bytes)``) on
publishers created with the topic's installed message type and a QoS taken from the bag's
offered profiles (``player.playback_qos``). A topic whose type is not installed is skipped
with one warning. Timing runs on ``time.monotonic``: the player sleeps until each message is
due (``player.schedule``); ``PlayStats.max_lateness_s`` says how late the latest one went out.

Playing does not need an executor: ``play()`` runs in the calling thread, and the node is
not spun meanwhile (so it serves no parameter services while playing).

As a process: ``player_node --ros-args -p bag:=DIR -p rate:=2.0 -p clock_hz:=100.0``; ROS
remapping (``-r old:=new``) applies to the player's publishers as to any node's. SIGINT and
SIGTERM stop playback; the exit code is then 0.
"""
from __future__ import annotations

from functools import partial
from dataclasses import dataclass, field
import gc
from pathlib import Path
import signal
import sys
import time
from typing import Any, Optional, Protocol, Sequence

from rcl_interfaces.msg import ParameterType
import rclpy
from rclpy.context import Context
from rclpy.exceptions import NameValidationException, ParameterException
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.publisher import Publisher
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.signals import SignalHandlerOptions
from rosgraph_msgs.msg import Clock

from twmr_sim.bag import one_line
from twmr_sim.bag.player import (
    playback_origin,
    playback_qos,
    PlayOptions,
    schedule,
    Timeline,
)
from twmr_sim.bag.message_types import message_type, MissingMessageTypeError
from twmr_sim.bag.reader import BagReader
from twmr_sim.errors import BagError
from twmr_control.core.errors import ParameterError, TwmrError
from twmr_control.core.time import NS_PER_S
from twmr_control.ros.node import descriptor, StopFlag

__all__ = ['PlayerNode', 'PlayStats', 'main', 'play_bag']

_descriptor = partial(descriptor, read_only=True)  # every parameter here is read-only


CLOCK_TOPIC = '/clock'
_SLEEP_SLICE = 0.05  # [s] longest sleep between two looks at the stop flag


class StopSignal(Protocol):
    """Anything with ``is_set()``, such as ``threading.Event``."""

    def is_set(self) -> bool: ...


@dataclass
class PlayStats:
    """What a playback did.

    Attributes:
        published: Messages published per bag topic.
        skipped: Topics not played because their type is not installed: ``{topic: type}``.
        clock_messages: ``/clock`` messages published.
        loops: Passes through the bag (completed or started).
        wall_time_s: Time from the first pass's start to the end [s].
        max_lateness_s: Largest delay of a publication after its due time [s].
        subscribers_matched: Whether the wait for subscribers ended with all of them matched.
        stopped: Playback ended by the stop signal.
    """

    published: dict[str, int] = field(default_factory=dict)
    skipped: dict[str, str] = field(default_factory=dict)
    clock_messages: int = 0
    loops: int = 0
    wall_time_s: float = 0.0
    max_lateness_s: float = 0.0
    subscribers_matched: bool = True
    stopped: bool = False

    @property
    def message_count(self) -> int:
        """Messages published on all bag topics."""
        return sum(self.published.values())



def _qos_profile(reliable: bool, transient_local: bool, depth: int) -> QoSProfile:
    return QoSProfile(
        history=HistoryPolicy.KEEP_LAST, depth=depth,
        reliability=ReliabilityPolicy.RELIABLE if reliable else ReliabilityPolicy.BEST_EFFORT,
        durability=DurabilityPolicy.TRANSIENT_LOCAL if transient_local
        else DurabilityPolicy.VOLATILE)


class PlayerNode(Node):
    """A node that publishes one bag.

    Constructor arguments are the defaults of the node's read-only parameters (``bag``,
    ``rate``, ``loop``, ``start_offset``, ``topics``, ``remap`` as ``old:=new`` strings,
    ``clock_hz``, ``wait_for_subscribers``, ``wait_timeout``, ``default_depth``);
    ``--ros-args -p`` and ``parameter_overrides`` win over them.

    Args:
        bag: Bag directory, ``.mcap`` file, or an open ``BagReader``.
        options: Playback options.
        node_name: The node's name.
        **node_kwargs: Passed to ``rclpy.node.Node`` (``context``, ``namespace``, …).

    Raises:
        BagError: The bag cannot be read, or a selected topic is not in it.
        ParameterError: A parameter is out of range.
    """

    def __init__(self, bag: 'Optional[str | Path | BagReader]' = None,
                 options: Optional[PlayOptions] = None, *, node_name: str = 'player',
                 **node_kwargs: Any) -> None:
        super().__init__(node_name, **node_kwargs)
        self._bag_publishers: dict[str, Publisher] = {}
        self._clock_publisher: Optional[Publisher] = None
        try:
            self._configure(bag, options or PlayOptions())
        except (ParameterException, NameValidationException) as exc:
            name = self.get_name()
            self.destroy_node()
            raise ParameterError(f'{name}: {one_line(exc)}') from None
        except BaseException:
            self.destroy_node()
            raise

    def _configure(self, bag: 'Optional[str | Path | BagReader]', options: PlayOptions
                   ) -> None:
        string, string_array = ParameterType.PARAMETER_STRING, \
            ParameterType.PARAMETER_STRING_ARRAY
        boolean, integer, double = ParameterType.PARAMETER_BOOL, \
            ParameterType.PARAMETER_INTEGER, ParameterType.PARAMETER_DOUBLE
        given_reader = bag if isinstance(bag, BagReader) else None
        bag_value = self.declare_parameter(
            'bag', str(given_reader.path if given_reader else (bag or '')),
            _descriptor('Bag directory or .mcap file to play', string)).value
        rate = self.declare_parameter('rate', options.rate, _descriptor(
            'Speed factor (2.0: twice as fast)', double, float_range=(1e-6, 1000.0))).value
        loop = self.declare_parameter('loop', options.loop, _descriptor(
            'Play again after the last message until stopped', boolean)).value
        offset = self.declare_parameter('start_offset', options.start_offset, _descriptor(
            'Skip this much of the bag from its start [s]', double,
            float_range=(0.0, 1e12))).value
        topics = self.declare_parameter(
            'topics', list(options.topics) or Parameter.Type.STRING_ARRAY,
            _descriptor('Topics to play; empty: all', string_array)).value
        remap = self.declare_parameter(
            'remap', [f'{a}:={b}' for a, b in options.remap] or Parameter.Type.STRING_ARRAY,
            _descriptor('Topic remappings OLD:=NEW', string_array)).value
        clock_hz = self.declare_parameter('clock_hz', options.clock_hz, _descriptor(
            'Publish /clock at this rate [Hz] and at each message; 0: no /clock', double,
            float_range=(0.0, 10000.0))).value
        wait_count = self.declare_parameter(
            'wait_for_subscribers', options.wait_for_subscribers, _descriptor(
                'Wait for this many subscribers per topic before playing', integer,
                int_range=(0, 1_000_000))).value
        wait_timeout = self.declare_parameter('wait_timeout', options.wait_timeout, _descriptor(
            'Longest wait for subscribers [s]', double, float_range=(0.0, 3600.0))).value
        depth = self.declare_parameter('default_depth', options.default_depth, _descriptor(
            'Publisher depth where the bag records none', integer,
            int_range=(1, 1_000_000))).value
        self.options = PlayOptions(
            rate=rate, loop=loop, start_offset=offset, topics=tuple(topics or ()),
            remap=tuple(remap or ()), clock_hz=clock_hz, wait_for_subscribers=wait_count,
            wait_timeout=wait_timeout, default_depth=depth)
        if given_reader is not None and str(given_reader.path) == bag_value:
            self.reader = given_reader
        else:
            if not bag_value:
                raise BagError('no bag given (parameter bag is empty)')
            self.reader = BagReader(bag_value)
        self.topics = self.reader.require_topics(self.options.topics) if self.options.topics \
            else [t.name for t in self.reader.topics.values() if t.message_count]
        if self.options.clock_hz > 0.0 and CLOCK_TOPIC in self.topics:
            # Two /clock sources would fight; the generated one follows the played messages.
            self.topics.remove(CLOCK_TOPIC)
            self.get_logger().info(
                f'not playing the recorded {CLOCK_TOPIC}: the player publishes its own')
        remaps: dict[str, str] = {}
        unknown = []
        for old, new in self.options.remap:
            resolved = self.reader.resolve_topic(old)
            if resolved is None:
                unknown.append(old)
            else:
                remaps[resolved] = new
        if unknown:
            raise BagError(f'{self.reader.path}: remapped topic(s) not in the bag: '
                           f'{", ".join(unknown)}')
        self.skipped: dict[str, str] = {}
        for name in self.topics:
            info = self.reader.topics[name]
            try:
                msg_class = message_type(info.type)
            except MissingMessageTypeError:
                self.skipped[name] = info.type
                self.get_logger().warning(
                    f'not playing topic {name}: its type {info.type} is not installed')
                continue
            choice = playback_qos(info.offered_qos, self.options.default_depth)
            if choice.mixed:
                self.get_logger().warning(
                    f'topic {name}: the recorded publishers offered different QoS; '
                    'playing it reliable and volatile')
            self._bag_publishers[name] = self.create_publisher(
                msg_class, remaps.get(name, name),
                _qos_profile(choice.reliable, choice.transient_local, choice.depth))
        if self.options.clock_hz > 0.0:
            self._clock_publisher = self.create_publisher(
                Clock, CLOCK_TOPIC, _qos_profile(True, False, 100))

    def wait_for_subscribers(self) -> bool:
        """Wait until every publisher has ``wait_for_subscribers`` matches, bounded.

        Returns:
            ``True`` if all matched before ``wait_timeout``.
        """
        wanted = self.options.wait_for_subscribers
        if wanted <= 0:
            return True
        publishers = list(self._bag_publishers.values())
        if self._clock_publisher is not None:
            publishers.append(self._clock_publisher)
        deadline = time.monotonic() + self.options.wait_timeout
        while True:
            waiting = [p for p in publishers if p.get_subscription_count() < wanted]
            if not waiting:
                return True
            if time.monotonic() >= deadline:
                self.get_logger().warning(
                    'playing without all subscribers: '
                    + ', '.join(f'{p.topic_name} has {p.get_subscription_count()}'
                                for p in waiting))
                return False
            time.sleep(0.005)

    def play(self, stop: Optional[StopSignal] = None) -> PlayStats:
        """Publish the bag (once, or until ``stop`` with ``loop``); blocks.

        Args:
            stop: Checked at least every 50 ms; when set, playback ends.
        """
        stats = PlayStats(published=dict.fromkeys(self._bag_publishers, 0),
                          skipped=dict(self.skipped))
        if not self._bag_publishers:
            return stats
        names = list(self._bag_publishers)
        if self.options.start_offset > 0.0:
            origin = playback_origin(0, self.reader.start_time_ns, self.options.start_offset)
            start_ns: Optional[int] = origin
        else:
            stream = self.reader.messages(names)
            first = next(stream, None)
            getattr(stream, 'close', lambda: None)()
            if first is None:
                return stats
            origin, start_ns = first.log_time_ns, None
        timeline = Timeline(origin, self.options.rate)
        clock = self._clock_publisher
        clock_msg = Clock()
        begin = time.monotonic()
        while True:
            stats.loops += 1
            published_before = stats.message_count
            started = time.monotonic()
            for item in schedule(self.reader.messages(names, start_ns), timeline,
                                 self.options.clock_hz):
                due = started + item.due_s
                while True:
                    if stop is not None and stop.is_set():
                        stats.stopped = True
                        break
                    remaining = due - time.monotonic()
                    if remaining <= 0.0:
                        break
                    time.sleep(min(remaining, _SLEEP_SLICE))
                if stats.stopped:
                    break
                if clock is not None:
                    clock_msg.clock.sec, clock_msg.clock.nanosec = divmod(item.bag_ns,
                                                                          NS_PER_S)
                    clock.publish(clock_msg)
                    stats.clock_messages += 1
                message = item.message
                if message is not None:
                    self._bag_publishers[message.topic].publish(message.data)
                    stats.published[message.topic] += 1
                lateness = time.monotonic() - due
                if lateness > stats.max_lateness_s:
                    stats.max_lateness_s = lateness
            if stats.stopped or not self.options.loop \
                    or stats.message_count == published_before:
                break
            if stop is not None and stop.is_set():
                stats.stopped = True
                break
        stats.wall_time_s = time.monotonic() - begin
        return stats



def play_bag(path: 'str | Path | BagReader', options: Optional[PlayOptions] = None, *,
             context: Optional[Context] = None, stop: Optional[StopSignal] = None,
             node_name: str = 'player', freeze_gc: bool = False,
             **node_kwargs: Any) -> PlayStats:
    """Play a bag and return what was published.

    Args:
        path: Bag directory, ``.mcap`` file, or an open ``BagReader``.
        options: Playback options.
        context: An initialised rclpy context; ``None``: a private one, initialised and shut
            down here (without signal handlers).
        stop: Ends playback when set (needed to end a ``loop``).
        node_name: The player node's name.
        freeze_gc: Before playing, collect garbage and freeze what exists (``gc.freeze``)
            until the end, so that a collection of a large heap cannot hold back a message
            by tens of ms. Process-wide: for command-line use and tests.
        **node_kwargs: Passed to ``PlayerNode``.

    Raises:
        BagError: The bag cannot be read, or lacks a selected topic.
        ParameterError: Bad options.
    """
    reader = path if isinstance(path, BagReader) else BagReader(path)
    own_context = context is None
    if own_context:
        context = Context()
        rclpy.init(context=context, signal_handler_options=SignalHandlerOptions.NO)
    try:
        node = PlayerNode(reader, options, node_name=node_name, context=context,
                          **node_kwargs)
        try:
            matched = node.wait_for_subscribers()
            if freeze_gc:
                gc.collect()
                gc.freeze()
            try:
                stats = node.play(stop)
            finally:
                if freeze_gc:
                    gc.unfreeze()
            stats.subscribers_matched = matched
            return stats
        finally:
            node.destroy_node()
    finally:
        if own_context:
            rclpy.try_shutdown(context=context)


def run_player(*, args: Optional[Sequence[str]] = None, **node_kwargs: Any) -> PlayStats:
    """Play with parameters from ``args`` (``--ros-args``); SIGINT/SIGTERM stop playback."""
    context = Context()
    rclpy.init(args=list(args) if args is not None else None, context=context,
               signal_handler_options=SignalHandlerOptions.NO)
    stop = StopFlag()
    previous = {s: signal.signal(s, stop) for s in (signal.SIGINT, signal.SIGTERM)}
    try:
        node = PlayerNode(context=context, **node_kwargs)
        try:
            matched = node.wait_for_subscribers()
            gc.collect()
            gc.freeze()  # short collections while playing (see play_bag)
            stats = node.play(stop)
            stats.subscribers_matched = matched
            return stats
        finally:
            node.destroy_node()
    finally:
        rclpy.try_shutdown(context=context)
        for signum, handler in previous.items():
            signal.signal(signum, handler)


def main(args: Optional[Sequence[str]] = None) -> int:
    """Console script ``player_node``: parameters via ``--ros-args -p NAME:=VALUE``."""
    try:
        run_player(args=args)
    except TwmrError as exc:
        print(f'player_node: error: {exc}', file=sys.stderr)
        return 2
    return 0


if __name__ == '__main__':
    sys.exit(main())
