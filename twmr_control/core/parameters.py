# Copyright 2026 twmr developers
# Licensed under the Apache License, Version 2.0 (see LICENSE).
"""ROS 2 parameter files, read without ROS, with the semantics ``--params-file`` gives.

A file maps node names (or ``/**`` for every node) to ``ros__parameters``; nested mappings
become dotted names (``robot.b``). For one node, ``/**`` applies first and the node's own
section overrides it. ``--set NODE.PARAM=VALUE`` overrides go on top.
"""
from __future__ import annotations

from pathlib import Path
import sys
from typing import Any, Dict, Iterable, Mapping, Optional

import yaml

from twmr_control.core.errors import ConfigFileError, ParameterError

Flat = Dict[str, Any]
NODES = ('plant_node', 'path_node', 'controller_node')
WILDCARD = '/**'


def flatten(values: Mapping[str, Any], prefix: str = '') -> Flat:
    """``{'robot': {'b': 1}}`` → ``{'robot.b': 1}``."""
    flat: Flat = {}
    for key, value in values.items():
        name = f'{prefix}{key}'
        if isinstance(value, Mapping):
            flat.update(flatten(value, name + '.'))
        else:
            flat[name] = value
    return flat


def subtree(flat: Mapping[str, Any], prefix: str) -> Flat:
    """The entries under ``prefix.`` with the prefix removed."""
    cut = len(prefix) + 1
    return {key[cut:]: value for key, value in flat.items() if key.startswith(prefix + '.')}


def read_yaml(path: Path) -> Any:
    """A YAML file's document, or ConfigFileError naming the file and what is wrong."""
    try:
        return yaml.safe_load(Path(path).read_text())
    except OSError as exc:
        raise ConfigFileError(f'{path}: cannot read ({exc.strerror})') from None
    except yaml.YAMLError as exc:
        raise ConfigFileError(f'{path}: not valid YAML ({exc})'.replace('\n', ' ')) from None


def read_parameter_file(path: Path) -> Dict[str, Flat]:
    """Read a ROS 2 parameter file into ``{node_name: {dotted.name: value}}``."""
    path = Path(path)
    document = read_yaml(path)
    if not isinstance(document, Mapping):
        raise ConfigFileError(f'{path}: expected a mapping of node names to ros__parameters')
    nodes: Dict[str, Flat] = {}
    for node, section in document.items():
        if not isinstance(section, Mapping) or 'ros__parameters' not in section:
            raise ConfigFileError(f'{path}: section {node!r} has no ros__parameters mapping')
        parameters = section['ros__parameters']
        if not isinstance(parameters, Mapping):
            raise ConfigFileError(f'{path}: {node}.ros__parameters is not a mapping')
        nodes[str(node).lstrip('/') if node != WILDCARD else WILDCARD] = flatten(parameters)
    return nodes


def merge_files(paths: Iterable[Path]) -> Dict[str, Flat]:
    """Several parameter files, later ones overriding earlier ones entry by entry."""
    merged: Dict[str, Flat] = {}
    for path in paths:
        for node, flat in read_parameter_file(path).items():
            merged.setdefault(node, {}).update(flat)
    return merged


def node_parameters(files: Mapping[str, Flat], node: str) -> Flat:
    """What ``node`` sees: ``/**`` first, then its own section."""
    flat = dict(files.get(WILDCARD, {}))
    flat.update(files.get(node, {}))
    return flat


def apply_overrides(files: Dict[str, Flat], overrides: Iterable[str]) -> Dict[str, Flat]:
    """Apply ``NODE.PARAM=VALUE`` strings (VALUE parsed as YAML: 1.5, [1, 2], sat)."""
    result = {node: dict(flat) for node, flat in files.items()}
    for text in overrides:
        target, sep, raw = text.partition('=')
        node, dot, name = target.partition('.')
        if not sep or not dot or not name:
            raise ParameterError(f'--set {text!r}: expected NODE.PARAM=VALUE, '
                                 f'e.g. controller_node.gains.C1=12.0')
        if node not in NODES and node != WILDCARD:
            raise ParameterError(f'--set {text!r}: unknown node {node!r}; expected one of '
                                 f'{", ".join(NODES)}')
        try:
            value = yaml.safe_load(raw)
        except yaml.YAMLError:
            raise ParameterError(f'--set {text!r}: VALUE is not valid YAML') from None
        if isinstance(value, Mapping):
            result.setdefault(node, {}).update(flatten(value, name + '.'))
        else:
            result.setdefault(node, {})[name] = value
    return result


def default_config_dir() -> Path:
    """Where the installed (or source-tree) ``config/`` folder is."""
    here = Path(__file__).resolve().parents[1]
    candidates = [here.parent / 'config']  # a source tree or an editable install
    try:
        from ament_index_python.packages import get_package_share_directory
        candidates.append(Path(get_package_share_directory('twmr')) / 'config')
    except Exception:  # ament index absent or package not registered: try the others
        pass
    candidates.append(Path(sys.prefix) / 'share' / 'twmr' / 'config')
    for candidate in candidates:
        if (candidate / 'paper.yaml').is_file():
            return candidate
    raise ConfigFileError('config/paper.yaml not found (looked in '
                          + ', '.join(str(c) for c in candidates) + ')')


def paper_config_path() -> Path:
    return default_config_dir() / 'paper.yaml'


def load_parameters(config: Optional[Path] = None, overrides: Iterable[str] = ()
                    ) -> Dict[str, Flat]:
    """The parameters of every node: ``config`` (default: the paper) plus overrides."""
    return apply_overrides(read_parameter_file(config or paper_config_path()), overrides)


def unflatten(flat: Mapping[str, Any]) -> Dict[str, Any]:
    """``{'robot.b': 1}`` → ``{'robot': {'b': 1}}`` (inverse of ``flatten``)."""
    tree: Dict[str, Any] = {}
    for name, value in flat.items():
        node = tree
        *groups, leaf = name.split('.')
        for group in groups:
            node = node.setdefault(group, {})
        node[leaf] = value
    return tree


def parameter_file_text(files: Mapping[str, Flat]) -> str:
    """A ROS 2 parameter file holding ``files`` (what ``read_parameter_file`` returns)."""
    document = {node: {'ros__parameters': unflatten(flat)} for node, flat in files.items()}
    return yaml.safe_dump(document, sort_keys=False, default_flow_style=None)
