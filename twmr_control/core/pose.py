# Copyright 2026 twmr developers
# Licensed under the Apache License, Version 2.0 (see LICENSE).
"""A planar pose in the odom frame."""
from __future__ import annotations

from dataclasses import dataclass
import math
from typing import Any, Mapping

from twmr_control.core.errors import ParameterError
from twmr_control.core.validation import finite_float


@dataclass(frozen=True)
class Pose2D:
    """A planar pose: position [m] and heading [rad] in the odom frame."""

    x: float
    y: float
    phi: float

    @classmethod
    def from_mapping(cls, values: Mapping[str, Any], prefix: str) -> 'Pose2D':
        """From ``{x, y, phi_deg}`` (heading in degrees, as the paper's tables)."""
        unknown = sorted(set(values) - {'x', 'y', 'phi_deg'})
        if unknown:
            raise ParameterError(f'{prefix}: unknown field(s) {", ".join(unknown)}; '
                                 'expected x, y, phi_deg')
        return cls(finite_float(f'{prefix}.x', values.get('x', 0.0)),
                   finite_float(f'{prefix}.y', values.get('y', 0.0)),
                   math.radians(finite_float(f'{prefix}.phi_deg', values.get('phi_deg', 0.0))))
