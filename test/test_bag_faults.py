# Copyright 2026 twmr developers
# Licensed under the Apache License, Version 2.0 (see LICENSE).
"""Bad bags: the reader raises BagError naming the file; ``twmr play`` exits 2 in one line."""
from __future__ import annotations

import os
from pathlib import Path
import shutil
import subprocess
import sys

import pytest
from rclpy.serialization import serialize_message
from std_msgs.msg import String
import yaml

from twmr_sim.bag.qos import parse_offered_qos
from twmr_sim.bag.reader import BagReader
from twmr_sim.bag.writer import BagWriter, WriterOptions
from twmr_sim.cli import main as cli
from twmr_sim.errors import BagError

PROJECT_ROOT = Path(__file__).resolve().parents[1]
MESSAGES = 300


def write_bag(path, count=MESSAGES, chunk_size=4096):
    """Write ``count`` String messages on /chatter, 1 ms apart, in several chunks."""
    with BagWriter(path, WriterOptions(chunk_size=chunk_size)) as writer:
        chatter = writer.add_topic('/chatter', 'std_msgs/msg/String')
        for i in range(count):
            writer.write(chatter, 1_000_000_000 + i * 1_000_000,
                         serialize_message(String(data=f'message {i:05d}')))
    return path


def cut(source, target, keep):
    data = Path(source).read_bytes()
    size = int(len(data) * keep) if isinstance(keep, float) else keep
    Path(target).write_bytes(data[:size])
    return Path(target)


# --- bags that cannot be read -------------------------------------------------------------


def make_missing(tmp_path):
    return tmp_path / 'no_such_bag', 'does not exist'


def make_empty_directory(tmp_path):
    (tmp_path / 'empty_dir').mkdir()
    (tmp_path / 'empty_dir' / 'notes.txt').write_text('not a bag')
    return tmp_path / 'empty_dir', 'no metadata.yaml and no .mcap, .db3 or .bag file'


def make_empty_bag(tmp_path):
    with BagWriter(tmp_path / 'empty_bag') as writer:
        writer.add_topic('/chatter', 'std_msgs/msg/String')
    return tmp_path / 'empty_bag', 'bag is empty'


def make_unreadable_truncation(tmp_path):
    bag = write_bag(tmp_path / 'source')
    return cut(bag / 'source_0.mcap', tmp_path / 'stub.mcap', 200), 'nothing readable'


def make_zero_byte_mcap(tmp_path):
    (tmp_path / 'zero.mcap').write_bytes(b'')
    return tmp_path / 'zero.mcap', 'file is empty'


def make_not_mcap(tmp_path):
    (tmp_path / 'fake.mcap').write_bytes(b'SQLite format 3\x00' + bytes(100))
    return tmp_path / 'fake.mcap', 'not an MCAP file'


def make_missing_listed_file(tmp_path):
    bag = write_bag(tmp_path / 'lost_file')
    (bag / 'lost_file_0.mcap').unlink()
    return bag, 'lost_file_0.mcap, which is missing'


def make_bad_yaml(tmp_path):
    """metadata.yaml that does not parse, over an MCAP file that is unusable too."""
    bag = write_bag(tmp_path / 'bad_yaml')
    (bag / 'metadata.yaml').write_text('rosbag2_bagfile_information: [unclosed\n')
    cut(bag / 'bad_yaml_0.mcap', bag / 'bad_yaml_0.mcap', 200)
    return bag, 'not valid YAML'


def make_future_version(tmp_path):
    bag = write_bag(tmp_path / 'future')
    metadata = yaml.safe_load((bag / 'metadata.yaml').read_text())
    metadata['rosbag2_bagfile_information']['version'] = 10
    (bag / 'metadata.yaml').write_text(yaml.safe_dump(metadata))
    return bag, 'unsupported metadata version 10'


def make_unsupported_storage(tmp_path):
    bag = write_bag(tmp_path / 'rosbag_v2')
    metadata = yaml.safe_load((bag / 'metadata.yaml').read_text())
    metadata['rosbag2_bagfile_information']['storage_identifier'] = 'rosbag_v2'
    (bag / 'metadata.yaml').write_text(yaml.safe_dump(metadata))
    return bag, "storage 'rosbag_v2' is not supported (expected mcap or sqlite3)"


