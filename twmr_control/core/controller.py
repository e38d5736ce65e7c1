# Copyright 2026 twmr developers
# Licensed under the Apache License, Version 2.0 (see LICENSE).
"""Kinematic controller (Eq. 18) + integral sliding mode control (Eq. 20-24) + computed torque.

One step, from a measured state z = [v, ω], pose (x, y, φ) and the reference R:

    e = [e1, e2, e3]                                    Eq. 13
    z_d = [v_R cos e3 + C1 e1,
           ω_R + C2 v_R e2 + C3 sin e3]                 Eq. 18 (NOTES §3: exactly as written)
    ż_d = chain rule through Eq. 14 with the measured v, ω   (NOTES §3), below
    e_v = z_d − z,   S = e_v + K_v ∫ e_v dt              Eq. 20-21, integral from 0
    u = Q S + P sw(S) + K_v e_v                          Eq. 24, sw = sign | sat(S/Φ) | tanh(S/Φ)
    τ = M̂ T (ż_d + u) + V̂ T z                           consistent Eq. 10 (NOTES §1)

ż_d, differentiating Eq. 18 along Eq. 14 (ė from the measured v, ω):

    v̇_d = v̇_R cos e3 − v_R sin e3 · ė3 + C1 ė1                         (Eq. 18a')
    ω̇_d = ω̇_R + C2 (v̇_R e2 + v_R ė2) + C3 cos e3 · ė3                  (Eq. 18b')

The v̇_R, ω̇_R terms (the reference's accelerations, ``ReferenceAccel``) are used when the
reference carries them and ``accel_feedforward`` is on; without them they are left out,
as NOTES §3 does for the paper's constant-speed path, with the same arithmetic as before.

Baselines with the same kinematic controller and computed-torque structure:
``computed_torque`` u = K_v e_v, and ``computed_torque_high_gain`` u = (Q + K_v) e_v, the same
linear gain as the ISMC, so a comparison isolates the switching and integral terms.

The integral is a left Riemann sum over the stamps of successive calls:
I_k = I_{k−1} + e_v,k−1 (t_k − t_{k−1}), so S_0 = e_v,0 (no reaching phase).
Torque limit and anti-windup (conditional integration): when the previous command was
clipped at either wheel, an integral channel may only move towards zero; it never grows
while the actuators cannot deliver what it asks for. Its bound is then the value it had
when saturation began.

Everything is arithmetic plus ``xp`` functions, so the same step runs on floats (one robot)
or on numpy arrays (a batch of variants).
"""
from __future__ import annotations

from dataclasses import dataclass, field, replace
from typing import Any, Mapping, NamedTuple, Optional, Protocol, Tuple

from twmr_control.core.array_math import SCALAR
from twmr_control.core.dynamics import TorqueMap
from twmr_control.core.errors import ParameterError
from twmr_control.core.goal import GOAL_PARAMS, GoalTolerance
from twmr_control.core.parameters import subtree
from twmr_control.core.robot import ROBOT_PARAMS, RobotParameters
from twmr_control.core.schema import FROM_CONFIG, group, Param, Schema
from twmr_control.core.tracking import tracking_error, tracking_error_rate
from twmr_control.core.trajectory.points import ReferenceAccel, ReferencePoint

# The names ``control_step`` branches on, as module constants: a compiled copy of it (the
# batch kernel of twmr_sim) replaces them, and a config's names, by integer codes.
ISMC, COMPUTED_TORQUE, COMPUTED_TORQUE_HIGH_GAIN = LAWS = (
    'ismc', 'computed_torque', 'computed_torque_high_gain')
SIGN, SAT, TANH = SWITCHING = ('sign', 'sat', 'tanh')


REFERENCE_SYNC = ('auto', 'exact', 'extrapolate')
OUTPUTS = ('torque', 'twist')
ODOM_QOS = ('auto', 'reliable', 'best_effort')


@dataclass(frozen=True)
class Gains:
    """Controller gains (paper §IV). C1 [1/s], C2 [1/m²], C3 [1/s]; Q, P, K_v diagonals."""

    C1: float
    C2: float
    C3: float
    Q: Tuple[float, float]
    P: Tuple[float, float]
    K_v: Tuple[float, float]


