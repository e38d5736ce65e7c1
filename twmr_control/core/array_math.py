# Copyright 2026 twmr developers
# Licensed under the Apache License, Version 2.0 (see LICENSE).
"""Two array namespaces with the few functions the core needs, so one implementation of the
math serves a single run (Python floats, fastest for 2-vectors) and a batch of variants
(numpy arrays with a leading batch dimension).

Core functions take ``xp`` (``SCALAR`` or ``NUMPY``) and otherwise use only arithmetic
operators, which both floats and arrays support.
"""
from __future__ import annotations

import math
from typing import Any

import numpy as np

TAU = 2.0 * math.pi


class ScalarMath:
    """Python-float implementations."""

    cos = staticmethod(math.cos)
    sin = staticmethod(math.sin)
    tanh = staticmethod(math.tanh)
    sqrt = staticmethod(math.sqrt)
    fmod = staticmethod(math.fmod)
    isfinite = staticmethod(math.isfinite)
    fabs = staticmethod(math.fabs)

    @staticmethod
    def sign(value: float) -> float:
        """sign(0) = 0, as numpy's."""
        return 1.0 if value > 0.0 else (-1.0 if value < 0.0 else 0.0)

    @staticmethod
    def clip(value: float, low: float, high: float) -> float:
        return low if value < low else (high if value > high else value)

    @staticmethod
    def where(condition: Any, if_true: Any, if_false: Any) -> Any:
        return if_true if condition else if_false


class NumpyMath:
    """numpy implementations for arrays with a leading batch dimension."""

    cos = staticmethod(np.cos)
    sin = staticmethod(np.sin)
    tanh = staticmethod(np.tanh)
    sqrt = staticmethod(np.sqrt)
    fmod = staticmethod(np.fmod)
    isfinite = staticmethod(np.isfinite)
    fabs = staticmethod(np.fabs)
    sign = staticmethod(np.sign)
    clip = staticmethod(np.clip)
    where = staticmethod(np.where)


SCALAR = ScalarMath()
NUMPY = NumpyMath()


def wrap_angle(angle: Any, xp: Any = SCALAR) -> Any:
    """Wrap an angle [rad] to (−π, π] (NOTES §2: e3 = φ_r − φ wrapped).

    fmod is exact, and so are both folds (Sterbenz), so the result never leaves the range.
    """
    wrapped = xp.fmod(angle, TAU)
    wrapped = xp.where(wrapped > math.pi, wrapped - TAU, wrapped)
    return xp.where(wrapped <= -math.pi, wrapped + TAU, wrapped)
