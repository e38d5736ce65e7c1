# Copyright 2026 twmr developers
# Licensed under the Apache License, Version 2.0 (see LICENSE).
"""The recorder: in-process and as a process, clean shutdown, SIGKILL, splitting, metadata."""
from __future__ import annotations

import os
from pathlib import Path
import re
import signal
import subprocess
import sys
import time

from builtin_interfaces.msg import Time
from geometry_msgs.msg import PoseStamped
from mcap_ros2.reader import read_ros2_messages
from nav_msgs.msg import Odometry
from nav_msgs.msg import Path as PathMsg
import pytest
import rclpy
from rclpy.executors import SingleThreadedExecutor
from rclpy.parameter import Parameter
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from rclpy.serialization import serialize_message
from rosbags.highlevel import AnyReader
from rosbags.interfaces import (
    Qos,
    QosDurability,
    QosHistory,
    QosLiveliness,
    QosReliability,
    QosTime,
)
from rosbags.typesys import get_typestore, Stores
from rosgraph_msgs.msg import Clock
from std_msgs.msg import Float64MultiArray, String

from twmr_control.core.errors import ParameterError
from twmr_sim.bag.message_types import deserialize
from twmr_sim.bag.metadata import load_metadata
from twmr_sim.bag.qos import qos_yaml, request_qos
from twmr_sim.bag.reader import BagReader
from twmr_sim.bag.recorder import DEFAULT_TOPICS
from twmr_sim.bag.recorder_node import RecorderNode
from twmr_sim.bag.writer import BagWriter, WriterOptions
from twmr_sim.errors import BagError

PROJECT_ROOT = Path(__file__).resolve().parents[1]
DEADLINE_S = 20.0


def spin_until(executor, predicate, timeout=DEADLINE_S):
    """Spin until ``predicate()`` holds; False if it still does not after ``timeout`` [s]."""
    deadline = time.monotonic() + timeout
    while not predicate():
        if time.monotonic() > deadline:
            return False
        executor.spin_once(timeout_sec=0.02)
    return True


def wait_for(predicate, timeout=DEADLINE_S):
    """Poll ``predicate()`` (no executor) until it holds or ``timeout`` [s] passed."""
    deadline = time.monotonic() + timeout
    while not predicate():
        if time.monotonic() > deadline:
            return False
        time.sleep(0.02)
    return True


def readable_count(bag, topic):
    """Messages of ``topic`` readable now in a (possibly unfinished) bag; 0 if none yet."""
    try:
        return BagReader(bag, allow_empty=True).topics.get(topic).message_count
    except (BagError, AttributeError):
        return 0


def qos(reliability, durability):
    forever = QosTime(9223372036, 854775807)
    return Qos(QosHistory.UNKNOWN, 0, reliability, durability, forever, forever,
               QosLiveliness.AUTOMATIC, forever, False)


# --- pure parts ---------------------------------------------------------------------------


@pytest.mark.parametrize('offered, expected', [
    ([], (True, False)),
    ([qos(QosReliability.RELIABLE, QosDurability.VOLATILE)], (True, False)),
    ([qos(QosReliability.RELIABLE, QosDurability.TRANSIENT_LOCAL)], (True, True)),
    ([qos(QosReliability.BEST_EFFORT, QosDurability.VOLATILE)], (False, False)),
    ([qos(QosReliability.RELIABLE, QosDurability.TRANSIENT_LOCAL),
      qos(QosReliability.BEST_EFFORT, QosDurability.VOLATILE)], (False, False)),
])
def test_request_qos_matches_every_publisher(offered, expected):
    choice = request_qos(offered, depth=1000)
    assert (choice.reliable, choice.transient_local) == expected
    assert choice.depth == 1000


def test_qos_yaml_is_rosbag2_version_9_form():
    text = qos_yaml([qos(QosReliability.RELIABLE, QosDurability.TRANSIENT_LOCAL)])
    assert text.startswith('- history: unknown\n  depth: 0\n')
    assert 'reliability: reliable\n' in text and 'durability: transient_local\n' in text
    assert qos_yaml([]) == ''


