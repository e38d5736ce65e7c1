# Copyright 2026 twmr developers
# Licensed under the Apache License, Version 2.0 (see LICENSE).
"""What a bag directory's ``metadata.yaml`` says, field by field, for the reader (no rclpy).

``read_bag_metadata`` tells two failures apart: ``MetadataDamage`` for a file that does not
parse or has a field of the wrong type (the reader then sets it aside and reads the storage
files alone, as rosbag2's reindexing does), and ``BagError`` for a bag that asks for what the
reader does not support (a later version, another storage, compression).
"""
from __future__ import annotations

from pathlib import Path
from typing import Any, Mapping, NamedTuple

from rosbags.interfaces import Qos

from twmr_sim.bag.message_types import normalize_type_name
from twmr_sim.bag.metadata import load_metadata, METADATA_FILE
from twmr_sim.bag.qos import parse_offered_qos
from twmr_sim.errors import BagError

__all__ = ['MAX_METADATA_VERSION', 'BagMetadata', 'MetadataDamage', 'TopicRecord',
           'read_bag_metadata']

#: The latest ``metadata.yaml`` version read (rosbag2 of Jazzy writes 9).
MAX_METADATA_VERSION = 9


class MetadataDamage(BagError):
    """``metadata.yaml`` does not parse or has a field of the wrong type."""


class TopicRecord(NamedTuple):
    """What a bag records of a topic (in ``metadata.yaml`` or a storage file).

    Attributes:
        type: Message type, ``pkg/msg/Type``.
        serialization_format: ``cdr`` (``ros1`` for a ROS 1 bag).
        offered_qos: QoS profiles offered by the recorded publishers (empty: unknown).
        type_description_hash: ``RIHS01_…`` or ``''``.
    """

    type: str
    serialization_format: str
    offered_qos: tuple[Qos, ...]
    type_description_hash: str


class BagMetadata(NamedTuple):
    """A checked ``metadata.yaml``.

    Attributes:
        version: Its version, 1 to ``MAX_METADATA_VERSION``.
        storage: ``mcap`` or ``sqlite3``.
        file_names: The storage files, relative to the bag directory, in split order.
        topics: ``TopicRecord`` by topic name.
    """

    version: int
    storage: str
    file_names: list[str]
    topics: dict[str, TopicRecord]


def _shown(value: Any) -> str:
    """``value`` for an error message: its repr, cut to one short line."""
    text = ' '.join(repr(value).split())
    return text if len(text) <= 60 else text[:57] + '...'


def _entries(info: Mapping[str, Any], key: str, where: Path) -> list[Mapping[str, Any]]:
    """The mappings listed under ``key`` (none where it is absent)."""
    value = info.get(key)
    if value is None:
        return []
    if not isinstance(value, list) or not all(isinstance(x, Mapping) for x in value):
        raise MetadataDamage(f'{where}: {key}: expected a list of mappings, got '
                             f'{_shown(value)}')
    return value


def _strings(info: Mapping[str, Any], key: str, where: Path) -> list[Any]:
    """The list under ``key`` (empty where it is absent)."""
    value = info.get(key)
    if value is None:
        return []
    if not isinstance(value, list):
        raise MetadataDamage(f'{where}: {key}: expected a list of file names, got '
                             f'{_shown(value)}')
    return value


def _string(info: Mapping[str, Any], key: str, default: str, where: Path) -> str:
    value = info.get(key) or default
    if not isinstance(value, str):
        raise MetadataDamage(f'{where}: {key}: expected a string, got {_shown(value)}')
    return value


def _topic(index: int, entry: Mapping[str, Any], where: Path) -> tuple[str, TopicRecord]:
    topic = entry.get('topic_metadata')
    if not isinstance(topic, Mapping) or not isinstance(topic.get('name'), str) \
            or not isinstance(topic.get('type'), str) or not topic['name'] \
            or not topic['type']:
        raise MetadataDamage(f'{where}: topics_with_message_count[{index}]: expected '
                             f'topic_metadata with a name and a type, got {_shown(topic)}')
    name = topic['name']
    try:
        offered_qos = parse_offered_qos(topic.get('offered_qos_profiles'),
                                        f'{where}: topic {name}')
    except BagError as exc:
        raise MetadataDamage(str(exc)) from None
    return name, TopicRecord(normalize_type_name(topic['type']),
                             str(topic.get('serialization_format') or 'cdr'), offered_qos,
                             str(topic.get('type_description_hash') or ''))


def read_bag_metadata(directory: Path) -> BagMetadata:
    """The storage files and topics a bag directory's ``metadata.yaml`` lists.

    Args:
        directory: The bag directory.

    Returns:
        Its checked content.

    Raises:
        MetadataDamage: The file does not parse, or a field has the wrong type.
        BagError: It asks for a later version, another storage than mcap or sqlite3, or
            compression.
    """
    where = directory / METADATA_FILE
    try:
        info = load_metadata(directory)
    except BagError as exc:
        raise MetadataDamage(str(exc)) from None
    version = info.get('version')
    if not isinstance(version, int) or isinstance(version, bool) or version < 1:
        raise MetadataDamage(f'{where}: version: expected an integer from 1 to '
                             f'{MAX_METADATA_VERSION}, got {_shown(version)}')
    if version > MAX_METADATA_VERSION:
        raise BagError(f'{where}: unsupported metadata version {version!r} '
                       f'(expected 1 to {MAX_METADATA_VERSION})')
    storage = _string(info, 'storage_identifier', 'mcap', where)
    if storage not in ('mcap', 'sqlite3'):
        raise BagError(f'{where}: storage {storage!r} is not supported '
                       '(expected mcap or sqlite3)')
    compression = _string(info, 'compression_format', '', where)
    if compression:
        raise BagError(f'{where}: compressed bags ({compression}, mode '
                       f'{info.get("compression_mode") or "?"}) are not supported')
    names = _strings(info, 'relative_file_paths', where) or [
        f.get('path') for f in _entries(info, 'files', where)]
    if not names or not all(isinstance(n, str) and n for n in names):
        raise MetadataDamage(f'{where}: relative_file_paths: expected the storage file names, '
                             f'got {_shown(names)}')
    topics = dict(_topic(index, entry, where) for index, entry in
                  enumerate(_entries(info, 'topics_with_message_count', where)))
    return BagMetadata(version, storage, list(names), topics)