@dataclass(frozen=True)
class VelocityLimits:
    """Bounds of the velocity command of ``output: twist`` (0 = none).

    Attributes:
        max_speed: |v| bound [m/s].
        max_yaw_rate: |ω| bound [rad/s].
        max_accel: |v̇| bound between commands [m/s²].
        max_yaw_accel: |ω̇| bound between commands [rad/s²].
    """

    max_speed: float = 0.0
    max_yaw_rate: float = 0.0
    max_accel: float = 0.0
    max_yaw_accel: float = 0.0


@dataclass(frozen=True)
class ControllerConfig:
    """The controller: law, gains, the model it believes in, and actuator limits.

    Built by ``controller_config_from_parameters``, which checks every value against
    ``CONTROLLER_SCHEMA``; a batch builds it from stacked arrays of checked values.

    Attributes:
        gains: KC and ISMC gains.
        model: the controller's robot model (M̂, V̂); differs from the plant's in mismatch
            studies.
        law: ``ismc`` (the paper), ``computed_torque`` or ``computed_torque_high_gain``.
        switching: ``sign`` (the paper), ``sat`` or ``tanh`` with boundary layer Φ.
        boundary_layer: Φ, in the units of S [m/s, rad/s].
        torque_limit_nm: per-wheel command limit [N·m]; 0 = none.
        rate_hz: nominal control rate [Hz] (NOTES §5: 100 Hz).
        torque_map: G = M̂T and H = V̂₀T; derived from ``model`` unless given.
        accel_feedforward: Use the reference's (v̇_R, ω̇_R) in ż_d when given (Eq. 18').
        goal: The goal check's tolerances (``goal``).
        output: ``torque`` (KC + ISMC, ``wheel_torques``) or ``twist`` (the kinematic
            controller alone, ``cmd_vel``; ``velocity_command``).
        velocity_limits: Bounds of the ``twist`` command.
    """

    gains: Gains
    model: RobotParameters
    law: str = 'ismc'
    switching: str = 'sign'
    boundary_layer: float = 0.01
    torque_limit_nm: float = 0.0
    rate_hz: float = 100.0
    torque_map: Optional[TorqueMap] = field(default=None, repr=False, compare=False)
    accel_feedforward: bool = True
    goal: GoalTolerance = GoalTolerance()
    output: str = 'torque'
    velocity_limits: VelocityLimits = VelocityLimits()

    def __post_init__(self) -> None:
        if self.torque_map is None:  # a batch passes the stacked maps of its variants
            object.__setattr__(self, 'torque_map', TorqueMap.from_robot(self.model))


_GAINS = (
    Param('C1', 'double', FROM_CONFIG, 'KC gain on e1 (Eq. 18) [1/s]', 0.0, 1.0e6,
          low_open=True),
    Param('C2', 'double', FROM_CONFIG, 'KC gain on e2 (Eq. 18) [1/m^2]', 0.0, 1.0e6,
          low_open=True),
    Param('C3', 'double', FROM_CONFIG, 'KC gain on sin e3 (Eq. 18) [1/s]', 0.0, 1.0e6,
          low_open=True),
    Param('Q', 'double_array', FROM_CONFIG, 'ISMC gain diag(Q1, Q2) (Eq. 24) [1/s]', 0.0, 1.0e6,
          size=2),
    Param('P', 'double_array', FROM_CONFIG, 'ISMC switching gain diag(P1, P2) (Eq. 24) '
          '[m/s^2, rad/s^2]', 0.0, 1.0e6, size=2),
    Param('K_v', 'double_array', FROM_CONFIG, 'integral gain diag(K_v1, K_v2) (Eq. 21) [1/s]',
          0.0, 1.0e6, low_open=True, size=2),
)

