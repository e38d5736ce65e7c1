# Copyright 2026 twmr developers
# Licensed under the Apache License, Version 2.0 (see LICENSE).
"""Boundary checks, done once where input enters: each names the parameter it rejects."""
from __future__ import annotations

import math
import numbers
from typing import Any, Iterable, List, Optional, Sequence, Tuple

import numpy as np

from twmr_control.core.errors import ParameterError


def finite_float(name: str, value: Any, *, minimum: Optional[float] = None,
                 maximum: Optional[float] = None, strict_minimum: bool = False) -> float:
    """Return ``value`` as a finite float, or raise ParameterError naming ``name``.

    Args:
        name: the parameter's name as the user writes it (e.g. ``controller_node.gains.C1``).
        value: anything float() accepts except bool (numpy scalars included).
        minimum: lower bound; ``strict_minimum`` makes it exclusive.
        maximum: inclusive upper bound.
        strict_minimum: ``minimum`` itself is refused.
    """
    if isinstance(value, bool):
        raise ParameterError(f'{name}: expected a number, got {value!r}')
    try:
        number = float(value)
    except (TypeError, ValueError):
        raise ParameterError(f'{name}: expected a number, got {value!r}') from None
    if not math.isfinite(number):
        raise ParameterError(f'{name}: expected a finite number, got {value!r}')
    if minimum is not None:
        if strict_minimum and not number > minimum:
            raise ParameterError(f'{name}: expected a value > {minimum:g}, got {number:g}')
        if not strict_minimum and not number >= minimum:
            raise ParameterError(f'{name}: expected a value >= {minimum:g}, got {number:g}')
    if maximum is not None and not number <= maximum:
        raise ParameterError(f'{name}: expected a value <= {maximum:g}, got {number:g}')
    return number


def positive(name: str, value: Any) -> float:
    """A finite float > 0."""
    return finite_float(name, value, minimum=0.0, strict_minimum=True)


def non_negative(name: str, value: Any) -> float:
    """A finite float >= 0."""
    return finite_float(name, value, minimum=0.0)


def float_pair(name: str, value: Any, *, minimum: Optional[float] = None,
               strict_minimum: bool = False) -> Tuple[float, float]:
    """A pair of finite floats, e.g. a diagonal gain ``[Q1, Q2]``; a scalar means both."""
    if isinstance(value, (int, float)) and not isinstance(value, bool):
        items: Sequence[Any] = (value, value)
    else:
        try:
            items = list(value)
        except TypeError:
            raise ParameterError(f'{name}: expected two numbers, got {value!r}') from None
    if len(items) != 2:
        raise ParameterError(f'{name}: expected two numbers, got {len(items)}: {value!r}')
    first, second = (finite_float(f'{name}[{i}]', item, minimum=minimum,
                                  strict_minimum=strict_minimum) for i, item in enumerate(items))
    return first, second


def choice(name: str, value: Any, allowed: Sequence[str]) -> str:
    """One of the ``allowed`` names."""
    if not isinstance(value, str) or value not in allowed:
        raise ParameterError(f'{name}: expected one of {", ".join(allowed)}, got {value!r}')
    return value


def known_keys(name: str, keys: Iterable[Any], allowed: Sequence[str]) -> None:
    """Refuse any of ``keys`` (a mapping's) that is not among the ``allowed`` names."""
    unknown = sorted(str(key) for key in keys if key not in allowed)
    if unknown:
        raise ParameterError(f'{name}: expected keys among {", ".join(allowed)}, got '
                             f'unknown key(s) {", ".join(unknown)}')


def integer(name: str, value: Any, *, minimum: Optional[float] = None,
            maximum: Optional[float] = None) -> int:
    """An int (not a bool; integral floats such as 3.0 are refused, as ROS does)."""
    if isinstance(value, bool) or not isinstance(value, numbers.Integral):
        raise ParameterError(f'{name}: expected an integer, got {value!r}')
    number = int(value)
    if minimum is not None and number < minimum:
        raise ParameterError(f'{name}: expected a value >= {minimum:g}, got {number}')
    if maximum is not None and number > maximum:
        raise ParameterError(f'{name}: expected a value <= {maximum:g}, got {number}')
    return number


def boolean(name: str, value: Any) -> bool:
    """A bool (true / false in a parameter file)."""
    if not isinstance(value, (bool, np.bool_)):
        raise ParameterError(f'{name}: expected true or false, got {value!r}')
    return bool(value)


def string(name: str, value: Any) -> str:
    """A str."""
    if not isinstance(value, str):
        raise ParameterError(f'{name}: expected a string, got {value!r}')
    return value


def _items(name: str, value: Any, what: str, size: Optional[int]) -> List[Any]:
    if isinstance(value, (str, bytes)) or not hasattr(value, '__iter__'):
        raise ParameterError(f'{name}: expected a list of {what}, got {value!r}')
    items = list(value)
    if size is not None and len(items) != size:
        raise ParameterError(f'{name}: expected {size} {what}, got {len(items)}: {value!r}')
    return items


def float_list(name: str, value: Any, *, size: Optional[int] = None,
               minimum: Optional[float] = None, maximum: Optional[float] = None,
               strict_minimum: bool = False) -> List[float]:
    """A list of finite floats, each within the bounds."""
    return [finite_float(f'{name}[{i}]', item, minimum=minimum, maximum=maximum,
                         strict_minimum=strict_minimum)
            for i, item in enumerate(_items(name, value, 'numbers', size))]


def string_list(name: str, value: Any, *, size: Optional[int] = None) -> List[str]:
    """A list of strings."""
    return [string(f'{name}[{i}]', item)
            for i, item in enumerate(_items(name, value, 'strings', size))]
