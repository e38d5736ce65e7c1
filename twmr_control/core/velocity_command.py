# Copyright 2026 twmr developers
# Licensed under the Apache License, Version 2.0 (see LICENSE).
"""The velocity command of a velocity-interface robot: Eq. 18's (v_d, ω_d), within limits.

``controller_node`` with ``output: twist`` and the offline runner both call ``twist_step``:
the kinematic controller (Eq. 18, ``kinematic_law``) gives z_d = (v_d, ω_d), and
``VelocityLimiter`` bounds it, one step after another:

    v = clip(v_d, v_prev ± max_accel Δt, ±max_speed)
    ω = clip(ω_d, ω_prev ± max_yaw_accel Δt, ±max_yaw_rate)

with Δt the time since the previous command (one control period at the first, from the
measured velocities), so the command is continuous across steps and the robot's own
velocity loop (diff_drive_controller, a motor driver) is never asked for a jump. A limit of
0 is none. The ISMC (Eq. 20-24) and the computed torque are not used: the robot's velocity
loop takes their place.
"""
from __future__ import annotations

import math
from typing import Optional, Tuple

from twmr_control.core.controller import (
    ControllerConfig,
    ControlOutput,
    kinematic_law,
    Measured,
    VelocityLimits,
)
from twmr_control.core.trajectory.points import ReferenceAccel, ReferencePoint

NAN = math.nan


def _clip(value: float, bound: float) -> float:
    return value if bound <= 0.0 else min(bound, max(-bound, value))


def _step_towards(base: float, target: float, largest_step: float) -> float:
    """``target``, or ``base`` moved ``largest_step`` towards it if it is farther (0: none)."""
    if largest_step <= 0.0 or abs(target - base) <= largest_step:
        return target
    return base + math.copysign(largest_step, target - base)


class VelocityLimiter:
    """Speed, yaw-rate and acceleration limits on successive velocity commands.

    Args:
        limits: The bounds.
        period_s: The nominal control period [s]: the Δt of the first command after a reset.
    """

    def __init__(self, limits: VelocityLimits, period_s: float) -> None:
        self.limits = limits
        self.period_s = period_s
        self.reset()

    def reset(self) -> None:
        """Forget the previous command: the next starts from the measured velocities."""
        self.prev_t: Optional[float] = None
        self.prev_v = 0.0
        self.prev_omega = 0.0

    def limit(self, t: float, v_d: float, omega_d: float, v: float,
              omega: float) -> Tuple[float, float, bool]:
        """The command at t [s] nearest to (v_d, ω_d) within the limits; updates the state.

        Args:
            t: Stamp of the command [s]; must not decrease between calls.
            v_d: Desired linear velocity [m/s].
            omega_d: Desired angular velocity [rad/s].
            v: Measured linear velocity [m/s], the base of the first command.
            omega: Measured angular velocity [rad/s], likewise.

        Returns:
            (v [m/s], ω [rad/s], whether a limit changed the command).
        """
        limits = self.limits
        if self.prev_t is None:
            dt, base_v, base_omega = self.period_s, v, omega
        else:
            dt, base_v, base_omega = t - self.prev_t, self.prev_v, self.prev_omega
        cmd_v = _clip(v_d, limits.max_speed)
        cmd_omega = _clip(omega_d, limits.max_yaw_rate)
        cmd_v = _step_towards(base_v, cmd_v, limits.max_accel * dt)
        cmd_omega = _step_towards(base_omega, cmd_omega, limits.max_yaw_accel * dt)
        self.prev_t, self.prev_v, self.prev_omega = t, cmd_v, cmd_omega
        return cmd_v, cmd_omega, (cmd_v != v_d) or (cmd_omega != omega_d)


def twist_step(limiter: VelocityLimiter, config: ControllerConfig, t: float,
               measured: Measured, reference: ReferencePoint,
               reference_accel: Optional[ReferenceAccel] = None) -> ControlOutput:
    """One step of the kinematic controller alone (Eq. 18), limited; updates ``limiter``.

    Args:
        limiter: The limits and the previous command, updated in place.
        config: The gains C1-C3 (the ISMC's are not used).
        t: Stamp of the measurement [s].
        measured: Pose of M in odom [m, m, rad] and body velocities [m/s, rad/s].
        reference: The reference R at t: pose in odom and (v_r, ω_r).
        reference_accel: Not needed by Eq. 18 (only ż_d uses it); accepted for symmetry with
            ``control_step``.

    Returns:
        A ``ControlOutput`` whose v_d, omega_d are the command sent (Eq. 18 within the
        limits) and ``saturated`` whether a limit changed it; the ISMC's and the torque's
        fields are NaN.
    """
    del reference_accel  # Eq. 18 has no acceleration term
    e1, e2, e3, v_d, omega_d, _, _ = kinematic_law(config.gains, measured, reference)
    cmd_v, cmd_omega, limited = limiter.limit(t, float(v_d), float(omega_d),
                                              float(measured.v), float(measured.omega))
    return ControlOutput(NAN, NAN, e1, e2, e3, cmd_v, cmd_omega, NAN, NAN, NAN, NAN, NAN, NAN,
                         limited)

