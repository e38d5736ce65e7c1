# Copyright 2026 twmr developers
# Licensed under the Apache License, Version 2.0 (see LICENSE).
"""One ``.mcap`` file opened for reading: indexed by its summary, or scanned (no rclpy).

Every length and offset taken from the file is checked against the file, or against the
record that holds it, before it is used (``mcap_records``). A file without a valid footer and
summary (cut by a crash, a SIGKILL or a full disk) is scanned record by record; of an
uncompressed chunk that the cut runs through, every message that ends before the cut is kept.
A record that cannot be decoded (a chunk whose checksum or compression is wrong, a record
whose fields overrun it) is skipped and listed in ``skipped``; reading goes on after it.
"""
from __future__ import annotations

import heapq
from itertools import count
from pathlib import Path
import struct
from typing import BinaryIO, Iterator, Optional, Union
import zlib

from rosbags.interfaces import MessageDefinition, MessageDefinitionFormat

from twmr_sim.bag import mcap_records as rec
from twmr_sim.bag.mcap_records import Fields, MCAP_MAGIC, RecordError
from twmr_sim.bag.message_types import normalize_type_name
from twmr_sim.bag.qos import parse_offered_qos
from twmr_sim.bag.storage import BagMessage, ChannelInfo, NO_DEFINITION, SkippedRecord
from twmr_sim.errors import BagError

__all__ = ['MCAP_MAGIC', 'BagMessage', 'McapFileReader']

_TAIL = rec.FOOTER_RECORD.size + len(MCAP_MAGIC)  # footer record and closing magic
_DEFINITION_FORMATS = {'ros2msg': MessageDefinitionFormat.MSG,
                       'ros2idl': MessageDefinitionFormat.IDL}
Scanned = tuple[int, int, bytes]  # log time [ns], channel id, data