def make_sqlite_bag_of_mcap_files(tmp_path):
    bag = write_bag(tmp_path / 'sqlite')
    metadata = yaml.safe_load((bag / 'metadata.yaml').read_text())
    metadata['rosbag2_bagfile_information']['storage_identifier'] = 'sqlite3'
    (bag / 'metadata.yaml').write_text(yaml.safe_dump(metadata))
    return bag, 'sqlite_0.mcap: not an SQLite 3 database (bad magic bytes)'


def make_not_sqlite(tmp_path):
    (tmp_path / 'bag.db3').write_bytes(b'x')
    return tmp_path / 'bag.db3', 'not an SQLite 3 database'


def make_not_ros1(tmp_path):
    (tmp_path / 'old.bag').write_bytes(b'#ROSBAG V1.2\n' + bytes(100))
    return tmp_path / 'old.bag', 'not a ROS 1 bag (expected #ROSBAG V2.0)'


def make_wrong_suffix(tmp_path):
    (tmp_path / 'bag.txt').write_bytes(b'x')
    return tmp_path / 'bag.txt', 'expected a bag directory, or an .mcap, .db3 or ROS 1 .bag file'


FAULTS = [make_missing, make_empty_directory, make_empty_bag, make_unreadable_truncation,
          make_zero_byte_mcap, make_not_mcap, make_missing_listed_file, make_bad_yaml,
          make_future_version, make_unsupported_storage, make_sqlite_bag_of_mcap_files,
          make_not_sqlite, make_not_ros1, make_wrong_suffix]


@pytest.mark.parametrize('make', FAULTS, ids=lambda f: f.__name__[5:])
def test_reader_raises_bag_error_naming_the_file(tmp_path, make):
    path, what = make(tmp_path)
    with pytest.raises(BagError) as caught:
        BagReader(path)
    message = str(caught.value)
    assert what in message
    assert path.name in message
    assert '\n' not in message


@pytest.mark.parametrize('make', FAULTS, ids=lambda f: f.__name__[5:])
def test_cli_play_fails_in_one_line(tmp_path, make, capsys):
    path, what = make(tmp_path)
    assert cli.main(['play', str(path)]) == 2
    captured = capsys.readouterr()
    lines = captured.err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith('twmr play: error: ')
    assert what in lines[0] and 'Traceback' not in captured.err


def test_cli_play_nonexistent_as_a_process():
    env = dict(os.environ)
    env['PYTHONPATH'] = os.pathsep.join(
        [str(PROJECT_ROOT)] + [p for p in env.get('PYTHONPATH', '').split(os.pathsep) if p])
    done = subprocess.run([sys.executable, '-m', 'twmr_sim.cli.main', 'play', '/nonexistent'],
                          cwd=PROJECT_ROOT, env=env, capture_output=True, text=True,
                          timeout=60)
    assert done.returncode == 2
    assert done.stderr.strip().splitlines() == [
        'twmr play: error: /nonexistent: no such bag (file or directory does not exist)']


@pytest.mark.parametrize('argv, what', [
    (['--rate', '-1'], 'rate: expected a value > 0, got -1'),
    (['--remap', 'chatter'], 'OLD:=NEW'),
    (['--topics', '/nope'], 'topic(s) not in the bag: /nope'),
])
def test_cli_play_rejects_bad_options(tmp_path, capsys, argv, what):
    bag = write_bag(tmp_path / 'ok', count=3)
    assert cli.main(['play', str(bag), *argv]) == 2
    err = capsys.readouterr().err
    assert len(err.strip().splitlines()) == 1 and what in err


def test_cli_record_refuses_existing_output(tmp_path, capsys):
    assert cli.main(['record', '--out', str(tmp_path), '--duration', '1']) == 2
    assert 'exists already' in capsys.readouterr().err


# --- what can still be read ---------------------------------------------------------------


