# Copyright 2026 twmr developers
# Licensed under the Apache License, Version 2.0 (see LICENSE).
"""A velocity-interface robot: per-wheel velocity servos with a first-order lag.

The stand-in for a diff_drive_controller base and its hardware (``plant_node`` with
``input: velocity``): the command is the body velocity z_c = (v_c, ω_c) of ``cmd_vel``, the
servos make the wheel speeds follow η_c = T z_c (Eq. 6) with the time constant τ_s
(``wheel_servo_tau_s``), η̇ = (η_c − η)/τ_s, and since T is constant the body velocities
follow z_c with the same lag. Over one plant step h, held:

    z(s) = z_c + (z_0 − z_c) e^(−s/τ_s)                      exact
    φ(s) = φ_0 + ω_c s + (ω_0 − ω_c) τ_s (1 − e^(−s/τ_s))       exact
    x, y: ẋ = v cos φ, ẏ = v sin φ (Eq. 2, 5) by Simpson's rule (RK4 of a function of s)

so the plant is stable for any τ_s and h. The torque it reports (``applied_torque``,
``joint_states`` effort) is what the servo applies to the robot of Eq. 12 to follow the lag,
τ = M̄ T ż + V̄ T z, at the start of the hold; the timeout action is a zero velocity command.
"""
from __future__ import annotations

import math
from typing import Optional, Tuple

from twmr_control.core.dynamics import TorqueMap
from twmr_control.core.errors import ParameterError
from twmr_sim.errors import SimulationError
from twmr_sim.plant.dynamics import State
from twmr_sim.plant.simulator import Plant, PlantConfig


class VelocityPlant(Plant):
    """A ``Plant`` whose two command numbers are (v_c [m/s], ω_c [rad/s]), not torques."""

    def __init__(self, config: PlantConfig) -> None:
        self._torque_map = TorqueMap.from_robot(config.robot)
        super().__init__(config)

    def limit(self, tau_r: float, tau_l: float) -> Tuple[float, float]:
        """No torque limit: the command is a velocity."""
        return tau_r, tau_l

    def servo_torque(self, v_c: float, omega_c: float) -> Tuple[float, float]:
        """The servos' torques [N·m] (right, left) at the current state under (v_c, ω_c).

        τ = G ż + ω H z with ż = (z_c − z)/τ_s, G = M̄ T, H = V̄₀ T of the true robot (Eq. 12).
        """
        _, _, _, v, omega = self.state[:5]
        tau_s = self.config.wheel_servo_tau_s
        a1, a2 = (v_c - v) / tau_s, (omega_c - omega) / tau_s
        g, h = self._torque_map
        return (g[0] * a1 + g[1] * a2 + omega * (h[0] * v + h[1] * omega),
                g[2] * a1 + g[3] * a2 + omega * (h[2] * v + h[3] * omega))

    def command_effort(self, first: float, second: float) -> Tuple[float, float]:
        """The torques [N·m] a command (v_c, ω_c) puts on the wheels now (``servo_torque``)."""
        return self.servo_torque(first, second)

    def timeout_torque(self, action: str, brake_torque_nm: float) -> Tuple[float, float]:
        """A zero velocity command's servo torques, whatever ``action``."""
        return self.servo_torque(0.0, 0.0)

    def advance(self, tau_r: float, tau_l: float, duration_ns: int,
                step_ns: Optional[int] = None) -> State:
        """Hold the velocity command (v_c, ω_c) = (tau_r, tau_l) for ``duration_ns``.

        The command comes in the torque arguments' places so that the watchdog, the runner and
        ``plant_node`` drive both plants alike. ``duration_ns``: whole plant steps.
        """
        step = self._step_ns if step_ns is None else step_ns
        substeps, remainder = divmod(duration_ns, step)
        if remainder:
            raise ParameterError(f'plant: a hold of {duration_ns} ns is not a whole number of '
                                 f'{step} ns steps (control period vs plant_node.rate_hz)')
        v_c, omega_c = tau_r, tau_l
        self.applied_torque = self.servo_torque(v_c, omega_c)
        self._integrate(v_c, omega_c, step, substeps)
        return self.state

    def advance_without_command(self, duration_ns: int, action: str = 'brake',
                                brake_torque_nm: float = 20.0) -> State:
        """No valid command: the servos hold zero velocity (``action`` does not matter)."""
        return self.advance(0.0, 0.0, duration_ns)

    def _integrate(self, v_c: float, omega_c: float, step_ns: int, substeps: int) -> None:
        """The exact lag and Simpson's rule on the pose (module docstring), ``substeps`` times."""
        if not (math.isfinite(v_c) and math.isfinite(omega_c)):
            raise SimulationError(f'plant: expected a finite velocity command at t = '
                                  f'{self.t:.3f} s, got [{v_c!r}, {omega_c!r}]')
        h = step_ns * 1e-9
        tau_s = self.config.wheel_servo_tau_s
        r, b = self.config.robot.r, self.config.robot.b
        decay_half, decay = math.exp(-0.5 * h / tau_s), math.exp(-h / tau_s)
        cos, sin = math.cos, math.sin
        x, y, phi, v, omega, theta_r, theta_l = self.state
        for _ in range(substeps):
            dv0, domega0 = v - v_c, omega - omega_c
            v_half, v_end = v_c + dv0 * decay_half, v_c + dv0 * decay
            phi_half = phi + omega_c * 0.5 * h + domega0 * tau_s * (1.0 - decay_half)
            phi_end = phi + omega_c * h + domega0 * tau_s * (1.0 - decay)
            c0, ch, c1 = cos(phi), cos(phi_half), cos(phi_end)
            s0, sh, s1 = sin(phi), sin(phi_half), sin(phi_end)
            x += h / 6.0 * (v * c0 + 4.0 * v_half * ch + v_end * c1)
            y += h / 6.0 * (v * s0 + 4.0 * v_half * sh + v_end * s1)
            travel = v_c * h + dv0 * tau_s * (1.0 - decay)
            turn = phi_end - phi
            theta_r += (travel + b * turn) / r
            theta_l += (travel - b * turn) / r
            phi, v, omega = phi_end, v_end, omega_c + domega0 * decay
        self.state = (x, y, phi, v, omega, theta_r, theta_l)
        self.t_ns += step_ns * substeps
