# Copyright 2026 twmr developers
# Licensed under the Apache License, Version 2.0 (see LICENSE).
"""One ``.mcap`` file of a bag being written: rosbags' MCAP storage with rosbag2's naming.

What rosbags' ``McapWriter`` leaves out: a file name of the caller's choice (rosbag2's
``NAME_<index>.mcap``), a chunk closed and flushed by size or by age, the channel metadata
rosbag2 writes (offered QoS and type hash), and each chunk's CRC (rosbags writes 0, "none"),
by which a reader tells a damaged chunk from a sound one. No rclpy.
"""
from __future__ import annotations

from collections import defaultdict
from importlib.metadata import version as package_version
from io import BytesIO
from pathlib import Path
import struct
import time
import zlib

from rosbags.interfaces import Connection, ConnectionExtRosbag2
from rosbags.rosbag2.storage_mcap import (
    Channel,
    McapWriter,
    PendingChunk,
    write_channel,
    write_record,
    write_string,
)

__all__ = ['MAX_TIME', 'NO_HASH', 'McapFileWriter']

#: Largest timestamp [ns]: the start time of a file or chunk that holds no message yet.
MAX_TIME = 2**63 - 1
#: rosbags.rosbag2.Writer insists on a type hash; this stands in where none is known and is
#: replaced by '' in everything written.
NO_HASH = 'RIHS01_' + '0' * 64
_MESSAGE_HEADER = struct.Struct('<BQHIQQ')
# A chunk record: opcode, length, start and end time, uncompressed size, then the CRC.
_CHUNK_CRC_AT = 1 + 8 + 3 * 8
_CRC = struct.Struct('<I')
_OP_MESSAGE = 0x05


class McapFileWriter(McapWriter):
    """rosbags' MCAP storage with a chosen file name, chunk size and flush period.

    Args:
        path: The ``.mcap`` file to create; it must not exist.
        chunk_size: Close and flush the open chunk at this size [bytes].
        flush_period: Close and flush the open chunk when its oldest message is this old [s].
    """

    # This sets McapWriter's attributes itself and reuses its chunk, index and summary code:
    # tied to rosbags 0.11 (setup.py pins ~=0.11.9), which the tests cover.

    def __init__(self, path: Path, chunk_size: int, flush_period: float) -> None:
        # Same start of file as McapWriter.__init__, which would name the file after the
        # directory instead of rosbag2's NAME_<index>.mcap.
        self.path = path
        self.bio = path.open('xb')
        self.bio.write(b'\x89MCAP\x30\r\n')
        header = BytesIO()
        write_string(header, 'ros2')
        write_string(header, f'twmr (rosbags {package_version("rosbags")})')
        write_record(self.bio, 0x01, header)
        self.schemas = []
        self.channels = []
        self.chunks = []
        self.chunk = PendingChunk(MAX_TIME, 0, BytesIO(), defaultdict(list))
        self.compression = ''
        self.compressor = bytes
        self.message_start_time = MAX_TIME
        self.message_end_time = 0
        self.channel_stats = {}
        self.chunk_size = chunk_size
        self.flush_period = flush_period
        self.pending_since = 0.0
        self.bio.flush()

    @property
    def size(self) -> int:
        """Bytes written to the file plus bytes of the open chunk."""
        return self.bio.tell() + self.chunk.bio.tell()

    def add_connection(self, connection: Connection, offered_qos_profiles: str) -> None:
        """Add a channel with rosbag2's channel metadata (offered QoS and type hash)."""
        metadata = BytesIO()
        digest = '' if connection.digest == NO_HASH else connection.digest
        for key, value in (('offered_qos_profiles', offered_qos_profiles),
                           ('topic_type_hash', digest)):
            write_string(metadata, key)
            write_string(metadata, value)
        ext = connection.ext
        assert isinstance(ext, ConnectionExtRosbag2)
        self.channels.append(Channel(connection.id, connection.msgtype, connection.topic,
                                     ext.serialization_format, metadata.getvalue()))
        self.channel_stats[connection.id] = 0
        write_channel(self.chunk.bio, self.channels[-1], self.schemas)

    def write(self, connection: Connection, timestamp: int, data: 'bytes | memoryview') -> None:
        """Append one message record to the open chunk; flush the chunk if full or due."""
        # One write call per record, so that an exception between two statements (a
        # KeyboardInterrupt) cannot leave half a record in the chunk.
        chunk = self.chunk
        channel_id = connection.id
        sequence = self.channel_stats[channel_id]
        if not chunk.msgs:
            self.pending_since = time.monotonic()
        offset = chunk.bio.tell()
        chunk.bio.write(_MESSAGE_HEADER.pack(
            _OP_MESSAGE, 22 + len(data), channel_id, sequence & 0xFFFFFFFF, timestamp,
            timestamp) + bytes(data))
        chunk.msgs[channel_id].append((timestamp, offset))
        self.channel_stats[channel_id] = sequence + 1
        if timestamp < chunk.message_start_time:
            chunk.message_start_time = timestamp
        if timestamp > chunk.message_end_time:
            chunk.message_end_time = timestamp
        if timestamp < self.message_start_time:
            self.message_start_time = timestamp
        if timestamp > self.message_end_time:
            self.message_end_time = timestamp
        if chunk.bio.tell() >= self.chunk_size \
                or time.monotonic() - self.pending_since >= self.flush_period:
            self.flush()

    def close_chunk(self) -> None:
        """Write the open chunk (rosbags' ``close_chunk``), then its CRC into its header."""
        crc = zlib.crc32(self.chunk.bio.getbuffer())
        start = self.bio.tell()
        super().close_chunk()
        end = self.bio.tell()
        self.bio.seek(start + _CHUNK_CRC_AT)
        self.bio.write(_CRC.pack(crc))
        self.bio.seek(end)

    def flush(self) -> None:
        """Close the open chunk if it holds a message; hand the file's bytes to the OS."""
        if self.chunk.msgs:
            self.close_chunk()
        self.bio.flush()

    def flush_if_due(self) -> None:
        """Flush if the open chunk's oldest message is ``flush_period`` old."""
        if self.chunk.msgs and time.monotonic() - self.pending_since >= self.flush_period:
            self.flush()
