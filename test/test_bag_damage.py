# Copyright 2026 twmr developers
# Licensed under the Apache License, Version 2.0 (see LICENSE).
"""Damaged bags read as far as they can be: what is skipped, what it cost, what is said.

Chunks whose CRC or lengths do not hold, a cut chunk, a damaged summary, a message that does
not deserialise, a ``metadata.yaml`` that does not parse or has a field of the wrong type, and
damaged sqlite3 and ROS 1 files.
"""
from __future__ import annotations

from pathlib import Path
import shutil
import struct

import pytest
from rosbags.typesys import get_typestore, Stores
import yaml

from twmr_sim.bag.reader import BagReader
from twmr_sim.bag.storage import skipped_by_topic
from twmr_sim.bag.writer import BagWriter, WriterOptions
from twmr_sim.errors import BagError

MESSAGES = 300
STORE = get_typestore(Stores.ROS2_JAZZY)
RECORD = struct.Struct('<BQ')


def cdr(text: str) -> bytes:
    return bytes(STORE.serialize_cdr(STORE.types['std_msgs/msg/String'](data=text),
                                     'std_msgs/msg/String'))


def write_bag(path: Path) -> Path:
    """300 String messages, every third on /other, the rest on /chatter; chunks of 4 KiB."""
    with BagWriter(path, WriterOptions(chunk_size=4096)) as writer:
        chatter = writer.add_topic('/chatter', 'std_msgs/msg/String')
        other = writer.add_topic('/other', 'std_msgs/msg/String')
        for i in range(MESSAGES):
            writer.write(other if i % 3 == 0 else chatter, 1_000_000_000 + i * 1_000_000,
                         cdr(f'message {i:05d}'))
    return path


def chunks(data: bytes) -> list:
    """``(start, end)`` of each top-level chunk record."""
    found, position = [], 8
    while position + RECORD.size <= len(data):
        opcode, length = RECORD.unpack_from(data, position)
        end = position + RECORD.size + length
        if opcode == 0x06:
            found.append((position, end))
        position = end
    return found


def texts(reader: BagReader) -> list:
    return [msg.data for _, msg in reader.deserialized()]


@pytest.fixture
def bag(tmp_path) -> Path:
    return write_bag(tmp_path / 'bag')


def test_a_chunk_failing_its_crc_is_skipped_and_its_messages_counted_per_topic(bag):
    file = bag / 'bag_0.mcap'
    data = bytearray(file.read_bytes())
    start, end = chunks(bytes(data))[2]
    data[start + 200:start + 264] = bytes(64)
    file.write_bytes(bytes(data))
    reader = BagReader(bag)
    assert reader.recovered_files == ()  # the summary is sound: read through it
    read = texts(reader)
    [skipped] = reader.skipped_records
    assert skipped.offset == start and 'chunk checksum mismatch' in skipped.reason
    lost = skipped_by_topic(reader.skipped_records)
    assert sum(lost.values()) == MESSAGES - len(read) and set(lost) == {'/chatter', '/other'}
    everything = [f'message {i:05d}' for i in range(MESSAGES)]
    assert read == [t for t in everything if t in read]  # the rest, in order
    assert 'skipped 1 damaged record(s), losing /chatter' in reader.warning
    assert '\n' not in reader.warning