class McapFileReader:
    """One ``.mcap`` file: channels, message counts and time range, indexed or recovered.

    Args:
        path: The file.

    Attributes:
        truncated: The file was read by recovery: its footer or summary is missing or
            damaged (a file whose footer says it has no summary is complete).
        skipped: Records skipped as damaged; reading messages of an indexed file can add
            the chunks found damaged on the way (each once).

    Raises:
        BagError: The file cannot be opened, is empty, is not MCAP, or a channel's offered
            QoS cannot be read.
    """

    def __init__(self, path: Path) -> None:
        self.path = path
        self.channels: dict[int, ChannelInfo] = {}
        self.counts: dict[int, int] = {}
        self.start_ns = 0
        self.end_ns = 0
        self.truncated = False
        self.skipped: list[SkippedRecord] = []
        self._schemas: dict[int, tuple[str, MessageDefinition]] = {}
        self._chunks: list[rec.ChunkIndex] = []
        self._scanned: Optional[list[Scanned]] = None
        self._damaged_chunks: set[int] = set()
        self._load()

    @property
    def message_count(self) -> int:
        """Readable messages in the file."""
        return sum(self.counts.values())

    def _skip(self, offset: Optional[int], reason: str,
              lost: tuple[tuple[str, int], ...] = ()) -> None:
        self.skipped.append(SkippedRecord(self.path, offset, reason, lost))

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
            footer = self._footer(stream, size)
            # No footer: cut short. A footer saying "no summary" is a complete file, and so is
            # one whose summary has no chunk index (no message, or messages outside chunks).
            self.truncated = footer is None
            if footer is not None and footer[0]:
                try:
                    if self._read_summary(stream, footer[0], size - _TAIL, footer[1]):
                        return
                except RecordError as damage:
                    self._skip(footer[0], f'summary unreadable ({damage.args[0]}); the file '
                                          'was scanned instead')
                    self.truncated = True
                self.channels, self.counts, self._schemas, self._chunks = {}, {}, {}, []
            self._scan(stream, size)

    @staticmethod
    def _footer(stream: BinaryIO, size: int) -> Optional[tuple[int, bytes]]:
        """``(summary start, the footer record)`` of a file that ends in one, else ``None``."""
        if size < len(MCAP_MAGIC) + _TAIL:
            return None
        stream.seek(size - _TAIL)
        tail = stream.read(_TAIL)
        opcode, length, summary_start, _, _ = rec.FOOTER_RECORD.unpack_from(tail)
        if tail[-len(MCAP_MAGIC):] != MCAP_MAGIC or opcode != rec.FOOTER or length != 20:
            return None
        return summary_start, tail[:rec.FOOTER_RECORD.size]

    def _schema(self, body: memoryview) -> None:
        fields = Fields(body)
        schema_id = fields.number(rec.U16, 'schema id')
        name = normalize_type_name(fields.string('schema name'))
        encoding = fields.string('schema encoding')
        data = bytes(fields.raw(fields.number(rec.U32, 'schema data'), 'schema data'))
        definition = NO_DEFINITION
        if encoding in _DEFINITION_FORMATS:
            try:
                definition = MessageDefinition(_DEFINITION_FORMATS[encoding], data.decode())
            except UnicodeDecodeError:
                raise RecordError('schema data is not UTF-8 text') from None
        self._schemas[schema_id] = (name, definition)

    def _channel(self, body: memoryview) -> None:
        fields = Fields(body)
        channel_id = fields.number(rec.U16, 'channel id')
        schema_id = fields.number(rec.U16, 'channel schema id')
        topic = fields.string('channel topic')
        encoding = fields.string('channel message encoding')
        size = fields.number(rec.U32, 'channel metadata')
        entries = Fields(body, fields.take(size, 'channel metadata'), fields.position)
        metadata = {}
        while entries.position < entries.end:
            key = entries.string('channel metadata key')
            metadata[key] = entries.string('channel metadata value')
        type_name, definition = self._schemas.get(schema_id, ('', NO_DEFINITION))
        self.channels[channel_id] = ChannelInfo(
            topic, type_name, encoding or 'cdr',
            parse_offered_qos(metadata.get('offered_qos_profiles'),
                              f'{self.path}: topic {topic}'),
            metadata.get('topic_type_hash', ''), definition)

    def _meta_record(self, opcode: int, body: memoryview) -> None:
        """Read a schema or channel record; other records hold no metadata."""
        if opcode == rec.SCHEMA:
            self._schema(body)
        elif opcode == rec.CHANNEL:
            self._channel(body)

    def _read_summary(self, stream: BinaryIO, start: int, footer_at: int,
                      footer: bytes) -> bool:
        """Channels, counts and chunk indexes from the summary section ``[start, footer_at)``.

        Returns:
            Whether the summary indexes the file (it has statistics and chunk indexes).

        Raises:
            RecordError: The summary is outside the file, fails its CRC, or one of its
                records cannot be read.
        """
        data_start = len(MCAP_MAGIC)
        if not data_start <= start <= footer_at:
            raise RecordError(f'summary offset {start} outside the data ({data_start} to '
                              f'{footer_at})')
        stream.seek(start)
        section = stream.read(footer_at - start)
        crc = int(rec.U32.unpack_from(footer, rec.FOOTER_RECORD.size - 4)[0])
        if crc and zlib.crc32(footer[:-4], zlib.crc32(section)) != crc:
            raise RecordError('summary checksum mismatch')
        statistics: Optional[rec.Statistics] = None
        channels = []
        for opcode, _, body in rec.records(section, 'summary'):
            if opcode == rec.STATISTICS:
                statistics = rec.statistics(body)
            elif opcode == rec.CHUNK_INDEX:
                self._chunks.append(rec.chunk_index(body, data_start, start))
            elif opcode == rec.CHANNEL:
                channels.append(body)  # after every schema, whatever the order
            else:
                self._meta_record(opcode, body)
        for body in channels:
            self._channel(body)
        if statistics is None or not self._chunks:
            return False
        self.counts = {cid: n for cid, n in statistics.counts.items() if cid in self.channels}
        if self.message_count:
            self.start_ns, self.end_ns = statistics.start_ns, statistics.end_ns
        return True

    def _records_of_chunk(self, body: memoryview, messages: list[Scanned]) -> None:
        for opcode, _, inner in rec.records(rec.chunk_records(body), 'chunk'):
            if opcode == rec.MESSAGE:
                channel_id, log_time, data = rec.message_record(inner)
                messages.append((log_time, channel_id, data))
            else:
                self._meta_record(opcode, inner)

    def _scan(self, stream: BinaryIO, size: int) -> None:
        """Read the data section record by record, up to the data end, the footer or a cut."""
        messages: list[Scanned] = []
        position = len(MCAP_MAGIC)
        while position < size:
            stream.seek(position)
            head = stream.read(rec.RECORD.size)
            if len(head) < rec.RECORD.size:
                self._skip(position, 'record header cut by the end of the file')
                break
            opcode, length = rec.RECORD.unpack(head)
            if opcode in (rec.FOOTER, rec.DATA_END):
                break
            if opcode == 0:
                self._skip(position, 'invalid record opcode 0x00: the rest of the file '
                                     'cannot be read')
                break
            body_start = position + rec.RECORD.size
            if length > size - body_start:
                self._cut_record(stream, opcode, position, size, messages)
                break
            body = memoryview(stream.read(length))
            try:
                if opcode == rec.MESSAGE:
                    channel_id, log_time, data = rec.message_record(body)
                    messages.append((log_time, channel_id, data))
                elif opcode == rec.CHUNK:
                    self._records_of_chunk(body, messages)
                else:
                    self._meta_record(opcode, body)
            except RecordError as damage:
                self._skip(position, damage.args[0])
            position = body_start + length
        self._keep_scanned(messages)

    def _cut_record(self, stream: BinaryIO, opcode: int, position: int, size: int,
                    messages: list[Scanned]) -> None:
        """Recover the complete records of an uncompressed chunk that the file's end cuts."""
        stream.seek(position + rec.RECORD.size)
        fields = Fields(stream.read(size - position - rec.RECORD.size))
        try:
            if opcode != rec.CHUNK:
                raise RecordError('record cut by the end of the file')
            fields.take(28, 'chunk header')
            compression = fields.string('chunk compression')
            fields.take(8, 'chunk data length')
            if compression:
                raise RecordError(f'{compression} chunk cut by the end of the file')
            kept = 0
            try:
                for inner, _, body in rec.records(fields.data[fields.position:], 'cut chunk'):
                    if inner == rec.MESSAGE:
                        channel_id, log_time, data = rec.message_record(body)
                        messages.append((log_time, channel_id, data))
                        kept += 1
                    else:
                        self._meta_record(inner, body)
            except RecordError:
                pass  # the record the cut runs through
            raise RecordError(f'chunk cut by the end of the file: its first {kept} '
                              'message(s) kept, the rest lost')
        except RecordError as damage:
            self._skip(position, damage.args[0])

    def _keep_scanned(self, messages: list[Scanned]) -> None:
        unknown = sorted({m[1] for m in messages if m[1] not in self.channels})
        if unknown:
            lost = sum(1 for m in messages if m[1] not in self.channels)
            self._skip(None, f'{lost} message(s) on channel id(s) {unknown}, which no '
                             'channel record defines', (('', lost),))
            messages = [m for m in messages if m[1] in self.channels]
        if any(messages[i][0] > messages[i + 1][0] for i in range(len(messages) - 1)):
            messages.sort(key=lambda m: m[0])
        self._scanned = messages
        for _, channel_id, _ in messages:
            self.counts[channel_id] = self.counts.get(channel_id, 0) + 1
        if messages:
            self.start_ns = messages[0][0]
            self.end_ns = messages[-1][0]

    def _chunk_messages(self, stream: BinaryIO, chunk: rec.ChunkIndex) -> list[Scanned]:
        """The messages of an indexed chunk, in file order; those before a damage are kept."""
        found: list[Scanned] = []
        try:
            stream.seek(chunk.offset)
            record = memoryview(stream.read(chunk.length))
            opcode, length = rec.RECORD.unpack_from(record)
            if opcode != rec.CHUNK or length != chunk.length - rec.RECORD.size:
                raise RecordError('the chunk index points to no chunk of its length')
            for inner, _, body in rec.records(rec.chunk_records(record[rec.RECORD.size:]),
                                              'chunk'):
                if inner == rec.MESSAGE:
                    channel_id, log_time, data = rec.message_record(body)
                    found.append((log_time, channel_id, data))
        except (RecordError, struct.error) as damage:
            if chunk.offset not in self._damaged_chunks:
                self._damaged_chunks.add(chunk.offset)
                self._skip(chunk.offset, str(damage.args[0]), self._lost(chunk, found))
        return found

    def _lost(self, chunk: rec.ChunkIndex, found: list[Scanned]) -> tuple[tuple[str, int], ...]:
        """Messages per topic that a damaged chunk's index lists and were not read."""
        if not chunk.counts:
            return ()
        read: dict[int, int] = {}
        for _, channel_id, _ in found:
            read[channel_id] = read.get(channel_id, 0) + 1
        lost: dict[str, int] = {}
        for channel_id, expected in chunk.counts.items():
            missing = expected - read.get(channel_id, 0)
            if missing > 0:
                channel = self.channels.get(channel_id)
                topic = channel.topic if channel else ''
                lost[topic] = lost.get(topic, 0) + missing
        return tuple(sorted(lost.items()))

    def messages(self, topics: Optional[set[str]], start_ns: Optional[int]
                 ) -> Iterator[BagMessage]:
        """Messages of this file in log time order, of ``topics`` (``None``: all).

        Args:
            topics: Topic names as recorded; ``None``: every topic.
            start_ns: Only messages logged at or after this time [ns].

        Raises:
            BagError: The file can no longer be opened.
        """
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
        # The mcap library's order: log time, then chunk offset, then place in the chunk. A
        # chunk goes into the queue at its start time and is read when it comes out.
        order = count()
        Entry = tuple[int, int, int, int, Union[rec.ChunkIndex, tuple[int, bytes]]]
        queue: list[Entry] = [
            (chunk.start_ns, chunk.offset, -1, next(order), chunk) for chunk in self._chunks
            if (start_ns is None or chunk.end_ns >= start_ns)
            and (not chunk.channel_ids or chunk.channel_ids & wanted)]
        heapq.heapify(queue)
        try:
            stream = self.path.open('rb')
        except OSError as exc:
            raise BagError(f'{self.path}: cannot be opened ({exc.strerror})') from None
        with stream:
            while queue:
                log_time, offset, _, _, item = heapq.heappop(queue)
                if isinstance(item, rec.ChunkIndex):
                    for index, (time_ns, channel_id, data) in enumerate(
                            self._chunk_messages(stream, item)):
                        if channel_id in wanted and (start_ns is None or time_ns >= start_ns):
                            heapq.heappush(queue, (time_ns, offset, index, next(order),
                                                   (channel_id, data)))
                    continue
                channel_id, data = item
                info = self.channels[channel_id]
                yield BagMessage(info.topic, info.type, log_time, data)
