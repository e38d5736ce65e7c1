# Copyright 2026 twmr developers
# Licensed under the Apache License, Version 2.0 (see LICENSE).
"""The rosbag2 bag writer behind the recorder (no rclpy).

``BagWriter`` is a ``rosbags.rosbag2.Writer`` (metadata version 9, MCAP storage) extended with
what rosbags leaves out: bounded loss after a crash, splitting into several files, rosbag2's
file naming and the MCAP channel metadata rosbag2 writes. A bag directory ``NAME/`` holds
``NAME_0.mcap``, ``NAME_1.mcap``, … and, once closed, ``metadata.yaml``.

Loss bound after SIGKILL (or any crash of the recording process):
    Messages are collected in an in-memory MCAP chunk. The chunk is closed, written and
    flushed to the operating system (``flush()``, no ``fsync``) as soon as it holds
    ``chunk_size`` bytes [default 256 KiB] or its oldest message is ``flush_period`` old
    [default 1.0 s]; the age is checked on every write and by the caller's timer
    (``flush_if_due``; ``RecorderNode`` runs it every ``flush_period / 4``). A process killed
    at any moment therefore loses only the open chunk: at most ``chunk_size`` bytes of records,
    and nothing received more than ``flush_period`` (+ one timer period, + however long the
    executor was busy elsewhere) before the kill. ``twmr_sim.bag.reader`` reads the rest of
    such a file (complete chunks before the cut); the bag then has no ``metadata.yaml`` and
    its last file no summary. Data flushed this way survives the death of the process, not a
    power cut (the OS page cache is not synced).

Clean close (``close()``, context-manager exit, ``RecorderNode.destroy_node()``) writes the
last chunk, each file's summary, index and footer, and ``metadata.yaml`` (through a temporary
file and ``os.replace``, so it is never half-written).

Metadata follows rosbag2 version 9: ``offered_qos_profiles`` is a YAML sequence with policy
names (``reliable``, ``transient_local``, …) in ``metadata.yaml`` and a YAML string of the same
in each MCAP channel's metadata, beside ``topic_type_hash``.

The writer is not thread-safe: call it from one thread (one executor) at a time.

The MCAP storage reuses rosbags' ``McapWriter`` (its chunk, index and summary code) and sets
its attributes itself; that ties this module to rosbags 0.11, which the tests cover.
"""
from __future__ import annotations

from collections import defaultdict
from dataclasses import dataclass
from importlib.metadata import version as package_version
from io import BytesIO
import math
import numbers
import os
from pathlib import Path
import re
import struct
import sys
import threading
import time
from typing import Any, cast, Literal, Mapping, NamedTuple, Optional, Sequence

from rosbags.interfaces import (
    Connection,
    ConnectionExtRosbag2,
    Qos,
    QosDurability,
    QosReliability,
)
from rosbags.rosbag2 import Writer
from rosbags.rosbag2.enums import StoragePlugin
from rosbags.rosbag2.errors import WriterError
from rosbags.rosbag2.metadata import dump_qos_v9
from rosbags.rosbag2.storage_mcap import (
    Channel,
    McapWriter,
    PendingChunk,
    write_channel,
    write_record,
    write_string,
)
import yaml

from twmr_sim.errors import BagError
from twmr_control.core.errors import ParameterError

__all__ = [
    'BagWriter',
    'SubscriptionQos',
    'WriterOptions',
    'message_definition',
    'qos_yaml',
    'request_qos',
]

METADATA_VERSION: Literal[9] = 9
_MAX_TIME = 2**63 - 1
# rosbags' own writer closes a chunk above 1 MiB whatever is asked, without flushing.
_MAX_CHUNK_SIZE = 2**20
_MIN_CHUNK_SIZE = 1024
# rosbags.rosbag2.Writer insists on a hash; this stands in where none is known and is
# replaced by '' in everything written.
_NO_HASH = 'RIHS01_' + '0' * 64
_MESSAGE_HEADER = struct.Struct('<BQHIQQ')
_OP_MESSAGE = 0x05
_PRIMITIVES = frozenset({
    'bool', 'byte', 'char', 'float32', 'float64', 'int8', 'uint8', 'int16', 'uint16',
    'int32', 'uint32', 'int64', 'uint64', 'string', 'wstring'})


