# Copyright 2026 twmr developers
# Licensed under the Apache License, Version 2.0 (see LICENSE).
"""One ROS 1 ``.bag`` file read through rosbags' ``rosbag1.Reader``, messages as CDR.

rosbags opens the bag (format 2.0, indexed; type names as ROS 2 names them) and reads its
records; the messages are taken chunk by chunk, so that a damaged chunk is skipped rather than
the end of the bag. Each message is converted to CDR with the bag's own definitions
(``MessageTypes.ros1_to_cdr``), so a ROS 1 bag plays on ROS 2 and deserialises like a rosbag2
bag. A latched topic is offered as
reliable and transient local. The file is opened through a path whose reads never ask for
more bytes than the file has left, so a damaged length cannot make rosbags allocate for it.
No rclpy.
"""
from __future__ import annotations

import heapq
import io
import os
from pathlib import Path, PosixPath
import struct
from typing import Any, Iterator, Optional

from rosbags.interfaces import (
    Connection,
    ConnectionExtRosbag1,
    Qos,
    QosDurability,
    QosHistory,
    QosLiveliness,
    QosReliability,
    QosTime,
)
from rosbags.rosbag1 import Reader, ReaderError
from rosbags.rosbag1.reader import Header, read_bytes, read_uint32, RecordType

from twmr_sim.bag.message_types import MessageDataError, MessageTypes, MissingMessageTypeError
from twmr_sim.bag.storage import BagMessage, ChannelInfo, check_magic, one_line, SkippedRecord
from twmr_sim.errors import BagError

__all__ = ['ROS1_MAGIC', 'Ros1FileReader']

ROS1_MAGIC = b'#ROSBAG V2.0\n'
_INFINITE = QosTime(2147483647, 4294967295)
#: What rosbags' converter offers for a latched ROS 1 topic.
LATCHED = (Qos(QosHistory.UNKNOWN, 0, QosReliability.RELIABLE, QosDurability.TRANSIENT_LOCAL,
               _INFINITE, _INFINITE, QosLiveliness.AUTOMATIC, _INFINITE, False),)
# What a damaged bag makes rosbags' reader (or its decompressors) raise.
_DAMAGE = (ReaderError, OSError, RuntimeError, EOFError, struct.error, ValueError, KeyError,
           IndexError, TypeError, AssertionError, UnicodeDecodeError, OverflowError,
           MemoryError)


class _ClampedReader(io.BufferedReader):
    """A file whose ``read(n)`` never asks for more than what is left of the file."""

    def __init__(self, raw: io.FileIO) -> None:
        super().__init__(raw)
        self._size = os.fstat(raw.fileno()).st_size

    def read(self, size: Optional[int] = -1) -> bytes:
        if size is not None and size > 0:
            size = min(size, max(0, self._size - self.tell()))
            if size == 0:
                return b''
        return super().read(size)


class _ClampedPath(PosixPath):
    """A path that opens for reading as a ``_ClampedReader``."""

    def open(self, mode: str = 'r', *args: Any, **kwargs: Any) -> Any:
        if mode in ('rb', 'br'):
            return _ClampedReader(io.FileIO(self, 'rb'))
        return super().open(mode, *args, **kwargs)



