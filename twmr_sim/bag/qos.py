# Copyright 2026 twmr developers
# Licensed under the Apache License, Version 2.0 (see LICENSE).
"""Offered and requested QoS: what a bag records of its publishers, what a recorder asks for.

No rclpy: a profile from the ROS graph is read through its attributes.
"""
from __future__ import annotations

from typing import Any, cast, Mapping, NamedTuple, Sequence

from rosbags.interfaces import (
    Qos,
    QosDurability,
    QosHistory,
    QosLiveliness,
    QosReliability,
    QosTime,
)
from rosbags.rosbag2.metadata import dump_qos_v9, parse_qos
import yaml

from twmr_control.core.time import NS_PER_S
from twmr_sim.bag.metadata import yaml_text
from twmr_sim.errors import BagError

__all__ = [
    'SubscriptionQos',
    'parse_offered_qos',
    'qos_from_profile',
    'qos_yaml',
    'request_qos',
]


class SubscriptionQos(NamedTuple):
    """The QoS a recorder requests for one topic.

    Attributes:
        reliable: Reliable (else best effort).
        transient_local: Transient local (else volatile).
        depth: Keep-last depth [messages].
    """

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

    Returns:
        The profile to subscribe with.
    """
    reliable = all(q.reliability == QosReliability.RELIABLE for q in offered)
    transient_local = bool(offered) and all(
        q.durability == QosDurability.TRANSIENT_LOCAL for q in offered)
    return SubscriptionQos(reliable, transient_local, int(depth))


def qos_yaml(profiles: Sequence[Qos]) -> str:
    """Return offered profiles as the YAML string rosbag2 (version 9) puts in MCAP channels.

    Args:
        profiles: The publishers' offered profiles.

    Returns:
        Policy names (``reliable``, ``transient_local``, …); ``''`` for no profile.
    """
    if not profiles:
        return ''
    return yaml_text(dump_qos_v9(list(profiles)))


def _enum(enum_type: Any, value: Any, unknown: Any) -> Any:
    try:
        return enum_type(int(value))
    except (TypeError, ValueError):
        return unknown


def _qos_time(duration: Any) -> QosTime:
    seconds, nanoseconds = divmod(int(duration.nanoseconds), NS_PER_S)
    return QosTime(seconds, nanoseconds)


def qos_from_profile(profile: Any) -> Qos:
    """Convert a publisher's QoS as the ROS graph reports it to rosbags' form.

    Args:
        profile: An ``rclpy.qos.QoSProfile`` (policies as integer enums, durations with
            ``nanoseconds``).

    Returns:
        The profile; a policy rosbags does not know is ``UNKNOWN``.
    """
    return Qos(
        _enum(QosHistory, profile.history, QosHistory.UNKNOWN),
        int(profile.depth),
        _enum(QosReliability, profile.reliability, QosReliability.UNKNOWN),
        _enum(QosDurability, profile.durability, QosDurability.UNKNOWN),
        _qos_time(profile.deadline),
        _qos_time(profile.lifespan),
        _enum(QosLiveliness, profile.liveliness, QosLiveliness.UNKNOWN),
        _qos_time(profile.liveliness_lease_duration),
        bool(profile.avoid_ros_namespace_conventions),
    )


# What rosbags' parse_qos needs and rosbag2 bags do not always hold: every key present, policy
# names without surrounding spaces, a bool never read as a policy number, an integer depth.

def _policy(value: Any) -> Any:
    if isinstance(value, str):
        return value.strip()
    if isinstance(value, int) and not isinstance(value, bool):
        return value
    return 'unknown'


def _integer(value: Any) -> int:
    try:
        return int(value)
    except (TypeError, ValueError, OverflowError):  # OverflowError: int(float('inf'))
        return 0


def _time(value: Any) -> dict[str, int]:
    if isinstance(value, Mapping):
        return {'sec': _integer(value.get('sec', 0)), 'nsec': _integer(value.get('nsec', 0))}
    return {'sec': 0, 'nsec': 0}


def _complete(item: Mapping[str, Any]) -> dict[str, Any]:
    depth = _integer(item.get('depth', 0))
    return {
        'history': _policy(item.get('history')),
        'depth': depth,
        'reliability': _policy(item.get('reliability')),
        'durability': _policy(item.get('durability')),
        'deadline': _time(item.get('deadline')),
        'lifespan': _time(item.get('lifespan')),
        'liveliness': _policy(item.get('liveliness')),
        'liveliness_lease_duration': _time(item.get('liveliness_lease_duration')),
        'avoid_ros_namespace_conventions': bool(
            item.get('avoid_ros_namespace_conventions', False)),
    }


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
        raise BagError(f'{where}: offered_qos_profiles: expected a sequence of QoS mappings, '
                       f'got {type(items).__name__}')
    return tuple(parse_qos(cast(Any, [_complete(item) for item in items])))