@pytest.mark.parametrize('kwargs, match', [
    ({'chunk_size': 10}, 'chunk_size'),
    ({'chunk_size': 1.5}, 'chunk_size'),
    ({'flush_period': 0.0}, 'flush_period'),
    ({'flush_period': float('nan')}, 'flush_period'),
    ({'max_bag_size': 100}, 'max_bag_size'),
    ({'max_bag_duration': -1.0}, 'max_bag_duration'),
])
def test_writer_options_reject_bad_values(kwargs, match):
    with pytest.raises(ParameterError, match=match):
        WriterOptions(**kwargs)


def test_writer_refuses_existing_directory(tmp_path):
    with pytest.raises(BagError, match='exists already'):
        BagWriter(tmp_path)


def test_writer_bag_reads_back_with_rosbags_and_mcap(tmp_path):
    bag = tmp_path / 'written'
    with BagWriter(bag, WriterOptions(chunk_size=4096)) as writer:
        chatter = writer.add_topic('/chatter', 'std_msgs/msg/String')
        for i in range(100):
            writer.write(chatter, 1_000_000_000 + i * 1000, serialize_message(String(data=f'{i}')))
    with AnyReader([bag], default_typestore=get_typestore(Stores.ROS2_JAZZY)) as reader:
        texts = [reader.deserialize(raw, c.msgtype).data for c, _, raw in reader.messages()]
    assert texts == [f'{i}' for i in range(100)]
    decoded = [m.ros_msg.data for m in read_ros2_messages(str(bag / 'written_0.mcap'))]
    assert decoded == texts


# --- in-process recording -----------------------------------------------------------------


def test_recorder_in_process_records_every_message(ros_context, tmp_path):
    bag = tmp_path / 'run'
    sim = rclpy.create_node('sim', context=ros_context, enable_rosout=False)
    odom_pub = sim.create_publisher(Odometry, 'odom', 1000)
    torque_pub = sim.create_publisher(Float64MultiArray, 'wheel_torques', 1000)
    latched = QoSProfile(depth=1, durability=DurabilityPolicy.TRANSIENT_LOCAL)
    path_pub = sim.create_publisher(PathMsg, 'path', latched)
    path_pub.publish(PathMsg(poses=[PoseStamped(), PoseStamped()]))  # before the recorder
    executor = SingleThreadedExecutor(context=ros_context)
    recorder = RecorderNode(output=bag, context=ros_context,
                            writer_options=WriterOptions(flush_period=0.2))
    n_odom, n_torque = 400, 300
    try:
        executor.add_node(sim)
        executor.add_node(recorder)
        assert recorder.wait_until_ready(executor, DEADLINE_S, ['odom', 'wheel_torques', 'path'])
        assert spin_until(executor, lambda: odom_pub.get_subscription_count() >= 1
                          and torque_pub.get_subscription_count() >= 1)
        for i in range(max(n_odom, n_torque)):
            if i < n_odom:
                odom = Odometry()
                odom.pose.pose.position.x = float(i)
                odom_pub.publish(odom)
            if i < n_torque:
                torque_pub.publish(Float64MultiArray(data=[float(i), -float(i)]))
            if i % 50 == 0:
                executor.spin_once(timeout_sec=0.0)
        expected = {'/odom': n_odom, '/wheel_torques': n_torque, '/path': 1}

        def all_recorded():
            counts = recorder.received_counts()
            return all(counts.get(t, 0) >= n for t, n in expected.items())

        assert spin_until(executor, all_recorded), recorder.received_counts()
    finally:
        executor.shutdown()
        recorder.destroy_node()
        sim.destroy_node()
    counts = recorder.received_counts()
    assert {t: counts[t] for t in expected} == expected
    assert set(DEFAULT_TOPICS) >= {'odom', 'path', 'wheel_torques', '/clock'}

    metadata = load_metadata(bag)
    assert metadata['version'] == 9
    assert metadata['storage_identifier'] == 'mcap'
    assert metadata['relative_file_paths'] == ['run_0.mcap']
    topics = {t['topic_metadata']['name']: t for t in metadata['topics_with_message_count']}
    assert {name: topics[name]['message_count'] for name in expected} == expected
    path_qos = topics['/path']['topic_metadata']['offered_qos_profiles']
    assert path_qos[0]['durability'] == 'transient_local'
    assert path_qos[0]['reliability'] == 'reliable'
    odom_meta = topics['/odom']['topic_metadata']
    assert odom_meta['type'] == 'nav_msgs/msg/Odometry'
    assert re.fullmatch(r'RIHS01_[0-9a-f]{64}', odom_meta['type_description_hash'])
    assert metadata['message_count'] == sum(t['message_count'] for t in topics.values())

    # Independent reader 1: rosbags.
    store = get_typestore(Stores.ROS2_JAZZY)
    with AnyReader([bag], default_typestore=store) as reader:
        odom_x, torques, times = [], [], []
        for connection, timestamp, raw in reader.messages():
            times.append(timestamp)
            if connection.topic == '/odom':
                odom_x.append(reader.deserialize(raw, connection.msgtype).pose.pose.position.x)
            elif connection.topic == '/wheel_torques':
                torques.append(list(reader.deserialize(raw, connection.msgtype).data))
    assert odom_x == [float(i) for i in range(n_odom)]
    assert torques == [[float(i), -float(i)] for i in range(n_torque)]
    assert times == sorted(times) and times[-1] > times[0]

    # Independent reader 2: mcap + mcap_ros2.
    decoded = {}
    for message in read_ros2_messages(str(bag / 'run_0.mcap')):
        decoded.setdefault(message.channel.topic, []).append(message.ros_msg)
    assert len(decoded['/odom']) == n_odom and len(decoded['/wheel_torques']) == n_torque
    assert len(decoded['/path']) == 1 and len(decoded['/path'][0].poses) == 2

    # The project's reader agrees and receive times increase.
    ours = BagReader(bag)
    assert {t: ours.topics[t].message_count for t in expected} == expected
    stamps = [m.log_time_ns for m in ours.messages(['/odom'])]
    assert all(b >= a for a, b in zip(stamps, stamps[1:], strict=False)) and stamps[-1] > stamps[0]


