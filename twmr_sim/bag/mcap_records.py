# Copyright 2026 twmr developers
# Licensed under the Apache License, Version 2.0 (see LICENSE).
"""MCAP records decoded with every length checked against the bytes that hold it (no rclpy).

The subset of the MCAP format that rosbag2 bags use: records framed as opcode and length,
chunks (uncompressed, zstd or lz4, with an optional CRC), messages, and the little-endian
fields and maps of the summary records. A field that would run past its record, a chunk that
does not decompress to the size its header says, or text that is not UTF-8 raises
``RecordError``; nothing is read or allocated on the word of a length that was not checked.
"""
from __future__ import annotations

import struct
import sys
from typing import Iterator, NamedTuple, Optional
import zlib

import lz4.frame  # type: ignore[import-untyped]

if sys.version_info >= (3, 14):
    from compression import zstd
else:
    from backports import zstd

__all__ = ['MAX_CHUNK_BYTES', 'MCAP_MAGIC', 'ChunkIndex', 'Fields', 'RecordError', 'Statistics',
           'chunk_index', 'chunk_records', 'decompress', 'message_record', 'records',
           'statistics']

MCAP_MAGIC = b'\x89MCAP0\r\n'
#: A chunk larger than this when uncompressed is taken for a damaged one [bytes].
MAX_CHUNK_BYTES = 1 << 30

HEADER, FOOTER, SCHEMA, CHANNEL, MESSAGE, CHUNK = 0x01, 0x02, 0x03, 0x04, 0x05, 0x06
CHUNK_INDEX, STATISTICS, DATA_END = 0x08, 0x0B, 0x0F
RECORD = struct.Struct('<BQ')  # opcode, body length
FOOTER_RECORD = struct.Struct('<BQQQI')  # opcode, length 20, summary start, offsets, CRC
U16, U32, U64 = struct.Struct('<H'), struct.Struct('<I'), struct.Struct('<Q')
_ID_ENTRY = struct.Struct('<HQ')  # an entry of a channel id -> count (or offset) map
# Message record: channel id, sequence, log time, publish time, then the data.
_MESSAGE_FIXED = struct.Struct('<HIQQ')


class RecordError(Exception):
    """A record that cannot be decoded; ``args[0]`` says why, in one line."""


class Fields:
    """The little-endian fields of one record body, each checked against the body's end.

    Args:
        data: The bytes holding the body.
        start: Where the body starts in ``data``.
        end: Where it ends (``None``: the end of ``data``).
    """

    def __init__(self, data: 'bytes | memoryview', start: int = 0,
                 end: Optional[int] = None) -> None:
        self.data = data
        self.position = start
        self.end = len(data) if end is None else end

    def take(self, size: int, what: str) -> int:
        """Step over ``size`` bytes; return where they start."""
        start = self.position
        if size < 0 or size > self.end - start:
            raise RecordError(f'{what} ({size} bytes) runs past the end of its record')
        self.position = start + size
        return start

    def number(self, layout: struct.Struct, what: str) -> int:
        """An unsigned integer of ``layout`` (``U16``, ``U32``, ``U64``)."""
        return int(layout.unpack_from(self.data, self.take(layout.size, what))[0])

    def raw(self, size: int, what: str) -> 'bytes | memoryview':
        """The next ``size`` bytes."""
        start = self.take(size, what)
        return self.data[start:start + size]

    def string(self, what: str) -> str:
        """A string: its byte length (uint32), then UTF-8 text."""
        data = self.raw(self.number(U32, what), what)
        try:
            return bytes(data).decode('utf-8')
        except UnicodeDecodeError:
            raise RecordError(f'{what} is not UTF-8 text') from None

    def id_map(self, what: str) -> dict[int, int]:
        """A map of uint16 channel ids to uint64 values (byte length first)."""
        size = self.number(U32, what)
        start = self.take(size, what)
        if size % _ID_ENTRY.size:
            raise RecordError(f'{what}: expected a multiple of {_ID_ENTRY.size} bytes, '
                              f'got {size}')
        return dict(_ID_ENTRY.iter_unpack(self.data[start:start + size]))


class ChunkIndex(NamedTuple):
    """Where a chunk is and what its message index says it holds.

    Attributes:
        start_ns: Log time of its first message [ns].
        end_ns: Log time of its last message [ns].
        offset: Where its record starts in the file [bytes].
        length: Its record's length, header included [bytes].
        channel_ids: The channels it holds messages of.
        counts: Messages per channel, from the message index sizes (``{}``: not known).
    """

    start_ns: int
    end_ns: int
    offset: int
    length: int
    channel_ids: frozenset[int]
    counts: dict[int, int]


def _index_counts(offsets: dict[int, int], end: int) -> dict[int, int]:
    """Messages per channel of a chunk, from where its message index records start.

    A message index record is 15 bytes and 16 per message; each ends where the next one
    starts, the last at ``end``.
    """
    ordered = sorted((offset, cid) for cid, offset in offsets.items())
    bounds = [offset for offset, _ in ordered[1:]] + [end] if ordered else []
    counts = {}
    for (offset, cid), stop in zip(ordered, bounds, strict=True):
        size = stop - offset - 15
        if size < 0 or size % 16:
            return {}
        counts[cid] = size // 16
    return counts


