# Copyright 2026 twmr developers
# Licensed under the Apache License, Version 2.0 (see LICENSE).
"""Message definitions and type hashes for a bag's schemas (no rclpy).

Known Jazzy types come from rosbags' type store; others are registered from the installed
``.msg`` files (``share/<pkg>/msg`` under ``AMENT_PREFIX_PATH`` or this Python's prefix).
"""
from __future__ import annotations

import os
from pathlib import Path
import re
import sys
import threading
from typing import Any, Optional

__all__ = ['message_definition', 'register_installed']

_PRIMITIVES = frozenset({
    'bool', 'byte', 'char', 'float32', 'float64', 'int8', 'uint8', 'int16', 'uint16',
    'int32', 'uint32', 'int64', 'uint64', 'string', 'wstring'})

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
    """Return the message types that a ``.msg`` text refers to, as ``pkg/msg/Type``."""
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


def register_installed(store: Any, type_name: str) -> bool:
    """Register ``type_name`` and what it uses from installed ``.msg`` files.

    Args:
        store: A rosbags ``Typestore``.
        type_name: ``pkg/msg/Type``.

    Returns:
        Whether every ``.msg`` file needed was found (and registered).

    Raises:
        TypesysError: A ``.msg`` file cannot be parsed or clashes with a registered type.
    """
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

    Args:
        type_name: ``pkg/msg/Type``.

    Returns:
        ``(definition, hash)``; ``('', '')`` where the type cannot be found.
    """
    from rosbags.typesys import TypesysError

    with _typestore_lock:
        store = _get_typestore()
        if type_name not in store.fielddefs:
            try:
                if not register_installed(store, type_name):
                    return '', ''
            except (TypesysError, OSError, ValueError, KeyError):
                return '', ''
        try:
            definition, _ = store.generate_msgdef(type_name, ros_version=2)
            return definition, store.hash_rihs01(type_name)
        except (TypesysError, KeyError, ValueError):
            return '', ''