def test_recorder_splits_by_size(ros_context, tmp_path):
    bag = tmp_path / 'split'
    sim = rclpy.create_node('sim_split', context=ros_context, enable_rosout=False)
    odom_pub = sim.create_publisher(Odometry, 'odom', 1000)
    executor = SingleThreadedExecutor(context=ros_context)
    recorder = RecorderNode(['odom'], output=bag, context=ros_context,
                            writer_options=WriterOptions(chunk_size=4096, max_bag_size=16384))
    count = 300
    try:
        executor.add_node(sim)
        executor.add_node(recorder)
        assert recorder.wait_until_ready(executor, DEADLINE_S)
        assert spin_until(executor, lambda: odom_pub.get_subscription_count() >= 1)
        for i in range(count):
            odom = Odometry()
            odom.twist.twist.linear.x = float(i)
            odom_pub.publish(odom)
        assert spin_until(executor, lambda: recorder.received_counts()['/odom'] >= count)
    finally:
        executor.shutdown()
        recorder.destroy_node()
        sim.destroy_node()
    metadata = load_metadata(bag)
    names = metadata['relative_file_paths']
    assert len(names) >= 4
    assert names == [f'split_{i}.mcap' for i in range(len(names))]
    assert [f['path'] for f in metadata['files']] == names
    assert sum(f['message_count'] for f in metadata['files']) == count
    assert all((bag / name).is_file() for name in names)
    reader = BagReader(bag)
    speeds = [deserialize(m.data, m.type).twist.twist.linear.x for m in reader.messages()]
    assert speeds == [float(i) for i in range(count)]
    with AnyReader([bag], default_typestore=get_typestore(Stores.ROS2_JAZZY)) as other:
        assert sum(1 for _ in other.messages()) == count


