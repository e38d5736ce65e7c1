# Copyright 2026 twmr developers
# Licensed under the Apache License, Version 2.0 (see LICENSE).
"""Message types by name: normalised names and the installed Python classes.

Nothing here imports rclpy except ``deserialize``, when called.
"""
from __future__ import annotations

import importlib
from typing import Any, cast

from twmr_sim.errors import BagError

__all__ = ['MissingMessageTypeError', 'deserialize', 'message_type', 'normalize_type_name']


class MissingMessageTypeError(BagError):
    """A message type named in a bag is not installed as a Python ROS message package."""


def normalize_type_name(type_name: str) -> str:
    """Return ``pkg/msg/Type`` for ``pkg/msg/Type`` or the old-style ``pkg/Type``."""
    parts = type_name.strip().split('/')
    if len(parts) == 2 and all(parts):
        return f'{parts[0]}/msg/{parts[1]}'
    return type_name.strip()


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

