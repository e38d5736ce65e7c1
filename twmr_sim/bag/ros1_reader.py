# Copyright 2026 twmr developers
# Licensed under the Apache License, Version 2.0 (see LICENSE).
"""One ROS 1 ``.bag`` file read through rosbags' ``rosbag1.Reader``, messages as CDR.

rosbags reads the bag (format 2.0, indexed; type names as ROS 2 names them); each message is
converted to CDR with the bag's own definitions (``MessageTypes.ros1_to_cdr``), so a ROS 1
bag plays on ROS 2 and deserialises like a rosbag2 bag. A latched topic is offered as
reliable and transient local. The file is opened through a path whose reads never ask for
more bytes than the file has left, so a damaged length cannot make rosbags allocate for it.
No rclpy.
"""
from __future__ import annotations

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

from twmr_sim.bag.message_types import MessageDataError, MessageTypes, MissingMessageTypeError
from twmr_sim.bag.storage import BagMessage, ChannelInfo, one_line, SkippedRecord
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
        self._skipped_seen: set[SkippedRecord] = set()
        self._types = types
        try:
            with path.open('rb') as stream:
                magic = stream.read(len(ROS1_MAGIC))
        except OSError as exc:
            raise BagError(f'{path}: cannot be opened ({exc.strerror})') from None
        if not magic:
            raise BagError(f'{path}: file is empty (0 bytes)')
        if magic != ROS1_MAGIC:
            raise BagError(f'{path}: not a ROS 1 bag (expected #ROSBAG V2.0)')
        reader = Reader(_ClampedPath(path))
        try:
            reader.open()
        except _DAMAGE as exc:
            raise BagError(f'{path}: not a readable ROS 1 bag ({one_line(exc)})') from None
        try:
            self._connections = {c.id: c for c in reader.connections}
            start, end = reader.start_time, reader.end_time
        finally:
            reader.close()
        for connection in self._connections.values():
            types.define(connection.msgtype, connection.msgdef)
        self.channels = {cid: self._channel(c) for cid, c in self._connections.items()}
        self.counts = {cid: c.msgcount for cid, c in self._connections.items()}
        self.start_ns = start if self.message_count else 0
        self.end_ns = end - 1 if self.message_count else 0  # rosbags gives last + 1 ns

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

    def messages(self, topics: Optional[set[str]], start_ns: Optional[int]
                 ) -> Iterator[BagMessage]:
        """Messages of this file in log time order as CDR, of ``topics`` (``None``: all).

        A message that does not convert is skipped and added to ``skipped``.

        Args:
            topics: Topic names as recorded; ``None``: every topic.
            start_ns: Only messages logged at or after this time [ns].

        Raises:
            BagError: The file is damaged.
        """
        wanted = [c for c in self._connections.values() if topics is None or c.topic in topics]
        if not wanted:
            return
        reader = Reader(_ClampedPath(self.path))
        try:
            reader.open()
            ids = {c.id for c in wanted}
            mine = [c for c in reader.connections if c.id in ids]
            for connection, log_time, data in reader.messages(mine, start_ns) if mine else ():
                info = self.channels[connection.id]
                try:
                    cdr = self._types.ros1_to_cdr(data, info.type)
                except (MessageDataError, MissingMessageTypeError) as exc:
                    skip = SkippedRecord(self.path, None, f'message on {info.topic} logged at '
                                                          f'{log_time} ns: {exc}',
                                         ((info.topic, 1),))
                    if skip not in self._skipped_seen:  # once, however often it is read
                        self._skipped_seen.add(skip)
                        self.skipped.append(skip)
                    continue
                yield BagMessage(info.topic, info.type, int(log_time), cdr)
        except _DAMAGE as exc:
            raise BagError(f'{self.path}: damaged ROS 1 bag data ({one_line(exc)})') from None
        finally:
            if reader.bio is not None:
                reader.close()