def test_recorder_stamps_with_sim_time(ros_context, tmp_path):
    bag = tmp_path / 'sim_time'
    sim = rclpy.create_node('sim_clock', context=ros_context, enable_rosout=False)
    clock_pub = sim.create_publisher(Clock, '/clock', 10)
    odom_pub = sim.create_publisher(Odometry, 'odom', 10)
    executor = SingleThreadedExecutor(context=ros_context)
    recorder = RecorderNode(['odom'], output=bag, context=ros_context,
                            parameter_overrides=[Parameter('use_sim_time', value=True)])
    try:
        executor.add_node(sim)
        executor.add_node(recorder)
        assert recorder.wait_until_ready(executor, DEADLINE_S)
        assert spin_until(executor, lambda: clock_pub.get_subscription_count() >= 1
                          and odom_pub.get_subscription_count() >= 1)
        clock_pub.publish(Clock(clock=Time(sec=1234, nanosec=5)))
        assert spin_until(executor, lambda: recorder.get_clock().now().nanoseconds
                          == 1234 * 10**9 + 5)
        odom_pub.publish(Odometry())
        assert spin_until(executor, lambda: recorder.received_counts()['/odom'] == 1)
    finally:
        executor.shutdown()
        recorder.destroy_node()
        sim.destroy_node()
    [message] = list(BagReader(bag).messages(['/odom']))
    assert message.log_time_ns == 1234 * 10**9 + 5


def test_cli_record_runs_for_a_duration(tmp_path, capsys):
    from twmr_sim.cli import main as cli

    bag = tmp_path / 'cli'
    assert cli.main(['record', '--out', str(bag), '--topics', 'chatter', '--duration', '0.3',
                     '--flush-period', '0.1']) == 0
    assert f'recorded 0 messages to {bag}' in capsys.readouterr().out
    assert load_metadata(bag)['version'] == 9


def test_recorder_rejects_bad_parameters(ros_context, tmp_path):
    with pytest.raises(ParameterError, match='flush_period'):
        RecorderNode(output=tmp_path / 'x', context=ros_context,
                     parameter_overrides=[Parameter('flush_period', value=-1.0)])
    assert not (tmp_path / 'x').exists()


# --- as a separate process ----------------------------------------------------------------


def start_recorder(output, *parameters):
    env = dict(os.environ)
    env['PYTHONPATH'] = os.pathsep.join(
        [str(PROJECT_ROOT)] + [p for p in env.get('PYTHONPATH', '').split(os.pathsep) if p])
    command = [sys.executable, '-m', 'twmr_sim.bag.recorder_node', '--ros-args',
               '-p', f'output:={output}', '-p', 'topics:=[chatter]',
               '-p', 'discovery_period:=0.1']
    for parameter in parameters:
        command += ['-p', parameter]
    return subprocess.Popen(command, env=env, cwd=PROJECT_ROOT, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)


def own_shm_segments(pid):
    """List the Fast DDS shared-memory segments of process ``pid`` (not port segments)."""
    try:
        maps = Path(f'/proc/{pid}/maps').read_text()
    except OSError:
        return set()
    return {Path(p) for p in re.findall(r'(/dev/shm/fastrtps_[0-9a-f]{16})\s*$', maps, re.M)}


def stop_process(process):
    if process.poll() is None:
        process.send_signal(signal.SIGINT)
        try:
            process.wait(timeout=DEADLINE_S)
        except subprocess.TimeoutExpired:
            process.kill()
            process.wait()


def test_recorder_process_sigint_closes_complete_bag(ros_context, tmp_path):
    bag = tmp_path / 'process'
    node = rclpy.create_node('talker', context=ros_context, enable_rosout=False)
    publisher = node.create_publisher(String, 'chatter', 1000)
    process = start_recorder(bag, 'flush_period:=0.1')
    count = 500
    try:
        assert wait_for(lambda: publisher.get_subscription_count() >= 1
                        or process.poll() is not None)
        assert process.poll() is None, process.communicate()
        for i in range(count):
            publisher.publish(String(data=f'message {i}'))
        # The recorder flushes every 0.1 s, so the unfinished bag shows what it has.
        assert wait_for(lambda: readable_count(bag, '/chatter') >= count)
        process.send_signal(signal.SIGINT)
        assert process.wait(timeout=DEADLINE_S) == 0, process.communicate()
    finally:
        stop_process(process)
        node.destroy_node()
    reader = BagReader(bag)
    assert reader.metadata_version == 9 and not reader.recovered_files
    assert reader.topics['/chatter'].message_count == count
    texts = [deserialize(m.data, m.type).data for m in reader.messages(['/chatter'])]
    assert texts == [f'message {i}' for i in range(count)]
    assert load_metadata(bag)['message_count'] == reader.message_count