@dataclass(frozen=True)
class WriterOptions:
    """How a ``BagWriter`` chunks, flushes and splits.

    Attributes:
        chunk_size: Close and flush the open chunk at this size [bytes], 1 KiB to 1 MiB.
        flush_period: Close and flush the open chunk when its oldest message is this old [s].
        max_bag_size: Start a new file when the current one reaches this size [bytes];
            0: never.
        max_bag_duration: Start a new file when a message is this much later than the
            current file's first message, in message time [s]; 0: never.
    """

    chunk_size: int = 256 * 1024
    flush_period: float = 1.0
    max_bag_size: int = 0
    max_bag_duration: float = 0.0

    def __post_init__(self) -> None:
        _check_int('chunk_size', self.chunk_size, _MIN_CHUNK_SIZE, _MAX_CHUNK_SIZE)
        _check_float('flush_period', self.flush_period, 1e-3, 3600.0)
        _check_int('max_bag_size', self.max_bag_size, 0, 2**62)
        if 0 < self.max_bag_size < 4 * _MIN_CHUNK_SIZE:
            raise ParameterError(
                f'max_bag_size must be 0 (no split) or at least {4 * _MIN_CHUNK_SIZE} bytes, '
                f'found {self.max_bag_size}')
        _check_float('max_bag_duration', self.max_bag_duration, 0.0, 1e9)


def _check_int(name: str, value: Any, low: int, high: int) -> None:
    if isinstance(value, bool) or not isinstance(value, numbers.Integral):
        raise ParameterError(f'{name} must be an integer, found {value!r}')
    if not low <= int(value) <= high:
        raise ParameterError(f'{name} must be in [{low}, {high}], found {value}')


def _check_float(name: str, value: Any, low: float, high: float) -> None:
    try:
        number = float(value)
    except (TypeError, ValueError):
        raise ParameterError(f'{name} must be a number, found {value!r}') from None
    if isinstance(value, bool) or not math.isfinite(number) or not low <= number <= high:
        raise ParameterError(f'{name} must be a finite number in [{low}, {high}], '
                             f'found {value!r}')


class SubscriptionQos(NamedTuple):
    """The QoS a recorder requests for one topic."""

    reliable: bool
    transient_local: bool
    depth: int


def request_qos(offered: Sequence[Qos], depth: int = 1000) -> SubscriptionQos:
    """Choose the subscription QoS that matches every publisher offering ``offered``.

    Reliable only if every publisher is reliable (a reliable request would not match a
    best-effort publisher); transient-local only if every publisher is (so latched messages
    such as a path are received, and a volatile publisher is not refused).

    Args:
        offered: The publishers' offered profiles (empty: none known yet).
        depth: Keep-last history depth [messages].
    """
    reliable = all(q.reliability == QosReliability.RELIABLE for q in offered)
    transient_local = bool(offered) and all(
        q.durability == QosDurability.TRANSIENT_LOCAL for q in offered)
    return SubscriptionQos(reliable, transient_local, int(depth))


def qos_yaml(profiles: Sequence[Qos]) -> str:
    """Offered profiles as the YAML string rosbag2 (version 9) puts in MCAP channel metadata."""
    if not profiles:
        return ''
    return str(yaml.safe_dump(dump_qos_v9(list(profiles)), sort_keys=False,
                              default_flow_style=False)).strip()


# --- message definitions ------------------------------------------------------------------

_typestore_lock = threading.Lock()
_typestore: Any = None


def _get_typestore() -> Any:
    global _typestore
    if _typestore is None:
        from rosbags.typesys import get_typestore, Stores

        _typestore = get_typestore(Stores.ROS2_JAZZY)
    return _typestore


def _share_directories() -> list[Path]:
    prefixes = [p for p in os.environ.get('AMENT_PREFIX_PATH', '').split(os.pathsep) if p]
    prefixes.append(sys.prefix)
    return [Path(p) / 'share' for p in dict.fromkeys(prefixes)]


def _find_msg_file(type_name: str) -> Optional[Path]:
    package, kind, leaf = type_name.split('/')
    for share in _share_directories():
        candidate = share / package / kind / f'{leaf}.msg'
        if candidate.is_file():
            return candidate
    return None


