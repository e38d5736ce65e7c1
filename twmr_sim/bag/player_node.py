# Copyright 2026 twmr developers
# Licensed under the Apache License, Version 2.0 (see LICENSE).
"""``PlayerNode`` and ``play_bag``: publish a bag's messages with their original timing.

Playing does not need an executor: ``PlayerNode.play`` runs in the calling thread, and the
node is not spun meanwhile (so it serves no parameter services while playing).

As a process: ``player_node --ros-args -p bag:=DIR -p rate:=2.0 -p clock_hz:=100.0``; ROS
remapping (``-r old:=new``) applies to the player's publishers as to any node's. Exit code 0
after the end of the bag, SIGINT or SIGTERM; 1 with one line on stderr for bad parameters or a
bag that cannot be played.
"""
from __future__ import annotations

from dataclasses import dataclass, field, fields
import gc
from pathlib import Path
import sys
import time
from typing import Any, Optional, Sequence

import rclpy
from rclpy.context import Context
from rclpy.exceptions import NameValidationException
from rclpy.node import Node
from rclpy.publisher import Publisher
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.signals import SignalHandlerOptions
from rosgraph_msgs.msg import Clock

from twmr_control.core.errors import ParameterError
from twmr_control.core.time import NS_PER_S
from twmr_control.ros.node import declare_schema, run_node, StopFlag
from twmr_sim.bag.backpressure import (
    HeldPublisher,
    STOP_SLICE_S,
    StopSignal,
    wait_for_acknowledgements,
)
from twmr_sim.bag.message_types import message_type, MissingMessageTypeError
from twmr_sim.bag.player import (
    NODE_NAME,
    playback_qos,
    playback_start,
    PlayOptions,
    schedule,
    SCHEMA,
)
from twmr_sim.bag.reader import BagReader
from twmr_sim.errors import BagError

__all__ = ['PlayerNode', 'PlayStats', 'main', 'play', 'play_bag']


CLOCK_TOPIC = '/clock'
_SLEEP_SLICE = STOP_SLICE_S  # [s] longest sleep between two looks at the stop flag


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
        unacked_topics: Reliable topics whose subscribers had not all acknowledged every
            message ``wait_for_all_acked`` after the end (one of them may miss the tail).
        dropped: Messages not published, per topic: the publisher's history stayed full
            (a subscriber acknowledged nothing) for ``wait_for_all_acked``, and until it
            took a message again.
    """

    published: dict[str, int] = field(default_factory=dict)
    skipped: dict[str, str] = field(default_factory=dict)
    clock_messages: int = 0
    loops: int = 0
    wall_time_s: float = 0.0
    max_lateness_s: float = 0.0
    subscribers_matched: bool = True
    stopped: bool = False
    unacked_topics: int = 0
    dropped: dict[str, int] = field(default_factory=dict)

    @property
    def message_count(self) -> int:
        """Messages published on all bag topics."""
        return sum(self.published.values())


def _qos_profile(reliable: bool, transient_local: bool, depth: int,
                 keep_all: bool = False) -> QoSProfile:
    """Return a publisher profile: KEEP_ALL, or KEEP_LAST ``depth``."""
    return QoSProfile(
        history=HistoryPolicy.KEEP_ALL if keep_all else HistoryPolicy.KEEP_LAST, depth=depth,
        reliability=ReliabilityPolicy.RELIABLE if reliable else ReliabilityPolicy.BEST_EFFORT,
        durability=DurabilityPolicy.TRANSIENT_LOCAL if transient_local
        else DurabilityPolicy.VOLATILE)


class PlayerNode(Node):
    """A node that publishes one bag.

    Each played topic gets a publisher of its installed message type with the QoS that
    ``player.playback_qos`` chooses from the recorded offers; the bag's serialized bytes are
    published as they are. A topic whose type is not installed is skipped with one warning.

    Constructor arguments are the defaults of the node's parameters (``SCHEMA``);
    ``--ros-args -p`` and ``parameter_overrides`` win over them.

    Args:
        bag: Bag directory, bag file (``.mcap``, ``.db3``, ROS 1 ``.bag``) or a ``BagReader``.
        options: Playback options.
        node_name: The node's name.
        **node_kwargs: Passed to ``rclpy.node.Node`` (``context``, ``namespace``, …).

    Raises:
        BagError: The bag cannot be read, or a selected topic is not in it.
        ParameterError: A parameter has the wrong type or is out of range, or a topic name
            is not valid.
    """

    def __init__(self, bag: 'Optional[str | Path | BagReader]' = None,
                 options: Optional[PlayOptions] = None, *, node_name: str = NODE_NAME,
                 **node_kwargs: Any) -> None:
        super().__init__(node_name, **node_kwargs)
        self._held: dict[str, HeldPublisher] = {}  # each played topic's publisher
        self._acked: set[str] = set()  # reliable topics whose acknowledgements are awaited
        self._clock_publisher: Optional[Publisher] = None
        try:
            self._configure(bag, options or PlayOptions())
        except BaseException:
            self.destroy_node()
            raise

    def _configure(self, bag: 'Optional[str | Path | BagReader]', options: PlayOptions
                   ) -> None:
        given_reader = bag if isinstance(bag, BagReader) else None
        # every option is a parameter of the same name, its value the default
        values = declare_schema(self, SCHEMA, {
            **{option.name: getattr(options, option.name) for option in fields(PlayOptions)},
            'bag': str(given_reader.path if given_reader else (bag or '')),
            'topics': list(options.topics), 'remap': [f'{a}:={b}' for a, b in options.remap]})
        bag_value = values.pop('bag')
        try:
            self.options = PlayOptions(**{**values, 'topics': tuple(values['topics']),
                                          'remap': tuple(values['remap'])})
        except ParameterError as exc:  # the rules the schema's ranges cannot say
            raise ParameterError(f'{self.get_name()}.{exc}') from None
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
            target = remaps.get(name, name)
            if choice.reliable and self.options.wait_for_all_acked > 0.0:
                self._acked.add(name)
            try:
                publisher = self.create_publisher(
                    msg_class, target,
                    _qos_profile(choice.reliable, choice.transient_local, choice.depth,
                                 choice.keep_all))
                self._held[name] = HeldPublisher(publisher, self.options.wait_for_all_acked,
                                                 self.get_logger().warning)
            except NameValidationException as exc:
                reason = str(exc).splitlines()[0].partition(': ')[2].rstrip(':')
                what = 'remap' if name in remaps else f'bag topic {name}'
                raise ParameterError(f'{self.get_name()}: expected a valid topic name for '
                                     f'{what}, got {target!r} ({reason})') from None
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
        publishers = [held.publisher for held in self._held.values()]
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

        Each message is published when due by ``player.schedule`` on ``time.monotonic``.

        Args:
            stop: Checked at least every 50 ms; when set, playback ends.

        Returns:
            What was published, and how late the latest publication was.
        """
        stats = PlayStats(published=dict.fromkeys(self._held, 0),
                          skipped=dict(self.skipped))
        if not self._held:
            return stats
        names = list(self._held)
        start = playback_start(self.reader, names, self.options)
        if start is None:
            return stats
        timeline, start_ns = start
        clock = self._clock_publisher
        clock_msg = Clock()
        begin = time.monotonic()
        while True:
            stats.loops += 1
            handled_before = stats.message_count + sum(stats.dropped.values())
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
                    if self._held[message.topic].publish(message.data, stop):
                        stats.published[message.topic] += 1
                    else:
                        stats.dropped[message.topic] = stats.dropped.get(message.topic, 0) + 1
                lateness = time.monotonic() - due
                if lateness > stats.max_lateness_s:
                    stats.max_lateness_s = lateness
            if stats.stopped or not self.options.loop \
                    or stats.message_count + sum(stats.dropped.values()) == handled_before:
                break
            if stop is not None and stop.is_set():
                stats.stopped = True
                break
        stats.wall_time_s = time.monotonic() - begin
        if not stats.stopped:  # the tail, before the publishers go (as rosbag2)
            stats.unacked_topics = wait_for_acknowledgements(
                [self._held[name].publisher for name in self._acked],
                self.options.wait_for_all_acked, stop)
        return stats


