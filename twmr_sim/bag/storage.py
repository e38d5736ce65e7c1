# Copyright 2026 twmr developers
# Licensed under the Apache License, Version 2.0 (see LICENSE).
"""What every storage file reader gives ``BagReader``: channels, counts, messages (no rclpy).

The three readers (``mcap_reader``, ``sqlite3_reader``, ``ros1_reader``) each open one file
and present it as a ``StorageFile``; ``BagReader`` merges them into one bag.
"""
from __future__ import annotations

from pathlib import Path
from typing import Iterator, NamedTuple, Optional, Protocol, Sequence

from rosbags.interfaces import MessageDefinition, MessageDefinitionFormat, Qos

from twmr_sim.errors import BagError

__all__ = ['NO_DEFINITION', 'BagMessage', 'ChannelInfo', 'SkippedRecord', 'StorageFile',
           'one_line', 'skipped_by_topic', 'skipped_note']

#: A channel whose file carries no message definition.
NO_DEFINITION = MessageDefinition(MessageDefinitionFormat.NONE, '')


def one_line(exc: BaseException) -> str:
    """An exception as one line for a message: its first line, else its type's name."""
    lines = str(exc).strip().splitlines()
    return lines[0].strip() if lines else type(exc).__name__


class BagMessage(NamedTuple):
    """One recorded message.

    Attributes:
        topic: Topic name as recorded (``/odom``; rosbag2 may store names without ``/``).
        type: Message type, ``pkg/msg/Type``.
        log_time_ns: Receive (log) time [ns]: system time since the epoch, or simulation time
            where the recorder ran on ``use_sim_time``.
        data: Serialized message, CDR with its 4-byte encapsulation header (a ROS 1 bag's
            messages are converted to CDR as they are read).
    """

    topic: str
    type: str
    log_time_ns: int
    data: bytes


class ChannelInfo(NamedTuple):
    """One channel (MCAP), topic row (sqlite3) or connection (ROS 1) of a storage file.

    Attributes:
        topic: Topic name as recorded.
        type: Message type, ``pkg/msg/Type`` (``''`` where the file does not say).
        serialization_format: ``cdr``, or ``ros1`` for a ROS 1 bag.
        offered_qos: QoS profiles offered by the recorded publishers (empty: unknown).
        type_description_hash: ``RIHS01_…``, or ``''`` where the file does not say.
        definition: The message definition the file carries for ``type``.
    """

    topic: str
    type: str
    serialization_format: str
    offered_qos: tuple[Qos, ...]
    type_description_hash: str
    definition: MessageDefinition


class SkippedRecord(NamedTuple):
    """A record of a damaged file that could not be trusted and was skipped.

    Attributes:
        path: The file (or, for a message that does not deserialise, the bag).
        offset: Where the record starts in the file [bytes]; ``None`` where not known.
        reason: What is wrong with it, one line.
        lost: ``((topic, messages), …)``: the messages it cost, per topic, where known
            (``''`` for messages whose topic is not known); empty: not known.
    """

    path: Path
    offset: Optional[int]
    reason: str
    lost: tuple[tuple[str, int], ...] = ()

    def __str__(self) -> str:
        where = f' at byte {self.offset}' if self.offset is not None else ''
        return f'{self.path}{where}: {" ".join(self.reason.split())}'


def skipped_by_topic(records: Sequence[SkippedRecord]) -> dict[str, int]:
    """Messages lost per topic in ``records`` (where known; ``''``: topic not known)."""
    lost: dict[str, int] = {}
    for record in records:
        for topic, messages in record.lost:
            lost[topic] = lost.get(topic, 0) + messages
    return lost


def skipped_note(records: Sequence[SkippedRecord]) -> str:
    """One line on the damaged records skipped: how many, what they cost, the first one.

    Returns:
        For example ``skipped 2 damaged record(s), losing /odom 9, /reference 9; the first:
        bag_0.mcap at byte 1204: chunk checksum mismatch``; ``''`` for no record.
    """
    if not records:
        return ''
    lost = skipped_by_topic(records)
    counts = ', '.join(f'{topic or "unknown topic"} {n}' for topic, n in sorted(lost.items()))
    unknown = sum(1 for r in records if not r.lost)
    cost = f'losing {counts}' if counts else ''
    if unknown:
        cost += (' and ' if cost else '') + f'{unknown} of unknown content'
    return f'skipped {len(records)} damaged record(s), {cost}; the first: {records[0]}'


class StorageFile(Protocol):
    """One storage file opened for reading.

    Attributes:
        path: The file.
        channels: ``ChannelInfo`` by the file's channel (connection) id.
        counts: Readable messages by channel id.
        start_ns: Log time of the first message [ns] (0 without messages).
        end_ns: Log time of the last message [ns] (0 without messages).
        truncated: The file was read by recovery (no valid footer or summary).
        skipped: Records skipped as damaged, so far (reading messages may add more).
    """

    path: Path
    channels: dict[int, ChannelInfo]
    counts: dict[int, int]
    start_ns: int
    end_ns: int
    truncated: bool
    skipped: list[SkippedRecord]

    @property
    def message_count(self) -> int:
        """Readable messages in the file."""

    def messages(self, topics: Optional[set[str]], start_ns: Optional[int]
                 ) -> Iterator[BagMessage]:
        """Messages in log time order, of ``topics`` only (``None``: all), from ``start_ns``.

        Raises:
            BagError: The file cannot be read on (a damage that ends the file's stream).
        """


def check_magic(path: Path, magic: bytes, expected: str) -> None:
    """Refuse a file that cannot be opened, is empty, or does not start with ``magic``.

    Args:
        path: The storage file.
        magic: The bytes its format starts with.
        expected: What the file should be, for the message (``an SQLite 3 database``).

    Raises:
        BagError: ``PATH: cannot be opened``, ``file is empty``, or ``not EXPECTED``.
    """
    try:
        with path.open('rb') as stream:
            head = stream.read(len(magic))
    except OSError as exc:
        raise BagError(f'{path}: cannot be opened ({exc.strerror})') from None
    if not head:
        raise BagError(f'{path}: file is empty (0 bytes)')
    if head != magic:
        raise BagError(f'{path}: not {expected}')