def _msg_dependencies(text: str, package: str) -> set[str]:
    """Message types that a ``.msg`` text refers to, as ``pkg/msg/Type``."""
    found = set()
    for line in text.splitlines():
        line = line.split('#', 1)[0].strip()
        if not line:
            continue
        field_type = re.split(r'\s+', line, maxsplit=1)[0]
        field_type = re.sub(r'\[.*\]$', '', field_type)
        field_type = field_type.split('<=', 1)[0]
        if field_type in _PRIMITIVES or '=' in field_type:
            continue
        if field_type == 'Header':
            found.add('std_msgs/msg/Header')
        elif '/' in field_type:
            parts = field_type.split('/')
            found.add(f'{parts[0]}/msg/{parts[-1]}')
        else:
            found.add(f'{package}/msg/{field_type}')
    return found


def _register_from_share(store: Any, type_name: str) -> bool:
    """Register ``type_name`` and what it uses from installed ``.msg`` files."""
    from rosbags.typesys import get_types_from_msg

    todo, texts = [type_name], {}
    while todo:
        name = todo.pop()
        if name in texts or name in store.fielddefs:
            continue
        path = _find_msg_file(name)
        if path is None:
            return False
        texts[name] = path.read_text(encoding='utf-8')
        todo.extend(_msg_dependencies(texts[name], name.split('/')[0]))
    types: dict[str, Any] = {}
    for name, text in texts.items():
        types.update(get_types_from_msg(text, name))
    store.register(types)
    return True


def message_definition(type_name: str) -> tuple[str, str]:
    """Return the ``ros2msg`` definition (with dependencies) and ``RIHS01_…`` hash of a type.

    Known Jazzy types come from rosbags' type store; others from installed ``.msg`` files
    (``share/<pkg>/msg`` under ``AMENT_PREFIX_PATH`` or this Python's prefix).

    Returns:
        ``(definition, hash)``; ``('', '')`` where the type cannot be found.
    """
    from rosbags.typesys import TypesysError

    with _typestore_lock:
        store = _get_typestore()
        if type_name not in store.fielddefs:
            try:
                if not _register_from_share(store, type_name):
                    return '', ''
            except (TypesysError, OSError, ValueError, KeyError):
                return '', ''
        try:
            definition, _ = store.generate_msgdef(type_name, ros_version=2)
            return definition, store.hash_rihs01(type_name)
        except (TypesysError, KeyError, ValueError):
            return '', ''


# --- storage --------------------------------------------------------------------------------


class _McapFile(McapWriter):
    """rosbags' MCAP storage with a chosen file name, chunk size and flush period.

    A message record is written to the open chunk with one ``write`` call, so an exception
    raised between two statements (a KeyboardInterrupt) cannot leave half a record.
    """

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
        self.chunk = PendingChunk(_MAX_TIME, 0, BytesIO(), defaultdict(list))
        self.compression = ''
        self.compressor = bytes
        self.message_start_time = _MAX_TIME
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
        digest = '' if connection.digest == _NO_HASH else connection.digest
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

    def flush(self) -> None:
        """Close the open chunk if it holds a message; hand the file's bytes to the OS."""
        if self.chunk.msgs:
            self.close_chunk()
        self.bio.flush()

    def flush_if_due(self) -> None:
        if self.chunk.msgs and time.monotonic() - self.pending_since >= self.flush_period:
            self.flush()


# --- writer ---------------------------------------------------------------------------------


class _FileStats:
    __slots__ = ('name', 'count', 'start', 'end')

    def __init__(self, name: str) -> None:
        self.name = name
        self.count = 0
        self.start = _MAX_TIME
        self.end = 0

    def info(self) -> dict[str, Any]:
        start = self.start if self.count else 0
        return {
            'path': self.name,
            'starting_time': {'nanoseconds_since_epoch': start},
            'duration': {'nanoseconds': self.end - start if self.count else 0},
            'message_count': self.count,
        }


