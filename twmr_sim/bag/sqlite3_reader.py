# Copyright 2026 twmr developers
# Licensed under the Apache License, Version 2.0 (see LICENSE).
"""One rosbag2 ``.db3`` file (sqlite3 storage) read through rosbags' ``Sqlite3Reader``.

rosbags reads the file (every schema version rosbag2 wrote, read-only and ``immutable``);
this module turns what it finds into ``StorageFile`` form, and whatever SQLite or rosbags
report for a damaged file into one ``BagError`` that names the file. No rclpy.
"""
from __future__ import annotations

from pathlib import Path
from typing import Iterator, Optional

import apsw
from rosbags.interfaces import Connection, ConnectionExtRosbag2
from rosbags.rosbag2 import ReaderError
from rosbags.rosbag2.storage_sqlite3 import Sqlite3Reader

from twmr_sim.bag.message_types import normalize_type_name
from twmr_sim.bag.storage import BagMessage, ChannelInfo, check_magic, one_line, SkippedRecord
from twmr_sim.errors import BagError

__all__ = ['SQLITE_MAGIC', 'Sqlite3FileReader']

SQLITE_MAGIC = b'SQLite format 3\x00'
# What a damaged database makes SQLite (apsw) or rosbags' table reading raise.
_DAMAGE = (ReaderError, apsw.Error, KeyError, TypeError, ValueError, AttributeError,
           IndexError, UnicodeDecodeError, OverflowError)



class Sqlite3FileReader:
    """One ``.db3`` file of a rosbag2 bag: topics, counts and time range.

    Args:
        path: The file.

    Raises:
        BagError: The file cannot be opened, is empty, is not an SQLite 3 database, or is
            not a readable rosbag2 database (damaged, or without its tables).
    """

    def __init__(self, path: Path) -> None:
        self.path = path
        self.truncated = False
        self.skipped: list[SkippedRecord] = []
        check_magic(path, SQLITE_MAGIC, 'an SQLite 3 database (bad magic bytes)')
        reader = Sqlite3Reader(path)
        try:
            reader.open()
        except _DAMAGE as exc:
            raise BagError(f'{path}: not a readable rosbag2 SQLite 3 file '
                           f'({one_line(exc)})') from None
        try:
            self._connections = {c.id: c for c in reader.connections}
            start, end, total = (reader.metadata.start_time, reader.metadata.end_time,
                                 reader.metadata.message_count)
        finally:
            reader.close()
        for cid, connection in list(self._connections.items()):
            if not isinstance(connection.topic, str) or not isinstance(connection.msgtype, str):
                del self._connections[cid]  # a damaged row of the topics table
                self.skipped.append(SkippedRecord(
                    path, None, f'topics row {cid}: expected a topic name and type, got '
                                f'{connection.topic!r} and {connection.msgtype!r}',
                    (('', connection.msgcount),)))
        self.channels = {cid: self._channel(c) for cid, c in self._connections.items()}
        self.counts = {cid: c.msgcount for cid, c in self._connections.items()}
        self.start_ns = start if total else 0
        self.end_ns = end - 1 if total else 0  # rosbags gives the end as last + 1 ns

    @staticmethod
    def _channel(connection: Connection) -> ChannelInfo:
        ext = connection.ext
        assert isinstance(ext, ConnectionExtRosbag2)
        return ChannelInfo(connection.topic, normalize_type_name(connection.msgtype),
                           ext.serialization_format or 'cdr',
                           tuple(ext.offered_qos_profiles), connection.digest or '',
                           connection.msgdef)

    @property
    def message_count(self) -> int:
        """Readable messages in the file."""
        return sum(self.counts.values())

    def messages(self, topics: Optional[set[str]], start_ns: Optional[int]
                 ) -> Iterator[BagMessage]:
        """Messages of this file in log time order, of ``topics`` (``None``: all).

        Args:
            topics: Topic names as recorded; ``None``: every topic.
            start_ns: Only messages logged at or after this time [ns].

        Raises:
            BagError: SQLite reports the file damaged.
        """
        wanted = [c for c in self._connections.values() if topics is None or c.topic in topics]
        if not wanted:
            return
        reader = Sqlite3Reader(self.path)
        try:
            reader.open()
            # rosbags matches the rows to its own reading of the topics table.
            ids = {c.id for c in wanted}
            mine = [c for c in reader.connections if c.id in ids]
            for connection, log_time, data in reader.messages(mine, start_ns):
                info = self.channels[connection.id]
                yield BagMessage(info.topic, info.type, int(log_time), bytes(data))
        except _DAMAGE as exc:
            raise BagError(f'{self.path}: damaged SQLite 3 data ({one_line(exc)})') from None
        finally:
            if reader.dbconn is not None:
                reader.close()
