# Copyright 2026 twmr developers
# Licensed under the Apache License, Version 2.0 (see LICENSE).
"""``RecorderNode``: records ROS topics, serialized, into a rosbag2 bag (``BagWriter``).

Topics are subscribed once a publisher for them shows in the graph (checked at start and then
every ``discovery_period`` seconds of wall time), with the type that publisher announces and a
QoS that matches every publisher seen (``recorder.request_qos``): reliable with a keep-last
depth of ``queue_depth`` unless a publisher is best-effort, transient-local when every
publisher is (so a latched path is caught). The publishers' offered profiles and type hash go
into the bag's metadata. Each message is stamped with the node's clock when taken (simulation
time under ``use_sim_time``) and its bytes go straight to the writer; a callback also takes
whatever else is already queued on its subscription (up to ``queue_depth``), which keeps the
per-message cost of the single-threaded executor low.

Used in-process (the simulation adds it to its executor)::

    recorder = RecorderNode(output=run_dir / 'bag', context=context)
    executor.add_node(recorder)
    recorder.wait_until_ready(executor, timeout_sec=5.0)   # every topic subscribed, matched
    ...                                                     # run
    recorder.destroy_node()                                 # closes the bag

As a process: ``recorder_node --ros-args -p output:=DIR -p topics:="[odom, path]"``; SIGINT or
SIGTERM close the bag and exit with 0. The loss bound after SIGKILL is the writer's (see
``twmr_sim.bag.writer``): what was taken more than ``flush_period`` before the kill, or
before the last ``chunk_size`` bytes, is in the bag.
"""
from __future__ import annotations

from functools import partial
import datetime
from pathlib import Path
import signal
import sys
import time
from typing import Any, Callable, Iterable, Optional, Sequence

from rcl_interfaces.msg import ParameterType
import rclpy
from rclpy.clock import Clock, ClockType
from rclpy.context import Context
from rclpy.event_handler import SubscriptionEventCallbacks
from rclpy.exceptions import NameValidationException, ParameterException
from rclpy.executors import Executor, ExternalShutdownException, SingleThreadedExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.signals import SignalHandlerOptions
from rclpy.subscription import Subscription
from rclpy.topic_endpoint_info import TopicEndpointInfo
from rclpy.topic_or_service_is_hidden import topic_or_service_is_hidden
from rclpy.validate_topic_name import validate_topic_name

from twmr_sim.bag import one_line
from twmr_sim.bag.message_types import message_type, MissingMessageTypeError
from twmr_sim.bag.qos import qos_from_profile, request_qos
from twmr_sim.bag.writer import BagWriter, WriterOptions
from twmr_control.core.errors import ParameterError, TwmrError
from twmr_control.ros.node import descriptor, StopFlag

__all__ = ['DEFAULT_TOPICS', 'RecorderNode', 'main', 'run_recorder']

_descriptor = partial(descriptor, read_only=True)  # every parameter here is read-only


#: Topics recorded by default, resolved against the recorder's namespace.
DEFAULT_TOPICS = (
    'odom',
    'ground_truth',
    'joint_states',
    'reference',
    'path',
    'wheel_torques',
    'controller_node/state',
    'controller_node/active',
    '/clock',
    '/parameter_events',
    '/rosout',
)


def _type_hash(info: TopicEndpointInfo) -> str:
    text = str(getattr(info, 'topic_type_hash', ''))
    return text if text.startswith('RIHS') else ''



class _Recorded:
    """One recorded topic: its subscription and bag handle."""

    __slots__ = ('name', 'type', 'subscription', 'connection')

    def __init__(self, name: str, type_name: str, connection: Any) -> None:
        self.name = name
        self.type = type_name
        self.connection = connection
        self.subscription: Optional[Subscription] = None


