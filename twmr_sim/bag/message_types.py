# Copyright 2026 twmr developers
# Licensed under the Apache License, Version 2.0 (see LICENSE).
"""Message types by name: normalised names, deserialisation without rclpy, installed classes.

Deserialisation and the ROS 1 → CDR conversion go through rosbags' type store
(``MessageTypes``): a ROS 2 bag's types are read with ROS 2 Jazzy's definitions, then with the
definitions the bag carries, then with the installed ``.msg`` files; a ROS 1 bag's with the
definitions it carries (ROS 2's ``std_msgs/msg/Header``, which has no ``seq``, as rosbags'
converter does). Only ``message_type`` imports ROS Python packages (for the player and the
recorder); nothing here imports rclpy.
"""
from __future__ import annotations

import importlib
import re
import threading
from typing import Any, cast, Optional

from rosbags.interfaces import MessageDefinition, MessageDefinitionFormat, Nodetype
from rosbags.serde import SerdeError
from rosbags.typesys import get_types_from_idl, get_types_from_msg, get_typestore, Stores
from rosbags.typesys.base import TypesysError
from rosbags.typesys.store import Typestore

from twmr_sim.bag.message_definitions import register_installed
from twmr_sim.bag.storage import one_line
from twmr_sim.errors import BagError

__all__ = ['MessageDataError', 'MessageTypes', 'MissingMessageTypeError', 'deserialize',
           'message_type', 'normalize_type_name']

_HEADER = 'std_msgs/msg/Header'
# Longest fixed array of strings or messages a bag's definition may declare.
_MAX_UNROLLED = 4096
_TYPE_NAME = re.compile(r'[A-Za-z_]\w*/msg/[A-Za-z_]\w*')
_IDL_SEPARATOR = '=' * 80 + '\n'
# What parsing a definition from a damaged file can raise inside rosbags' type system.
_DEFINITION_ERRORS = (TypesysError, KeyError, ValueError, IndexError, TypeError, SyntaxError,
                      RecursionError)


class MissingMessageTypeError(BagError):
    """A message type named in a bag is not known (nor installed, for ``message_type``)."""


class MessageDataError(BagError):
    """A message's serialized bytes cannot be read as its type."""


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


def _parse(definition: MessageDefinition, type_name: str) -> dict[str, Any]:
    """The types a bag's definition of ``type_name`` defines (rosbags' parse trees)."""
    if definition.format == MessageDefinitionFormat.MSG:
        return dict(get_types_from_msg(definition.data, type_name))
    if definition.format == MessageDefinitionFormat.IDL:
        types: dict[str, Any] = {}
        if definition.data.startswith(f'{_IDL_SEPARATOR}IDL: '):
            for section in definition.data.split(_IDL_SEPARATOR)[1:]:
                types.update(get_types_from_idl(section.partition('\n')[2]))
        else:
            types.update(get_types_from_idl(definition.data))
        return types
    return {}


def _check_arrays(types: dict[str, Any]) -> None:
    """Refuse fixed arrays of strings or messages longer than ``_MAX_UNROLLED``.

    rosbags' code generator writes one line per element of such an array, so a damaged
    bound (``Point[999999999999]``) would hang it.

    Raises:
        ValueError: Naming the field.
    """
    for type_name, (_, fields) in types.items():
        for field, description in fields:
            if description[0] != Nodetype.ARRAY:
                continue
            element, length = description[1]
            unrolled = element[0] == Nodetype.NAME or element[1][0] == 'string'
            if unrolled and length > _MAX_UNROLLED:
                raise ValueError(f'{type_name}.{field}: expected a fixed array of at most '
                                 f'{_MAX_UNROLLED} strings or messages, got {length}')


