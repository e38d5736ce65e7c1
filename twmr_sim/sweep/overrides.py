# Copyright 2026 twmr developers
# Licensed under the Apache License, Version 2.0 (see LICENSE).
"""Dotted ``NODE.PARAM`` values: applied to parameter files, and written as ``--set`` text."""
from __future__ import annotations

from typing import Any, Dict, List, Mapping, Tuple

import yaml

from twmr_control.core.errors import ParameterError
from twmr_control.core.parameters import Flat, flatten, NODES, WILDCARD

# A variant's swept parameter values: dotted name → value.
Values = Dict[str, Any]


def split_name(name: str, where: str) -> Tuple[str, str]:
    """Split a dotted name into its node and parameter.

    Args:
        name: e.g. ``plant_node.robot.m_c``.
        where: the name's place, for messages.

    Returns:
        (node, parameter), e.g. (``plant_node``, ``robot.m_c``).

    Raises:
        ParameterError: ``name`` is not ``NODE.PARAM`` with a known node.
    """
    node, dot, rest = str(name).partition('.')
    if not dot or not rest or (node not in NODES and node != WILDCARD):
        raise ParameterError(f'{where}: expected NODE.PARAM with NODE one of '
                             f'{", ".join(NODES + (WILDCARD,))}, got {name!r}')
    return node, rest


def apply_values(files: Mapping[str, Flat], values: Mapping[str, Any]) -> Dict[str, Flat]:
    """Return ``files`` with dotted ``NODE.PARAM`` values set, as ``--set`` would.

    Args:
        files: node name → flat parameters; not modified.
        values: dotted name → value; a mapping value sets every entry under it.

    Returns:
        A copy of ``files`` with the values set.

    Raises:
        ParameterError: a name is not ``NODE.PARAM``.
    """
    result = {node: dict(flat) for node, flat in files.items()}
    for name, value in values.items():
        node, rest = split_name(name, name)
        if isinstance(value, Mapping):
            result.setdefault(node, {}).update(flatten(value, rest + '.'))
        else:
            result.setdefault(node, {})[rest] = value
    return result


def override_strings(values: Mapping[str, Any]) -> List[str]:
    """Return ``--set`` strings that reproduce ``values`` exactly (full float precision).

    ``twmr run --offline --set …`` with them (and the spec's ``set``) is the variant's
    single run.

    Args:
        values: dotted name → value.

    Returns:
        One ``NAME=VALUE`` string per value, the value in YAML flow style.
    """
    texts = []
    for name, value in values.items():
        dumped = yaml.safe_dump(value, default_flow_style=True, width=1 << 16).strip()
        if dumped.endswith('\n...'):
            dumped = dumped[:-4].strip()
        elif dumped.endswith('...'):
            dumped = dumped[:-3].strip()
        texts.append(f'{name}={dumped}')
    return texts
