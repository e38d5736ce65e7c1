# Copyright 2026 twmr developers
# Licensed under the Apache License, Version 2.0 (see LICENSE).
"""Waypoint files: x, y [m] in the odom frame and an optional heading [deg], YAML or CSV.

YAML: a list, or a mapping with a ``waypoints`` list, whose items are ``[x, y]``,
``[x, y, heading_deg]`` or ``{x: …, y: …, heading_deg: …}``. CSV (``.csv``): one waypoint a
line, ``x,y[,heading_deg]``; an optional header line, blank lines and ``#`` comments are
skipped. A file that does not parse is one ``ConfigFileError`` naming the file and the line.
Headings are used at the two ends only (``spline``).
"""
from __future__ import annotations

import csv
import math
from pathlib import Path
from typing import Any, List, Optional, Tuple

import yaml

from twmr_control.core.errors import ConfigFileError

Waypoint = Tuple[float, float, Optional[float]]  # x [m], y [m], heading [rad] or None


def _number(text: Any, where: str, what: str) -> float:
    if isinstance(text, bool):
        raise ConfigFileError(f'{where}: expected a number for {what}, got {text!r}')
    try:
        value = float(text)
    except (TypeError, ValueError):
        raise ConfigFileError(f'{where}: expected a number for {what}, got {text!r}') from None
    if not math.isfinite(value):
        raise ConfigFileError(f'{where}: expected a finite number for {what}, got {text!r}')
    return value


def _waypoint(values: List[Any], where: str) -> Waypoint:
    if len(values) not in (2, 3):
        raise ConfigFileError(f'{where}: expected x, y[, heading_deg], got {values!r}')
    x, y = _number(values[0], where, 'x'), _number(values[1], where, 'y')
    heading = None
    if len(values) == 3 and values[2] not in (None, ''):
        heading = math.radians(_number(values[2], where, 'heading_deg'))
    return x, y, heading


def _read_csv(path: Path, text: str) -> List[Waypoint]:
    points: List[Waypoint] = []
    for number, row in enumerate(csv.reader(text.splitlines()), start=1):
        cells = [cell.strip() for cell in row]
        if not any(cells) or cells[0].startswith('#'):
            continue
        if not points and cells[0].lower() == 'x':
            continue  # header
        points.append(_waypoint(cells, f'{path}:{number}'))
    return points


def _read_yaml(path: Path, text: str) -> List[Waypoint]:
    try:
        root = yaml.compose(text)
    except yaml.MarkedYAMLError as exc:
        mark = exc.problem_mark or exc.context_mark
        line = mark.line + 1 if mark is not None else 1
        raise ConfigFileError(f'{path}:{line}: not valid YAML ({exc.problem})') from None
    if isinstance(root, yaml.MappingNode):
        found = [value for key, value in root.value if key.value == 'waypoints']
        if not found:
            raise ConfigFileError(f'{path}:{root.start_mark.line + 1}: expected a list of '
                                  'waypoints or a mapping with a waypoints list')
        root = found[0]
    if not isinstance(root, yaml.SequenceNode):
        line = root.start_mark.line + 1 if root is not None else 1
        raise ConfigFileError(f'{path}:{line}: expected a list of waypoints')
    points = []
    for item in root.value:
        where = f'{path}:{item.start_mark.line + 1}'
        if isinstance(item, yaml.SequenceNode):
            values = [getattr(node, 'value', None) for node in item.value]
        elif isinstance(item, yaml.MappingNode):
            fields = {key.value: value.value for key, value in item.value}
            unknown = sorted(set(fields) - {'x', 'y', 'heading_deg'})
            if unknown or 'x' not in fields or 'y' not in fields:
                raise ConfigFileError(f'{where}: expected x, y and an optional heading_deg, '
                                      f'got {", ".join(sorted(fields)) or "nothing"}')
            values = [fields['x'], fields['y']] + (
                [fields['heading_deg']] if 'heading_deg' in fields else [])
        else:
            raise ConfigFileError(f'{where}: expected [x, y] or {{x, y}}, got {item.value!r}')
        points.append(_waypoint(values, where))
    return points


def read_waypoints(path: Path) -> List[Waypoint]:
    """The waypoints of a YAML or CSV file (module docstring).

    Raises:
        ConfigFileError: The file cannot be read, or a line does not parse (``FILE:LINE:``).
    """
    path = Path(path)
    try:
        text = path.read_text()
    except OSError as exc:
        raise ConfigFileError(f'{path}: cannot read ({exc.strerror})') from None
    if path.suffix.lower() == '.csv':
        return _read_csv(path, text)
    return _read_yaml(path, text)