def test_a_cut_chunk_keeps_its_complete_messages_and_says_the_rest_is_lost(bag):
    file = bag / 'bag_0.mcap'
    data = file.read_bytes()
    start, end = chunks(data)[2]
    file.write_bytes(data[:(start + end) // 2])
    reader = BagReader(bag)
    assert reader.recovered_files == (file,)
    read = texts(reader)
    assert read == [f'message {i:05d}' for i in range(len(read))]
    [skipped] = reader.skipped_records
    assert skipped.offset == start and 'chunk cut by the end of the file' in skipped.reason
    assert skipped.lost == ()  # what the rest held is not known
    assert 'of unknown content' in reader.warning


def test_a_damaged_summary_is_read_around_by_scanning(bag):
    file = bag / 'bag_0.mcap'
    data = bytearray(file.read_bytes())
    summary_start = struct.unpack_from('<Q', data, len(data) - 8 - 29 + 9)[0]
    data[summary_start + 1:summary_start + 9] = struct.pack('<Q', 2**62)  # a record length
    file.write_bytes(bytes(data))
    reader = BagReader(bag)
    assert reader.recovered_files == (file,)
    assert texts(reader) == [f'message {i:05d}' for i in range(MESSAGES)]
    [skipped] = reader.skipped_records
    assert skipped.offset == summary_start and 'summary unreadable' in skipped.reason


def test_a_message_that_does_not_deserialise_is_skipped(tmp_path):
    with BagWriter(tmp_path / 'bag') as writer:
        chatter = writer.add_topic('/chatter', 'std_msgs/msg/String')
        for i in range(5):
            writer.write(chatter, 1_000 + i, b'\x00\x01\x00\x00\xff\xff\xff\x7f' if i == 2
                         else cdr(f'{i}'))
    reader = BagReader(tmp_path / 'bag')
    assert texts(reader) == ['0', '1', '3', '4']
    assert skipped_by_topic(reader.skipped_records) == {'/chatter': 1}
    assert texts(reader) == ['0', '1', '3', '4']  # read again: counted once
    assert len(reader.skipped_records) == 1


def test_a_rosbag2_bag_with_its_zstd_chunk_damaged(fixtures_dir, tmp_path):
    bag = tmp_path / 'talker'
    shutil.copytree(fixtures_dir / 'talker', bag)
    data = bytearray((bag / 'talker.mcap').read_bytes())
    data[2000:2016] = bytes(16)
    (bag / 'talker.mcap').write_bytes(bytes(data))
    reader = BagReader(bag)
    assert list(reader.messages()) == []
    assert skipped_by_topic(reader.skipped_records) == {'/rosout': 10, '/topic': 10}
    assert 'zstd chunk does not decompress' in reader.warning


@pytest.mark.parametrize('mangle, what', [
    (lambda text: text.replace('version: 9', 'version: [9'), 'not valid YAML'),
    (lambda text: text.replace('version: 9', 'version: nine'),
     "version: expected an integer from 1 to 9, got 'nine'"),
    (lambda text: text.replace('relative_file_paths:\n  - bag_0.mcap',
                               'relative_file_paths: 5'),
     'relative_file_paths: expected a list of file names, got 5'),
    (lambda text: text.replace('    type: std_msgs/msg/String', '    type: 17', 1),
     'topics_with_message_count[0]: expected topic_metadata with a name and a type'),
])
def test_metadata_yaml_that_does_not_parse_is_set_aside(bag, mangle, what):
    metadata = bag / 'metadata.yaml'
    text = metadata.read_text()
    assert mangle(text) != text
    metadata.write_text(mangle(text))
    reader = BagReader(bag)
    assert reader.metadata_version is None
    assert texts(reader) == [f'message {i:05d}' for i in range(MESSAGES)]
    assert what in reader.metadata_warning
    assert reader.warning.endswith('read the storage files alone instead')
    assert set(reader.topics) == {'/chatter', '/other'}


def test_unusable_metadata_and_unusable_files_give_one_error_naming_both(bag):
    (bag / 'metadata.yaml').write_text(yaml.safe_dump({'rosbag2_bagfile_information': []}))
    (bag / 'bag_0.mcap').write_bytes(b'\x89MCAP0\r\n' + bytes(20))
    with pytest.raises(BagError) as caught:
        BagReader(bag)
    message = str(caught.value)
    assert 'bag_0.mcap' in message and 'no rosbag2_bagfile_information mapping' in message
    assert '\n' not in message


def test_a_damaged_sqlite3_file_is_one_error_naming_it(fixtures_dir, tmp_path):
    bag = tmp_path / 'cdr_test'
    shutil.copytree(fixtures_dir / 'sqlite3' / 'cdr_test', bag)
    file = bag / 'cdr_test_0.db3'
    data = bytearray(file.read_bytes())
    data[4096:8192] = b'\xa5' * 4096  # the second page
    file.write_bytes(bytes(data))
    with pytest.raises(BagError, match='cdr_test_0.db3: ') as caught:
        reader = BagReader(bag)
        list(reader.messages())
    assert '\n' not in str(caught.value)


def write_ros1_bag(path: Path, compression: str = '') -> Path:
    """300 String messages as ``write_bag`` does, in ROS 1 chunks of about 1 KiB."""
    from rosbags.rosbag1 import Writer

    writer = Writer(path)
    writer.chunk_threshold = 1024
    if compression:
        writer.set_compression(getattr(Writer.CompressionFormat, compression))
    with writer:
        chatter = writer.add_connection('/chatter', 'std_msgs/msg/String', typestore=STORE)
        other = writer.add_connection('/other', 'std_msgs/msg/String', typestore=STORE)
        for i in range(MESSAGES):
            writer.write(other if i % 3 == 0 else chatter, 1_000_000_000 + i * 1_000_000,
                         STORE.serialize_ros1(STORE.types['std_msgs/msg/String'](
                             data=f'message {i:05d}'), 'std_msgs/msg/String'))
    return path


@pytest.mark.parametrize('compression', ['', 'LZ4', 'BZ2'])
def test_a_damaged_ros1_chunk_is_skipped_and_counted_per_topic(tmp_path, compression):
    path = write_ros1_bag(tmp_path / 'robot.bag', compression)
    assert texts(BagReader(path)) == [f'message {i:05d}' for i in range(MESSAGES)]
    data = bytearray(path.read_bytes())
    middle = len(data) // 2
    data[middle:middle + 64] = bytes(64)
    path.write_bytes(bytes(data))
    reader = BagReader(path)
    read = texts(reader)
    assert 0 < len(read) < MESSAGES
    assert read == [t for t in (f'message {i:05d}' for i in range(MESSAGES)) if t in read]
    assert sum(skipped_by_topic(reader.skipped_records).values()) == MESSAGES - len(read)
    assert reader.warning.startswith('skipped ')


def test_a_cut_ros1_bag_is_one_error_naming_it(tmp_path):
    path = write_ros1_bag(tmp_path / 'cut.bag')
    path.write_bytes(path.read_bytes()[:-100])
    with pytest.raises(BagError, match=r'cut.bag: not a readable ROS 1 bag'):
        BagReader(path)


def test_play_of_a_bag_with_nothing_left_is_one_error(fixtures_dir, tmp_path, capsys):
    from twmr_sim.cli.main import main

    bag = tmp_path / 'talker'
    shutil.copytree(fixtures_dir / 'talker', bag)
    data = bytearray((bag / 'talker.mcap').read_bytes())
    data[2000:2016] = bytes(16)
    (bag / 'talker.mcap').write_bytes(bytes(data))
    assert main(['play', str(bag)]) == 2
    [line] = capsys.readouterr().err.strip().splitlines()
    assert line.startswith(f'twmr play: error: {bag}: nothing left to play (skipped 1 damaged')