def test_truncated_mcap_reads_complete_chunks(tmp_path):
    bag = write_bag(tmp_path / 'recorded')
    assert BagReader(bag).message_count == MESSAGES
    lone = cut(bag / 'recorded_0.mcap', tmp_path / 'half.mcap', 0.5)
    reader = BagReader(lone)
    assert reader.recovered_files == (lone,)
    count = reader.message_count
    assert 0 < count < MESSAGES
    texts = [m.data for m in reader.messages()]
    assert len(texts) == count
    assert texts == [serialize_message(String(data=f'message {i:05d}')) for i in range(count)]
    # Message-level recovery: the first message not read did not fit before the cut.
    first_lost = serialize_message(String(data=f'message {count:05d}'))
    assert first_lost not in lone.read_bytes()


def test_bag_directory_with_cut_file_and_metadata(tmp_path):
    bag = write_bag(tmp_path / 'damaged')
    cut(bag / 'damaged_0.mcap', bag / 'damaged_0.mcap', 0.7)
    reader = BagReader(bag)
    assert reader.metadata_version == 9
    assert reader.recovered_files == (bag / 'damaged_0.mcap',)
    assert 0 < reader.topics['/chatter'].message_count < MESSAGES


def test_killed_recording_without_metadata_is_read(tmp_path):
    bag = tmp_path / 'aborted'
    writer = BagWriter(bag, WriterOptions(chunk_size=4096))
    writer.open()
    chatter = writer.add_topic('/chatter', 'std_msgs/msg/String')
    for i in range(MESSAGES):
        writer.write(chatter, 1_000 + i, serialize_message(String(data=f'{i}')))
    writer.abort()  # what a crash leaves: no summary, no metadata.yaml
    assert not (bag / 'metadata.yaml').exists()
    reader = BagReader(bag)
    assert reader.metadata_version is None
    assert reader.message_count == MESSAGES  # abort() flushed the open chunk


def test_required_topics_are_named_when_missing(tmp_path):
    reader = BagReader(write_bag(tmp_path / 'topics', count=3))
    assert reader.require_topics(['chatter']) == ['/chatter']
    with pytest.raises(BagError, match=r'topics: topic\(s\) not in the bag: /odom, /path '
                                       r'\(the bag has: /chatter\)'):
        reader.require_topics(['/chatter', '/odom', '/path'])
    with pytest.raises(BagError, match='/odom'):
        list(reader.messages(['/odom']))


def test_fixture_bags_open_in_place(fixtures_dir):
    seek = BagReader(fixtures_dir / 'test_bag_for_seek')
    assert seek.metadata_version == 6
    assert seek.topics['topic1'].type == 'test_msgs/msg/BasicTypes'  # was test_msgs/BasicTypes
    assert seek.topics['topic1'].offered_qos == ()  # '' in the metadata
    talker = BagReader(fixtures_dir / 'talker')
    assert talker.metadata_version == 4 and talker.message_count == 20
    assert talker.topics['/rosout'].offered_qos[0].lifespan.sec == 10
    cdr = BagReader(fixtures_dir / 'cdr_test')
    assert {t.name: t.message_count for t in cdr.topics.values()} == {
        '/array_topic': 4, '/test_topic': 3}


def test_bad_offered_qos_is_a_bag_error():
    with pytest.raises(BagError, match='offered_qos_profiles'):
        parse_offered_qos('- history: [unclosed', 'metadata.yaml: topic /x')
    with pytest.raises(BagError, match='sequence'):
        parse_offered_qos('just text', 'metadata.yaml: topic /x')
    assert parse_offered_qos('') == () and parse_offered_qos(None) == ()


def test_split_bag_order_is_numeric(tmp_path):
    bag = tmp_path / 'many'
    with BagWriter(bag, WriterOptions(chunk_size=1024, max_bag_size=4096)) as writer:
        chatter = writer.add_topic('/chatter', 'std_msgs/msg/String')
        for i in range(1000):
            writer.write(chatter, 1_000 + i, serialize_message(String(data=f'{i}')))
    assert len(writer.files) > 10
    (bag / 'metadata.yaml').unlink()  # read by file names only
    reader = BagReader(bag)
    assert [f.name for f in reader.files] == [f'many_{i}.mcap' for i in range(len(reader.files))]
    assert [m.log_time_ns for m in reader.messages()] == [1_000 + i for i in range(1000)]
    shutil.rmtree(bag)
