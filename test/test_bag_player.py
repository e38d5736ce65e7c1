# Copyright 2026 twmr developers
# Licensed under the Apache License, Version 2.0 (see LICENSE).
"""The player: rosbag2's own bags and ours, timing, rate, clock, offset, remap, loop, split."""
from __future__ import annotations

from dataclasses import fields, MISSING
import os
from pathlib import Path
import signal
import statistics
import subprocess
import sys
import threading
import time

from nav_msgs.msg import Odometry
import numpy as np
import pytest
import rclpy
from rclpy.executors import SingleThreadedExecutor
from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.serialization import deserialize_message, serialize_message
from rosbags.interfaces import (
    Qos,
    QosDurability,
    QosHistory,
    QosLiveliness,
    QosReliability,
    QosTime,
)
from rosgraph_msgs.msg import Clock
from std_msgs.msg import String

from twmr_control.core.errors import ParameterError
from twmr_sim.bag.message_types import message_type
from twmr_sim.bag.player import (
    DEFAULT_CLOCK_HZ,
    parse_remaps,
    playback_origin,
    playback_qos,
    PlayOptions,
    schedule,
    Timeline,
)
from twmr_sim.bag.player_node import play_bag, PlayerNode
from twmr_sim.bag.reader import BagMessage, BagReader
from twmr_sim.bag.recorder_node import RecorderNode
from twmr_sim.bag.writer import BagWriter, WriterOptions
from twmr_sim.cli import bag as bag_cli
from twmr_sim.errors import BagError

DEADLINE_S = 20.0
MEDIAN_TOLERANCE_S = 0.005
MAX_TOLERANCE_S = 0.015


class Collector:
    """A subscriber node that keeps ``(receive time [s], bytes)`` per topic.

    The receive time is the middleware's (``received_timestamp``, system clock), so the
    executor's own latency does not enter the timing checks.
    """

    def __init__(self, context, topics, qos=1000):
        self.node = rclpy.create_node('collector', context=context, enable_rosout=False)
        self.received = {name: [] for name in topics}
        for name, type_name in topics.items():
            self.node.create_subscription(
                message_type(type_name), name, self._callback(name), qos, raw=True)
        self.executor = SingleThreadedExecutor(context=context)
        self.executor.add_node(self.node)

    def _callback(self, name):
        store = self.received[name]
        return lambda data, info: store.append((info['received_timestamp'] * 1e-9, data))

    def play(self, bag, options, done=None, **kwargs):
        """Play in a thread while spinning here; then wait until ``done()`` (bounded)."""
        result = {}

        def run():
            try:
                result['stats'] = play_bag(bag, options, context=self.node.context,
                                           freeze_gc=True, **kwargs)
            except BaseException as exc:  # handed to the test thread
                result['error'] = exc

        thread = threading.Thread(target=run, name='player')
        # Player and collector share this interpreter: hand the GIL over within 0.1 ms
        # rather than Python's 5 ms, so that the collector's callbacks do not hold back a
        # message the player has due (a player of its own process has no such neighbour).
        switch_interval = sys.getswitchinterval()
        sys.setswitchinterval(1e-4)
        thread.start()
        try:
            while thread.is_alive():
                self.executor.spin_once(timeout_sec=0.05)
                if done is not None and kwargs.get('stop') is not None and done():
                    kwargs['stop'].set()
        finally:
            thread.join()
            sys.setswitchinterval(switch_interval)
        if 'error' in result:
            raise result['error']
        if done is not None:
            self.spin_until(done)
        return result['stats']

    def spin_until(self, predicate, timeout=DEADLINE_S):
        deadline = time.monotonic() + timeout
        while not predicate() and time.monotonic() < deadline:
            self.executor.spin_once(timeout_sec=0.02)
        return predicate()

    def close(self):
        self.executor.shutdown()
        self.node.destroy_node()


@pytest.fixture
def collector_factory(ros_context):
    made = []

    def make(topics, qos=1000):
        made.append(Collector(ros_context, topics, qos))
        return made[-1]

    yield make
    for collector in made:
        collector.close()


