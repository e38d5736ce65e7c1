# Copyright 2026 twmr developers
# Licensed under the Apache License, Version 2.0 (see LICENSE).
"""``RecorderNode``: records ROS topics, serialized, into a rosbag2 bag (``BagWriter``).

Used in-process (the simulation adds it to its executor)::

    recorder = RecorderNode(output=run_dir / 'bag', context=context)
    executor.add_node(recorder)
    recorder.wait_until_ready(executor, timeout_sec=5.0)   # every topic subscribed, matched
    ...                                                     # run
    recorder.destroy_node()                                 # closes the bag

As a process: ``recorder_node --ros-args -p output:=DIR -p topics:="[odom, path]"``; exit code
0 after SIGINT or SIGTERM (the bag closed and complete), 1 with one line on stderr for bad
parameters.
"""
from __future__ import annotations

import datetime
from pathlib import Path
import signal
import sys
import time
from typing import Any, Callable, Iterable, Mapping, Optional, Sequence

import rclpy
from rclpy.clock import Clock, ClockType
from rclpy.context import Context
from rclpy.event_handler import SubscriptionEventCallbacks
from rclpy.exceptions import NameValidationException
from rclpy.executors import Executor, ExternalShutdownException, SingleThreadedExecutor
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.signals import SignalHandlerOptions
from rclpy.subscription import Subscription
from rclpy.topic_endpoint_info import TopicEndpointInfo
from rclpy.topic_or_service_is_hidden import topic_or_service_is_hidden
from rclpy.validate_topic_name import validate_topic_name

from twmr_control.core.errors import ParameterError
from twmr_control.ros.node import declare_schema, run_node, StopFlag
from twmr_sim.bag.message_types import message_type, MissingMessageTypeError
from twmr_sim.bag.qos import qos_from_profile, request_qos
from twmr_sim.bag.recorder import DEFAULT_TOPICS, NODE_NAME, SCHEMA
from twmr_sim.bag.writer import BagWriter, WriterOptions

__all__ = ['RecorderNode', 'main', 'record', 'run_recorder']

def _type_hash(info: TopicEndpointInfo) -> str:
    text = str(getattr(info, 'topic_type_hash', ''))
    return text if text.startswith('RIHS') else ''


class _Recorded:
    """One recorded topic: its bag handle and subscription."""

    __slots__ = ('connection', 'subscription')

    def __init__(self, connection: Any) -> None:
        self.connection = connection
        self.subscription: Optional[Subscription] = None