CONTROLLER_SCHEMA = Schema('controller_node', (
    Param('control_rate_hz', 'double', FROM_CONFIG, 'nominal control rate [Hz]', 1.0, 10000.0,
          read_only=True),
    *group('robot', (replace(param, description='controller model: ' + param.description)
                     for param in ROBOT_PARAMS)),
    *group('model_scale', (Param(param.name, 'double', 1.0,
                                 f'factor on the model\'s robot.{param.name} (mismatch studies)',
                                 0.01, 100.0) for param in ROBOT_PARAMS)),
    *group('gains', _GAINS),
    Param('law', 'string', FROM_CONFIG, 'control law', choices=LAWS),
    Param('switching', 'string', FROM_CONFIG, 'ISMC switching function sw(S)',
          choices=SWITCHING),
    Param('boundary_layer', 'double', FROM_CONFIG,
          'boundary layer width Phi of sat / tanh [units of S]', 0.0, 1.0e3, low_open=True),
    Param('torque_limit_nm', 'double', FROM_CONFIG, 'per-wheel torque limit [N m], 0 = none',
          0.0, 1.0e4),
    Param('accel_feedforward', 'bool', True, 'use the reference\'s accelerations '
          '(reference_accel) in dz_d/dt when they come'),
    *GOAL_PARAMS,
    Param('output', 'string', 'torque', 'what the controller sends: torque (KC + ISMC, '
          'wheel_torques) or twist (the kinematic controller alone, Eq. 18, on cmd_vel, for '
          'velocity-interface robots)', choices=OUTPUTS, read_only=True),
    Param('max_speed', 'double', 1.0, 'twist output: |v| bound [m/s], 0 = none', 0.0, 1.0e3),
    Param('max_yaw_rate', 'double', 2.0, 'twist output: |omega| bound [rad/s], 0 = none', 0.0,
          1.0e3),
    Param('max_accel', 'double', 2.0, 'twist output: |dv/dt| bound between commands '
          '[m/s^2], 0 = none', 0.0, 1.0e4),
    Param('max_yaw_accel', 'double', 4.0, 'twist output: |domega/dt| bound between commands '
          '[rad/s^2], 0 = none', 0.0, 1.0e4),
    Param('odom_timeout_s', 'double', 0.5,
          'no odometry this long (steady clock): zero torque, integral frozen [s]', 0.001,
          3600.0),
    Param('reference_sync', 'string', 'auto', 'pairing of odometry and reference: exact waits '
          'for the reference of each stamp, extrapolate carries the latest; auto = exact under '
          'sim time', choices=REFERENCE_SYNC),
    Param('reference_timeout_s', 'double', 0.2,
          'exact sync: longest wait for the reference of a stamp [s]', 0.0, 60.0),
    Param('reference_max_gap_s', 'double', 10.0,
          'longest time a reference is carried forward or back to an odometry stamp [s]',
          1.0e-3, 3600.0),
    Param('odom_qos', 'string', 'auto', 'how odom is read: auto = reliable under exact sync, '
          'else best effort', choices=ODOM_QOS),
))


def controller_config_from_parameters(flat: Mapping[str, Any],
                                      prefix: str = 'controller_node') -> ControllerConfig:
    """ControllerConfig from the controller node's parameters (as in config/paper.yaml).

    Args:
        flat: Dotted names to values; checked against ``CONTROLLER_SCHEMA``.
        prefix: What parameter names are reported under (the node's name).

    Returns:
        The configuration; the model is ``robot.*`` with the ``model_scale.*`` factors.

    Raises:
        ParameterError: An unknown, missing or bad parameter, named ``PREFIX.NAME``, or a
            ``twist`` output without a speed or yaw-rate bound (``check_velocity_limits``).
    """
    values = CONTROLLER_SCHEMA.check(flat, prefix)
    limits = VelocityLimits(values['max_speed'], values['max_yaw_rate'], values['max_accel'],
                            values['max_yaw_accel'])
    check_velocity_limits(values['output'], limits, prefix)
    model = RobotParameters(**subtree(values, 'robot')).scaled(**subtree(values, 'model_scale'))
    gains = subtree(values, 'gains')
    return ControllerConfig(
        gains=Gains(C1=gains['C1'], C2=gains['C2'], C3=gains['C3'], Q=tuple(gains['Q']),
                    P=tuple(gains['P']), K_v=tuple(gains['K_v'])),
        model=model, law=values['law'], switching=values['switching'],
        boundary_layer=values['boundary_layer'], torque_limit_nm=values['torque_limit_nm'],
        rate_hz=values['control_rate_hz'], accel_feedforward=values['accel_feedforward'],
        goal=GoalTolerance(values['goal_xy_tolerance'], values['goal_yaw_tolerance'],
                           values['goal_stopped_velocity']),
        output=values['output'], velocity_limits=limits)


def check_velocity_limits(output: str, limits: VelocityLimits, prefix: str) -> None:
    """Refuse a ``twist`` output without a speed or a yaw-rate bound.

    A velocity-interface robot takes the command as it is; Eq. 18 asks C1 e1 of it
    (0.5 m/s at the paper's start), so it must be bounded.

    Raises:
        ParameterError: ``PREFIX.max_speed`` or ``PREFIX.max_yaw_rate`` is 0 with ``twist``.
    """
    if output != 'twist':
        return
    for name in ('max_speed', 'max_yaw_rate'):
        if getattr(limits, name) <= 0.0:
            raise ParameterError(f'{prefix}.{name}: expected > 0 with output twist (a velocity '
                                 f'command must be bounded), got {getattr(limits, name):g}')