class MessageTypes:
    """The message types of one bag: CDR deserialisation and ROS 1 → CDR conversion.

    Args:
        ros1: The bag is a ROS 1 bag: its types come from its own definitions only.
    """

    def __init__(self, *, ros1: bool = False) -> None:
        self.ros1 = ros1
        self._store: Typestore = get_typestore(Stores.EMPTY if ros1 else Stores.ROS2_JAZZY)
        self._jazzy_header = get_typestore(Stores.ROS2_JAZZY).fielddefs[_HEADER] if ros1 \
            else None
        self._definitions: dict[str, MessageDefinition] = {}
        self._known: dict[str, Optional[str]] = {}  # type -> None (usable) or why not
        self._lock = threading.Lock()

    def define(self, type_name: str, definition: MessageDefinition) -> None:
        """Note the definition a bag carries for ``type_name`` (the first one given counts)."""
        if definition.format != MessageDefinitionFormat.NONE and definition.data:
            self._definitions.setdefault(normalize_type_name(type_name), definition)

    def _register(self, name: str) -> Optional[str]:
        """Make ``name`` usable; ``None``, or why it cannot be."""
        store = self._store
        damaged = ''
        if name not in store.fielddefs and name in self._definitions:
            try:
                types = _parse(self._definitions[name], name)
                if self._jazzy_header is not None and _HEADER in types:
                    types[_HEADER] = self._jazzy_header
                _check_arrays(types)
                store.register({k: v for k, v in types.items() if k not in store.fielddefs})
            except _DEFINITION_ERRORS as exc:  # an installed definition may still do
                damaged = f'; the bag\'s definition cannot be used ({one_line(exc)})'
            if name not in store.fielddefs and not damaged:
                damaged = '; the bag\'s definition does not define it'
        if name not in store.fielddefs and not self.ros1 and _TYPE_NAME.fullmatch(name):
            try:
                register_installed(store, name)
            except _DEFINITION_ERRORS + (OSError, UnicodeDecodeError):
                pass
        if name not in store.fielddefs:
            where = 'the bag defines it' if self.ros1 else \
                'ROS 2 Jazzy has it, the bag defines it or it is installed'
            return f'message type {name} is not known (expected that {where}){damaged}'
        try:
            store.get_msgdef(name)  # generates the (de)serialisers, checks every field type
        except _DEFINITION_ERRORS as exc:
            return f'message type {name}: its definition cannot be used ({one_line(exc)})'
        return None

    def _check(self, type_name: str) -> str:
        name = normalize_type_name(type_name)
        with self._lock:
            if name not in self._known:
                self._known[name] = self._register(name)
            reason = self._known[name]
        if reason is not None:
            raise MissingMessageTypeError(reason)
        return name

    def deserialize(self, data: bytes, type_name: str) -> Any:
        """Turn serialized CDR bytes into a rosbags message object.

        Args:
            data: CDR with its 4-byte encapsulation header.
            type_name: ``pkg/msg/Type`` or ``pkg/Type``.

        Returns:
            The message, with the field names of the ROS message (arrays as numpy arrays).

        Raises:
            MissingMessageTypeError: The type is not known.
            MessageDataError: ``data`` is not a message of that type.
        """
        name = self._check(type_name)
        try:
            return self._store.deserialize_cdr(data, name)
        except (SerdeError, AssertionError, IndexError, KeyError, OverflowError) as exc:
            raise MessageDataError(f'{name}: expected CDR data of that type, got data that '
                                   f'does not deserialise ({one_line(exc)})') from None

    def ros1_to_cdr(self, data: bytes, type_name: str) -> bytes:
        """Convert a ROS 1 serialized message to CDR (what a ROS 2 publisher sends).

        Raises:
            MissingMessageTypeError: The type is not known.
            MessageDataError: ``data`` is not a ROS 1 message of that type.
        """
        name = self._check(type_name)
        try:
            return bytes(self._store.ros1_to_cdr(data, name))
        except (SerdeError, AssertionError, IndexError, KeyError, OverflowError) as exc:
            raise MessageDataError(f'{name}: expected ROS 1 data of that type, got data that '
                                   f'does not convert ({one_line(exc)})') from None


_default_types: Optional[MessageTypes] = None
_default_lock = threading.Lock()


def deserialize(data: bytes, type_name: str) -> Any:
    """Turn serialized CDR bytes into a rosbags message object (ROS 2 Jazzy or installed types).

    Raises:
        MissingMessageTypeError: The type is not known.
        MessageDataError: ``data`` is not a message of that type.
    """
    global _default_types
    with _default_lock:
        if _default_types is None:
            _default_types = MessageTypes()
    return _default_types.deserialize(data, type_name)