class RecorderNode(Node):
    """Record topics into a rosbag2 bag directory.

    Constructor arguments are the defaults of the node's parameters (``SCHEMA``);
    ``--ros-args -p`` and ``parameter_overrides`` win over them. An argument left ``None``
    takes the schema's default.

    Args:
        topics: Topics to record (relative names resolve in the node's namespace); empty:
            ``DEFAULT_TOPICS``.
        all_topics: Record every topic with a publisher, including those that appear later
            (hidden topics excepted).
        output: Bag directory to create; ``None``: ``rosbag2_<date>-<time>`` in the working
            directory.
        node_name: The node's name.
        writer_options: Chunk size, flush period and splitting.
        queue_depth: Subscription history depth [messages].
        discovery_period: Graph re-scan period [s] (wall time).
        qos_event_warnings: Keep rclpy's default QoS-event handlers on the subscriptions.
        **node_kwargs: Passed to ``rclpy.node.Node`` (``context``, ``namespace``,
            ``parameter_overrides``, …).

    Raises:
        ParameterError: A parameter has the wrong type or is out of range, or a topic name
            is not valid.
        BagError: The output directory exists or cannot be created.
    """

    def __init__(self, topics: Optional[Sequence[str]] = None, all_topics: bool = False,
                 output: 'Optional[str | Path]' = None, *, node_name: str = NODE_NAME,
                 writer_options: Optional[WriterOptions] = None,
                 queue_depth: Optional[int] = None, discovery_period: Optional[float] = None,
                 qos_event_warnings: bool = True, **node_kwargs: Any) -> None:
        super().__init__(node_name, **node_kwargs)
        # Without rclpy's default QoS-event handlers (see twmr_control.ros.node.TwmrNode): the
        # in-process simulation, whose endpoints are known to match, records faster.
        self._event_callbacks = None if qos_event_warnings else SubscriptionEventCallbacks(
            use_default_callbacks=False)
        defaults: dict[str, Any] = {'topics': list(topics or ()), 'all_topics': all_topics,
                                    'output': '' if output is None else str(output),
                                    'queue_depth': queue_depth,
                                    'discovery_period': discovery_period}
        if writer_options is not None:
            defaults.update(chunk_size=writer_options.chunk_size,
                            flush_period=writer_options.flush_period,
                            max_bag_size=writer_options.max_bag_size,
                            max_bag_duration=writer_options.max_bag_duration)
        try:
            self._configure({k: v for k, v in defaults.items() if v is not None})
        except BaseException:
            self._abandon()
            raise

    def _abandon(self) -> None:
        """Undo a construction that failed half-way."""
        writer = getattr(self, '_writer', None)
        if writer is not None:
            writer.close()
        super().destroy_node()

    def _configure(self, defaults: Mapping[str, Any]) -> None:
        self._recorded: dict[str, _Recorded] = {}
        self._ignored: set[str] = set()
        self._own_timers: list[Any] = []
        values = declare_schema(self, SCHEMA, defaults)
        try:
            self.writer_options = WriterOptions(
                chunk_size=values['chunk_size'], flush_period=values['flush_period'],
                max_bag_size=values['max_bag_size'],
                max_bag_duration=values['max_bag_duration'])
        except ParameterError as exc:  # the rule the schema's range cannot say
            raise ParameterError(f'{self.get_name()}.{exc}') from None
        self.all_topics: bool = values['all_topics']
        self.queue_depth: int = values['queue_depth']
        #: Full names of the topics to record (empty when recording all topics).
        self.wanted_topics = self._wanted(
            [t for t in values['topics'] if t] or list(DEFAULT_TOPICS))
        self.bag_path = Path(values['output']) if values['output'] else Path.cwd() / (
            'rosbag2_' + datetime.datetime.now().strftime('%Y_%m_%d-%H_%M_%S'))
        self._writer = BagWriter(self.bag_path, self.writer_options)
        self._writer.open()
        steady = Clock(clock_type=ClockType.STEADY_TIME)
        self._own_timers = [
            self.create_timer(values['discovery_period'], self.scan, clock=steady),
            self.create_timer(self.writer_options.flush_period / 4.0,
                              self._writer.flush_if_due, clock=steady),
        ]
        self.scan()

    def _wanted(self, requested: Sequence[str]) -> tuple[str, ...]:
        """Check the names in the ``topics`` parameter; return them in full, unless all."""
        wanted = []
        for topic in requested:
            try:
                validate_topic_name(topic)
                if not self.all_topics:
                    wanted.append(self.resolve_topic_name(topic))
            except NameValidationException as exc:
                reason = str(exc).splitlines()[0].partition(': ')[2].rstrip(':')
                raise ParameterError(f'{self.get_name()}.topics: expected valid topic names, '
                                     f'got {topic!r} ({reason})') from None
        return tuple(dict.fromkeys(wanted))

    # -- discovery

    @property
    def recorded_topics(self) -> tuple[str, ...]:
        """Topics subscribed so far."""
        return tuple(self._recorded)

    def missing_topics(self) -> list[str]:
        """Wanted topics not subscribed yet (no publisher seen, or type not installed)."""
        return [t for t in self.wanted_topics if t not in self._recorded]

    def received_counts(self) -> dict[str, int]:
        """Messages recorded per topic so far."""
        return self._writer.topic_counts()

    def scan(self) -> list[str]:
        """Look at the graph now and subscribe to the wanted topics that have appeared.

        A topic is subscribed with the type its first publisher announces and the QoS that
        matches every publisher seen (``qos.request_qos``).

        Returns:
            The names of the topics subscribed now.
        """
        if not self._writer.is_open:
            return []
        if self.all_topics:
            candidates: Iterable[str] = [
                name for name, _ in self.get_topic_names_and_types()
                if not topic_or_service_is_hidden(name)]
        else:
            candidates = self.wanted_topics
        added = []
        for name in candidates:
            if name in self._recorded or name in self._ignored:
                continue
            publishers = self.get_publishers_info_by_topic(name)
            if publishers and self._subscribe(name, publishers):
                added.append(name)
        return added

    def _subscribe(self, name: str, publishers: list[TopicEndpointInfo]) -> bool:
        type_name = publishers[0].topic_type
        others = sorted({p.topic_type for p in publishers} - {type_name})
        if others:
            self.get_logger().warning(
                f'topic {name} has publishers of several types ({type_name}, '
                f'{", ".join(others)}): recording {type_name} only')
            publishers = [p for p in publishers if p.topic_type == type_name]
        try:
            msg_class = message_type(type_name)
        except MissingMessageTypeError:
            self._ignored.add(name)
            self.get_logger().warning(
                f'not recording topic {name}: its type {type_name} is not installed')
            return False
        offered = [qos_from_profile(p.qos_profile) for p in publishers]
        choice = request_qos(offered, self.queue_depth)
        qos = QoSProfile(
            history=HistoryPolicy.KEEP_LAST, depth=choice.depth,
            reliability=ReliabilityPolicy.RELIABLE if choice.reliable
            else ReliabilityPolicy.BEST_EFFORT,
            durability=DurabilityPolicy.TRANSIENT_LOCAL if choice.transient_local
            else DurabilityPolicy.VOLATILE)
        connection = self._writer.add_topic(
            name, type_name, offered_qos=offered, type_hash=_type_hash(publishers[0]))
        record = _Recorded(connection)
        record.subscription = self.create_subscription(
            msg_class, name, self._make_callback(record, msg_class), qos, raw=True,
            event_callbacks=self._event_callbacks)
        self._recorded[name] = record
        return True

    def _make_callback(self, record: _Recorded, msg_class: type) -> Callable[[bytes], None]:
        write = self._writer.write
        now = self.get_clock().now
        connection = record.connection
        drain_limit = self.queue_depth

        def on_message(data: bytes) -> None:
            write(connection, now().nanoseconds, data)
            # Take what else is queued now, sparing one executor round trip per message.
            subscription = record.subscription
            if subscription is None:
                return
            handle = subscription.handle
            with handle:
                for _ in range(drain_limit):
                    taken = handle.take_message(msg_class, True)
                    if taken is None:
                        break
                    write(connection, now().nanoseconds, taken[0])

        return on_message

    def is_ready(self, topics: Optional[Iterable[str]] = None) -> bool:
        """Whether each topic is subscribed and matched with every publisher in the graph.

        Args:
            topics: Names to check (default: the wanted topics, or what is recorded when
                recording all topics).

        Returns:
            ``True`` if every topic is subscribed and matched.
        """
        names = self._names(topics)
        for name in names:
            record = self._recorded.get(name)
            if record is None or record.subscription is None:
                return False
            publishers = self.count_publishers(name)
            if publishers == 0 or record.subscription.get_publisher_count() < publishers:
                return False
        return True

    def _names(self, topics: Optional[Iterable[str]]) -> list[str]:
        if topics is not None:
            return [self.resolve_topic_name(t) for t in topics]
        return list(self.wanted_topics or self._recorded)

    def wait_until_ready(self, executor: Executor, timeout_sec: float = 10.0,
                         topics: Optional[Iterable[str]] = None) -> bool:
        """Spin ``executor`` until ``is_ready(topics)`` or the timeout.

        For zero loss from the very first message, a publisher should also see the match
        (``publisher.get_subscription_count()``) before it publishes.

        Args:
            executor: An executor that spins this node.
            timeout_sec: Longest wait [s] (wall time).
            topics: As for ``is_ready``.

        Returns:
            ``is_ready(topics)`` at the end.
        """
        names = self._names(topics)
        deadline = time.monotonic() + float(timeout_sec)
        while True:
            self.scan()
            if self.is_ready(names):
                return True
            if time.monotonic() >= deadline:
                return False
            executor.spin_once(timeout_sec=0.02)

    # -- shutdown

    def close(self) -> None:
        """Stop recording and finish the bag (summary, index, ``metadata.yaml``)."""
        for record in self._recorded.values():
            if record.subscription is not None:
                self.destroy_subscription(record.subscription)
                record.subscription = None
        for timer in self._own_timers:
            self.destroy_timer(timer)
        self._own_timers = []
        self._writer.close()

    def destroy_node(self) -> None:
        """Close the bag, then destroy the node."""
        if hasattr(self, '_writer'):
            self.close()
        super().destroy_node()


