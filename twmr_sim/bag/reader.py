# Copyright 2026 twmr developers
# Licensed under the Apache License, Version 2.0 (see LICENSE).
"""Read rosbag2 bags with MCAP storage, without rosbag2 and without rclpy.

Accepted inputs:
    * a rosbag2 bag directory with ``metadata.yaml`` (versions 1 to 9; the file list comes from
      ``relative_file_paths`` or, where that is absent, from ``files``), split over any number
      of ``.mcap`` files;
    * a bag directory without ``metadata.yaml`` (a recording that was killed before it could
      write one): every ``*.mcap`` file in it, in split order;
    * a lone ``.mcap`` file: topics, types, QoS and counts come from the MCAP channels,
      schemas and summary.

Messages come out as ``BagMessage(topic, type, log_time_ns, data)`` in log (receive) time
order across all files, ``data`` being the serialized CDR bytes. Type names are normalised
to ``pkg/msg/Type`` (rosbag2 once wrote ``pkg/Type``).

Truncated files (recovery):
    An ``.mcap`` file without a valid footer and summary (cut by a crash, a SIGKILL or a full
    disk) is scanned record by record from the start. Every complete record is used: all
    messages of the complete chunks (and unchunked messages) before the cut and, where the
    cut runs through an uncompressed chunk (this project writes no other kind), each message
    of that chunk that ends before the cut; of a compressed chunk cut short nothing can be
    decoded. Such a file is reported in ``BagReader.recovered_files``. Only a file with no
    readable message at all raises ``BagError`` (if the bag has nothing else). The messages
    of a recovered file are held in memory, so recovery suits files up to a few hundred MB;
    complete files are streamed.

Every failure raises ``twmr_sim.errors.BagError`` with a one-line message that names the file
and says what is missing or wrong.
"""
from __future__ import annotations

from dataclasses import dataclass
import heapq
import importlib
import io
import os
from pathlib import Path
import re
import struct
from typing import (
    Any,
    BinaryIO,
    cast,
    Iterable,
    Iterator,
    Mapping,
    NamedTuple,
    Optional,
)

from mcap.data_stream import ReadDataStream
from mcap.exceptions import EndOfFile, McapError
from mcap.opcode import Opcode
from mcap.reader import make_reader
from mcap.records import Channel, Message, Schema
from mcap.stream_reader import StreamReader
from rosbags.interfaces import (
    Qos,
    QosDurability,
    QosHistory,
    QosLiveliness,
    QosReliability,
    QosTime,
)
import yaml

from twmr_sim.errors import BagError

__all__ = [
    'BagMessage',
    'BagReader',
    'MissingMessageTypeError',
    'TopicInfo',
    'deserialize',
    'message_type',
    'normalize_type_name',
    'parse_offered_qos',
]

METADATA_FILE = 'metadata.yaml'
MCAP_MAGIC = b'\x89MCAP0\r\n'
_OP_FOOTER = 0x02
_OP_CHUNK = 0x06
_RECORD_HEADER = struct.Struct('<BQ')
# Chunk record body: message start and end time, uncompressed size, uncompressed CRC.
_CHUNK_FIXED = struct.Struct('<QQQI')
_MAX_METADATA_VERSION = 9
# Errors a damaged record can raise inside the mcap library while it is being decoded.
_DECODE_ERRORS = (McapError, struct.error, ValueError, EOFError, LookupError, OSError)


class MissingMessageTypeError(BagError):
    """A message type named in a bag is not installed as a Python ROS message package."""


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


@dataclass(frozen=True)
class TopicInfo:
    """What a bag says about one topic.

    Attributes:
        name: Topic name as recorded.
        type: Message type, ``pkg/msg/Type``.
        serialization_format: ``cdr`` for every bag this project reads.
        message_count: Messages readable in the bag's files (after recovery, if any).
        offered_qos: QoS profiles offered by the recorded publishers (empty: unknown).
        type_description_hash: ``RIHS01_…`` or ``''`` where the bag does not say.
    """

    name: str
    type: str
    serialization_format: str
    message_count: int
    offered_qos: tuple[Qos, ...]
    type_description_hash: str


def normalize_type_name(type_name: str) -> str:
    """Return ``pkg/msg/Type`` for ``pkg/msg/Type`` or the old-style ``pkg/Type``."""
    parts = type_name.strip().split('/')
    if len(parts) == 2 and all(parts):
        return f'{parts[0]}/msg/{parts[1]}'
    return type_name.strip()


