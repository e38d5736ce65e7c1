# Copyright 2026 twmr developers
# Licensed under the Apache License, Version 2.0 (see LICENSE).
"""The distributions of a sweep spec and the per-(seed, parameter, variant) draws."""
from __future__ import annotations

from dataclasses import dataclass
from typing import Any, List, Mapping, Tuple
import zlib

import numpy as np

from twmr_control.core.errors import ParameterError
from twmr_control.core.validation import choice, finite_float

DISTRIBUTIONS = ('uniform', 'loguniform', 'normal', 'choice')


@dataclass(frozen=True)
class Distribution:
    """How one parameter varies across the variants.

    Attributes:
        name: the dotted ROS parameter name, e.g. ``plant_node.robot.m_c``.
        kind: one of ``DISTRIBUTIONS``.
        args: ``(low, high)`` or ``(mean, std)`` as float arrays of one shape, or the
            options of ``choice``.
        shape: ``()`` for a number, ``(k,)`` for a list of k numbers.
    """

    name: str
    kind: str
    args: Tuple[Any, ...]
    shape: Tuple[int, ...] = ()

    def draw(self, seed: int, count: int) -> List[Any]:
        """Return the values of variants 0 … count−1.

        Variant i's value is the i-th draw of a generator seeded with (seed, crc32 of the
        name): it depends only on (seed, name, i), not on the count or other parameters.

        Args:
            seed: the sweep's seed.
            count: number of variants.

        Returns:
            One value per variant: a float, a list of floats or one of the options.
        """
        rng = np.random.default_rng([seed, zlib.crc32(self.name.encode())])
        size = (count,) + self.shape
        if self.kind == 'choice':
            return [self.args[i] for i in rng.integers(0, len(self.args), size=count)]
        if self.kind == 'uniform':
            drawn = rng.uniform(self.args[0], self.args[1], size=size)
        elif self.kind == 'loguniform':
            drawn = np.exp(rng.uniform(np.log(self.args[0]), np.log(self.args[1]), size=size))
        else:
            drawn = rng.normal(self.args[0], self.args[1], size=size)
        return drawn.tolist()

    def representatives(self) -> List[Any]:
        """Return the values checked against the scenario's validation before anything runs.

        Returns:
            The bounds (uniform, loguniform), the mean (normal) or every option (choice).
        """
        if self.kind == 'choice':
            return list(self.args)
        if self.kind == 'normal':
            return [np.asarray(self.args[0]).tolist()]
        return [np.asarray(bound).tolist() for bound in self.args]


def _numbers(where: str, value: Any) -> np.ndarray:
    """Return a number or a flat list of numbers as a float array.

    Raises:
        ParameterError: naming ``where``, for anything else.
    """
    items = value if isinstance(value, (list, tuple)) else None
    if items is not None:
        if not items or any(isinstance(item, (list, tuple, dict)) for item in items):
            raise ParameterError(f'{where}: expected a number or a list of numbers, '
                                 f'got {value!r}')
        return np.array([finite_float(f'{where}[{i}]', item) for i, item in enumerate(items)])
    return np.array(finite_float(where, value))


def parse_distribution(name: str, text: Any, where: str) -> Distribution:
    """Parse one ``parameters`` entry of a spec, e.g. ``{uniform: [30, 36]}``.

    Args:
        name: the dotted parameter name.
        text: the entry as read from YAML.
        where: the entry's place, for messages (file and key).

    Returns:
        The validated distribution.

    Raises:
        ParameterError: naming ``where`` and the bad value.
    """
    if not isinstance(text, Mapping) or len(text) != 1:
        raise ParameterError(f'{where}: expected one of {{{", ".join(DISTRIBUTIONS)}: ...}}, '
                             f'got {text!r}')
    kind, args = next(iter(text.items()))
    choice(where, kind, DISTRIBUTIONS)
    where = f'{where}.{kind}'
    if not isinstance(args, (list, tuple)):
        raise ParameterError(f'{where}: expected a list, got {args!r}')
    if kind == 'choice':
        if not args:
            raise ParameterError(f'{where}: expected at least one option, got {args!r}')
        return Distribution(name, kind, tuple(args))
    first_name, second_name = ('mean', 'std') if kind == 'normal' else ('low', 'high')
    if len(args) != 2:
        raise ParameterError(f'{where}: expected [{first_name}, {second_name}], '
                             f'got {args!r}')
    first = _numbers(f'{where}.{first_name}', args[0])
    second = _numbers(f'{where}.{second_name}', args[1])
    if first.shape != second.shape:
        raise ParameterError(f'{where}: expected {first_name} and {second_name} of one '
                             f'length, got {first.size} and {second.size}')
    if kind == 'normal':
        if np.any(second < 0.0):
            raise ParameterError(f'{where}.std: expected values >= 0, got {args[1]!r}')
    else:
        if np.any(first > second):
            raise ParameterError(f'{where}: expected low <= high, got {args!r}')
        if kind == 'loguniform' and np.any(first <= 0.0):
            raise ParameterError(f'{where}.low: expected values > 0, got {args[0]!r}')
    return Distribution(name, kind, (first, second), first.shape)
