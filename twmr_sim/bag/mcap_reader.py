# Copyright 2026 twmr developers
# Licensed under the Apache License, Version 2.0 (see LICENSE).
"""One ``.mcap`` file opened for reading, indexed by its summary or recovered (no rclpy).

A file without a valid footer and summary (cut by a crash, a SIGKILL or a full disk) is
scanned record by record: every complete record before the cut is used, and of an
uncompressed chunk that the cut runs through, every message that ends before the cut.
"""
from __future__ import annotations

import io
from pathlib import Path
import struct
from typing import Any, BinaryIO, Iterator, Mapping, NamedTuple, Optional

from mcap.data_stream import ReadDataStream
from mcap.exceptions import EndOfFile, McapError
from mcap.opcode import Opcode
from mcap.reader import make_reader
from mcap.records import Channel, Message, Schema
from mcap.stream_reader import StreamReader

from twmr_sim.bag.message_types import normalize_type_name
from twmr_sim.errors import BagError

__all__ = ['MCAP_MAGIC', 'BagMessage', 'McapFileReader']

MCAP_MAGIC = b'\x89MCAP0\r\n'
_OP_FOOTER = 0x02
_OP_CHUNK = 0x06
_RECORD_HEADER = struct.Struct('<BQ')
# Chunk record body: message start and end time, uncompressed size, uncompressed CRC.
_CHUNK_FIXED = struct.Struct('<QQQI')
# Errors a damaged record can raise inside the mcap library while it is being decoded.
_DECODE_ERRORS = (McapError, struct.error, ValueError, EOFError, LookupError, OSError)


class BagMessage(NamedTuple):
    """One recorded message.

    Attributes:
        topic: Topic name as recorded (``/odom``; rosbag2 may store names without ``/``).
        type: Message type, ``pkg/msg/Type``.
        log_time_ns: Receive (log) time [ns]: system time since the epoch, or simulation time
            where the recorder ran on ``use_sim_time``.
        data: Serialized message, CDR with its 4-byte encapsulation header.
    """

    topic: str
    type: str
    log_time_ns: int
    data: bytes


class _Window(io.RawIOBase):
    """Read-only view of bytes ``[start, end)`` of an open file."""

    def __init__(self, stream: BinaryIO, start: int, end: int) -> None:
        super().__init__()
        self._stream = stream
        self._position = start
        self._end = end

    def readable(self) -> bool:
        return True

    def readinto(self, buffer: Any) -> int:
        count = min(len(buffer), self._end - self._position)
        if count <= 0:
            return 0
        self._stream.seek(self._position)
        data = self._stream.read(count)
        buffer[:len(data)] = data
        self._position += len(data)
        return len(data)


class _ChannelInfo(NamedTuple):
    topic: str
    type: str
    encoding: str
    metadata: Mapping[str, str]