class RecorderNode(Node):
    """Record topics into a rosbag2 bag directory.

    Constructor arguments are the defaults of the node's parameters; ``--ros-args -p`` and
    ``parameter_overrides`` win over them. Parameters (all read-only): ``output`` (bag
    directory, must not exist; ``''``: ``rosbag2_<date>-<time>`` in the working directory),
    ``topics`` (string array; empty: ``DEFAULT_TOPICS``), ``all_topics`` (bool),
    ``max_bag_size`` [bytes], ``max_bag_duration`` [s], ``flush_period`` [s], ``chunk_size``
    [bytes], ``queue_depth`` [messages], ``discovery_period`` [s].

    Args:
        topics: Topics to record (relative names resolve in the node's namespace).
        all_topics: Record every topic with a publisher, including those that appear later
            (hidden topics excepted).
        output: Bag directory to create.
        node_name: The node's name.
        writer_options: Chunk size, flush period and split defaults.
        queue_depth: Subscription history depth [messages].
        discovery_period: Graph re-scan period [s] (wall time).
        **node_kwargs: Passed to ``rclpy.node.Node`` (``context``, ``namespace``,
            ``parameter_overrides``, …).

    Raises:
        ParameterError: A parameter is out of range.
        BagError: The output directory exists or cannot be created.
    """

    def __init__(self, topics: Optional[Sequence[str]] = None, all_topics: bool = False,
                 output: 'Optional[str | Path]' = None, *, node_name: str = 'recorder',
                 writer_options: Optional[WriterOptions] = None, queue_depth: int = 1000,
                 discovery_period: float = 0.5, qos_event_warnings: bool = True,
                 **node_kwargs: Any) -> None:
        super().__init__(node_name, **node_kwargs)
        # Without rclpy's default QoS-event handlers (see twmr_control.ros.node.TwmrNode): the
        # in-process simulation, whose endpoints are known to match, records faster.
        self._event_callbacks = None if qos_event_warnings else SubscriptionEventCallbacks(
            use_default_callbacks=False)
        try:
            self._configure(topics, all_topics, output, writer_options or WriterOptions(),
                            queue_depth, discovery_period)
        except (ParameterException, NameValidationException) as exc:
            name = self.get_name()
            self._abandon()
            raise ParameterError(f'{name}: {one_line(exc)}') from None
        except BaseException:
            self._abandon()
            raise

    def _abandon(self) -> None:
        """Undo a construction that failed half-way."""
        writer = getattr(self, '_writer', None)
        if writer is not None:
            writer.close()
        super().destroy_node()

    def _configure(self, topics: Optional[Sequence[str]], all_topics: bool,
                   output: 'Optional[str | Path]', options: WriterOptions, queue_depth: int,
                   discovery_period: float) -> None:
        self._recorded: dict[str, _Recorded] = {}
        self._ignored: set[str] = set()
        self._own_timers: list[Any] = []
        string, string_array = ParameterType.PARAMETER_STRING, \
            ParameterType.PARAMETER_STRING_ARRAY
        boolean, integer, double = ParameterType.PARAMETER_BOOL, \
            ParameterType.PARAMETER_INTEGER, ParameterType.PARAMETER_DOUBLE
        output_value = self.declare_parameter('output', str(output or ''), _descriptor(
            'Bag directory to create (must not exist); empty: rosbag2_<date>-<time>', string)
        ).value
        topic_values = self.declare_parameter(
            'topics', list(topics) if topics else Parameter.Type.STRING_ARRAY, _descriptor(
                'Topics to record; empty: the default list', string_array)).value
        all_value = self.declare_parameter('all_topics', bool(all_topics), _descriptor(
            'Record every topic with a publisher, also those appearing later', boolean)).value
        size = self.declare_parameter('max_bag_size', int(options.max_bag_size), _descriptor(
            'Split to a new .mcap file at this size [bytes]; 0: never', integer,
            int_range=(0, 2**62))).value
        duration = self.declare_parameter(
            'max_bag_duration', float(options.max_bag_duration), _descriptor(
                'Split to a new .mcap file after this much message time [s]; 0: never',
                double, float_range=(0.0, 1e9))).value
        flush = self.declare_parameter('flush_period', float(options.flush_period), _descriptor(
            'Longest time a received message stays unwritten [s]', double,
            float_range=(0.001, 3600.0))).value
        chunk = self.declare_parameter('chunk_size', int(options.chunk_size), _descriptor(
            'Write a chunk when it reaches this size [bytes]', integer,
            int_range=(1024, 2**20))).value
        depth = self.declare_parameter('queue_depth', int(queue_depth), _descriptor(
            'Subscription history depth [messages]', integer, int_range=(1, 1_000_000))).value
        period = self.declare_parameter('discovery_period', float(discovery_period),
                                        _descriptor('Graph re-scan period [s]', double,
                                                    float_range=(0.01, 60.0))).value
        self.writer_options = WriterOptions(chunk_size=chunk, flush_period=flush,
                                            max_bag_size=size, max_bag_duration=duration)
        self.all_topics = bool(all_value)
        self.queue_depth = int(depth)
        requested = [t for t in (topic_values or []) if t] or list(DEFAULT_TOPICS)
        for name in requested:
            validate_topic_name(name)
        #: Full names of the topics to record (empty when recording all topics).
        self.wanted_topics: tuple[str, ...] = () if self.all_topics else tuple(
            dict.fromkeys(self.resolve_topic_name(t) for t in requested))
        self.bag_path = Path(output_value) if output_value else Path.cwd() / (
            'rosbag2_' + datetime.datetime.now().strftime('%Y_%m_%d-%H_%M_%S'))
        self._writer = BagWriter(self.bag_path, self.writer_options)
        self._writer.open()
        steady = Clock(clock_type=ClockType.STEADY_TIME)
        self._own_timers = [
            self.create_timer(float(period), self.scan, clock=steady),
            self.create_timer(self.writer_options.flush_period / 4.0,
                              self._writer.flush_if_due, clock=steady),
        ]
        self.scan()

    # -- discovery

    @property
    def writer(self) -> BagWriter:
        """The bag writer (closed once the node is closed)."""
        return self._writer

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
        """Look at the graph now and subscribe to new topics; returns their names."""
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
        record = _Recorded(name, type_name, connection)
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
        """Spin ``executor`` until ``is_ready(topics)`` or the timeout [s]; returns it.

        For zero loss from the very first message, a publisher should also see the match
        (``publisher.get_subscription_count()``) before it publishes.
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



def run_recorder(*, args: Optional[Sequence[str]] = None, duration: Optional[float] = None,
                 on_start: Optional[Callable[[RecorderNode], None]] = None,
                 **node_kwargs: Any) -> int:
    """Run a ``RecorderNode`` in its own context until SIGINT/SIGTERM or ``duration`` [s].

    The signal handlers only set a flag, so the bag is closed outside any write.

    Args:
        args: Command line for ``rclpy.init`` (``--ros-args`` …); ``None``: ``sys.argv``.
        duration: Stop after this wall time [s]; ``None``: until a signal.
        on_start: Called with the node once it exists (to learn ``bag_path``).
        **node_kwargs: ``RecorderNode`` arguments.

    Returns:
        0.

    Raises:
        TwmrError: Bad parameters or output directory.
    """
    context = Context()
    rclpy.init(args=list(args) if args is not None else None, context=context,
               signal_handler_options=SignalHandlerOptions.NO)
    stop = StopFlag()
    previous = {s: signal.signal(s, stop) for s in (signal.SIGINT, signal.SIGTERM)}
    node: Optional[RecorderNode] = None
    executor: Optional[SingleThreadedExecutor] = None
    try:
        node = RecorderNode(context=context, **node_kwargs)
        if on_start is not None:
            on_start(node)
        executor = SingleThreadedExecutor(context=context)
        executor.add_node(node)
        deadline = None if duration is None else time.monotonic() + float(duration)
        while not stop.requested and context.ok() and (
                deadline is None or time.monotonic() < deadline):
            executor.spin_once(timeout_sec=0.1)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        try:
            if executor is not None:
                executor.shutdown()
            if node is not None:
                node.destroy_node()
        finally:
            rclpy.try_shutdown(context=context)
            for signum, handler in previous.items():
                signal.signal(signum, handler)
    return 0


def main(args: Optional[Sequence[str]] = None) -> int:
    """Console script ``recorder_node``: parameters via ``--ros-args -p NAME:=VALUE``."""
    try:
        return run_recorder(args=args)
    except TwmrError as exc:
        print(f'recorder_node: error: {exc}', file=sys.stderr)
        return 2


if __name__ == '__main__':
    sys.exit(main())