class ControlOutput(NamedTuple):
    """One step's command and the quantities behind it (SI units, body frame)."""

    tau_r: Any      # right wheel torque [N·m]
    tau_l: Any      # left wheel torque [N·m]
    e1: Any         # along-track error [m]
    e2: Any         # cross-track error [m]
    e3: Any         # heading error [rad]
    v_d: Any        # desired linear velocity [m/s]
    omega_d: Any    # desired angular velocity [rad/s]
    e_v1: Any       # velocity error v_d − v [m/s]
    e_v2: Any       # velocity error ω_d − ω [rad/s]
    s1: Any         # sliding surface, linear channel [m/s]
    s2: Any         # sliding surface, angular channel [rad/s]
    u1: Any         # auxiliary input [m/s²]
    u2: Any         # auxiliary input [rad/s²]
    saturated: Any  # the command was clipped at the torque limit


class ControllerState:
    """All the controller remembers between steps: the integral of e_v and what extends it.

    ``reset()`` returns to a fresh start (integral 0).
    """

    __slots__ = ('integral1', 'integral2', 'prev_t', 'prev_e_v1', 'prev_e_v2',
                 'prev_saturated')

    def __init__(self) -> None:
        self.reset()

    def reset(self) -> None:
        """Forget everything: integral 0, no previous step."""
        self.integral1: Any = 0.0
        self.integral2: Any = 0.0
        self.prev_t: Optional[float] = None
        self.prev_e_v1: Any = 0.0
        self.prev_e_v2: Any = 0.0
        self.prev_saturated: Any = False


class Measured(Protocol):
    """The measured state of M: ``Measurement``, or anything with its fields (odometry)."""

    @property
    def x(self) -> Any: ...  # noqa: D102 (the fields are Measurement's)

    @property
    def y(self) -> Any: ...  # noqa: D102

    @property
    def phi(self) -> Any: ...  # noqa: D102

    @property
    def v(self) -> Any: ...  # noqa: D102

    @property
    def omega(self) -> Any: ...  # noqa: D102


class Measurement(NamedTuple):
    """The measured state of M: floats for one robot, arrays for a batch of variants."""

    x: Any      # position of M in odom [m]
    y: Any      # [m]
    phi: Any    # heading [rad]
    v: Any      # linear velocity of M, body frame [m/s]
    omega: Any  # angular velocity [rad/s]


def kinematic_law(gains: Gains, measured: Measured, reference: ReferencePoint,
                  reference_accel: Optional[ReferenceAccel] = None, xp: Any = SCALAR
                  ) -> Tuple[Any, Any, Any, Any, Any, Any, Any]:
    """The tracking error, z_d (Eq. 18) and ż_d (Eq. 18'), from the measured state.

    Args:
        gains: C1, C2, C3.
        measured: Pose of M in odom [m, m, rad] and body velocities [m/s, rad/s].
        reference: R: pose in odom and (v_r, ω_r).
        reference_accel: (v̇_r, ω̇_r) [m/s², rad/s²]; None: left out (NOTES §3).
        xp: ``SCALAR`` for floats, ``NUMPY`` for batch arrays.

    Returns:
        (e1, e2, e3, v_d, ω_d, v̇_d, ω̇_d) [m, m, rad, m/s, rad/s, m/s², rad/s²].
    """
    x, y, phi, v, omega = measured.x, measured.y, measured.phi, measured.v, measured.omega
    x_r, y_r, phi_r, v_r, omega_r = reference
    c1, c2, c3 = gains.C1, gains.C2, gains.C3
    e1, e2, e3 = tracking_error(x, y, phi, x_r, y_r, phi_r, xp)
    cos_e3, sin_e3 = xp.cos(e3), xp.sin(e3)
    v_d = v_r * cos_e3 + c1 * e1                       # Eq. 18
    omega_d = omega_r + c2 * v_r * e2 + c3 * sin_e3
    de1, de2, de3 = tracking_error_rate(e1, e2, e3, v, omega, v_r, omega_r, xp)
    dv_d = -v_r * sin_e3 * de3 + c1 * de1              # Eq. 18' (NOTES §3)
    domega_d = c2 * v_r * de2 + c3 * cos_e3 * de3
    if reference_accel is not None:                    # the v̇_r, ω̇_r terms of Eq. 18'
        dv_r, domega_r = reference_accel
        dv_d = dv_d + dv_r * cos_e3
        domega_d = domega_d + domega_r + c2 * dv_r * e2
    return e1, e2, e3, v_d, omega_d, dv_d, domega_d