def bag_messages(reader, topic):
    return list(reader.messages([topic]))


def timing_errors(received, expected, rate):
    """|receive interval - bag interval / rate| [s] for consecutive messages of one topic."""
    return [abs((b[0] - a[0]) - (mb.log_time_ns - ma.log_time_ns) * 1e-9 / rate)
            for a, b, ma, mb in zip(received, received[1:], expected, expected[1:],
                                       strict=False)]


def timing_within_tolerance(errors):
    """Median and worst timing error within the tolerances (errors pooled over topics)."""
    return bool(errors) and statistics.median(errors) < MEDIAN_TOLERANCE_S \
        and max(errors) < MAX_TOLERANCE_S


TIMING_ATTEMPTS = 3


@pytest.mark.parametrize('name, rate', [
    ('talker', 1.0), ('test_bag_for_seek', 1.0), ('cdr_test', 1.0), ('talker', 2.0),
    ('sqlite3/talker', 1.0), ('sqlite3/cdr_test', 1.0)])
def test_plays_rosbag2_bags_with_original_timing(fixtures_dir, collector_factory, name, rate):
    reader = BagReader(fixtures_dir / name)
    topics = {t.name: t.type for t in reader.topics.values() if t.message_count}
    collector = collector_factory(topics)
    expected = {topic: bag_messages(reader, topic) for topic in topics}

    def done():
        return all(len(collector.received[t]) >= len(expected[t]) for t in topics)

    # Every play must deliver every message in order. The timing is judged on the best of
    # up to three plays: on a 2-core machine shared with other CPU-bound work, the scheduler
    # alone can wake the player tens of ms late now and then (it does not on an idle one).
    attempts = []
    for _ in range(TIMING_ATTEMPTS):
        for received in collector.received.values():
            received.clear()
        stats = collector.play(reader, PlayOptions(rate=rate, wait_for_subscribers=1), done)
        assert stats.subscribers_matched and not stats.skipped
        assert stats.published == {t: len(m) for t, m in expected.items()}
        errors = []
        for topic in topics:
            want = {m.data for m in expected[topic]}
            # /rosout may also carry other nodes' logs: keep the bag's messages.
            got = [(t, d) for t, d in collector.received[topic] if d in want]
            assert [d for _, d in got] == [m.data for m in expected[topic]], topic
            errors += timing_errors(got, expected[topic], rate)
        span_error = abs(stats.wall_time_s - reader.duration_ns * 1e-9 / rate)
        attempts.append((max(errors), statistics.median(errors), span_error, stats))
        if timing_within_tolerance(errors) and span_error < MAX_TOLERANCE_S:
            break
    else:
        pytest.fail(f'timing out of tolerance in {TIMING_ATTEMPTS} plays '
                    '(max, median, span error [s]; player lateness [s]): '
                    + '; '.join(f'{a[0]:.4f}, {a[1]:.4f}, {a[2]:.4f}; {a[3].max_lateness_s:.4f}'
                                for a in attempts))


def test_plays_lone_mcap_file(fixtures_dir, collector_factory):
    reader = BagReader(fixtures_dir / 'cdr_test' / 'cdr_test_0.mcap')
    assert reader.metadata_version is None
    topics = {t.name: t.type for t in reader.topics.values()}
    collector = collector_factory(topics)
    expected = {topic: [m.data for m in bag_messages(reader, topic)] for topic in topics}
    stats = collector.play(reader, PlayOptions(wait_for_subscribers=1), lambda: all(
        len(collector.received[t]) >= len(expected[t]) for t in topics))
    assert stats.message_count == 7
    for topic in topics:
        assert [d for _, d in collector.received[topic]] == expected[topic]
    arrays = deserialize_message(collector.received['/array_topic'][0][1],
                                 message_type('test_msgs/msg/Arrays'))
    assert len(arrays.float64_values) == 3


def test_sqlite3_bags_play_the_messages_of_their_mcap_twins(fixtures_dir):
    for name in ('talker', 'cdr_test'):
        sqlite3, mcap = BagReader(fixtures_dir / 'sqlite3' / name), BagReader(fixtures_dir / name)
        assert sqlite3.storage == 'sqlite3'
        assert list(sqlite3.messages()) == list(mcap.messages())