def test_recorder_process_sigkill_loses_at_most_the_open_chunk(ros_context, tmp_path):
    bag = tmp_path / 'killed'
    chunk_size = 4096
    node = rclpy.create_node('talker_killed', context=ros_context, enable_rosout=False)
    publisher = node.create_publisher(String, 'chatter', 1000)
    process = start_recorder(bag, f'chunk_size:={chunk_size}', 'flush_period:=0.3')
    segments = set()
    try:
        assert wait_for(lambda: publisher.get_subscription_count() >= 1
                        or process.poll() is not None)
        assert process.poll() is None, process.communicate()
        segments = own_shm_segments(process.pid)
        # Time bound: 40 small messages fill no chunk; only the 0.3 s flush writes them.
        first = 40
        for i in range(first):
            publisher.publish(String(data=f'early {i}'))
        assert wait_for(lambda: readable_count(bag, '/chatter') == first)
        # Size bound: every full chunk is on disk before the flush period runs out.
        payload = 'x' * 200
        later = 400
        for i in range(later):
            publisher.publish(String(data=f'{i:04d}{payload}'))
        record = 9 + 22 + len(serialize_message(String(data=f'0000{payload}')))
        bound = chunk_size // record + 1
        published = first + later
        assert wait_for(lambda: readable_count(bag, '/chatter') >= published - bound)
        process.kill()
        process.wait(timeout=DEADLINE_S)
    finally:
        stop_process(process)
        node.destroy_node()
        for segment in segments:  # SIGKILL leaves the process's own segments behind
            for path in (segment, segment.with_name(segment.name + '_el')):
                path.unlink(missing_ok=True)
    assert not (bag / 'metadata.yaml').exists()
    reader = BagReader(bag)
    assert reader.recovered_files == (bag / 'killed_0.mcap',)
    assert reader.topics['/chatter'].message_count >= published - bound
    texts = [deserialize(m.data, m.type).data for m in reader.messages(['/chatter'])]
    assert texts[:first] == [f'early {i}' for i in range(first)]
    assert texts[first:] == [f'{i:04d}{payload}' for i in range(len(texts) - first)]


def test_recorder_process_reports_bad_output_in_one_line(tmp_path):
    process = start_recorder(tmp_path)  # exists already
    _, stderr = process.communicate(timeout=DEADLINE_S)
    assert process.returncode == 1  # every node executable's code for bad parameters
    lines = stderr.strip().splitlines()
    assert len(lines) == 1 and 'exists already' in lines[0] and str(tmp_path) in lines[0]


def test_all_topics_records_a_best_effort_publisher(ros_context, tmp_path):
    bag = tmp_path / 'best_effort'
    sim = rclpy.create_node('sim_be', context=ros_context, enable_rosout=False)
    sensor = QoSProfile(depth=100, reliability=ReliabilityPolicy.BEST_EFFORT)
    publisher = sim.create_publisher(Odometry, 'ground_truth', sensor)
    executor = SingleThreadedExecutor(context=ros_context)
    recorder = RecorderNode(output=bag, all_topics=True, context=ros_context)
    try:
        executor.add_node(sim)
        executor.add_node(recorder)
        assert recorder.wait_until_ready(executor, DEADLINE_S, ['ground_truth'])
        assert spin_until(executor, lambda: publisher.get_subscription_count() >= 1)
        for _ in range(10):
            publisher.publish(Odometry())
        assert spin_until(executor, lambda: recorder.received_counts()['/ground_truth'] == 10)
    finally:
        executor.shutdown()
        recorder.destroy_node()
        sim.destroy_node()
    info = BagReader(bag).topics['/ground_truth']
    assert info.message_count == 10
    assert info.offered_qos[0].reliability == QosReliability.BEST_EFFORT