def control_step(state: ControllerState, config: ControllerConfig, t: float,
                 measured: Measured, reference: ReferencePoint,
                 reference_accel: Optional[ReferenceAccel] = None,
                 xp: Any = SCALAR) -> ControlOutput:
    """One control step at time t [s] (module docstring); updates ``state``.

    Args:
        state: The integral state, updated in place.
        config: Law, gains and model.
        t: Stamp of the measurement [s]; must not decrease between calls.
        measured: Pose of M in odom [m, m, rad] and body velocities [m/s, rad/s].
        reference: The reference R at t: pose in odom and (v_r, ω_r).
        reference_accel: (v̇_r [m/s²], ω̇_r [rad/s²]) of R at t; None: left out of ż_d.
        xp: ``SCALAR`` for floats, ``NUMPY`` for batch arrays.

    Returns:
        The command and the quantities behind it.
    """
    v, omega = measured.v, measured.omega
    gains = config.gains
    e1, e2, e3, v_d, omega_d, dv_d, domega_d = kinematic_law(
        gains, measured, reference,
        reference_accel if config.accel_feedforward else None, xp)
    e_v1, e_v2 = v_d - v, omega_d - omega              # Eq. 20
    kv1, kv2 = gains.K_v

    if state.prev_t is not None:
        dt = t - state.prev_t
        step1, step2 = state.prev_e_v1 * dt, state.prev_e_v2 * dt
        if config.torque_limit_nm > 0.0:
            blocked = state.prev_saturated
            step1 = xp.where(blocked * (step1 * state.integral1 >= 0.0), 0.0, step1)
            step2 = xp.where(blocked * (step2 * state.integral2 >= 0.0), 0.0, step2)
        state.integral1 = state.integral1 + step1
        state.integral2 = state.integral2 + step2
    s1 = e_v1 + kv1 * state.integral1                  # Eq. 21
    s2 = e_v2 + kv2 * state.integral2

    law = config.law
    if law == ISMC:                                    # Eq. 24
        q1, q2 = gains.Q
        p1, p2 = gains.P
        switching = config.switching
        if switching == SIGN:
            sw1, sw2 = xp.sign(s1), xp.sign(s2)
        elif switching == SAT:
            phi_b = config.boundary_layer
            sw1, sw2 = xp.clip(s1 / phi_b, -1.0, 1.0), xp.clip(s2 / phi_b, -1.0, 1.0)
        else:
            phi_b = config.boundary_layer
            sw1, sw2 = xp.tanh(s1 / phi_b), xp.tanh(s2 / phi_b)
        u1 = q1 * s1 + p1 * sw1 + kv1 * e_v1
        u2 = q2 * s2 + p2 * sw2 + kv2 * e_v2
    elif law == COMPUTED_TORQUE:
        u1, u2 = kv1 * e_v1, kv2 * e_v2
    else:
        q1, q2 = gains.Q
        u1, u2 = (q1 + kv1) * e_v1, (q2 + kv2) * e_v2

    g, h = config.torque_map.G, config.torque_map.H  # type: ignore[union-attr]
    a1, a2 = dv_d + u1, domega_d + u2
    tau_r = g[0] * a1 + g[1] * a2 + omega * (h[0] * v + h[1] * omega)
    tau_l = g[2] * a1 + g[3] * a2 + omega * (h[2] * v + h[3] * omega)
    saturated: Any = False
    limit = config.torque_limit_nm
    if limit > 0.0:
        saturated = (xp.fabs(tau_r) > limit) + (xp.fabs(tau_l) > limit) > 0
        tau_r, tau_l = xp.clip(tau_r, -limit, limit), xp.clip(tau_l, -limit, limit)

    state.prev_t = t
    state.prev_e_v1, state.prev_e_v2 = e_v1, e_v2
    state.prev_saturated = saturated
    return ControlOutput(tau_r, tau_l, e1, e2, e3, v_d, omega_d, e_v1, e_v2, s1, s2, u1, u2,
                         saturated)