def ros1_odometry(store, i):
    """A ROS 1 nav_msgs/Odometry at x = i (its Header has ROS 1's seq)."""
    types = store.types
    point = types['geometry_msgs/msg/Point'](x=float(i), y=0.0, z=0.0)
    quaternion = types['geometry_msgs/msg/Quaternion'](x=0.0, y=0.0, z=0.0, w=1.0)
    vector = types['geometry_msgs/msg/Vector3'](x=0.0, y=0.0, z=0.0)
    pose = types['geometry_msgs/msg/PoseWithCovariance'](
        pose=types['geometry_msgs/msg/Pose'](position=point, orientation=quaternion),
        covariance=np.zeros(36))
    twist = types['geometry_msgs/msg/TwistWithCovariance'](
        twist=types['geometry_msgs/msg/Twist'](linear=vector, angular=vector),
        covariance=np.zeros(36))
    header = types['std_msgs/msg/Header'](
        seq=i, stamp=types['builtin_interfaces/msg/Time'](sec=100 + i, nanosec=5),
        frame_id='odom')
    return types['nav_msgs/msg/Odometry'](header=header, child_frame_id='base', pose=pose,
                                          twist=twist)


def test_plays_a_ros1_bag_as_cdr(tmp_path, collector_factory):
    """A ROS 1 bag (rosbags' writer): its messages reach ROS 2 subscribers, Header without seq."""
    from rosbags.rosbag1 import Writer
    from rosbags.typesys import get_typestore, Stores

    store = get_typestore(Stores.ROS1_NOETIC)
    path = tmp_path / 'robot.bag'
    with Writer(path) as writer:
        odom = writer.add_connection('/odom', 'nav_msgs/msg/Odometry', typestore=store)
        chatter = writer.add_connection('/chatter', 'std_msgs/msg/String', typestore=store,
                                        latching=1)
        for i in range(10):
            writer.write(odom, 1_000_000_000 + i * 20_000_000,
                         store.serialize_ros1(ros1_odometry(store, i), 'nav_msgs/msg/Odometry'))
            writer.write(chatter, 1_000_000_000 + i * 20_000_000 + 1, store.serialize_ros1(
                store.types['std_msgs/msg/String'](data=f'hello {i}'), 'std_msgs/msg/String'))
    reader = BagReader(path)
    assert reader.storage == 'ros1' and reader.message_count == 20
    assert reader.topics['/chatter'].offered_qos[0].durability.name == 'TRANSIENT_LOCAL'
    collector = collector_factory({'/odom': 'nav_msgs/msg/Odometry',
                                   '/chatter': 'std_msgs/msg/String'})
    stats = collector.play(reader, PlayOptions(wait_for_subscribers=1), lambda: all(
        len(collector.received[t]) >= 10 for t in ('/odom', '/chatter')))
    assert stats.published == {'/odom': 10, '/chatter': 10}
    odometry = [deserialize_message(d, Odometry) for _, d in collector.received['/odom']]
    assert [o.pose.pose.position.x for o in odometry] == [float(i) for i in range(10)]
    assert [(o.header.stamp.sec, o.header.stamp.nanosec, o.header.frame_id, o.child_frame_id)
            for o in odometry] == [(100 + i, 5, 'odom', 'base') for i in range(10)]
    texts = [deserialize_message(d, String).data for _, d in collector.received['/chatter']]
    assert texts == [f'hello {i}' for i in range(10)]


