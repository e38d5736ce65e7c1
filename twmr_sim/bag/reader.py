# Copyright 2026 twmr developers
# Licensed under the Apache License, Version 2.0 (see LICENSE).
"""Read rosbag2 bags (MCAP or sqlite3 storage) and ROS 1 bags, without rosbag2 and rclpy.

Accepted inputs:
    * a rosbag2 bag directory with ``metadata.yaml`` (versions 1 to 9, storage ``mcap`` or
      ``sqlite3``; the file list comes from ``relative_file_paths`` or, where that is absent,
      from ``files``), split over any number of files;
    * a bag directory without ``metadata.yaml`` (a recording that was killed before it could
      write one): its ``*.mcap`` files, else its ``*.db3`` files, else its ROS 1 ``*.bag``
      files, in split order;
    * a lone ``.mcap``, ``.db3`` or ROS 1 ``.bag`` file: topics, types, QoS and counts come
      from the file.

MCAP files are read by ``mcap_reader``, sqlite3 files and ROS 1 bags through rosbags
(``sqlite3_reader``, ``ros1_reader``; a ROS 1 bag's messages come as CDR). Messages
deserialise through rosbags' type store (``message_types``).

A truncated ``.mcap`` file is read as far as it goes and listed in
``BagReader.recovered_files``; records that cannot be trusted (and messages that do not
deserialise) are skipped and listed in ``BagReader.skipped_records``, with the messages they
cost per topic; a ``metadata.yaml`` that does not parse or has a field of the wrong type is
set aside for the storage files alone. ``BagReader.warning`` says all that in one line. Every
failure raises ``twmr_sim.errors.BagError`` with a one-line message that names the file and
says what is missing or wrong.
"""
from __future__ import annotations

from dataclasses import dataclass
import heapq
import os
from pathlib import Path
import re
from typing import Any, Iterable, Iterator, Mapping, Optional

from rosbags.interfaces import Qos

from twmr_sim.bag.mcap_reader import McapFileReader
from twmr_sim.bag.message_types import MessageDataError, MessageTypes
from twmr_sim.bag.metadata import METADATA_FILE
from twmr_sim.bag.metadata_fields import MetadataDamage, read_bag_metadata, TopicRecord
from twmr_sim.bag.ros1_reader import Ros1FileReader
from twmr_sim.bag.sqlite3_reader import Sqlite3FileReader
from twmr_sim.bag.storage import BagMessage, skipped_note, SkippedRecord, StorageFile
from twmr_sim.errors import BagError

__all__ = ['STORAGES', 'BagMessage', 'BagReader', 'SkippedRecord', 'TopicInfo']

#: Storage by file suffix: what a bag directory or a lone file can hold.
STORAGES = {'.mcap': 'mcap', '.db3': 'sqlite3', '.bag': 'ros1'}