def _enum_value(enum_type: Any, value: Any, unknown: Any) -> Any:
    """Read an enum member from rosbag2's integer (metadata ≤ 8) or string (9) form."""
    try:
        if isinstance(value, bool):
            return unknown
        if isinstance(value, int):
            return enum_type(value)
        if isinstance(value, str):
            return enum_type.__members__[value.strip().upper()]
    except (KeyError, ValueError):
        pass
    return unknown


def _qos_time(value: Any) -> QosTime:
    if isinstance(value, Mapping):
        return QosTime(int(value.get('sec', 0)), int(value.get('nsec', 0)))
    return QosTime(0, 0)


def parse_offered_qos(value: Any, where: str = 'offered_qos_profiles') -> tuple[Qos, ...]:
    """Parse rosbag2's ``offered_qos_profiles`` into rosbags ``Qos`` tuples.

    Args:
        value: The YAML string of metadata versions 4 to 8 and of MCAP channel metadata, the
            YAML sequence of version 9, or ``None``/``''`` (no profiles: callers use defaults).
        where: What to name in the error message (file and topic).

    Returns:
        One ``Qos`` per recorded publisher; policies that cannot be read are ``UNKNOWN``.

    Raises:
        BagError: The value is not YAML or not a sequence of mappings.
    """
    if value is None or value == '' or value == []:
        return ()
    items = value
    if isinstance(value, str):
        try:
            items = yaml.safe_load(value)
        except yaml.YAMLError as exc:
            first = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
            raise BagError(f'{where}: offered_qos_profiles is not valid YAML ({first})') from None
        if items is None:
            return ()
    if not isinstance(items, list) or not all(isinstance(x, Mapping) for x in items):
        raise BagError(
            f'{where}: offered_qos_profiles should be a sequence of QoS mappings, '
            f'found {type(items).__name__}')
    profiles = []
    for item in items:
        try:
            depth = int(item.get('depth', 0))
        except (TypeError, ValueError):
            depth = 0
        profiles.append(Qos(
            _enum_value(QosHistory, item.get('history'), QosHistory.UNKNOWN),
            depth,
            _enum_value(QosReliability, item.get('reliability'), QosReliability.UNKNOWN),
            _enum_value(QosDurability, item.get('durability'), QosDurability.UNKNOWN),
            _qos_time(item.get('deadline')),
            _qos_time(item.get('lifespan')),
            _enum_value(QosLiveliness, item.get('liveliness'), QosLiveliness.UNKNOWN),
            _qos_time(item.get('liveliness_lease_duration')),
            bool(item.get('avoid_ros_namespace_conventions', False)),
        ))
    return tuple(profiles)


def message_type(type_name: str) -> type:
    """Import the Python class of a ROS message type.

    Args:
        type_name: ``pkg/msg/Type`` or the old-style ``pkg/Type``.

    Returns:
        The generated message class (for example ``std_msgs.msg.String``).

    Raises:
        MissingMessageTypeError: The package or the type is not installed.
    """
    name = normalize_type_name(type_name)
    parts = name.split('/')
    if len(parts) != 3 or not all(parts):
        raise MissingMessageTypeError(
            f'message type {type_name!r} is not of the form pkg/msg/Type')
    try:
        from rosidl_runtime_py.utilities import get_message
    except ImportError:
        get_message = None
    if get_message is not None:
        try:
            return cast(type, get_message(name))
        except (AttributeError, ModuleNotFoundError, ValueError):
            raise MissingMessageTypeError(
                f'message type {name} is not installed') from None
    package, kind, leaf = parts
    try:
        module = importlib.import_module(f'{package}.{kind}')
        return cast(type, getattr(module, leaf))
    except (ModuleNotFoundError, AttributeError):
        raise MissingMessageTypeError(
            f'message type {name} is not installed (no Python module {package}.{kind} '
            f'with {leaf})') from None


def deserialize(data: bytes, type_name: str) -> Any:
    """Turn serialized CDR bytes into an rclpy message object (imports rclpy)."""
    from rclpy.serialization import deserialize_message

    return deserialize_message(data, message_type(type_name))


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


class _McapFile:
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


def _split_order(path: Path) -> list[Any]:
    """Sort key putting ``bag_2.mcap`` before ``bag_10.mcap``."""
    return [int(token) if token.isdigit() else token
            for token in re.split(r'(\d+)', path.name)]


class _TopicRecord(NamedTuple):
    type: str
    serialization_format: str
    offered_qos: tuple[Qos, ...]
    type_description_hash: str