def test_clock_follows_bag_time(fixtures_dir, collector_factory):
    reader = BagReader(fixtures_dir / 'test_bag_for_seek')
    collector = collector_factory({'topic1': 'test_msgs/msg/BasicTypes',
                                   '/clock': 'rosgraph_msgs/msg/Clock'})
    hz = 50.0
    stats = collector.play(reader, PlayOptions(clock_hz=hz, wait_for_subscribers=1),
                           lambda: len(collector.received['topic1']) >= 5)
    assert stats.published == {'topic1': 5}
    assert collector.spin_until(
        lambda: len(collector.received['/clock']) >= stats.clock_messages)
    clocks = [deserialize_message(d, Clock).clock for _, d in collector.received['/clock']]
    times = [c.sec * 10**9 + c.nanosec for c in clocks]
    assert len(times) == stats.clock_messages
    assert times == sorted(times)
    assert reader.start_time_ns <= times[0] and times[-1] <= reader.end_time_ns
    stamps = {m.log_time_ns for m in reader.messages()}
    assert stamps <= set(times)  # a /clock at each message
    ticks = len(times) - len(stamps)
    assert ticks == pytest.approx(reader.duration_ns * 1e-9 * hz, abs=2)


def test_start_offset_topic_filter_and_remap(fixtures_dir, collector_factory):
    reader = BagReader(fixtures_dir / 'test_bag_for_seek')
    collector = collector_factory({'/replayed': 'test_msgs/msg/BasicTypes'})
    options = PlayOptions(start_offset=0.25, topics=('/topic1',), remap=('topic1:=/replayed',),
                          wait_for_subscribers=1)
    stats = collector.play(reader, options, lambda: len(collector.received['/replayed']) >= 2)
    later = [m for m in reader.messages() if m.log_time_ns >= reader.start_time_ns + 250_000_000]
    assert [d for _, d in collector.received['/replayed']] == [m.data for m in later]
    assert stats.published == {'topic1': 2}
    # Timing is kept relative to the offset: the first message after 1.25 s is due at 0.05 s.
    assert stats.wall_time_s == pytest.approx(0.15, abs=0.03)


def test_loop_repeats_until_stopped(fixtures_dir, collector_factory):
    reader = BagReader(fixtures_dir / 'test_bag_for_seek')
    collector = collector_factory({'topic1': 'test_msgs/msg/BasicTypes'})
    stop = threading.Event()
    stats = collector.play(reader, PlayOptions(rate=8.0, loop=True, wait_for_subscribers=1),
                           lambda: len(collector.received['topic1']) >= 12, stop=stop)
    assert stats.stopped and stats.loops >= 3
    data = [d for _, d in collector.received['topic1']]
    one_pass = [m.data for m in reader.messages()]
    assert data[:10] == one_pass * 2


def test_split_bag_recorded_here_plays_fully(ros_context, tmp_path, collector_factory):
    bag = tmp_path / 'split'
    sim = rclpy.create_node('sim_for_split', context=ros_context, enable_rosout=False)
    publisher = sim.create_publisher(Odometry, 'odom', 1000)
    executor = SingleThreadedExecutor(context=ros_context)
    recorder = RecorderNode(['odom'], output=bag, context=ros_context,
                            writer_options=WriterOptions(chunk_size=4096, max_bag_size=8192))
    count = 120
    try:
        executor.add_node(sim)
        executor.add_node(recorder)
        assert recorder.wait_until_ready(executor, DEADLINE_S)
        deadline = time.monotonic() + DEADLINE_S
        while publisher.get_subscription_count() < 1 and time.monotonic() < deadline:
            executor.spin_once(timeout_sec=0.02)
        for i in range(count):
            odom = Odometry()
            odom.pose.pose.position.y = float(i)
            publisher.publish(odom)
            executor.spin_once(timeout_sec=0.0)
        while recorder.received_counts()['/odom'] < count and time.monotonic() < deadline:
            executor.spin_once(timeout_sec=0.02)
    finally:
        executor.shutdown()
        recorder.destroy_node()
        sim.destroy_node()
    reader = BagReader(bag)
    assert len(reader.files) >= 4 and reader.message_count == count
    collector = collector_factory({'/odom': 'nav_msgs/msg/Odometry'})
    stats = collector.play(reader, PlayOptions(wait_for_subscribers=1),
                           lambda: len(collector.received['/odom']) >= count)
    assert stats.published == {'/odom': count}
    ys = [deserialize_message(d, Odometry).pose.pose.position.y
          for _, d in collector.received['/odom']]
    assert ys == [float(i) for i in range(count)]


