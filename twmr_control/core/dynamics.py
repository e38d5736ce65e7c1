# Copyright 2026 twmr developers
# Licensed under the Apache License, Version 2.0 (see LICENSE).
"""Rigid-body dynamics of the robot in wheel coordinates (NOTES §1, paper Eq. 6, 9-12).

Wheel speeds η = [ω_rw, ω_lw] = T z with z = [v, ω] (Eq. 6) and the plant

    M̄ T ż + V̄(φ̇) T z + τ_d = τ − τ_f,      τ_d = M̄ T f,

where f = [f1, f2] is the disturbance in [m/s², rad/s²] and τ_f = c_f η an optional viscous
wheel friction. Solved for ż:

    ż = A τ − f − ω C z − F z,     A = (M̄ T)⁻¹,  C = A V̄₀ T,  F = c_f A T,  V̄ = φ̇ V̄₀.

The same matrices, built from the controller's own model, give the computed-torque law
τ = M̂ T (ż_d + u) + V̂ T z (NOTES §1, consistent Eq. 10): see ``TorqueMap``.

All coefficient arithmetic uses operators only, so a parameter may be a numpy array of
batch values and every coefficient becomes an array of the same shape.
"""
from __future__ import annotations

from typing import Any, NamedTuple, Tuple

import numpy as np

from twmr_control.core.robot import RobotParameters

Mat2 = Tuple[Any, Any, Any, Any]  # row-major (a11, a12, a21, a22)


def _mul(p: Mat2, q: Mat2) -> Mat2:
    return (p[0] * q[0] + p[1] * q[2], p[0] * q[1] + p[1] * q[3],
            p[2] * q[0] + p[3] * q[2], p[2] * q[1] + p[3] * q[3])


def _inv(p: Mat2) -> Mat2:
    det = p[0] * p[3] - p[1] * p[2]
    return (p[3] / det, -p[1] / det, -p[2] / det, p[0] / det)


def wheel_map_entries(robot: RobotParameters) -> Mat2:
    """T of Eq. 6: η = T z, [rad/s] from [m/s, rad/s]."""
    return (1.0 / robot.r, robot.b / robot.r, 1.0 / robot.r, -robot.b / robot.r)


def inertia_entries(robot: RobotParameters) -> Mat2:
    """M̄ of Eq. 12, wheel coordinates [kg·m²]."""
    scale = robot.r ** 2 / (4.0 * robot.b ** 2)
    mb2 = robot.mass * robot.b ** 2
    diagonal = scale * (mb2 + robot.inertia) + robot.I_w
    off = scale * (mb2 - robot.inertia)
    return (diagonal, off, off, diagonal)


def coriolis_entries(robot: RobotParameters) -> Mat2:
    """V̄₀ with V̄(φ̇) = φ̇ V̄₀ (Eq. 12) [kg·m²]."""
    k = robot.r ** 2 / (2.0 * robot.b) * robot.m_c * robot.d
    return (0.0 * k, k, -k, 0.0 * k)


def wheel_map(robot: RobotParameters) -> np.ndarray:
    """T (Eq. 6) as a 2×2 array."""
    return np.array(wheel_map_entries(robot), dtype=float).reshape(2, 2)


def inertia_matrix(robot: RobotParameters) -> np.ndarray:
    """M̄ (Eq. 12) as a 2×2 array [kg·m²]."""
    return np.array(inertia_entries(robot), dtype=float).reshape(2, 2)


def coriolis_matrix(robot: RobotParameters, phi_dot: float) -> np.ndarray:
    """V̄(φ̇) (Eq. 12) as a 2×2 array [kg·m²/s]."""
    return phi_dot * np.array(coriolis_entries(robot), dtype=float).reshape(2, 2)


class TorqueMap(NamedTuple):
    """The controller's model of the plant for τ = G (ż_d + u) + ω H z, G = M̂ T, H = V̂₀ T."""

    G: Mat2
    H: Mat2

    @classmethod
    def from_robot(cls, model: RobotParameters) -> 'TorqueMap':
        """G and H of the controller's ``model``."""
        wheel = wheel_map_entries(model)
        return cls(_mul(inertia_entries(model), wheel), _mul(coriolis_entries(model), wheel))
