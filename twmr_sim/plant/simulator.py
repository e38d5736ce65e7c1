# Copyright 2026 twmr developers
# Licensed under the Apache License, Version 2.0 (see LICENSE).
"""The simulated plant: one robot's state and time, advanced under held torques.

Safety: a frictionless plant under zero torque coasts forever, so a plant whose commands
stop must do something: ``Plant.advance_without_command`` applies ``zero`` torque or
``brake``, a motor-driver-like velocity loop that drives each wheel speed to zero with at most
``brake_torque_nm`` (``twmr_sim.plant.watchdog`` decides when).
"""
from __future__ import annotations

from dataclasses import dataclass
import math
from typing import Any, Dict, Mapping, Optional, Tuple

from twmr_control.core.array_math import SCALAR
from twmr_control.core.dynamics import inertia_entries
from twmr_control.core.errors import ParameterError
from twmr_control.core.parameters import subtree
from twmr_control.core.pose import Pose2D
from twmr_control.core.robot import RobotParameters
from twmr_control.core.time import NS_PER_S
from twmr_control.core.validation import choice
from twmr_sim.errors import SimulationError
from twmr_sim.plant.disturbance import Disturbance
from twmr_sim.plant.dynamics import PlantCoefficients, State
from twmr_sim.plant.integrator import integrate_hold
from twmr_sim.plant.mujoco_model import check_mujoco_robot, MujocoConfig
from twmr_sim.plant.parameters import plant_parameters, TIMEOUT_ACTIONS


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
        engine: ``model`` (this module: Eq. 12 by RK4) or ``mujoco`` (``mujoco_plant``).
        mujoco: the MuJoCo engine's settings (``engine`` ``mujoco``).
        input: ``torque`` (wheel torques) or ``velocity`` (``velocity_plant``: wheel velocity
            servos, the command is (v, ω)).
        wheel_servo_tau_s: the velocity servos' time constant τ_s [s] (``input`` velocity).
    """

    robot: RobotParameters
    rate_hz: float = 1000.0
    initial_pose: Pose2D = Pose2D(0.0, 0.0, 0.0)
    disturbance: Disturbance = Disturbance()
    torque_limit_nm: float = 0.0
    wheel_friction: float = 0.0
    engine: str = 'model'
    mujoco: MujocoConfig = MujocoConfig()
    input: str = 'torque'
    wheel_servo_tau_s: float = 0.05

    @property
    def step_ns(self) -> int:
        """Plant step [ns]: 1 / rate_hz, rounded to whole nanoseconds."""
        return round(NS_PER_S / self.rate_hz)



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
        """Back to the initial pose at rest, at t = 0, with zero applied torque."""
        pose = self.config.initial_pose
        self.state: State = (pose.x, pose.y, pose.phi, 0.0, 0.0, 0.0, 0.0)
        self.t_ns = 0
        self.applied_torque: Tuple[float, float] = (0.0, 0.0)

    @property
    def t(self) -> float:
        """Current time [s]."""
        return self.t_ns * 1e-9

    @property
    def odometry(self) -> State:
        """What a wheel-odometry driver reports (a ``State``): here, without slip, the truth."""
        return self.state

    def odometry_drift(self) -> Optional[Dict[str, float]]:
        """How far ``odometry`` drifted from the truth; None here, where they are one."""
        return None

    @property
    def wheel_speeds(self) -> Tuple[float, float]:
        """True wheel speeds η = T z (Eq. 6) [rad/s], (right, left)."""
        _, _, _, v, omega = self.state[:5]
        robot = self.config.robot
        return (v + robot.b * omega) / robot.r, (v - robot.b * omega) / robot.r

    def command_effort(self, first: float, second: float) -> Tuple[float, float]:
        """The torques [N·m] (right, left) that a command of two numbers applies now.

        Here the command is the torques themselves; a ``VelocityPlant``'s is (v, ω).
        """
        return first, second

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
        self._integrate(*self.applied_torque, step, substeps)
        return self.state

    def _integrate(self, tau_r: float, tau_l: float, step_ns: int, substeps: int) -> None:
        """``integrate_hold`` from the current state and time, refusing a non-finite state.

        A state that is no longer finite (huge torques make RK4 overflow, and cos(±inf) fails)
        is refused with an error that says when and under which torque, instead of carrying
        NaN on.
        """
        duration_s = step_ns * substeps * 1e-9
        try:
            state = integrate_hold(self.state, tau_r, tau_l, self.t, step_ns * 1e-9, substeps,
                                   self.coefficients, self.config.disturbance)
        except (ValueError, OverflowError) as exc:  # math.cos(±inf) is a ValueError
            raise self._diverged(tau_r, tau_l, duration_s) from exc
        if not all(map(math.isfinite, state)):
            raise self._diverged(tau_r, tau_l, duration_s)
        self.state = state
        self.t_ns += step_ns * substeps

    def _diverged(self, tau_r: float, tau_l: float, duration_s: float) -> SimulationError:
        return SimulationError(
            f'plant: the state left the finite numbers between t = {self.t:.3f} s and '
            f'{self.t + duration_s:.3f} s under wheel torques [{tau_r:.6g}, {tau_l:.6g}] N·m '
            f'(from the state [{", ".join(f"{value:.6g}" for value in self.state)}]); torques '
            f'this large are beyond the simulation: bound them with plant_node.torque_limit_nm',
            self.t)

    @property
    def brake_gain(self) -> float:
        """Gain k [N·m·s/rad] of the brake τ = −clip(k η, ±brake_torque_nm), per wheel.

        The brake torque is recomputed at every plant step h (a motor driver's velocity
        loop runs much faster than the 100 Hz controller) and held over that step. Without
        Coriolis and disturbance, M̄ η̇ = τ (Eq. 12), so one held step gives
        η⁺ = (I − h k M̄⁻¹) η, with eigenvalues 1 − h k/μ_i (μ_i the eigenvalues of M̄,
        a ± c for M̄ = [[a, c], [c, a]]). No eigenvalue changes sign, i.e. no wheel speed
        overshoots zero and chatters, iff h k < μ_min; k = μ_min / (2h) halves the fast mode
        each step and damps the slow one by 1 − μ_min/(2 μ_max) per step (Table 1 at 1 kHz:
        k ≈ 251 N·m·s/rad, slow time constant ≈ 8 ms). Recomputed once per hold instead
        (h = 10 ms) the same bound gives a ten times softer brake.
        """
        a, c, _, _ = inertia_entries(self.config.robot)  # floats: one robot
        gain: float = (a - abs(c)) / (2.0 * self._step_ns * 1e-9)
        return gain

    def timeout_torque(self, action: str, brake_torque_nm: float) -> Tuple[float, float]:
        """The wheel torques [N·m] the timeout ``action`` applies at the current state.

        ``zero``: (0, 0). ``brake``: τ_i = −clip(k η_i, ±brake_torque_nm) with η = T z
        (Eq. 6) the true wheel speeds and k = ``brake_gain``; then the actuator limit.
        """
        if action == 'zero':
            return 0.0, 0.0
        _, _, _, v, omega = self.state[:5]
        robot = self.config.robot
        return brake_torque(v, omega, robot.r, robot.b, self.brake_gain, brake_torque_nm,
                            self.config.torque_limit_nm)

    def advance_without_command(self, duration_ns: int, action: str = 'brake',
                                brake_torque_nm: float = 20.0) -> State:
        """Integrate ``duration_ns`` with no valid command: the timeout ``action``.

        ``zero`` holds τ = 0 (a frictionless plant then coasts). ``brake`` recomputes
        ``timeout_torque`` at every plant step (see ``brake_gain`` for why per step), so the
        wheels stop without chatter; against a constant disturbance f a pure velocity brake
        leaves a small creep speed η = M̄ T f / k, and with |M̄ T f| > brake_torque_nm it
        cannot hold at all. Afterwards ``applied_torque`` is the mean torque of the interval.

        Args:
            duration_ns: a whole number of plant steps [ns].
            action: ``zero`` or ``brake``.
            brake_torque_nm: largest braking torque per wheel [N·m].
        """
        choice('timeout_action', action, TIMEOUT_ACTIONS)
        step = self._step_ns
        substeps, remainder = divmod(duration_ns, step)
        if remainder:
            raise ParameterError(f'plant: a hold of {duration_ns} ns is not a whole number of '
                                 f'{step} ns steps (plant_node.rate_hz)')
        if action == 'zero' or substeps == 0:
            return self.advance(0.0, 0.0, duration_ns)
        sum_r = sum_l = 0.0
        for _ in range(substeps):
            tau_r, tau_l = self.timeout_torque(action, brake_torque_nm)
            sum_r, sum_l = sum_r + tau_r, sum_l + tau_l
            self._integrate(tau_r, tau_l, step, 1)
        self.applied_torque = (sum_r / substeps, sum_l / substeps)
        return self.state


def brake_torque(v: Any, omega: Any, r: Any, b: Any, gain: Any, brake_torque_nm: Any,
                 torque_limit_nm: float, xp: Any = SCALAR) -> Tuple[Any, Any]:
    """The brake's wheel torques [N·m]: τ_i = −clip(k η_i, ±brake_torque_nm), then the limit.

    η = T z (Eq. 6), the true wheel speeds; ``Plant.timeout_torque`` and the batch kernel's
    watchdog (``twmr_sim.batch``) both call it.

    Args:
        v: forward speed [m/s].
        omega: turn rate [rad/s].
        r: wheel radius [m].
        b: half wheel separation [m].
        gain: k [N·m·s/rad] (``Plant.brake_gain``).
        brake_torque_nm: largest braking torque per wheel [N·m].
        torque_limit_nm: the actuators' limit [N·m]; 0 = none (as ``Plant.limit``).
        xp: ``SCALAR`` (or its compiled namespace).

    Returns:
        (tau_r, tau_l) [N·m].
    """
    clip = xp.clip
    tau_r = clip(-gain * (v + b * omega) / r, -brake_torque_nm, brake_torque_nm)
    tau_l = clip(-gain * (v - b * omega) / r, -brake_torque_nm, brake_torque_nm)
    if torque_limit_nm > 0.0:
        return (clip(tau_r, -torque_limit_nm, torque_limit_nm),
                clip(tau_l, -torque_limit_nm, torque_limit_nm))
    return tau_r, tau_l


def plant_config_from_parameters(flat: Mapping[str, Any],
                                 prefix: str = 'plant_node') -> PlantConfig:
    """PlantConfig from the plant node's parameters (dotted names, as in config/paper.yaml).

    Raises:
        ParameterError: A parameter ``PLANT_SCHEMA`` refuses, an RK4 rate without a whole
            number of nanoseconds per step, or a robot the MuJoCo engine cannot build (engine
            ``mujoco``, ``check_mujoco_robot``), or what a velocity input has not
            (``check_velocity_input``); named ``PREFIX.NAME``.
    """
    values = plant_parameters(flat, prefix)
    rate = values['rate_hz']
    if NS_PER_S % round(NS_PER_S / rate) or abs(NS_PER_S / round(NS_PER_S / rate) - rate) > 1e-9:
        raise ParameterError(f'{prefix}.rate_hz: expected a rate with a whole number of '
                             f'nanoseconds per step, got {rate:g}')
    robot = RobotParameters(**subtree(values, 'robot'))
    mujoco = MujocoConfig(**subtree(values, 'mujoco'))
    if values['engine'] == 'mujoco':
        check_mujoco_robot(robot, mujoco, 1.0 / rate, prefix)
    check_velocity_input(values, prefix)
    return PlantConfig(
        robot=robot,
        rate_hz=rate,
        initial_pose=Pose2D.from_mapping(subtree(values, 'initial_pose'),
                                         f'{prefix}.initial_pose'),
        disturbance=Disturbance.from_mapping(subtree(values, 'disturbance'),
                                             f'{prefix}.disturbance'),
        torque_limit_nm=values['torque_limit_nm'],
        wheel_friction=values['wheel_friction'],
        engine=values['engine'],
        mujoco=mujoco,
        input=values['input'],
        wheel_servo_tau_s=values['wheel_servo_tau_s'],
    )


def check_velocity_input(values: Mapping[str, Any], prefix: str = 'plant_node') -> None:
    """Refuse what a velocity-servo plant (``input`` velocity) has not.

    Its servos follow the command whatever the load, so a torque limit or a disturbance
    (both torques) would be silently ignored; and only the model engine has the servos.

    Raises:
        ParameterError: ``PREFIX.engine``, ``PREFIX.torque_limit_nm`` or
            ``PREFIX.disturbance.kind`` set beside ``input`` velocity.
    """
    if values['input'] != 'velocity':
        return
    for name, wanted in (('engine', 'model'), ('torque_limit_nm', 0.0),
                         ('disturbance.kind', 'none')):
        if values[name] != wanted:
            raise ParameterError(f'{prefix}.{name}: expected {wanted!r} with input velocity, '
                                 f'got {values[name]!r}')