def test_topic_with_missing_type_is_skipped(ros_context, tmp_path, collector_factory, capfd):
    bag = tmp_path / 'mixed'
    with BagWriter(bag) as writer:
        ghost = writer.add_topic('/ghost', 'ghost_msgs/msg/Nothing')
        chatter = writer.add_topic('/chatter', 'std_msgs/msg/String')
        for i in range(5):
            writer.write(ghost, 1_000 + i * 1_000_000, b'\x00\x01\x00\x00')
            writer.write(chatter, 2_000 + i * 1_000_000, serialize_message(String(data=f'{i}')))
    collector = collector_factory({'/chatter': 'std_msgs/msg/String'})
    stats = collector.play(bag, PlayOptions(wait_for_subscribers=1),
                           lambda: len(collector.received['/chatter']) >= 5)
    assert stats.skipped == {'/ghost': 'ghost_msgs/msg/Nothing'}
    assert stats.published == {'/chatter': 5}
    texts = [deserialize_message(d, String).data for _, d in collector.received['/chatter']]
    assert texts == ['0', '1', '2', '3', '4']
    err = capfd.readouterr().err
    assert err.count('not playing topic /ghost: its type ghost_msgs/msg/Nothing') == 1


def test_player_node_parameters_override_arguments(ros_context, fixtures_dir):
    from rclpy.parameter import Parameter

    given = PlayOptions(rate=3.0, loop=True, start_offset=0.5, topics=('/topic',),
                        remap=(('/topic', '/renamed'),), clock_hz=10.0, wait_for_subscribers=2,
                        wait_timeout=1.5, default_depth=7, wait_for_all_acked=0.0)
    assert all(getattr(given, f.name) != f.default for f in fields(PlayOptions)
               if f.default is not MISSING)  # every option, as a default of its parameter
    node = PlayerNode(fixtures_dir / 'talker', given, context=ros_context)
    try:
        assert node.options == given
    finally:
        node.destroy_node()

    node = PlayerNode(fixtures_dir / 'talker', PlayOptions(rate=3.0), context=ros_context,
                      parameter_overrides=[Parameter('topics', value=['/topic']),
                                           Parameter('clock_hz', value=10.0)])
    try:
        assert node.options.rate == 3.0 and node.options.clock_hz == 10.0
        assert node.topics == ['/topic']
    finally:
        node.destroy_node()
    with pytest.raises(BagError, match='not in the bag: /nope'):
        PlayerNode(fixtures_dir / 'talker', PlayOptions(topics=('/nope',)), context=ros_context)


# --- pure parts ---------------------------------------------------------------------------


def test_timeline_and_schedule_with_clock_ticks():
    timeline = Timeline(origin_ns=10_000_000_000, rate=2.0)
    assert timeline.due(11_000_000_000) == pytest.approx(0.5)
    assert timeline.bag_time(0.5) == 11_000_000_000
    messages = [BagMessage('/a', 'std_msgs/msg/String', t, b'')
                for t in (9_000_000_000, 10_000_000_000, 10_200_000_000, 10_500_000_000)]
    items = list(schedule(messages, timeline, clock_hz=10.0))
    assert [i.message.log_time_ns for i in items if i.message] == [
        10_000_000_000, 10_200_000_000, 10_500_000_000]
    assert [i.due_s for i in items] == sorted(i.due_s for i in items)
    ticks = [i for i in items if i.message is None]
    assert [t.bag_ns for t in ticks] == [10_000_000_000, 10_200_000_000, 10_400_000_000]
    assert playback_origin(5, 2, 0.0) == 5
    assert playback_origin(5, 2, 1.5) == 2 + 1_500_000_000


def qos(reliability, durability, depth):
    zero = QosTime(0, 0)
    return Qos(QosHistory.KEEP_LAST, depth, reliability, durability, zero, zero,
               QosLiveliness.AUTOMATIC, zero, False)


