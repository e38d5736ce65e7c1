# Copyright 2026 twmr developers
# Licensed under the Apache License, Version 2.0 (see LICENSE).
"""A bag directory's ``metadata.yaml``: loading it and writing it whole (no rclpy)."""
from __future__ import annotations

import os
from pathlib import Path
from typing import Any, cast, Literal, Mapping

import yaml

from twmr_sim.errors import BagError

__all__ = ['METADATA_FILE', 'WRITTEN_VERSION', 'load_metadata', 'write_metadata', 'yaml_text']

METADATA_FILE = 'metadata.yaml'
#: The metadata version the writer produces (rosbag2 of Jazzy).
WRITTEN_VERSION: Literal[9] = 9


def yaml_text(document: Any) -> str:
    """Return ``document`` as block-style YAML in rosbag2's key order, without end spaces."""
    return str(yaml.safe_dump(document, sort_keys=False, default_flow_style=False)).strip()


def load_metadata(path: 'str | os.PathLike[str]') -> Mapping[str, Any]:
    """Return the ``rosbag2_bagfile_information`` mapping of a bag directory.

    Args:
        path: The bag directory.

    Raises:
        BagError: ``metadata.yaml`` cannot be read, is not YAML, or holds no
            ``rosbag2_bagfile_information`` mapping.
    """
    metadata_file = Path(path) / METADATA_FILE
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
    return cast(Mapping[str, Any], info)


def write_metadata(path: Path, info: Mapping[str, Any]) -> None:
    """Write ``metadata.yaml`` into bag directory ``path`` through a temporary file.

    The file is synced and then renamed over ``metadata.yaml``, so a reader never finds it
    half-written.

    Args:
        path: The bag directory.
        info: The ``rosbag2_bagfile_information`` mapping.
    """
    metadata_file = path / METADATA_FILE
    text = yaml.safe_dump({'rosbag2_bagfile_information': dict(info)}, sort_keys=False,
                          default_flow_style=False)
    temporary = metadata_file.with_suffix('.yaml.tmp')
    with temporary.open('w', encoding='utf-8') as stream:
        stream.write(text)
        stream.flush()
        os.fsync(stream.fileno())
    os.replace(temporary, metadata_file)