def play_bag(path: 'str | Path | BagReader', options: Optional[PlayOptions] = None, *,
             context: Optional[Context] = None, stop: Optional[StopSignal] = None,
             node_name: str = NODE_NAME, freeze_gc: bool = False,
             **node_kwargs: Any) -> PlayStats:
    """Play a bag and return what was published.

    Args:
        path: Bag directory, bag file (``.mcap``, ``.db3``, ROS 1 ``.bag``) or a ``BagReader``.
        options: Playback options.
        context: An initialised rclpy context; ``None``: a private one, initialised and shut
            down here (without signal handlers).
        stop: Ends playback when set (needed to end a ``loop``).
        node_name: The player node's name.
        freeze_gc: Before playing, collect garbage and freeze what exists (``gc.freeze``)
            until the end, so that a collection of a large heap cannot hold back a message
            by tens of ms. Process-wide: for command-line use and tests.
        **node_kwargs: Passed to ``PlayerNode``.

    Returns:
        What was published.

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


def play(node: Node, stop: StopFlag) -> None:
    """Wait for subscribers, then play ``node``'s bag until its end or ``stop``.

    Garbage is collected and what exists frozen (``gc.freeze``) before playing, as
    ``play_bag(freeze_gc=True)`` does.

    Args:
        node: The player.
        stop: Checked at least every 50 ms while playing.
    """
    assert isinstance(node, PlayerNode)
    node.wait_for_subscribers()
    gc.collect()
    gc.freeze()
    try:
        node.play(stop)
    finally:
        gc.unfreeze()


def main(args: Optional[Sequence[str]] = None) -> int:
    """Run the console script ``player_node`` (parameters: ``--ros-args -p NAME:=VALUE``).

    Args:
        args: Command line (``--ros-args`` …); ``None``: ``sys.argv``.

    Returns:
        The exit code: 0 after the end of the bag, SIGINT or SIGTERM; 1 for bad parameters
        or a bag that cannot be played.
    """
    return run_node(PlayerNode, args, run=play)


if __name__ == '__main__':
    sys.exit(main())