def record(node: Node, stop: StopFlag, duration: Optional[float] = None) -> None:
    """Spin ``node`` until ``stop`` is set, its context shuts down, or ``duration`` passed.

    Args:
        node: The recorder.
        stop: Checked at least every 0.1 s.
        duration: Longest time to record [s] (wall time); ``None``: no limit.
    """
    executor = SingleThreadedExecutor(context=node.context)
    executor.add_node(node)
    deadline = None if duration is None else time.monotonic() + float(duration)
    try:
        while not stop.is_set() and node.context.ok() and (
                deadline is None or time.monotonic() < deadline):
            executor.spin_once(timeout_sec=0.1)
    finally:
        executor.shutdown()


def run_recorder(*, args: Optional[Sequence[str]] = None, duration: Optional[float] = None,
                 on_start: Optional[Callable[[RecorderNode], None]] = None,
                 **node_kwargs: Any) -> None:
    """Record in a context of its own until SIGINT, SIGTERM or ``duration`` (``twmr record``).

    The signal handlers only set a flag, so the bag is closed outside any write.

    Args:
        args: Command line for ``rclpy.init`` (``--ros-args`` …); ``None``: ``sys.argv``.
        duration: Stop after this wall time [s]; ``None``: until a signal.
        on_start: Called with the node once it exists (to learn ``bag_path``).
        **node_kwargs: ``RecorderNode`` arguments.

    Raises:
        TwmrError: Bad parameters or output directory.
    """
    context = Context()
    rclpy.init(args=list(args) if args is not None else None, context=context,
               signal_handler_options=SignalHandlerOptions.NO)
    stop = StopFlag()
    previous = {s: signal.signal(s, stop) for s in (signal.SIGINT, signal.SIGTERM)}
    node: Optional[RecorderNode] = None
    try:
        node = RecorderNode(context=context, **node_kwargs)
        if on_start is not None:
            on_start(node)
        record(node, stop, duration)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        try:
            if node is not None:
                node.destroy_node()
        finally:
            rclpy.try_shutdown(context=context)
            for signum, handler in previous.items():
                signal.signal(signum, handler)


def main(args: Optional[Sequence[str]] = None) -> int:
    """Run the console script ``recorder_node`` (parameters: ``--ros-args -p NAME:=VALUE``).

    Args:
        args: Command line (``--ros-args`` …); ``None``: ``sys.argv``.

    Returns:
        The exit code: 0 after a normal end, SIGINT or SIGTERM; 1 for bad parameters.
    """
    return run_node(RecorderNode, args, run=record)


if __name__ == '__main__':
    sys.exit(main())
