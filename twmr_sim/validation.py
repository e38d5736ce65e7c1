# Copyright 2026 twmr developers
# Licensed under the Apache License, Version 2.0 (see LICENSE).
"""Boundary checks, done once where input enters: each names the parameter it rejects."""
from __future__ import annotations

import math
from typing import Any, Optional, Sequence, Tuple

from twmr_sim.errors import ParameterError


def finite_float(name: str, value: Any, *, minimum: Optional[float] = None,
                 maximum: Optional[float] = None, strict_minimum: bool = False) -> float:
    """Return ``value`` as a finite float, or raise ParameterError naming ``name``.

    Args:
        name: the parameter's name as the user writes it (e.g. ``controller_node.gains.C1``).
        value: anything float() accepts except bool (numpy scalars included).
        minimum: lower bound; ``strict_minimum`` makes it exclusive.
        maximum: inclusive upper bound.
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