class McapFileReader:
    """One ``.mcap`` file: channels, message counts and time range, indexed or recovered."""

    def __init__(self, path: Path) -> None:
        self.path = path
        self.channels: dict[int, _ChannelInfo] = {}
        self.counts: dict[int, int] = {}
        self.start_ns = 0
        self.end_ns = 0
        self.truncated = False
        self._scanned: Optional[list[tuple[int, int, bytes]]] = None
        self._load()

    @property
    def message_count(self) -> int:
        """Readable messages in the file."""
        return sum(self.counts.values())

    def _load(self) -> None:
        try:
            size = self.path.stat().st_size
            stream = self.path.open('rb')
        except OSError as exc:
            raise BagError(f'{self.path}: cannot be opened ({exc.strerror})') from None
        with stream:
            if size == 0:
                raise BagError(f'{self.path}: file is empty (0 bytes)')
            if stream.read(len(MCAP_MAGIC)) != MCAP_MAGIC:
                raise BagError(f'{self.path}: not an MCAP file (bad magic bytes)')
            summary = None
            try:
                stream.seek(0)
                summary = make_reader(stream).get_summary()
            except _DECODE_ERRORS:
                summary = None
            if summary is not None and summary.statistics is not None \
                    and summary.chunk_indexes:
                self._from_summary(summary)
            else:
                self._scan(stream, size)

    def _from_summary(self, summary: Any) -> None:
        schemas: Mapping[int, Schema] = summary.schemas
        for channel_id, channel in summary.channels.items():
            self.channels[channel_id] = self._channel_info(channel, schemas)
        statistics = summary.statistics
        self.counts = {cid: int(n) for cid, n in statistics.channel_message_counts.items()}
        if self.message_count:
            self.start_ns = int(statistics.message_start_time)
            self.end_ns = int(statistics.message_end_time)

    @staticmethod
    def _channel_info(channel: Channel, schemas: Mapping[int, Schema]) -> _ChannelInfo:
        schema = schemas.get(channel.schema_id)
        type_name = normalize_type_name(schema.name) if schema is not None else ''
        return _ChannelInfo(channel.topic, type_name, channel.message_encoding,
                            dict(channel.metadata))

    def _complete_records_end(self, stream: BinaryIO, size: int) -> tuple[int, bool]:
        """Find the end of the last complete top-level record before any footer.

        Returns:
            ``(offset, footer_seen)``.
        """
        position = len(MCAP_MAGIC)
        while position + _RECORD_HEADER.size <= size:
            stream.seek(position)
            opcode, length = _RECORD_HEADER.unpack(stream.read(_RECORD_HEADER.size))
            end = position + _RECORD_HEADER.size + length
            if end > size:
                return position, False
            if opcode == _OP_FOOTER:
                return position, True
            position = end
        return position, False

    def _scan(self, stream: BinaryIO, size: int) -> None:
        end, footer_seen = self._complete_records_end(stream, size)
        self.truncated = not footer_seen
        schemas: dict[int, Schema] = {}
        messages: list[tuple[int, int, bytes]] = []
        reader = StreamReader(_Window(stream, len(MCAP_MAGIC), end), skip_magic=True,
                              record_size_limit=None)
        try:
            for record in reader.records:
                if isinstance(record, Message):
                    messages.append((record.log_time, record.channel_id, bytes(record.data)))
                elif isinstance(record, Schema):
                    schemas[record.id] = record
                elif isinstance(record, Channel):
                    self.channels[record.id] = self._channel_info(record, schemas)
        except EndOfFile:
            if end < size:  # the cut runs through the record at ``end``
                for record in self._cut_chunk_records(stream, end, size):
                    if isinstance(record, Message):
                        messages.append((record.log_time, record.channel_id,
                                         bytes(record.data)))
                    elif isinstance(record, Schema):
                        schemas[record.id] = record
                    elif isinstance(record, Channel):
                        self.channels[record.id] = self._channel_info(record, schemas)
        except _DECODE_ERRORS:
            # A damaged record: keep what came before it, as for a cut file.
            self.truncated = True
        messages = [m for m in messages if m[1] in self.channels]
        if any(messages[i][0] > messages[i + 1][0] for i in range(len(messages) - 1)):
            messages.sort(key=lambda m: m[0])
        self._scanned = messages
        for _, channel_id, _ in messages:
            self.counts[channel_id] = self.counts.get(channel_id, 0) + 1
        if messages:
            self.start_ns = messages[0][0]
            self.end_ns = messages[-1][0]

    @staticmethod
    def _cut_chunk_records(stream: BinaryIO, position: int, size: int) -> list[Any]:
        """Complete records inside an uncompressed chunk that the end of the file cuts.

        Message-level recovery: a compressed chunk cut short cannot be decoded, so it gives
        nothing; an uncompressed one (as this project writes them) gives every record that
        ends before the cut.
        """
        stream.seek(position)
        cut = stream.read(size - position)
        if len(cut) < _RECORD_HEADER.size or cut[0] != _OP_CHUNK:
            return []
        offset = _RECORD_HEADER.size + _CHUNK_FIXED.size
        if len(cut) < offset + 4:
            return []
        (name_length,) = struct.unpack_from('<I', cut, offset)
        offset += 4
        compression = cut[offset:offset + name_length]
        offset += name_length + 8  # the compression name, then the records' length
        if compression != b'' or len(cut) < offset:
            return []
        records: list[Any] = []
        while offset + _RECORD_HEADER.size <= len(cut):
            opcode, length = _RECORD_HEADER.unpack_from(cut, offset)
            body_start = offset + _RECORD_HEADER.size
            if body_start + length > len(cut):
                break
            body = ReadDataStream(io.BytesIO(cut[body_start:body_start + length]))
            try:
                if opcode == Opcode.MESSAGE:
                    records.append(Message.read(body, length))
                elif opcode == Opcode.SCHEMA:
                    records.append(Schema.read(body))
                elif opcode == Opcode.CHANNEL:
                    records.append(Channel.read(body))
            except _DECODE_ERRORS:
                break
            offset = body_start + length
        return records

    def messages(self, topics: Optional[set[str]], start_ns: Optional[int]
                 ) -> Iterator[BagMessage]:
        """Messages of this file in log time order, optionally filtered."""
        wanted = {cid for cid, ch in self.channels.items()
                  if topics is None or ch.topic in topics}
        if self._scanned is not None:
            for log_time, channel_id, data in self._scanned:
                if channel_id in wanted and (start_ns is None or log_time >= start_ns):
                    info = self.channels[channel_id]
                    yield BagMessage(info.topic, info.type, log_time, data)
            return
        if not wanted:
            return
        names = sorted({self.channels[cid].topic for cid in wanted})
        try:
            with self.path.open('rb') as stream:
                reader = make_reader(stream)
                for _, record_channel, message in reader.iter_messages(
                        topics=names, log_time_order=True, starting_at=start_ns):
                    found = self.channels.get(record_channel.id)
                    if found is None:
                        continue
                    data = message.data
                    yield BagMessage(found.topic, found.type, message.log_time,
                                     data if isinstance(data, bytes) else bytes(data))
        except _DECODE_ERRORS as exc:
            raise BagError(f'{self.path}: damaged MCAP data ({exc})') from None
