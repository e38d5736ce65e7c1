# Copyright 2026 twmr developers
# Licensed under the Apache License, Version 2.0 (see LICENSE).
"""Two array namespaces (``SCALAR``, ``NUMPY``) with the few functions the core needs.

One implementation of the math serves a single run (Python floats, fastest for 2-vectors)
and a batch of variants (numpy arrays with a leading batch dimension).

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
    fmod = staticmethod(math.fmod)
    fabs = staticmethod(math.fabs)

    @staticmethod
    def sign(value: float) -> float:
        """The sign of ``value``: -1.0, 0.0 (at 0, as numpy's) or 1.0."""
        return 1.0 if value > 0.0 else (-1.0 if value < 0.0 else 0.0)

    @staticmethod
    def clip(value: float, low: float, high: float) -> float:
        """``value`` limited to [low, high]."""
        return low if value < low else (high if value > high else value)

    @staticmethod
    def where(condition: Any, if_true: Any, if_false: Any) -> Any:
        """``if_true`` where ``condition`` holds, else ``if_false``."""
        return if_true if condition else if_false


class NumpyMath:
    """numpy implementations for arrays with a leading batch dimension."""

    cos = staticmethod(np.cos)
    sin = staticmethod(np.sin)
    tanh = staticmethod(np.tanh)
    fmod = staticmethod(np.fmod)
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
