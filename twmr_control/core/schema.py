# Copyright 2026 twmr developers
# Licensed under the Apache License, Version 2.0 (see LICENSE).
"""One parameter schema per node: name, type, default, range, description, read-only.

The ROS part declares every parameter from it (``twmr_control.ros.node.declare_schema``), and
the core checks values with it and builds the node's typed configuration from what the check
returns, so declarations, checks and configuration never disagree. A parameter whose default
is ``FROM_CONFIG`` takes it from the installed ``config/paper.yaml``, where the paper's numbers
are written once.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Dict, Iterable, Iterator, Mapping, Optional, Tuple

from twmr_control.core.errors import ParameterError
from twmr_control.core import validation

# ROS 2 parameter types (rcl_interfaces/ParameterType names).
TYPES = ('double', 'integer', 'bool', 'string', 'double_array', 'string_array')
# Declared by rclpy itself on every node: allowed in a parameter set, never in a schema.
IMPLICIT = frozenset({'use_sim_time', 'start_type_description_service'})


class _FromConfig:
    """Marker: the default is the node's value in the installed config/paper.yaml."""

    def __repr__(self) -> str:
        return 'FROM_CONFIG'


FROM_CONFIG: Any = _FromConfig()


@dataclass(frozen=True)
class Param:
    """One parameter of a node.

    Attributes:
        name: Dotted name, as in a parameter file (``gains.C1``).
        type: One of ``TYPES``.
        default: The value when none is given, or ``FROM_CONFIG``.
        description: What it is, with its unit.
        low: Smallest value (of each element, for ``double_array``); None: unbounded.
        high: Largest value (likewise); None: unbounded.
        low_open: ``low`` itself is refused (a strictly positive quantity).
        choices: For a ``string``: the values it may take.
        size: For an array: its length; None: any.
        read_only: Cannot change while the node runs.
    """

    name: str
    type: str
    default: Any
    description: str
    low: Optional[float] = None
    high: Optional[float] = None
    low_open: bool = False
    choices: Tuple[str, ...] = ()
    size: Optional[int] = None
    read_only: bool = False

    def __post_init__(self) -> None:
        if self.type not in TYPES:
            raise ValueError(f'{self.name}: type {self.type!r} is not one of {TYPES}')

    def check(self, value: Any, prefix: str) -> Any:
        """Return ``value`` checked and normalised (floats as float, arrays as lists).

        Args:
            value: The value given.
            prefix: What the name is reported under, usually the node's name.

        Raises:
            ParameterError: ``PREFIX.NAME: expected X, got Y``.
        """
        name = f'{prefix}.{self.name}'
        if self.type == 'double':
            return validation.finite_float(name, value, minimum=self.low, maximum=self.high,
                                           strict_minimum=self.low_open)
        if self.type == 'integer':
            return validation.integer(name, value, minimum=self.low, maximum=self.high)
        if self.type == 'bool':
            return validation.boolean(name, value)
        if self.type == 'string':
            if self.choices:
                return validation.choice(name, value, self.choices)
            return validation.string(name, value)
        if self.type == 'double_array':
            return validation.float_list(name, value, size=self.size, minimum=self.low,
                                         maximum=self.high, strict_minimum=self.low_open)
        return validation.string_list(name, value, size=self.size)


class Schema:
    """The parameters of one node.

    Args:
        node: The node's default name, the prefix of its error messages.
        params: Its parameters; names must be unique.
    """

    def __init__(self, node: str, params: Iterable[Param]) -> None:
        self.node = node
        self._params: Dict[str, Param] = {}
        for param in params:
            if param.name in self._params or param.name in IMPLICIT:
                raise ValueError(f'{node}: parameter {param.name} declared twice')
            self._params[param.name] = param

    def __iter__(self) -> Iterator[Param]:
        return iter(self._params.values())

    def __getitem__(self, name: str) -> Param:
        return self._params[name]

    def __contains__(self, name: object) -> bool:
        return name in self._params

    @property
    def names(self) -> Tuple[str, ...]:
        """Every parameter's name, in declaration order."""
        return tuple(self._params)

    def defaults(self, config: Mapping[str, Any]) -> Dict[str, Any]:
        """Every default, those marked ``FROM_CONFIG`` taken from ``config``.

        Args:
            config: The node's section of the packaged parameter file (flat, dotted names).

        Raises:
            ParameterError: A ``FROM_CONFIG`` parameter is not in ``config``.
        """
        values = {}
        for param in self:
            if param.default is FROM_CONFIG:
                if param.name not in config:
                    raise ParameterError(f'{self.node}.{param.name}: expected a value in the '
                                         'packaged config/paper.yaml, got none')
                values[param.name] = config[param.name]
            else:
                values[param.name] = param.default
        return values

    def check(self, flat: Mapping[str, Any], prefix: Optional[str] = None) -> Dict[str, Any]:
        """Check a complete or partial parameter set; return it complete and normalised.

        A parameter not in ``flat`` takes its default (a ``FROM_CONFIG`` one must be given).
        ``IMPLICIT`` names pass through unchecked.

        Args:
            flat: Dotted names to values.
            prefix: Names are reported as ``PREFIX.NAME``; default: the schema's node.

        Raises:
            ParameterError: An unknown name, a missing one, or a bad value.
        """
        prefix = prefix or self.node
        unknown = sorted(set(flat) - set(self._params) - IMPLICIT)
        if unknown:
            raise ParameterError(f'{prefix}: expected parameters of {self.node}, got unknown '
                                 f'parameter(s) {", ".join(unknown)}')
        values = {name: flat[name] for name in IMPLICIT if name in flat}
        for param in self:
            if param.name in flat:
                values[param.name] = param.check(flat[param.name], prefix)
            elif param.default is FROM_CONFIG:
                raise ParameterError(f'{prefix}.{param.name}: expected a value, got none')
            else:
                values[param.name] = param.default
        return values

    def pick(self, flat: Mapping[str, Any], names: Iterable[str],
             prefix: Optional[str] = None) -> Dict[str, Any]:
        """Check only ``names`` of a partial parameter set; absent ones take their default.

        Raises:
            ParameterError: A bad value, or an absent ``FROM_CONFIG`` parameter.
        """
        prefix = prefix or self.node
        values = {}
        for name in names:
            param = self._params[name]
            if name in flat:
                values[name] = param.check(flat[name], prefix)
            elif param.default is FROM_CONFIG:
                raise ParameterError(f'{prefix}.{name}: expected a value, got none')
            else:
                values[name] = param.default
        return values


def group(prefix: str, params: Iterable[Param]) -> Tuple[Param, ...]:
    """The ``params`` with ``prefix.`` before their names (``robot`` + ``b`` → ``robot.b``)."""
    return tuple(Param(**{**param.__dict__, 'name': f'{prefix}.{param.name}'})
                 for param in params)
