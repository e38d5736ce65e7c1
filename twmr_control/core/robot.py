# Copyright 2026 twmr developers
# Licensed under the Apache License, Version 2.0 (see LICENSE).
"""The robot's physical parameters (paper Table 1) as one validated, immutable record."""
from __future__ import annotations

from dataclasses import dataclass, fields, replace
from typing import Any, Mapping

from twmr_control.core.errors import ParameterError
from twmr_control.core.validation import finite_float, non_negative, positive


@dataclass(frozen=True)
class RobotParameters:
    """Geometry and inertia of the two-wheeled robot (paper Fig. 1, Table 1).

    Attributes:
        b: half the distance between the wheels [m].
        r: wheel radius [m].
        d: distance from the axle midpoint M forward to the centre of mass C [m]
           (NOTES §5: Table 1's 0.45 m wins over Assumption 5's d = 0).
        l: body length [m]; footprint only, not in the dynamics.
        m_c: body mass [kg].
        m_w: mass of each driving wheel [kg].
        I_c: body inertia about the vertical axis through M [kg·m²].
        I_w: wheel inertia about its axle [kg·m²].
        I_m: wheel inertia about a wheel diameter [kg·m²].
    """

    b: float
    r: float
    d: float
    l: float
    m_c: float
    m_w: float
    I_c: float
    I_w: float
    I_m: float

    def __post_init__(self) -> None:
        for name in ('b', 'r', 'l', 'm_c', 'I_c', 'I_w'):
            object.__setattr__(self, name, positive(f'robot.{name}', getattr(self, name)))
        for name in ('m_w', 'I_m'):
            object.__setattr__(self, name, non_negative(f'robot.{name}', getattr(self, name)))
        object.__setattr__(self, 'd', finite_float('robot.d', self.d))

    @property
    def mass(self) -> float:
        """Total mass m = m_c + 2 m_w [kg] (Eq. 12)."""
        return self.m_c + 2.0 * self.m_w

    @property
    def inertia(self) -> float:
        """Total inertia about M, I = m_c d² + 2 m_w b² + I_c + 2 I_m [kg·m²] (Eq. 12)."""
        return (self.m_c * self.d ** 2 + 2.0 * self.m_w * self.b ** 2
                + self.I_c + 2.0 * self.I_m)

    @classmethod
    def from_mapping(cls, values: Mapping[str, Any], prefix: str = 'robot') -> 'RobotParameters':
        """Build from ``{'b': …, 'r': …}``; a missing or unknown key is named in the error."""
        names = [f.name for f in fields(cls)]
        unknown = sorted(set(values) - set(names))
        if unknown:
            raise ParameterError(f'{prefix}: unknown field(s) {", ".join(unknown)}; '
                                 f'expected {", ".join(names)}')
        missing = [name for name in names if name not in values]
        if missing:
            raise ParameterError(f'{prefix}: missing field(s) {", ".join(missing)}')
        try:
            return cls(**{name: values[name] for name in names})
        except ParameterError as exc:
            raise ParameterError(str(exc).replace('robot.', f'{prefix}.', 1)) from None

    def scaled(self, **factors: float) -> 'RobotParameters':
        """A copy with some fields multiplied, e.g. ``scaled(m_c=1.3)`` for a mismatch study."""
        return replace(self, **{name: getattr(self, name) * factor
                                for name, factor in factors.items()})