@dataclass(frozen=True)
class TopicInfo:
    """What a bag says about one topic.

    Attributes:
        name: Topic name as recorded.
        type: Message type, ``pkg/msg/Type``.
        serialization_format: ``cdr`` (``ros1`` for a ROS 1 bag, read as CDR).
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


def _split_order(path: Path) -> list[Any]:
    """Sort key putting ``bag_2.mcap`` before ``bag_10.mcap``."""
    return [int(token) if token.isdigit() else token
            for token in re.split(r'(\d+)', path.name)]


class BagReader:
    """A bag (directory or lone file; module docstring) opened for reading.

    Attributes:
        path: What was opened.
        storage: ``mcap``, ``sqlite3`` or ``ros1``.
        files: The storage files, in split order.
        metadata_version: ``metadata.yaml`` version, ``None`` without ``metadata.yaml``.
        topics: ``TopicInfo`` by topic name.
        message_count: Readable messages in all files.
        start_time_ns: Log time of the first message [ns].
        end_time_ns: Log time of the last message [ns].
        recovered_files: Files that had no valid footer or summary (read by recovery).
        message_types: The bag's types (``deserialized`` uses them).

    A ``metadata.yaml`` that does not parse or has a field of the wrong type is set aside
    (``metadata_warning``) and the directory's storage files are read as if it were absent.

    Args:
        path: Bag directory, its ``metadata.yaml``, or an ``.mcap``, ``.db3`` or ``.bag`` file.
        allow_empty: Accept a bag without messages (else ``BagError``).

    Raises:
        BagError: The path does not exist, is not a bag, lists missing files, uses storage or
            compression this reader does not support, is damaged beyond recovery, or (unless
            ``allow_empty``) holds no message.
    """

    def __init__(self, path: 'str | os.PathLike[str]', *, allow_empty: bool = False) -> None:
        self.path = Path(path)
        self.metadata_version: Optional[int] = None
        self.storage = 'mcap'
        self._metadata_damage = ''
        self._skipped: list[SkippedRecord] = []
        self._skipped_seen: set[tuple[str, int, bytes]] = set()
        metadata: dict[str, TopicRecord] = {}
        if not self.path.exists():
            raise BagError(f'{self.path}: no such bag (file or directory does not exist)')
        if self.path.is_file() and self.path.name == METADATA_FILE:
            self.path = self.path.parent
        if self.path.is_dir():
            metadata_file = self.path / METADATA_FILE
            if metadata_file.is_file():
                try:
                    info = read_bag_metadata(self.path)
                    self.metadata_version, self.storage = info.version, info.storage
                    metadata = info.topics
                    self.files = tuple(self._resolve_file(metadata_file, n)
                                       for n in info.file_names)
                except MetadataDamage as damage:  # as rosbag2's reindexing: the files alone
                    self._metadata_damage = str(damage)
                    self.files = self._found_files()
            else:
                self.files = self._found_files()
        elif self.path.suffix in STORAGES:
            self.storage = STORAGES[self.path.suffix]
            self.files = (self.path,)
        else:
            raise BagError(f'{self.path}: not a bag (expected a bag directory, or an .mcap, '
                           '.db3 or ROS 1 .bag file)')
        self.message_types = MessageTypes(ros1=self.storage == 'ros1')
        try:
            self._sources = [self._open(f) for f in self.files]
        except BagError as exc:
            raise self._error(str(exc)) from None
        for source in self._sources:
            for channel in source.channels.values():
                self.message_types.define(channel.type, channel.definition)
        self.recovered_files = tuple(s.path for s in self._sources if s.truncated)
        self.topics = self._merge_topics(metadata)
        self.message_count = sum(t.message_count for t in self.topics.values())
        with_messages = [s for s in self._sources if s.message_count]
        self.start_time_ns = min((s.start_ns for s in with_messages), default=0)
        self.end_time_ns = max((s.end_ns for s in with_messages), default=0)
        if self.message_count == 0 and not allow_empty:
            if self.recovered_files:
                raise self._error(
                    f'{self.recovered_files[0]}: truncated MCAP file with no complete '
                    'message record (nothing readable)')
            raise self._error(f'{self.path}: bag is empty (no messages)')

    @property
    def duration_ns(self) -> int:
        """Time from the first to the last message [ns]."""
        return self.end_time_ns - self.start_time_ns

    @property
    def skipped_records(self) -> tuple[SkippedRecord, ...]:
        """Damaged records skipped so far: found on opening, and while reading messages."""
        return tuple(r for s in self._sources for r in s.skipped) + tuple(self._skipped)

    @property
    def metadata_warning(self) -> str:
        """Why ``metadata.yaml`` was not used and the storage files were read alone; or ``''``."""
        if not self._metadata_damage:
            return ''
        return f'{self._metadata_damage}; read the storage files alone instead'

    @property
    def warning(self) -> str:
        """One line on what was not read as recorded; ``''`` for an intact bag.

        It joins ``metadata_warning`` and the records skipped so far, with the messages they
        cost per topic (``storage.skipped_note``).
        """
        return '; '.join(part for part in (self.metadata_warning,
                                           skipped_note(self.skipped_records)) if part)

    def _error(self, message: str) -> BagError:
        """``message`` as a ``BagError``, with why ``metadata.yaml`` could not help."""
        if self._metadata_damage:
            message += f' (and {self._metadata_damage})'
        return BagError(message)

    def __enter__(self) -> 'BagReader':
        return self

    def __exit__(self, *exc_info: object) -> None:
        return None

    def __repr__(self) -> str:
        return (f'BagReader({str(self.path)!r}, storage={self.storage}, '
                f'files={len(self.files)}, topics={len(self.topics)}, '
                f'messages={self.message_count})')

    def _found_files(self) -> tuple[Path, ...]:
        """A directory's storage files without ``metadata.yaml``: one storage, split order."""
        for suffix, storage in STORAGES.items():
            found = sorted(self.path.glob(f'*{suffix}'), key=_split_order)
            if found:
                self.storage = storage
                return tuple(found)
        if self._metadata_damage:
            raise BagError(f'{self._metadata_damage}, and the bag has no .mcap, .db3 or .bag '
                           'file to read instead')
        raise BagError(f'{self.path}: not a bag (no {METADATA_FILE} and no .mcap, .db3 or '
                       '.bag file)')

    def _open(self, path: Path) -> StorageFile:
        if self.storage == 'sqlite3':
            return Sqlite3FileReader(path)
        if self.storage == 'ros1':
            return Ros1FileReader(path, self.message_types)
        return McapFileReader(path)

    def _resolve_file(self, metadata_file: Path, name: str) -> Path:
        candidate = self.path / name
        if candidate.is_file():
            return candidate
        # rosbag2 of Foxy wrote the bag directory's name in front of the file name.
        fallback = self.path / Path(name).name
        if fallback.is_file():
            return fallback
        raise BagError(f'{metadata_file}: lists storage file {name}, which is missing')

    def _merge_topics(self, metadata: Mapping[str, TopicRecord]) -> dict[str, TopicInfo]:
        counts: dict[str, int] = {}
        from_files: dict[str, TopicRecord] = {}
        for source in self._sources:
            for channel_id, channel in source.channels.items():
                counts[channel.topic] = counts.get(channel.topic, 0) \
                    + source.counts.get(channel_id, 0)
                if channel.topic not in from_files:
                    from_files[channel.topic] = TopicRecord(
                        channel.type, channel.serialization_format, channel.offered_qos,
                        channel.type_description_hash)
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
        """Iterate messages in log time order across all files (data as CDR).

        Args:
            topics: Only these topics (with or without leading ``/``); ``None``: all.
            start_ns: Only messages logged at or after this time [ns].

        Raises:
            BagError: A requested topic is not in the bag; a file is damaged beyond reading.
        """
        wanted = None if topics is None else set(self.require_topics(topics))
        streams = [s.messages(wanted, start_ns) for s in self._sources if s.message_count]
        if len(streams) == 1:
            return streams[0]
        return heapq.merge(*streams, key=lambda m: m.log_time_ns)

    def deserialized(self, topics: Optional[Iterable[str]] = None
                     ) -> Iterator[tuple[BagMessage, Any]]:
        """Iterate ``(BagMessage, message)`` pairs in time order; no rclpy.

        The messages are rosbags objects with the ROS message's field names (arrays as
        numpy arrays). One that does not deserialise is skipped and added to
        ``skipped_records``.

        Raises:
            MissingMessageTypeError: A selected topic's type is not known.
            BagError: As ``messages``.
        """
        for message in self.messages(topics):
            type_name = message.type or self.topics[message.topic].type
            try:
                yield message, self.message_types.deserialize(message.data, type_name)
            except MessageDataError as exc:
                key = (message.topic, message.log_time_ns, message.data)
                if key not in self._skipped_seen:  # once, however often it is read
                    self._skipped_seen.add(key)
                    self._skipped.append(SkippedRecord(
                        self.path, None, f'message on {message.topic} logged at '
                                         f'{message.log_time_ns} ns: {exc}',
                        ((message.topic, 1),)))
