# Copyright 2026 twmr developers
# Licensed under the Apache License, Version 2.0 (see LICENSE).
"""The layout's rules, read from the source: dependency direction, ROS-free cores, no cycles.

Every ``import`` counts, also those inside functions (a lazy import is still a dependency),
except under ``if TYPE_CHECKING:``.
"""
from __future__ import annotations

import ast
from pathlib import Path
from typing import Dict, List, Set

import pytest

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ('twmr_control', 'twmr_sim')
# What a robot runs and what the simulator's math is: no ROS at all.
ROS_FREE = ('twmr_control.core', 'twmr_sim.plant', 'twmr_sim.offline', 'twmr_sim.batch',
            'twmr_sim.sweep', 'twmr_sim.tune')
ROS_PACKAGES = ('rclpy', 'rcl_interfaces', 'builtin_interfaces', 'nav_msgs', 'std_msgs',
                'std_srvs', 'geometry_msgs', 'sensor_msgs', 'rosgraph_msgs')
# Where rclpy may be imported: the ROS parts, the bag nodes, and the benchmarks of a ROS graph.
RCLPY_ALLOWED = ('twmr_control.ros', 'twmr_sim.ros', 'twmr_sim.bag.recorder_node',
                 'twmr_sim.bag.player_node', 'twmr_sim.bag.backpressure',
                 'twmr_sim.analysis.bench_ros')


def module_name(path: Path) -> str:
    parts = list(path.relative_to(ROOT).with_suffix('').parts)
    if parts[-1] == '__init__':
        parts.pop()
    return '.'.join(parts)


def _type_checking_block(node: ast.AST) -> bool:
    return isinstance(node, ast.If) and 'TYPE_CHECKING' in ast.unparse(node.test)


def imports_of(path: Path) -> Set[str]:
    """Every module ``path`` imports (absolute names; ``from a import b`` gives a and a.b)."""
    tree = ast.parse(path.read_text(), str(path))
    found: Set[str] = set()

    def visit(node: ast.AST) -> None:
        if _type_checking_block(node):
            return
        if isinstance(node, ast.Import):
            found.update(alias.name for alias in node.names)
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            found.add(node.module)
            found.update(f'{node.module}.{alias.name}' for alias in node.names)
        for child in ast.iter_child_nodes(node):
            visit(child)

    visit(tree)
    return found


@pytest.fixture(scope='module')
def graph() -> Dict[str, Set[str]]:
    """Project module → the project modules and external top-level packages it imports."""
    files = {module_name(path): path for package in PACKAGES
             for path in (ROOT / package).rglob('*.py')}
    edges: Dict[str, Set[str]] = {}
    for name, path in files.items():
        targets = set()
        for imported in imports_of(path):
            if imported.split('.')[0] in PACKAGES:
                if imported in files:  # ``from pkg import name`` also lists pkg.name
                    targets.add(imported)
            else:
                targets.add(imported.split('.')[0])
        targets.discard(name)
        edges[name] = targets
    return edges


def _within(name: str, prefixes: tuple) -> bool:
    return any(name == prefix or name.startswith(prefix + '.') for prefix in prefixes)


def test_the_graph_holds_every_module(graph):
    assert 'twmr_control.core.controller' in graph and 'twmr_sim.cli.main' in graph
    assert 'twmr_control.core.controller' in graph['twmr_control.ros.controller_node']


def test_the_controller_never_imports_the_simulator(graph):
    wrong = sorted(f'{name} imports {target}' for name, targets in graph.items()
                   if name.startswith('twmr_control') for target in targets
                   if target.startswith('twmr_sim'))
    assert not wrong, '\n'.join(wrong)


def test_the_cores_import_nothing_from_ros(graph):
    wrong = sorted(f'{name} imports {target}' for name, targets in graph.items()
                   if _within(name, ROS_FREE) for target in targets
                   if target in ROS_PACKAGES or _within(target, ('twmr_control.ros',
                                                                 'twmr_sim.ros')))
    assert not wrong, '\n'.join(wrong)


def test_rclpy_only_in_the_ros_parts(graph):
    wrong = sorted(name for name, targets in graph.items()
                   if 'rclpy' in targets and not _within(name, RCLPY_ALLOWED))
    assert not wrong, 'rclpy imported outside the ROS parts: ' + ', '.join(wrong)


def find_cycles(edges: Dict[str, Set[str]]) -> List[List[str]]:
    """The strongly connected components with more than one module (Tarjan)."""
    index: Dict[str, int] = {}
    low: Dict[str, int] = {}
    stack: List[str] = []
    on_stack: Set[str] = set()
    cycles: List[List[str]] = []

    def connect(name: str) -> None:
        index[name] = low[name] = len(index)
        stack.append(name)
        on_stack.add(name)
        for target in edges.get(name, ()):
            if target not in edges:
                continue
            if target not in index:
                connect(target)
                low[name] = min(low[name], low[target])
            elif target in on_stack:
                low[name] = min(low[name], index[target])
        if low[name] == index[name]:
            component = []
            while True:
                member = stack.pop()
                on_stack.discard(member)
                component.append(member)
                if member == name:
                    break
            if len(component) > 1:
                cycles.append(sorted(component))

    for name in sorted(edges):
        if name not in index:
            connect(name)
    return cycles


def test_no_import_cycles(graph):
    cycles = find_cycles(graph)
    assert not cycles, 'import cycles: ' + '; '.join(' <-> '.join(c) for c in cycles)


def test_the_cycle_finder_finds_a_cycle():
    assert find_cycles({'a': {'b'}, 'b': {'c'}, 'c': {'a'}, 'd': {'a'}}) == [['a', 'b', 'c']]
    assert find_cycles({'a': {'b'}, 'b': set()}) == []