class Ros1FileReader:
    """One ROS 1 bag file: connections, counts and time range; messages converted to CDR.

    Args:
        path: The file.
        types: The bag's message types; the file's definitions are added to it.

    Raises:
        BagError: The file cannot be opened, is empty, is not a ROS 1 bag (format 2.0), is
            not indexed, or is damaged.
    """

    def __init__(self, path: Path, types: MessageTypes) -> None:
        self.path = path
        self.truncated = False
        self.skipped: list[SkippedRecord] = []
        self._skipped_seen: set[tuple[object, ...]] = set()
        self._types = types
        check_magic(path, ROS1_MAGIC, 'a ROS 1 bag (expected #ROSBAG V2.0)')
        reader = Reader(_ClampedPath(path))
        try:
            reader.open()
        except _DAMAGE as exc:
            raise BagError(f'{path}: not a readable ROS 1 bag ({one_line(exc)})') from None
        try:
            self._connections = {c.id: c for c in reader.connections}
            start, end = reader.start_time, reader.end_time
            unindexed = self._unindexed(reader)
        finally:
            reader.close()
        for connection in self._connections.values():
            types.define(connection.msgtype, connection.msgdef)
        self.channels = {cid: self._channel(c) for cid, c in self._connections.items()}
        self.counts = {cid: c.msgcount for cid, c in self._connections.items()}
        for position, cid, listed, found in unindexed:
            topic = self.channels[cid].topic if cid in self.channels else ''
            self._skip(('index', position, cid), position,
                       f'the index of the chunk lists {found} of its {listed} messages on '
                       f'{topic or f"connection {cid}"}', ((topic, listed - found),))
        self.start_ns = start if self.message_count else 0
        self.end_ns = end - 1 if self.message_count else 0  # rosbags gives last + 1 ns

    @staticmethod
    def _unindexed(reader: Reader) -> list[tuple[int, int, int, int]]:
        """``(chunk position, connection id, messages listed, index entries)`` short of it.

        A chunk's info record gives its messages per connection; the index data records after
        it point to each. Where a damaged index holds fewer entries, the rest are lost.
        """
        found: dict[tuple[int, int], int] = {}
        for cid, entries in reader.indexes.items():
            for entry in entries:
                found[entry.chunk_pos, cid] = found.get((entry.chunk_pos, cid), 0) + 1
        return [(info.pos, cid, listed, found.get((info.pos, cid), 0))
                for info in reader.chunk_infos
                for cid, listed in info.connection_counts.items()
                if found.get((info.pos, cid), 0) < listed]

    @staticmethod
    def _channel(connection: Connection) -> ChannelInfo:
        ext = connection.ext
        latched = isinstance(ext, ConnectionExtRosbag1) and bool(ext.latching)
        return ChannelInfo(connection.topic, connection.msgtype, 'ros1',
                           LATCHED if latched else (), '', connection.msgdef)

    @property
    def message_count(self) -> int:
        """Readable messages in the file."""
        return sum(self.counts.values())

    def _skip(self, key: tuple[object, ...], offset: Optional[int], reason: str,
              lost: tuple[tuple[str, int], ...]) -> None:
        """Note a skipped record once, however often the file is read (``key`` says which)."""
        if key not in self._skipped_seen:
            self._skipped_seen.add(key)
            self.skipped.append(SkippedRecord(self.path, offset, reason, lost))

    def _chunk_lost(self, reader: Reader, position: int) -> tuple[tuple[str, int], ...]:
        """Messages per topic that the index places in the chunk at ``position``."""
        lost: dict[str, int] = {}
        for cid, entries in reader.indexes.items():
            count = sum(1 for entry in entries if entry.chunk_pos == position)
            if count and cid in self.channels:
                topic = self.channels[cid].topic
                lost[topic] = lost.get(topic, 0) + count
        return tuple(sorted(lost.items()))

    def _records(self, reader: Reader, connections: list[Connection],
                 start_ns: Optional[int]) -> Iterator[tuple[tuple[object, ...], int, int, bytes]]:
        """``(key, connection id, log time, ROS 1 data)`` in log time order, chunk by chunk.

        rosbags' ``Reader.messages`` without its end at the first damaged chunk: a chunk that
        does not decompress, or a record in it that does not hold, is skipped and counted.
        """
        assert reader.bio is not None
        streams = [[(entry, c.id, k) for k, entry in enumerate(reader.indexes[c.id])]
                   for c in connections]
        bad: set[int] = set()
        position, chunk = -1, io.BytesIO()
        # Log time, then the order of recording (rosbags breaks ties by connection).
        for entry, cid, k in heapq.merge(*streams, key=lambda item: tuple(item[0])):
            key = ('entry', cid, k)  # the k-th index entry of the connection
            if start_ns is not None and entry.time < start_ns or entry.chunk_pos in bad:
                continue
            if entry.chunk_pos != position:
                try:
                    header = reader.chunks[entry.chunk_pos]
                    reader.bio.seek(header.datapos)
                    chunk = io.BytesIO(header.decompressor(
                        read_bytes(reader.bio, header.datasize)))
                    position = entry.chunk_pos
                except _DAMAGE as exc:
                    bad.add(entry.chunk_pos)
                    self._skip(('chunk', entry.chunk_pos), entry.chunk_pos,
                               f'chunk unreadable ({one_line(exc)})',
                               self._chunk_lost(reader, entry.chunk_pos))
                    continue
            try:
                chunk.seek(entry.offset)
                record = Header.read(chunk)
                while record.get_uint8('op') == RecordType.CONNECTION:
                    chunk.seek(read_uint32(chunk), os.SEEK_CUR)
                    record = Header.read(chunk)
                if record.get_uint8('op') != RecordType.MSGDATA \
                        or record.get_uint32('conn') != cid \
                        or record.get_time('time') != entry.time:
                    raise ReaderError('the index points to no message of its connection and time')
                data = read_bytes(chunk, read_uint32(chunk))
            except _DAMAGE as exc:
                topic = self.channels[cid].topic if cid in self.channels else ''
                self._skip(key, entry.chunk_pos, f'message record at {entry.offset} of the '
                                                 f'chunk: {one_line(exc)}', ((topic, 1),))
                continue
            yield key, cid, entry.time, data

    def messages(self, topics: Optional[set[str]], start_ns: Optional[int]
                 ) -> Iterator[BagMessage]:
        """Messages of this file in log time order as CDR, of ``topics`` (``None``: all).

        A chunk or message that cannot be read or converted is skipped and added to
        ``skipped``.

        Args:
            topics: Topic names as recorded; ``None``: every topic.
            start_ns: Only messages logged at or after this time [ns].

        Raises:
            BagError: The file can no longer be opened.
        """
        wanted = {c.id for c in self._connections.values() if topics is None or c.topic in topics}
        if not wanted:
            return
        reader = Reader(_ClampedPath(self.path))
        try:
            reader.open()
        except _DAMAGE as exc:
            raise BagError(f'{self.path}: not a readable ROS 1 bag ({one_line(exc)})') from None
        try:
            mine = [c for c in reader.connections if c.id in wanted]
            for key, cid, log_time, data in self._records(reader, mine, start_ns):
                info = self.channels[cid]
                try:
                    cdr = self._types.ros1_to_cdr(data, info.type)
                except (MessageDataError, MissingMessageTypeError) as exc:
                    self._skip(key, None, f'message on {info.topic} logged at {log_time} ns: '
                                          f'{exc}', ((info.topic, 1),))
                    continue
                yield BagMessage(info.topic, info.type, int(log_time), cdr)
        finally:
            if reader.bio is not None:
                reader.close()
