# Copyright 2026 twmr developers
# Licensed under the Apache License, Version 2.0 (see LICENSE).
"""The plant's equations of motion in wheel coordinates (NOTES §1, paper Eq. 2, 5, 6, 9-12).

    ż = A τ − f − ω C z − F z,     A = (M̄ T)⁻¹,  C = A V̄₀ T,  F = c_f A T,  V̄ = φ̇ V̄₀,

with f the disturbance [m/s², rad/s²] and c_f an optional viscous wheel friction. M̄, V̄₀ and
T come from ``twmr_control.core.dynamics``, which the controller's computed torque uses too.
"""
from __future__ import annotations

from typing import Any, NamedTuple, Tuple

from twmr_control.core.dynamics import (
    _inv,
    _mul,
    coriolis_entries,
    inertia_entries,
    Mat2,
    wheel_map_entries,
)
from twmr_control.core.robot import RobotParameters


class PlantCoefficients(NamedTuple):
    """Constant matrices of ż = A τ − f − ω C z − F z (module docstring).

    Also b, r for the wheel-angle kinematics.
    """

    A: Mat2
    C: Mat2
    F: Mat2
    b: Any
    r: Any

    @classmethod
    def from_robot(cls, robot: RobotParameters,
                   wheel_friction: Any = 0.0) -> 'PlantCoefficients':
        """Args: robot: the true robot; wheel_friction: c_f [N·m·s/rad] per wheel."""
        wheel = wheel_map_entries(robot)
        a = _inv(_mul(inertia_entries(robot), wheel))
        c = _mul(a, _mul(coriolis_entries(robot), wheel))
        f = tuple(wheel_friction * entry for entry in _mul(a, wheel))
        return cls(a, c, f, robot.b, robot.r)



# Plant state: (x [m], y [m], φ [rad], v [m/s], ω [rad/s], θ_r [rad], θ_l [rad]),
# M in the odom frame, velocities of M in the body frame, wheel angles.
State = Tuple[Any, Any, Any, Any, Any, Any, Any]


def state_derivative(state: State, accel_v: Any, accel_w: Any, c: PlantCoefficients,
                     xp: Any) -> State:
    """ẋ of the plant given the input part of ż, ``(A τ − f)`` = (accel_v, accel_w).

    Kinematics Eq. 2, 5, 6; dynamics as in the module docstring.
    """
    _, _, phi, v, w, _, _ = state
    C, F = c.C, c.F
    dv = accel_v - w * (C[0] * v + C[1] * w) - (F[0] * v + F[1] * w)
    dw = accel_w - w * (C[2] * v + C[3] * w) - (F[2] * v + F[3] * w)
    return (v * xp.cos(phi), v * xp.sin(phi), w, dv, dw,
            (v + c.b * w) / c.r, (v - c.b * w) / c.r)