class BagWriter(Writer):
    """Write a rosbag2 bag directory (metadata version 9, MCAP storage).

    Usage::

        with BagWriter(path, WriterOptions(flush_period=0.5)) as bag:
            odom = bag.add_topic('/odom', 'nav_msgs/msg/Odometry', offered_qos=profiles)
            bag.write(odom, receive_time_ns, cdr_bytes)

    Args:
        path: The bag directory to create; it must not exist.
        options: Chunking, flushing and splitting.

    Raises:
        BagError: ``path`` exists already.
    """

    def __init__(self, path: 'str | os.PathLike[str]', options: Optional[WriterOptions] = None
                 ) -> None:
        path = Path(path)
        if path.exists():
            raise BagError(f'{path}: exists already (a recording never overwrites a bag)')
        super().__init__(path, version=METADATA_VERSION, storage_plugin=StoragePlugin.MCAP)
        self.options = options or WriterOptions()
        self.storage: Optional[_McapFile] = None
        self._finished_files: list[_FileStats] = []
        self._file: Optional[_FileStats] = None
        self._by_topic: dict[str, Connection] = {}
        self._type_hashes: dict[int, str] = {}
        self._max_size = self.options.max_bag_size
        self._max_duration_ns = int(self.options.max_bag_duration * 1e9)
        self._closed = False

    # -- life cycle

    def open(self) -> None:
        """Create the bag directory and its first file."""
        try:
            self.path.mkdir(mode=0o755, parents=True)
        except FileExistsError:
            raise BagError(f'{self.path}: exists already (a recording never overwrites a bag)'
                           ) from None
        except OSError as exc:
            raise BagError(f'{self.path}: cannot create the bag directory ({exc.strerror})'
                           ) from None
        self.storage = self._new_file()

    def _new_file(self) -> _McapFile:
        index = len(self._finished_files)
        name = f'{self.path.name}_{index}.mcap'
        self._file = _FileStats(name)
        return _McapFile(self.path / name, self.options.chunk_size, self.options.flush_period)

    @property
    def is_open(self) -> bool:
        """Whether messages can be written."""
        return self.storage is not None

    @property
    def files(self) -> list[str]:
        """Names of the bag's ``.mcap`` files so far, in split order."""
        names = [f.name for f in self._finished_files]
        if self._file is not None and self.storage is not None:
            names.append(self._file.name)
        return names

    def close(self) -> None:
        """Finish the last file (summary, index, footer) and write ``metadata.yaml``.

        Safe to call more than once.
        """
        storage, self.storage = self.storage, None
        if storage is None:
            return
        assert self._file is not None
        storage.close(self.version, self._info_yaml(extra=self._file))
        self._finished_files.append(self._file)
        self._file = None
        self._closed = True
        self._write_metadata()

    def abort(self) -> None:
        """Stop writing without summary or metadata (leaves what a crash would)."""
        storage, self.storage = self.storage, None
        if storage is not None:
            storage.flush()
            storage.abort()

    def __enter__(self) -> 'BagWriter':
        self.open()
        return self

    # -- topics and messages

    def add_topic(self, topic: str, type_name: str, *, offered_qos: Sequence[Qos] = (),
                  type_hash: str = '', serialization_format: str = 'cdr') -> Connection:
        """Register a topic; returns the handle to pass to ``write``.

        Args:
            topic: Full topic name (``/odom``).
            type_name: ``pkg/msg/Type``.
            offered_qos: The publishers' offered profiles, recorded in the metadata.
            type_hash: ``RIHS01_…`` from the publisher; ``''``: computed where possible.
            serialization_format: ``cdr``.

        Raises:
            BagError: The bag is not open, or the topic was added with another type.
        """
        if self.storage is None:
            raise BagError(f'{self.path}: bag is not open for writing')
        existing = self._by_topic.get(topic)
        if existing is not None:
            if existing.msgtype != type_name:
                raise BagError(f'{self.path}: topic {topic} is recorded as {existing.msgtype}, '
                               f'cannot add it again as {type_name}')
            return existing
        definition, computed_hash = message_definition(type_name)
        digest = type_hash or computed_hash
        try:
            connection = self.add_connection(
                topic, type_name, msgdef=definition, rihs01=digest or _NO_HASH,
                serialization_format=serialization_format, offered_qos_profiles=offered_qos)
        except WriterError as exc:
            raise BagError(f'{self.path}: cannot add topic {topic}: {exc}') from None
        self._by_topic[topic] = connection
        self._type_hashes[connection.id] = digest
        return connection

    def write(self, connection: Connection, timestamp: int, data: 'bytes | memoryview'
              ) -> None:
        """Append one serialized message.

        Args:
            connection: Handle from ``add_topic``.
            timestamp: Receive time [ns].
            data: Serialized CDR message.
        """
        storage = self.storage
        if storage is None:
            raise BagError(f'{self.path}: bag is not open for writing')
        current = self._file
        assert current is not None
        if current.count and (
                (self._max_size and storage.size >= self._max_size)
                or (self._max_duration_ns
                    and timestamp - current.start >= self._max_duration_ns)):
            self.split()
            current = self._file
            assert current is not None
        super().write(connection, timestamp, data)
        current.count += 1
        if timestamp < current.start:
            current.start = timestamp
        if timestamp > current.end:
            current.end = timestamp

    def flush(self) -> None:
        """Write the open chunk now (see the loss bound in the module docstring)."""
        if self.storage is not None:
            self.storage.flush()

    def flush_if_due(self) -> None:
        """Write the open chunk if its oldest message is ``flush_period`` old."""
        if self.storage is not None:
            self.storage.flush_if_due()

    def split(self) -> None:
        """Finish the current file and continue in ``NAME_<index+1>.mcap``."""
        old = self.storage
        if old is None:
            raise BagError(f'{self.path}: bag is not open for writing')
        assert self._file is not None
        old.close(self.version, self._info_yaml(extra=self._file))
        self._finished_files.append(self._file)
        new = self._new_file()
        added: set[str] = set()
        for connection in self.connections:
            if connection.msgtype not in added:
                new.add_msgtype(connection)
                added.add(connection.msgtype)
            ext = connection.ext
            assert isinstance(ext, ConnectionExtRosbag2)
            new.add_connection(connection, qos_yaml(ext.offered_qos_profiles))
        self.storage = new

    # -- statistics and metadata

    def topic_counts(self) -> dict[str, int]:
        """Messages written per topic."""
        return {c.topic: self.counts[c.id] for c in self.connections}

    @property
    def message_count(self) -> int:
        """Messages written in all files."""
        return sum(self.counts.values())

    def _info(self, extra: Optional[_FileStats] = None) -> dict[str, Any]:
        files = list(self._finished_files)
        if extra is not None and extra not in files:
            files.append(extra)
        count = self.message_count
        start = self.min_timestamp if count else 0
        topics = []
        for connection in self.connections:
            ext = connection.ext
            assert isinstance(ext, ConnectionExtRosbag2)
            topics.append({
                'topic_metadata': {
                    'name': connection.topic,
                    'type': connection.msgtype,
                    'serialization_format': ext.serialization_format,
                    'offered_qos_profiles': dump_qos_v9(list(ext.offered_qos_profiles)),
                    'type_description_hash': self._type_hashes.get(connection.id, ''),
                },
                'message_count': self.counts[connection.id],
            })
        return {
            'version': self.version,
            'storage_identifier': 'mcap',
            'duration': {'nanoseconds': self.max_timestamp - start if count else 0},
            'starting_time': {'nanoseconds_since_epoch': start},
            'message_count': count,
            'topics_with_message_count': topics,
            'compression_format': '',
            'compression_mode': '',
            'relative_file_paths': [f.name for f in files],
            'files': [f.info() for f in files],
            'custom_data': dict(self.custom_data) or None,
            'ros_distro': os.environ.get('ROS_DISTRO', 'jazzy'),
        }

    def _info_yaml(self, extra: Optional[_FileStats] = None) -> str:
        return str(yaml.safe_dump(self._info(extra), sort_keys=False,
                                  default_flow_style=False)).strip()

    def _write_metadata(self) -> None:
        document = {'rosbag2_bagfile_information': self._info()}
        text = yaml.safe_dump(document, sort_keys=False, default_flow_style=False)
        temporary = self.metapath.with_suffix('.yaml.tmp')
        with temporary.open('w', encoding='utf-8') as stream:
            stream.write(text)
            stream.flush()
            os.fsync(stream.fileno())
        os.replace(temporary, self.metapath)


def load_metadata(path: 'str | os.PathLike[str]') -> Mapping[str, Any]:
    """Return the ``rosbag2_bagfile_information`` mapping of a bag directory."""
    metadata_file = Path(path) / 'metadata.yaml'
    try:
        document = yaml.safe_load(metadata_file.read_text(encoding='utf-8'))
    except (OSError, yaml.YAMLError) as exc:
        raise BagError(f'{metadata_file}: cannot be read ({exc})') from None
    if not isinstance(document, Mapping) or 'rosbag2_bagfile_information' not in document:
        raise BagError(f'{metadata_file}: no rosbag2_bagfile_information mapping')
    return cast(Mapping[str, Any], document['rosbag2_bagfile_information'])
