# Copyright 2026 twmr developers
# Licensed under the Apache License, Version 2.0 (see LICENSE).
"""Kinematic controller (Eq. 18) + integral sliding mode control (Eq. 20-24) + computed torque.

One step, from a measured state z = [v, ω], pose (x, y, φ) and the reference R:

    e = [e1, e2, e3]                                    Eq. 13
    z_d = [v_R cos e3 + C1 e1,
           ω_R + C2 v_R e2 + C3 sin e3]                 Eq. 18 (NOTES §3: exactly as written)
    ż_d = chain rule through Eq. 14 with the measured v, ω   (NOTES §3)
    e_v = z_d − z,   S = e_v + K_v ∫ e_v dt              Eq. 20-21, integral from 0
    u = Q S + P sw(S) + K_v e_v                          Eq. 24, sw = sign | sat(S/Φ) | tanh(S/Φ)
    τ = M̂ T (ż_d + u) + V̂ T z                           consistent Eq. 10 (NOTES §1)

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

from dataclasses import dataclass, field
from typing import Any, Mapping, NamedTuple, Optional, Tuple

from twmr_control.core.tracking import tracking_error, tracking_error_rate
from twmr_control.core.array_math import SCALAR
from twmr_control.core.dynamics import TorqueMap
from twmr_control.core.errors import ParameterError
from twmr_control.core.parameters import check_known, subtree
from twmr_control.core.robot import RobotParameters
from twmr_control.core.validation import choice, float_pair, non_negative, positive

LAWS = ('ismc', 'computed_torque', 'computed_torque_high_gain')
SWITCHING = ('sign', 'sat', 'tanh')


@dataclass(frozen=True)
class Gains:
    """Controller gains (paper §IV). C1 [1/s], C2 [1/m²], C3 [1/s]; Q, P, K_v diagonals."""

    C1: float
    C2: float
    C3: float
    Q: Tuple[float, float]
    P: Tuple[float, float]
    K_v: Tuple[float, float]

    @classmethod
    def from_mapping(cls, values: Mapping[str, Any], prefix: str = 'gains') -> 'Gains':
        names = ('C1', 'C2', 'C3', 'Q', 'P', 'K_v')
        unknown = sorted(set(values) - set(names))
        if unknown:
            raise ParameterError(f'{prefix}: unknown gain(s) {", ".join(unknown)}; '
                                 f'expected {", ".join(names)}')
        missing = [name for name in names if name not in values]
        if missing:
            raise ParameterError(f'{prefix}: missing gain(s) {", ".join(missing)}')
        return cls(
            C1=positive(f'{prefix}.C1', values['C1']),
            C2=positive(f'{prefix}.C2', values['C2']),
            C3=positive(f'{prefix}.C3', values['C3']),
            Q=float_pair(f'{prefix}.Q', values['Q'], minimum=0.0),
            P=float_pair(f'{prefix}.P', values['P'], minimum=0.0),
            K_v=float_pair(f'{prefix}.K_v', values['K_v'], minimum=0.0, strict_minimum=True),
        )


@dataclass(frozen=True)
class ControllerConfig:
    """The controller: law, gains, the model it believes in, and actuator limits.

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
    """

    gains: Gains
    model: RobotParameters
    law: str = 'ismc'
    switching: str = 'sign'
    boundary_layer: float = 0.01
    torque_limit_nm: float = 0.0
    rate_hz: float = 100.0
    torque_map: Optional[TorqueMap] = field(default=None, repr=False, compare=False)

    def __post_init__(self) -> None:
        choice('controller_node.law', self.law, LAWS)
        choice('controller_node.switching', self.switching, SWITCHING)
        positive('controller_node.boundary_layer', self.boundary_layer)
        non_negative('controller_node.torque_limit_nm', self.torque_limit_nm)
        positive('controller_node.rate_hz', self.rate_hz)
        if self.torque_map is None:  # a batch passes the stacked maps of its variants
            object.__setattr__(self, 'torque_map', TorqueMap.from_robot(self.model))

    def boundary_layer_is_stable(self) -> bool:
        """NOTES §4: a sampled boundary layer only works when Ts (Q + P/Φ) < 2."""
        ts = 1.0 / self.rate_hz
        return all(ts * (q + p / self.boundary_layer) < 2.0
                   for q, p in zip(self.gains.Q, self.gains.P))


CONTROLLER_PARAMETERS = ('use_sim_time', 'control_rate_hz', 'robot.*', 'model_scale.*', 'gains.*',
                         'law', 'switching', 'boundary_layer', 'torque_limit_nm')
# Parameters only the ROS controller node has.
CONTROLLER_NODE_PARAMETERS = ('odom_timeout_s', 'reference_sync', 'reference_timeout_s',
                              'reference_max_gap_s', 'odom_qos')


def controller_config_from_parameters(flat: Mapping[str, Any]) -> ControllerConfig:
    """ControllerConfig from the controller node's parameters (as in config/paper.yaml).

    The controller's model is ``robot.*`` with ``model_scale.*`` factors applied.
    """
    check_known(flat, CONTROLLER_PARAMETERS + CONTROLLER_NODE_PARAMETERS, 'controller_node')
    model = RobotParameters.from_mapping(subtree(flat, 'robot'), 'controller_node.robot')
    scale = {name: positive(f'controller_node.model_scale.{name}', factor)
             for name, factor in subtree(flat, 'model_scale').items()}
    try:
        model = model.scaled(**scale)
    except TypeError:
        raise ParameterError(f'controller_node.model_scale: unknown field(s) in {sorted(scale)}; '
                             'expected names of robot fields') from None
    return ControllerConfig(
        gains=Gains.from_mapping(subtree(flat, 'gains'), 'controller_node.gains'),
        model=model,
        law=str(flat.get('law', 'ismc')),
        switching=str(flat.get('switching', 'sign')),
        boundary_layer=positive('controller_node.boundary_layer',
                                flat.get('boundary_layer', 0.01)),
        torque_limit_nm=non_negative('controller_node.torque_limit_nm',
                                     flat.get('torque_limit_nm', 0.0)),
        rate_hz=positive('controller_node.control_rate_hz', flat.get('control_rate_hz', 100.0)),
    )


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
    """All the controller remembers between steps: the integral of e_v and what it needs
    to extend it. ``reset()`` returns to a fresh start (integral 0)."""

    __slots__ = ('integral1', 'integral2', 'prev_t', 'prev_e_v1', 'prev_e_v2',
                 'prev_saturated')

    def __init__(self) -> None:
        self.reset()

    def reset(self) -> None:
        self.integral1: Any = 0.0
        self.integral2: Any = 0.0
        self.prev_t: Optional[float] = None
        self.prev_e_v1: Any = 0.0
        self.prev_e_v2: Any = 0.0
        self.prev_saturated: Any = False


def control_step(state: ControllerState, config: ControllerConfig, t: float,
                 x: Any, y: Any, phi: Any, v: Any, omega: Any,
                 x_r: Any, y_r: Any, phi_r: Any, v_r: Any, omega_r: Any,
                 xp: Any = SCALAR) -> ControlOutput:
    """One control step at time t [s] (module docstring); updates ``state``.

    Args:
        state: the integral state, updated in place.
        config: law, gains and model.
        t: stamp of the measurement [s]; must not decrease between calls.
        x, y, phi: measured pose of M in odom [m, m, rad].
        v, omega: measured body velocities [m/s, rad/s].
        x_r, y_r, phi_r, v_r, omega_r: the reference R at t.
        xp: ``SCALAR`` for floats, ``NUMPY`` for batch arrays.
    """
    gains = config.gains
    c1, c2, c3 = gains.C1, gains.C2, gains.C3
    e1, e2, e3 = tracking_error(x, y, phi, x_r, y_r, phi_r, xp)
    cos_e3, sin_e3 = xp.cos(e3), xp.sin(e3)
    v_d = v_r * cos_e3 + c1 * e1                       # Eq. 18
    omega_d = omega_r + c2 * v_r * e2 + c3 * sin_e3
    de1, de2, de3 = tracking_error_rate(e1, e2, e3, v, omega, v_r, omega_r, xp)
    dv_d = -v_r * sin_e3 * de3 + c1 * de1              # NOTES §3
    domega_d = c2 * v_r * de2 + c3 * cos_e3 * de3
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
    if law == 'ismc':                                  # Eq. 24
        q1, q2 = gains.Q
        p1, p2 = gains.P
        switching = config.switching
        if switching == 'sign':
            sw1, sw2 = xp.sign(s1), xp.sign(s2)
        elif switching == 'sat':
            phi_b = config.boundary_layer
            sw1, sw2 = xp.clip(s1 / phi_b, -1.0, 1.0), xp.clip(s2 / phi_b, -1.0, 1.0)
        else:
            phi_b = config.boundary_layer
            sw1, sw2 = xp.tanh(s1 / phi_b), xp.tanh(s2 / phi_b)
        u1 = q1 * s1 + p1 * sw1 + kv1 * e_v1
        u2 = q2 * s2 + p2 * sw2 + kv2 * e_v2
    elif law == 'computed_torque':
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