def test_playback_qos_follows_recorded_offers():
    reliable, best = QosReliability.RELIABLE, QosReliability.BEST_EFFORT
    latched, volatile = QosDurability.TRANSIENT_LOCAL, QosDurability.VOLATILE
    assert playback_qos([], 100) == (True, False, 100, False)
    assert playback_qos([qos(reliable, latched, 4)], 100) == (True, True, 4, False)
    assert playback_qos([qos(best, volatile, 0)], 100) == (False, False, 100, False)
    assert playback_qos([qos(best, volatile, 5), qos(reliable, volatile, 7)], 100) == (
        True, False, 7, True)


@pytest.mark.parametrize('kwargs, match', [
    ({'rate': 0.0}, 'rate'), ({'rate': float('inf')}, 'rate'),
    ({'start_offset': -1.0}, 'start_offset'), ({'clock_hz': -5.0}, 'clock_hz'),
    ({'remap': ('a=b',)}, 'OLD:=NEW'), ({'remap': ('a:=b', 'a:=c')}, 'more than once'),
    ({'wait_for_subscribers': -1}, 'wait_for_subscribers'), ({'topics': 'abc'}, 'topics'),
])
def test_play_options_reject_bad_values(kwargs, match):
    with pytest.raises(ParameterError, match=match):
        PlayOptions(**kwargs)


def test_parse_remaps_and_cli_clock_default():
    assert parse_remaps(['/a:=/b', 'c:=d']) == (('/a', '/b'), ('c', 'd'))
    assert parse_remaps({'x': 'y'}) == (('x', 'y'),)
    assert bag_cli._DEFAULT_CLOCK_HZ == DEFAULT_CLOCK_HZ
    assert bag_cli._DEFAULT_ACK_WAIT_S == PlayOptions().wait_for_all_acked


def test_recorded_clock_gives_way_to_generated_clock(tmp_path, collector_factory):
    bag = tmp_path / 'with_clock'
    with BagWriter(bag) as writer:
        recorded_clock = writer.add_topic('/clock', 'rosgraph_msgs/msg/Clock')
        chatter = writer.add_topic('/chatter', 'std_msgs/msg/String')
        for i in range(3):
            stamp = 5_000_000_000 + i * 10_000_000
            writer.write(recorded_clock, stamp, serialize_message(Clock()))
            writer.write(chatter, stamp, serialize_message(String(data=f'{i}')))
    collector = collector_factory({'/chatter': 'std_msgs/msg/String',
                                   '/clock': 'rosgraph_msgs/msg/Clock'})
    stats = collector.play(bag, PlayOptions(clock_hz=100.0, wait_for_subscribers=1),
                           lambda: len(collector.received['/chatter']) >= 3)
    assert stats.published == {'/chatter': 3}
    assert collector.spin_until(lambda: len(collector.received['/clock']) >= stats.clock_messages)
    clocks = [deserialize_message(d, Clock).clock for _, d in collector.received['/clock']]
    assert all(c.sec == 5 for c in clocks)  # none of the recorded (zero) clocks


def test_player_process_bad_parameter_exits_1_in_one_line(fixtures_dir):
    root = Path(__file__).resolve().parents[1]
    env = dict(os.environ)
    env['PYTHONPATH'] = os.pathsep.join(
        [str(root)] + [p for p in env.get('PYTHONPATH', '').split(os.pathsep) if p])
    done = subprocess.run(
        [sys.executable, '-m', 'twmr_sim.bag.player_node', '--ros-args',
         '-p', f'bag:={fixtures_dir / "talker"}', '-p', 'rate:=0.0'],
        cwd=root, env=env, capture_output=True, text=True, timeout=DEADLINE_S)
    assert done.returncode == 1
    assert done.stderr.strip().splitlines() == ['error: player.rate: expected a value > 0, got 0']


PROJECT_ROOT = Path(__file__).resolve().parents[1]
BURST = 5000


def burst_bag(folder, count=BURST):
    """A bag of ``count`` messages 1 µs apart: 5 ms of bag time for BURST."""
    with BagWriter(folder) as writer:
        chatter = writer.add_topic('/chatter', 'std_msgs/msg/String')
        for i in range(count):
            writer.write(chatter, 1_000_000_000 + 1_000 * i,
                         serialize_message(String(data=f'{i}')))
    return folder


