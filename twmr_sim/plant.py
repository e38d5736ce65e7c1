# Copyright 2026 twmr developers
# Licensed under the Apache License, Version 2.0 (see LICENSE).
"""The simulated plant: fixed-step RK4 of the dynamics under a zero-order-held torque.

``integrate_hold`` is the one integrator: the offline runner, the batch engine and the
plant node all advance the plant through it (via ``Plant`` for single runs).
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Mapping, Optional, Tuple

from twmr_sim.array_math import SCALAR
from twmr_sim.disturbance import Disturbance
from twmr_sim.dynamics import PlantCoefficients, State, state_derivative
from twmr_sim.errors import ParameterError
from twmr_sim.pose import Pose2D
from twmr_sim.parameters import check_known, subtree
from twmr_sim.robot import RobotParameters
from twmr_sim.validation import non_negative, positive

NS_PER_S = 1_000_000_000


def integrate_hold(state: State, tau_r: Any, tau_l: Any, t0: float, step: float, substeps: int,
                   coefficients: PlantCoefficients, disturbance: Disturbance,
                   xp: Any = SCALAR) -> State:
    """Advance ``state`` by ``substeps`` classical RK4 steps of ``step`` [s] from ``t0`` [s],
    with wheel torques τ = [tau_r, tau_l] [N·m] held constant (zero-order hold).

    This is ``dynamics.state_derivative`` under RK4, written out with local variables: the
    paper run takes 245 660 steps, and in pure Python the tuple and call overhead of the
    generic form would triple its cost (a test holds the two to 1e-12). Wheel angles are
    linear in (s, φ), so their RK4 increments are T applied to those of the travelled
    distance s = ∫v dt and of φ.
    """
    a, (c11, c12, c21, c22), (f11, f12, f21, f22) = (
        coefficients.A, coefficients.C, coefficients.F)
    base_v = a[0] * tau_r + a[1] * tau_l
    base_w = a[2] * tau_r + a[3] * tau_l
    b_over_r = coefficients.b / coefficients.r
    inv_r = 1.0 / coefficients.r
    cos, sin = xp.cos, xp.sin
    half = 0.5 * step
    sixth = step / 6.0
    constant = disturbance.is_zero
    av0 = av1 = av2 = base_v
    aw0 = aw1 = aw2 = base_w
    x, y, phi, v, w, theta_r, theta_l = state
    for i in range(substeps):
        if not constant:
            t = t0 + i * step
            f1, f2 = disturbance.at(t, xp)
            av0, aw0 = base_v - f1, base_w - f2
            f1, f2 = disturbance.at(t + half, xp)
            av1, aw1 = base_v - f1, base_w - f2
            f1, f2 = disturbance.at(t + step, xp)
            av2, aw2 = base_v - f1, base_w - f2
        # stage 1 at (x, …); each stage: ẋ = v cos φ, ẏ = v sin φ, φ̇ = ω, ż as in dynamics
        dv1 = av0 - w * (c11 * v + c12 * w) - (f11 * v + f12 * w)
        dw1 = aw0 - w * (c21 * v + c22 * w) - (f21 * v + f22 * w)
        cp1, sp1 = cos(phi), sin(phi)
        v2, w2, phi2 = v + half * dv1, w + half * dw1, phi + half * w
        dv2 = av1 - w2 * (c11 * v2 + c12 * w2) - (f11 * v2 + f12 * w2)
        dw2 = aw1 - w2 * (c21 * v2 + c22 * w2) - (f21 * v2 + f22 * w2)
        cp2, sp2 = cos(phi2), sin(phi2)
        v3, w3, phi3 = v + half * dv2, w + half * dw2, phi + half * w2
        dv3 = av1 - w3 * (c11 * v3 + c12 * w3) - (f11 * v3 + f12 * w3)
        dw3 = aw1 - w3 * (c21 * v3 + c22 * w3) - (f21 * v3 + f22 * w3)
        cp3, sp3 = cos(phi3), sin(phi3)
        v4, w4, phi4 = v + step * dv3, w + step * dw3, phi + step * w3
        dv4 = av2 - w4 * (c11 * v4 + c12 * w4) - (f11 * v4 + f12 * w4)
        dw4 = aw2 - w4 * (c21 * v4 + c22 * w4) - (f21 * v4 + f22 * w4)
        cp4, sp4 = cos(phi4), sin(phi4)
        x = x + sixth * (v * cp1 + 2.0 * (v2 * cp2 + v3 * cp3) + v4 * cp4)
        y = y + sixth * (v * sp1 + 2.0 * (v2 * sp2 + v3 * sp3) + v4 * sp4)
        ds = sixth * (v + 2.0 * (v2 + v3) + v4)
        dphi = sixth * (w + 2.0 * (w2 + w3) + w4)
        theta_r = theta_r + (ds * inv_r + dphi * b_over_r)
        theta_l = theta_l + (ds * inv_r - dphi * b_over_r)
        phi = phi + dphi
        v = v + sixth * (dv1 + 2.0 * (dv2 + dv3) + dv4)
        w = w + sixth * (dw1 + 2.0 * (dw2 + dw3) + dw4)
    return (x, y, phi, v, w, theta_r, theta_l)


@dataclass(frozen=True)
class PlantConfig:
    """Everything the simulated plant needs.

    Attributes:
        robot: the true robot.
        rate_hz: RK4 rate [Hz] (NOTES §5: 1 kHz).
        initial_pose: start pose of M, at rest (Table 2: 0.22 m, 0.35 m, 30°).
        disturbance: f(t).
        torque_limit_nm: per-wheel actuator limit [N·m]; 0 = none.
        wheel_friction: viscous wheel friction c_f [N·m·s/rad]; 0 = frictionless.
    """

    robot: RobotParameters
    rate_hz: float = 1000.0
    initial_pose: Pose2D = Pose2D(0.0, 0.0, 0.0)
    disturbance: Disturbance = Disturbance()
    torque_limit_nm: float = 0.0
    wheel_friction: float = 0.0

    def __post_init__(self) -> None:
        positive('plant_node.rate_hz', self.rate_hz)
        non_negative('plant_node.torque_limit_nm', self.torque_limit_nm)
        non_negative('plant_node.wheel_friction', self.wheel_friction)
        if NS_PER_S % round(NS_PER_S / self.rate_hz) or abs(
                NS_PER_S / round(NS_PER_S / self.rate_hz) - self.rate_hz) > 1e-9:
            raise ParameterError(f'plant_node.rate_hz: expected a rate with a whole number of '
                                 f'nanoseconds per step, got {self.rate_hz:g}')

    @property
    def step_ns(self) -> int:
        return round(NS_PER_S / self.rate_hz)


def period_ns(rate_hz: float, name: str) -> int:
    """The period of ``rate_hz`` in whole nanoseconds, or an error naming ``name``."""
    rate = positive(name, rate_hz)
    period = round(NS_PER_S / rate)
    if period <= 0 or abs(NS_PER_S / period - rate) > 1e-6 * rate:
        raise ParameterError(f'{name}: expected a rate with a whole number of nanoseconds per '
                             f'period, got {rate_hz:g}')
    return period


class Plant:
    """A single simulated robot: state, time, and one call to advance it.

    Time is kept in integer nanoseconds so that stamps in the ROS graph and times in the
    offline runner are the same numbers.
    """

    def __init__(self, config: PlantConfig) -> None:
        self.config = config
        self.coefficients = PlantCoefficients.from_robot(config.robot, config.wheel_friction)
        self._step_ns = config.step_ns
        self.reset()

    def reset(self) -> None:
        pose = self.config.initial_pose
        self.state: State = (pose.x, pose.y, pose.phi, 0.0, 0.0, 0.0, 0.0)
        self.t_ns = 0
        self.applied_torque: Tuple[float, float] = (0.0, 0.0)

    @property
    def t(self) -> float:
        """Current time [s]."""
        return self.t_ns * 1e-9

    def limit(self, tau_r: float, tau_l: float) -> Tuple[float, float]:
        """The torques the actuators deliver: clipped to ±torque_limit_nm when a limit is set."""
        limit = self.config.torque_limit_nm
        if limit > 0.0:
            return (SCALAR.clip(tau_r, -limit, limit), SCALAR.clip(tau_l, -limit, limit))
        return tau_r, tau_l

    def advance(self, tau_r: float, tau_l: float, duration_ns: int,
                step_ns: Optional[int] = None) -> State:
        """Hold τ = [tau_r, tau_l] [N·m] for ``duration_ns`` and integrate (RK4).

        ``duration_ns`` must be a whole number of plant steps.
        """
        step = self._step_ns if step_ns is None else step_ns
        substeps, remainder = divmod(duration_ns, step)
        if remainder:
            raise ParameterError(f'plant: a hold of {duration_ns} ns is not a whole number of '
                                 f'{step} ns steps (control period vs plant_node.rate_hz)')
        self.applied_torque = self.limit(tau_r, tau_l)
        self.state = integrate_hold(self.state, *self.applied_torque, self.t, step * 1e-9,
                                    substeps, self.coefficients, self.config.disturbance)
        self.t_ns += duration_ns
        return self.state


PLANT_PARAMETERS = ('use_sim_time', 'control_rate_hz', 'rate_hz', 'torque_limit_nm',
                    'wheel_friction', 'robot.*', 'initial_pose.*', 'disturbance.*')


def plant_config_from_parameters(flat: Mapping[str, Any]) -> PlantConfig:
    """PlantConfig from the plant node's parameters (dotted names, as in config/paper.yaml)."""
    check_known(flat, PLANT_PARAMETERS + PLANT_NODE_PARAMETERS, 'plant_node')
    return PlantConfig(
        robot=RobotParameters.from_mapping(subtree(flat, 'robot'), 'plant_node.robot'),
        rate_hz=positive('plant_node.rate_hz', flat.get('rate_hz', 1000.0)),
        initial_pose=Pose2D.from_mapping(subtree(flat, 'initial_pose'), 'plant_node.initial_pose'),
        disturbance=Disturbance.from_mapping(subtree(flat, 'disturbance'),
                                             'plant_node.disturbance'),
        torque_limit_nm=non_negative('plant_node.torque_limit_nm',
                                     flat.get('torque_limit_nm', 0.0)),
        wheel_friction=non_negative('plant_node.wheel_friction', flat.get('wheel_friction', 0.0)),
    )


# Parameters only the ROS plant node has (the node declares and validates them).
PLANT_NODE_PARAMETERS = ('lockstep', 'real_time_factor', 'command_timeout_s', 'timeout_action',
                         'brake_torque_nm', 'odom_noise.*', 'odom_latency_s', 'odom_dropout',
                         'seed', 'frame_id', 'child_frame_id')
