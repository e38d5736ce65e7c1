# Copyright 2026 twmr developers
# Licensed under the Apache License, Version 2.0 (see LICENSE).
"""The robot's physical parameters (paper Table 1) as one validated, immutable record."""
from __future__ import annotations

from dataclasses import dataclass, replace
from typing import Any, Mapping

from twmr_control.core.errors import ParameterError
from twmr_control.core.schema import FROM_CONFIG, Param

# The fields of RobotParameters, as parameters (under ``robot.`` in a node's schema).
ROBOT_PARAMS = (
    Param('b', 'double', FROM_CONFIG, 'half the distance between the wheels [m]', 0.0,
          low_open=True),
    Param('r', 'double', FROM_CONFIG, 'wheel radius [m]', 0.0, low_open=True),
    Param('d', 'double', FROM_CONFIG, 'axle midpoint M forward to the centre of mass C [m]'),
    Param('l', 'double', FROM_CONFIG, 'body length [m] (footprint only)', 0.0, low_open=True),
    Param('m_c', 'double', FROM_CONFIG, 'body mass [kg]', 0.0, low_open=True),
    Param('m_w', 'double', FROM_CONFIG, 'mass of each driving wheel [kg]', 0.0),
    Param('I_c', 'double', FROM_CONFIG,
          'body inertia about the vertical axis through its centre of mass C [kg m^2]', 0.0,
          low_open=True),
    Param('I_w', 'double', FROM_CONFIG, 'wheel inertia about its axle [kg m^2]', 0.0,
          low_open=True),
    Param('I_m', 'double', FROM_CONFIG, 'wheel inertia about a wheel diameter [kg m^2]', 0.0),
)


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
        I_c: body inertia about the vertical axis through its centre of mass C [kg·m²]
           (NOTES §5: Eq. 12 adds the parallel-axis term m_c d² itself).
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
        for param in ROBOT_PARAMS:
            object.__setattr__(self, param.name, param.check(getattr(self, param.name), 'robot'))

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
        names = [param.name for param in ROBOT_PARAMS]
        unknown = sorted(set(values) - set(names))
        if unknown:
            raise ParameterError(f'{prefix}: expected the fields {", ".join(names)}, got '
                                 f'unknown field(s) {", ".join(unknown)}')
        missing = [name for name in names if name not in values]
        if missing:
            raise ParameterError(f'{prefix}: expected the fields {", ".join(names)}, got no '
                                 f'{", ".join(missing)}')
        return cls(**{param.name: param.check(values[param.name], prefix)
                      for param in ROBOT_PARAMS})

    def scaled(self, **factors: float) -> 'RobotParameters':
        """A copy with some fields multiplied, e.g. ``scaled(m_c=1.3)`` for a mismatch study."""
        return replace(self, **{name: getattr(self, name) * factor
                                for name, factor in factors.items()})