def chunk_index(body: 'bytes | memoryview', data_start: int, data_end: int) -> ChunkIndex:
    """A chunk index record of the summary, its chunk checked to lie in the data section.

    Args:
        body: The record's body.
        data_start: Where the data section starts [bytes].
        data_end: Where it ends (the summary's start) [bytes].

    Raises:
        RecordError: A field runs past the body, or the chunk lies outside the data.
    """
    fields = Fields(body)
    first = fields.number(U64, 'chunk index start time')
    last = fields.number(U64, 'chunk index end time')
    offset = fields.number(U64, 'chunk index offset')
    length = fields.number(U64, 'chunk index length')
    index_offsets = fields.id_map('chunk index message index offsets')
    index_length = fields.number(U64, 'chunk index message index length')
    if not data_start <= offset <= data_end - RECORD.size \
            or not RECORD.size <= length <= data_end - offset:
        raise RecordError(f'chunk index: a chunk of {length} bytes at {offset} outside '
                          f'the data ({data_start} to {data_end})')
    return ChunkIndex(first, last, offset, length, frozenset(index_offsets),
                      _index_counts(index_offsets, offset + length + index_length))


class Statistics(NamedTuple):
    """What a statistics record says of the file's messages.

    Attributes:
        start_ns: Log time of the first message [ns].
        end_ns: Log time of the last message [ns].
        counts: Messages per channel id.
    """

    start_ns: int
    end_ns: int
    counts: dict[int, int]


def statistics(body: 'bytes | memoryview') -> Statistics:
    """A statistics record.

    Raises:
        RecordError: A field runs past the body, or the time range is reversed.
    """
    fields = Fields(body)
    message_count = fields.number(U64, 'statistics message count')
    fields.take(18, 'statistics counts')  # schemas, channels, attachments, metadata, chunks
    first = fields.number(U64, 'statistics start time')
    last = fields.number(U64, 'statistics end time')
    if message_count and first > last:
        raise RecordError(f'statistics: start time {first} after end time {last}')
    return Statistics(first, last, fields.id_map('statistics channel counts'))


def records(data: 'bytes | memoryview', what: str) -> Iterator[tuple[int, int, memoryview]]:
    """Each record of ``data`` as ``(opcode, offset in data, body)``.

    Raises:
        RecordError: Where a record runs past the end of ``data``; the records before it
            have been yielded.
    """
    view = memoryview(data)
    position = 0
    while position < len(view):
        if RECORD.size > len(view) - position:
            raise RecordError(f'{what}: the record header at {position} runs past its end')
        opcode, length = RECORD.unpack_from(view, position)
        body = position + RECORD.size
        if length > len(view) - body:
            raise RecordError(f'{what}: the record at {position} ({length} bytes) runs past '
                              'its end')
        yield opcode, position, view[body:body + length]
        position = body + length


def decompress(compression: str, data: 'bytes | memoryview', size: int
               ) -> 'bytes | memoryview':
    """A chunk's records, uncompressed; never more than ``size`` bytes are produced.

    Args:
        compression: ``''``, ``zstd`` or ``lz4``.
        data: The chunk's compressed records.
        size: The uncompressed size the chunk's header gives [bytes].

    Raises:
        RecordError: The compression is unknown, the data does not decompress, or not to
            exactly ``size`` bytes, or ``size`` exceeds ``MAX_CHUNK_BYTES``.
    """
    if size > MAX_CHUNK_BYTES:
        raise RecordError(f'chunk of {size} bytes uncompressed (more than {MAX_CHUNK_BYTES})')
    if not compression:
        if len(data) != size:
            raise RecordError(f'uncompressed chunk of {len(data)} bytes, its header says '
                              f'{size}')
        return data
    decompressor: 'zstd.ZstdDecompressor | lz4.frame.LZ4FrameDecompressor'
    if compression == 'zstd':
        decompressor = zstd.ZstdDecompressor()
    elif compression == 'lz4':
        decompressor = lz4.frame.LZ4FrameDecompressor()
    else:
        raise RecordError(f'chunk compression {compression!r} is not supported (expected '
                          "zstd, lz4 or '')")
    try:
        result = decompressor.decompress(bytes(data), max_length=size)
    except (zstd.ZstdError, RuntimeError, ValueError, MemoryError) as exc:
        raise RecordError(f'{compression} chunk does not decompress ({exc})') from None
    if len(result) != size or not decompressor.eof:
        raise RecordError(f'{compression} chunk does not decompress to the {size} bytes its '
                          'header says')
    return bytes(result)


def chunk_records(body: 'bytes | memoryview') -> 'bytes | memoryview':
    """The uncompressed records of a chunk record's body (its CRC checked where it has one).

    Raises:
        RecordError: A field runs past the body, the data does not decompress, or the CRC
            does not match.
    """
    fields = Fields(body)
    fields.take(16, 'chunk time range')
    size = fields.number(U64, 'chunk size')
    crc = fields.number(U32, 'chunk checksum')
    compression = fields.string('chunk compression')
    compressed = fields.raw(fields.number(U64, 'chunk data'), 'chunk data')
    result = decompress(compression, compressed, size)
    if crc and zlib.crc32(result) != crc:
        raise RecordError('chunk checksum mismatch')
    return result


def message_record(body: 'bytes | memoryview') -> tuple[int, int, bytes]:
    """``(channel id, log time [ns], data)`` of a message record's body.

    Raises:
        RecordError: The body is shorter than a message record's fixed fields.
    """
    if len(body) < _MESSAGE_FIXED.size:
        raise RecordError(f'message record of {len(body)} bytes (expected at least '
                          f'{_MESSAGE_FIXED.size})')
    channel_id, _, log_time, _ = _MESSAGE_FIXED.unpack_from(body)
    return channel_id, log_time, bytes(body[_MESSAGE_FIXED.size:])