# A subscriber in a process of its own: reliable, KEEP_ALL (a reader of a burst must keep
# what it has not taken yet); prints "ready" once subscribed and "first" at the first
# message (and with "freeze", stops itself there: SIGSTOP, until a SIGCONT), then how many
# messages came and whether each came after the ones before (all of them, or none for the
# quiet time).
COUNTER = """
import os, signal, sys, time
import rclpy
from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
from std_msgs.msg import String
total, quiet_s, freeze = int(sys.argv[1]), float(sys.argv[2]), sys.argv[3:] == ['freeze']
rclpy.init()
node = rclpy.create_node('burst_counter', enable_rosout=False)
got = []
def take(message):
    if not got:
        print('first', flush=True)
        if freeze:
            os.kill(os.getpid(), signal.SIGSTOP)
    got.append(int(message.data))
node.create_subscription(String, '/chatter', take, QoSProfile(
    history=HistoryPolicy.KEEP_ALL, reliability=ReliabilityPolicy.RELIABLE))
print('ready', flush=True)
last = time.monotonic()
while len(got) < total and time.monotonic() - last < quiet_s:
    count = len(got)
    rclpy.spin_once(node, timeout_sec=0.05)
    if len(got) != count:
        last = time.monotonic()
print(len(got), got == sorted(set(got)), flush=True)
"""
COUNTER_TIMEOUT_S = 20.0


def start_counter(folder, total, quiet_s, *options):
    """Start COUNTER for ``total`` messages in a child process; return it once subscribed.

    With "freeze" the child talks UDP only (no Fast DDS shared memory): a process stopped
    mid-burst then holds no segment this process writes into.
    """
    env = os.environ.copy()  # ROS_DOMAIN_ID and localhost discovery from conftest
    if 'freeze' in options:
        env['FASTDDS_BUILTIN_TRANSPORTS'] = 'UDPv4'

    env['PYTHONPATH'] = os.pathsep.join([str(PROJECT_ROOT)] + [
        p for p in env.get('PYTHONPATH', '').split(os.pathsep) if p])
    counter = subprocess.Popen([sys.executable, '-c', COUNTER, str(total), str(quiet_s),
                                *options],
                               env=env, cwd=folder, stdout=subprocess.PIPE,
                               stderr=subprocess.PIPE, text=True)
    if counter.stdout.readline().strip() != 'ready':
        counter.kill()
        pytest.fail(f'the counting subscriber did not start: {counter.communicate()[1]}')
    return counter


def test_a_burst_replay_reaches_a_subscriber_in_another_process_whole(tmp_path, ros_context):
    """5000 messages due within 5 ms reach a reliable subscriber of another process, in order.

    Across processes the acknowledgements come back far slower than the burst is due: with
    the recorded depth (100) the publisher overwrote ~45 % of it, and without the wait at
    the end the subscriber missed the last few hundred (the publisher was gone before the
    repairs). KEEP_ALL and ``wait_for_all_acked`` deliver all 5000 (player_node).
    """
    bag = burst_bag(tmp_path / 'burst')
    counter = start_counter(tmp_path, BURST, COUNTER_TIMEOUT_S)
    try:
        stats = play_bag(bag, PlayOptions(wait_for_subscribers=1), context=ros_context)
        output, errors = counter.communicate(timeout=COUNTER_TIMEOUT_S + DEADLINE_S)
    finally:
        counter.kill()
        counter.wait()
    assert stats.subscribers_matched and stats.published == {'/chatter': BURST}
    assert stats.unacked_topics == 0 and stats.dropped == {}
    assert output.split() == ['first', str(BURST), 'True'], errors


