# Copyright 2026 twmr developers
# Licensed under the Apache License, Version 2.0 (see LICENSE).
"""The rosbag2 bag writer (metadata version 9, MCAP storage; no rclpy).

A bag directory ``NAME/`` holds ``NAME_0.mcap``, ``NAME_1.mcap``, … and, once closed,
``metadata.yaml``. The writer is not thread-safe: call it from one thread at a time.
"""
from __future__ import annotations

from dataclasses import dataclass
import os
from pathlib import Path
from typing import Any, Optional, Sequence

from rosbags.interfaces import Connection, ConnectionExtRosbag2, Qos
from rosbags.rosbag2 import Writer
from rosbags.rosbag2.enums import StoragePlugin
from rosbags.rosbag2.errors import WriterError
from rosbags.rosbag2.metadata import dump_qos_v9

from twmr_control.core.errors import ParameterError
from twmr_control.core.time import NS_PER_S
from twmr_control.core.validation import finite_float, integer
from twmr_sim.bag.mcap_writer import MAX_TIME, McapFileWriter, NO_HASH
from twmr_sim.bag.message_definitions import message_definition
from twmr_sim.bag.metadata import write_metadata, WRITTEN_VERSION, yaml_text
from twmr_sim.bag.qos import qos_yaml
from twmr_sim.errors import BagError

__all__ = [
    'CHUNK_SIZE_RANGE',
    'FLUSH_PERIOD_RANGE',
    'MAX_BAG_DURATION',
    'MAX_BAG_SIZE',
    'MIN_SPLIT_SIZE',
    'BagWriter',
    'WriterOptions',
]

#: Smallest and largest ``WriterOptions.chunk_size`` [bytes]. Above 1 MiB rosbags' own writer
#: closes a chunk whatever is asked, without flushing it.
CHUNK_SIZE_RANGE = (1024, 2**20)
#: Smallest and largest ``WriterOptions.flush_period`` [s].
FLUSH_PERIOD_RANGE = (1e-3, 3600.0)
#: Largest ``WriterOptions.max_bag_size`` [bytes].
MAX_BAG_SIZE = 2**62
#: Smallest ``WriterOptions.max_bag_size`` other than 0 [bytes]: four chunks of the least size.
MIN_SPLIT_SIZE = 4 * CHUNK_SIZE_RANGE[0]
#: Largest ``WriterOptions.max_bag_duration`` [s].
MAX_BAG_DURATION = 1e9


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

    Raises:
        ParameterError: ``NAME: expected X, got Y`` for a value out of range.
    """

    chunk_size: int = 256 * 1024
    flush_period: float = 1.0
    max_bag_size: int = 0
    max_bag_duration: float = 0.0

    def __post_init__(self) -> None:
        set_ = object.__setattr__
        set_(self, 'chunk_size', integer('chunk_size', self.chunk_size,
                                         minimum=CHUNK_SIZE_RANGE[0],
                                         maximum=CHUNK_SIZE_RANGE[1]))
        set_(self, 'flush_period', finite_float('flush_period', self.flush_period,
                                                minimum=FLUSH_PERIOD_RANGE[0],
                                                maximum=FLUSH_PERIOD_RANGE[1]))
        set_(self, 'max_bag_size', integer('max_bag_size', self.max_bag_size, minimum=0,
                                           maximum=MAX_BAG_SIZE))
        if 0 < self.max_bag_size < MIN_SPLIT_SIZE:
            raise ParameterError(f'max_bag_size: expected 0 (no split) or at least '
                                 f'{MIN_SPLIT_SIZE} bytes, got {self.max_bag_size}')
        set_(self, 'max_bag_duration', finite_float('max_bag_duration', self.max_bag_duration,
                                                    minimum=0.0, maximum=MAX_BAG_DURATION))


class _FileStats:
    __slots__ = ('name', 'count', 'start', 'end')

    def __init__(self, name: str) -> None:
        self.name = name
        self.count = 0
        self.start = MAX_TIME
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
        super().__init__(path, version=WRITTEN_VERSION, storage_plugin=StoragePlugin.MCAP)
        self.options = options or WriterOptions()
        self.storage: Optional[McapFileWriter] = None
        self._finished_files: list[_FileStats] = []
        self._file: Optional[_FileStats] = None
        self._by_topic: dict[str, Connection] = {}
        self._type_hashes: dict[int, str] = {}
        self._max_size = self.options.max_bag_size
        self._max_duration_ns = int(self.options.max_bag_duration * NS_PER_S)

    # -- life cycle

    def open(self) -> None:
        """Create the bag directory and its first file.

        Raises:
            BagError: The directory exists already or cannot be created.
        """
        try:
            self.path.mkdir(mode=0o755, parents=True)
        except FileExistsError:
            raise BagError(f'{self.path}: exists already (a recording never overwrites a bag)'
                           ) from None
        except OSError as exc:
            raise BagError(f'{self.path}: cannot create the bag directory ({exc.strerror})'
                           ) from None
        self.storage = self._new_file()

    def _new_file(self) -> McapFileWriter:
        index = len(self._finished_files)
        name = f'{self.path.name}_{index}.mcap'
        self._file = _FileStats(name)
        return McapFileWriter(self.path / name, self.options.chunk_size,
                               self.options.flush_period)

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
        write_metadata(self.path, self._info())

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
        """Register a topic, once; a second call with the same type returns the same handle.

        Args:
            topic: Full topic name (``/odom``).
            type_name: ``pkg/msg/Type``.
            offered_qos: The publishers' offered profiles, recorded in the metadata.
            type_hash: ``RIHS01_…`` from the publisher; ``''``: computed where possible.
            serialization_format: ``cdr``.

        Returns:
            The handle to pass to ``write``.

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
                topic, type_name, msgdef=definition, rihs01=digest or NO_HASH,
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

        Raises:
            BagError: The bag is not open.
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
        """Close the open chunk and hand the file's bytes to the OS (no ``fsync``)."""
        if self.storage is not None:
            self.storage.flush()

    def flush_if_due(self) -> None:
        """Write the open chunk if its oldest message is ``flush_period`` old."""
        if self.storage is not None:
            self.storage.flush_if_due()

    def split(self) -> None:
        """Finish the current file and continue in ``NAME_<index+1>.mcap``.

        Raises:
            BagError: The bag is not open.
        """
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
        return yaml_text(self._info(extra))