class BagReader:
    """A rosbag2 bag (directory or lone ``.mcap`` file) opened for reading.

    Attributes:
        path: What was opened.
        files: The ``.mcap`` files, in split order.
        metadata_version: ``metadata.yaml`` version, ``None`` without ``metadata.yaml``.
        topics: ``TopicInfo`` by topic name.
        message_count: Readable messages in all files.
        start_time_ns: Log time of the first message [ns].
        end_time_ns: Log time of the last message [ns].
        recovered_files: Files that had no valid footer (read by recovery).

    Args:
        path: Bag directory, its ``metadata.yaml``, or an ``.mcap`` file.
        allow_empty: Accept a bag without messages (else ``BagError``).

    Raises:
        BagError: The path does not exist, is not a bag, lists missing files, uses storage or
            compression this reader does not support, is damaged beyond recovery, or (unless
            ``allow_empty``) holds no message.
    """

    def __init__(self, path: 'str | os.PathLike[str]', *, allow_empty: bool = False) -> None:
        self.path = Path(path)
        self.metadata_version: Optional[int] = None
        metadata: dict[str, _TopicRecord] = {}
        if not self.path.exists():
            raise BagError(f'{self.path}: no such bag (file or directory does not exist)')
        if self.path.is_file() and self.path.name == METADATA_FILE:
            self.path = self.path.parent
        if self.path.is_dir():
            metadata_file = self.path / METADATA_FILE
            if metadata_file.is_file():
                file_names, metadata = self._read_metadata(metadata_file)
                self.files = tuple(self._resolve_file(metadata_file, n) for n in file_names)
            else:
                found = sorted(self.path.glob('*.mcap'), key=_split_order)
                if not found:
                    raise BagError(
                        f'{self.path}: not a bag (no {METADATA_FILE} and no .mcap file)')
                self.files = tuple(found)
        elif self.path.suffix == '.mcap':
            self.files = (self.path,)
        else:
            raise BagError(f'{self.path}: not a bag (expected a bag directory or an .mcap file)')
        self._sources = [_McapFile(f) for f in self.files]
        self.recovered_files = tuple(s.path for s in self._sources if s.truncated)
        self.topics = self._merge_topics(metadata)
        self.message_count = sum(t.message_count for t in self.topics.values())
        with_messages = [s for s in self._sources if s.message_count]
        self.start_time_ns = min((s.start_ns for s in with_messages), default=0)
        self.end_time_ns = max((s.end_ns for s in with_messages), default=0)
        if self.message_count == 0 and not allow_empty:
            if self.recovered_files:
                raise BagError(
                    f'{self.recovered_files[0]}: truncated MCAP file with no complete '
                    'message record (nothing readable)')
            raise BagError(f'{self.path}: bag is empty (no messages)')

    @property
    def duration_ns(self) -> int:
        """Time from the first to the last message [ns]."""
        return self.end_time_ns - self.start_time_ns

    def __enter__(self) -> 'BagReader':
        return self

    def __exit__(self, *exc_info: object) -> None:
        return None

    def __repr__(self) -> str:
        return (f'BagReader({str(self.path)!r}, files={len(self.files)}, '
                f'topics={len(self.topics)}, messages={self.message_count})')

    def _read_metadata(self, metadata_file: Path
                       ) -> tuple[list[str], dict[str, _TopicRecord]]:
        try:
            document = yaml.safe_load(metadata_file.read_text(encoding='utf-8'))
        except (OSError, UnicodeDecodeError) as exc:
            raise BagError(f'{metadata_file}: cannot be read ({exc})') from None
        except yaml.YAMLError as exc:
            first = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
            raise BagError(f'{metadata_file}: not valid YAML ({first})') from None
        info = document.get('rosbag2_bagfile_information') \
            if isinstance(document, Mapping) else None
        if not isinstance(info, Mapping):
            raise BagError(f'{metadata_file}: no rosbag2_bagfile_information mapping')
        version = info.get('version')
        if not isinstance(version, int) or isinstance(version, bool) \
                or not 1 <= version <= _MAX_METADATA_VERSION:
            raise BagError(f'{metadata_file}: unsupported metadata version {version!r} '
                           f'(expected 1 to {_MAX_METADATA_VERSION})')
        self.metadata_version = version
        storage = info.get('storage_identifier', 'mcap') or 'mcap'
        if storage != 'mcap':
            raise BagError(f'{metadata_file}: storage {storage!r} is not supported '
                           '(only mcap)')
        compression = info.get('compression_format') or ''
        if compression:
            raise BagError(f'{metadata_file}: compressed bags ({compression}, mode '
                           f'{info.get("compression_mode") or "?"}) are not supported')
        names = info.get('relative_file_paths') or [
            f.get('path') for f in (info.get('files') or []) if isinstance(f, Mapping)]
        if not names or not all(isinstance(n, str) and n for n in names):
            raise BagError(f'{metadata_file}: lists no storage file '
                           '(relative_file_paths and files are empty)')
        topics: dict[str, _TopicRecord] = {}
        for entry in info.get('topics_with_message_count') or []:
            topic = entry.get('topic_metadata') if isinstance(entry, Mapping) else None
            if not isinstance(topic, Mapping) or not topic.get('name') \
                    or not topic.get('type'):
                raise BagError(f'{metadata_file}: a topics_with_message_count entry has no '
                               'topic_metadata name and type')
            name = str(topic['name'])
            topics[name] = _TopicRecord(
                normalize_type_name(str(topic['type'])),
                str(topic.get('serialization_format') or 'cdr'),
                parse_offered_qos(topic.get('offered_qos_profiles'),
                                  f'{metadata_file}: topic {name}'),
                str(topic.get('type_description_hash') or ''))
        return list(names), topics

    def _resolve_file(self, metadata_file: Path, name: str) -> Path:
        candidate = self.path / name
        if candidate.is_file():
            return candidate
        # rosbag2 of Foxy wrote the bag directory's name in front of the file name.
        fallback = self.path / Path(name).name
        if fallback.is_file():
            return fallback
        raise BagError(f'{metadata_file}: lists storage file {name}, which is missing')

    def _merge_topics(self, metadata: Mapping[str, _TopicRecord]) -> dict[str, TopicInfo]:
        counts: dict[str, int] = {}
        from_files: dict[str, _TopicRecord] = {}
        for source in self._sources:
            for channel_id, channel in source.channels.items():
                counts[channel.topic] = counts.get(channel.topic, 0) \
                    + source.counts.get(channel_id, 0)
                if channel.topic not in from_files:
                    from_files[channel.topic] = _TopicRecord(
                        channel.type, channel.encoding or 'cdr',
                        parse_offered_qos(channel.metadata.get('offered_qos_profiles'),
                                          f'{source.path}: topic {channel.topic}'),
                        channel.metadata.get('topic_type_hash', ''))
        topics: dict[str, TopicInfo] = {}
        for name in [*metadata, *[n for n in from_files if n not in metadata]]:
            meta = metadata.get(name)
            found = from_files.get(name)
            best = meta or found
            assert best is not None
            topics[name] = TopicInfo(
                name=name,
                type=best.type or (found.type if found else ''),
                serialization_format=best.serialization_format,
                message_count=counts.get(name, 0),
                offered_qos=best.offered_qos or (found.offered_qos if found else ()),
                type_description_hash=best.type_description_hash
                or (found.type_description_hash if found else ''),
            )
        return topics

    def resolve_topic(self, name: str) -> Optional[str]:
        """Return the bag's name for ``name``, given with or without the leading ``/``."""
        if name in self.topics:
            return name
        other = name[1:] if name.startswith('/') else '/' + name
        return other if other in self.topics else None

    def require_topics(self, names: Iterable[str]) -> list[str]:
        """Check that the bag has every topic in ``names``.

        Returns:
            The bag's names for them, in the order given.

        Raises:
            BagError: Naming every missing topic and the bag's topics.
        """
        names = list(names)
        resolved = [self.resolve_topic(n) for n in names]
        missing = [n for n, r in zip(names, resolved, strict=True) if r is None]
        if missing:
            have = ', '.join(sorted(self.topics)) or 'none'
            raise BagError(f'{self.path}: topic(s) not in the bag: {", ".join(missing)} '
                           f'(the bag has: {have})')
        return [r for r in resolved if r is not None]

    def messages(self, topics: Optional[Iterable[str]] = None,
                 start_ns: Optional[int] = None) -> Iterator[BagMessage]:
        """Iterate messages in log time order across all files.

        Args:
            topics: Only these topics (with or without leading ``/``); ``None``: all.
            start_ns: Only messages logged at or after this time [ns].

        Raises:
            BagError: A requested topic is not in the bag; a file is damaged.
        """
        wanted = None if topics is None else set(self.require_topics(topics))
        streams = [s.messages(wanted, start_ns) for s in self._sources if s.message_count]
        if len(streams) == 1:
            return streams[0]
        return heapq.merge(*streams, key=lambda m: m.log_time_ns)

    def deserialized(self, topics: Optional[Iterable[str]] = None
                     ) -> Iterator[tuple[BagMessage, Any]]:
        """Iterate ``(BagMessage, rclpy message)`` pairs in time order (imports rclpy).

        Raises:
            MissingMessageTypeError: A selected topic's type is not installed.
        """
        for message in self.messages(topics):
            yield message, deserialize(message.data, message.type)