def play_to_a_frozen_counter(folder, context, total, wait_for_all_acked, stop_after_s=None):
    """Play a burst to COUNTER, frozen (it stops itself) for 2 s at its first message.

    Args:
        folder: where the bag goes.
        context: the player's rclpy context.
        total: messages in the burst.
        wait_for_all_acked: the player's option.
        stop_after_s: set the player's stop signal this long after the freeze.

    Returns:
        The player's stats and what the counter printed after "first".
    """
    bag = burst_bag(folder / 'burst', total)
    counter = start_counter(folder, total, 5.0, 'freeze')
    result = {'frozen': False}
    stop = threading.Event()

    def freeze_and_thaw():
        if counter.stdout.readline().strip() == 'first':
            result['frozen'] = True
            if stop_after_s is not None:
                time.sleep(stop_after_s)
                stop.set()
            time.sleep(2.0 - (stop_after_s or 0.0))
            os.kill(counter.pid, signal.SIGCONT)
        result['rest'] = counter.stdout.read()

    thread = threading.Thread(target=freeze_and_thaw)
    thread.start()
    try:
        stats = play_bag(bag, PlayOptions(wait_for_subscribers=1,
                                          wait_for_all_acked=wait_for_all_acked),
                         context=context, stop=stop)
        thread.join(timeout=COUNTER_TIMEOUT_S + DEADLINE_S)
    finally:
        counter.kill()
        counter.wait()
        thread.join()
    assert result['frozen'], 'the counter never printed "first"'
    return stats, result['rest'].split()


def test_a_subscriber_frozen_mid_burst_still_gets_every_message(tmp_path, ros_context):
    """Frozen for 2 s, less than ``wait_for_all_acked`` (30 s): the player waits, loses none.

    The KEEP_ALL history fills with what the subscriber does not acknowledge, ``publish``
    blocks, and goes on once it answers again.
    """
    stats, printed = play_to_a_frozen_counter(tmp_path, ros_context, 4 * BURST,
                                              PlayOptions().wait_for_all_acked)
    assert stats.dropped == {} and stats.unacked_topics == 0
    assert stats.published == {'/chatter': 4 * BURST}
    assert printed == [str(4 * BURST), 'True'], stats


def test_a_subscriber_that_stops_answering_holds_the_replay_back_a_bounded_time(
        tmp_path, ros_context):
    """Frozen for 2 s, longer than ``wait_for_all_acked`` (0.5 s): messages are dropped.

    The first message that finds the history full is tried for 0.5 s and dropped; the
    topic is then stalled, its messages dropped at once but for a try every second, until
    one goes out again: playback goes on, and what went out arrives in order.
    """
    stats, printed = play_to_a_frozen_counter(tmp_path, ros_context, 4 * BURST, 0.5)
    dropped = stats.dropped.get('/chatter', 0)
    assert dropped >= 1 and stats.published['/chatter'] >= BURST  # one history went out
    assert stats.published['/chatter'] + dropped == 4 * BURST
    assert printed[-1] == 'True' and int(printed[0]) <= stats.published['/chatter']


def test_stop_ends_a_replay_held_back_by_a_frozen_subscriber(tmp_path, ros_context):
    """Stopped 0.5 s into a 2 s freeze: the held-back message is dropped, the player ends.

    At once, without the wait at the end (30 s).
    """
    stats, _ = play_to_a_frozen_counter(tmp_path, ros_context, 4 * BURST,
                                        PlayOptions().wait_for_all_acked, stop_after_s=0.5)
    assert stats.stopped and stats.dropped == {'/chatter': 1}
    assert stats.published['/chatter'] < 4 * BURST - 1 and stats.unacked_topics == 0


def test_a_burst_replay_reaches_a_reliable_subscriber_whole(tmp_path, collector_factory):
    """The same burst to a subscriber of this process (Fast DDS delivers it in-process)."""
    keep_all = QoSProfile(history=HistoryPolicy.KEEP_ALL,
                          reliability=ReliabilityPolicy.RELIABLE)
    collector = collector_factory({'/chatter': 'std_msgs/msg/String'}, keep_all)
    stats = collector.play(burst_bag(tmp_path / 'burst'), PlayOptions(wait_for_subscribers=1),
                           lambda: len(collector.received['/chatter']) >= BURST)
    received = [deserialize_message(d, String).data for _, d in collector.received['/chatter']]
    assert stats.published == {'/chatter': BURST}
    assert stats.unacked_topics == 0
    assert received == [f'{i}' for i in range(BURST)]

