# Copyright 2026 twmr developers
# Licensed under the Apache License, Version 2.0 (see LICENSE).
"""Wheel odometry as a robot's driver computes it: dead reckoning from the wheel encoders.

Each update takes the wheel angles θ_r, θ_l [rad] and speeds η_r, η_l [rad/s]; the angle
increments give the travel Δs = r (Δθ_r + Δθ_l) / 2 and the turn Δφ = r (Δθ_r − Δθ_l) / (2b)
(Eq. 6 inverted), and the pose moves along the arc they describe (the chord Δs sinc(Δφ/2) at
heading φ + Δφ/2, exact for constant wheel speeds). The speeds give v = r (η_r + η_l) / 2 and
ω = r (η_r − η_l) / (2b). Nothing here knows whether the wheels slipped: that is the point.
"""
from __future__ import annotations

import math
from typing import Optional

from twmr_control.core.pose import Pose2D
from twmr_control.core.robot import RobotParameters
from twmr_sim.plant.dynamics import State


class WheelOdometry:
    """Dead reckoning of the pose of M in the odom frame (module docstring).

    Args:
        robot: The robot whose r and b the driver is configured with.
        pose: The pose the driver starts from (the odom frame's initial pose of M).
        theta_r: Right wheel angle at the start [rad].
        theta_l: Left wheel angle at the start [rad].
        radius: The wheel radius the driver is calibrated with [m]; None: ``robot.r``.
    """

    def __init__(self, robot: RobotParameters, pose: Pose2D, theta_r: float = 0.0,
                 theta_l: float = 0.0, radius: Optional[float] = None) -> None:
        self._r = robot.r if radius is None else radius
        self._b = robot.b
        self.reset(pose, theta_r, theta_l)

    def reset(self, pose: Pose2D, theta_r: float = 0.0, theta_l: float = 0.0) -> None:
        """Start again at ``pose``, at rest, with these wheel angles [rad]."""
        self._x, self._y, self._phi = pose.x, pose.y, pose.phi
        self._theta = (theta_r, theta_l)
        self.state: State = (pose.x, pose.y, pose.phi, 0.0, 0.0, theta_r, theta_l)

    def update(self, theta_r: float, theta_l: float, eta_r: float, eta_l: float) -> State:
        """Integrate the wheel motion since the last update.

        Args:
            theta_r: Right wheel angle [rad].
            theta_l: Left wheel angle [rad].
            eta_r: Right wheel speed [rad/s].
            eta_l: Left wheel speed [rad/s].

        Returns:
            The odometry (x [m], y [m], φ [rad] of M in odom; v [m/s], ω [rad/s]; θ_r, θ_l
            [rad]), also kept as ``state``.
        """
        r, b = self._r, self._b
        d_r, d_l = theta_r - self._theta[0], theta_l - self._theta[1]
        travel = 0.5 * r * (d_r + d_l)
        half_turn = 0.25 * r * (d_r - d_l) / b
        chord = travel * (math.sin(half_turn) / half_turn if abs(half_turn) > 1e-9
                          else 1.0 - half_turn * half_turn / 6.0)
        heading = self._phi + half_turn
        self._x += chord * math.cos(heading)
        self._y += chord * math.sin(heading)
        self._phi += 2.0 * half_turn
        self._theta = (theta_r, theta_l)
        self.state = (self._x, self._y, self._phi, 0.5 * r * (eta_r + eta_l),
                      0.5 * r * (eta_r - eta_l) / b, theta_r, theta_l)
        return self.state
