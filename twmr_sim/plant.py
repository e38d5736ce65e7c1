# Copyright 2026 twmr developers
# Licensed under the Apache License, Version 2.0 (see LICENSE).
"""The simulated plant: fixed-step RK4 of the dynamics under a zero-order-held torque.

``rk4_hold`` is the one integrator: the offline runner and the plant node advance the
plant through ``integrate_hold`` (via ``Plant``), the batch engine through the same
function on numpy arrays or compiled by numba (``twmr_sim.kernels``).

Safety: a frictionless plant under zero torque coasts forever, so a plant whose commands
stop must do something. ``CommandWatchdog`` holds the last command for at most
``command_timeout_s`` and then applies the timeout action (``WatchdogConfig``): ``zero``
torque, or ``brake``, a motor-driver-like velocity loop that drives each wheel speed to zero
with at most ``brake_torque_nm`` (``Plant.advance_without_command``).
"""
from __future__ import annotations

from dataclasses import dataclass
import math
from typing import Any, Mapping, Optional, Tuple

from twmr_sim.array_math import SCALAR
from twmr_sim.disturbance import Disturbance, KINDS
from twmr_sim.dynamics import inertia_entries, Mat2, PlantCoefficients, State
from twmr_sim.errors import ParameterError, SimulationError
from twmr_sim.pose import Pose2D
from twmr_sim.parameters import check_known, subtree
from twmr_sim.robot import RobotParameters
from twmr_sim.validation import choice, non_negative, positive

NS_PER_S = 1_000_000_000


def integrate_hold(state: State, tau_r: Any, tau_l: Any, t0: float, step: float, substeps: int,
                   coefficients: PlantCoefficients, disturbance: Disturbance,
                   xp: Any = SCALAR) -> State:
    """Advance ``state`` by ``substeps`` classical RK4 steps of ``step`` [s] from ``t0`` [s],
    with wheel torques τ = [tau_r, tau_l] [N·m] held constant (zero-order hold).

    ``rk4_hold`` with ``xp``'s cos and sin: Python floats (``SCALAR``) or numpy arrays of
    variants (``NUMPY``). The batch engine runs the same ``rk4_hold`` compiled when numba is
    installed (``twmr_sim.kernels``).
    """
    kind, offset, amplitude, frequency_hz, phase_rad, step_change, step_time_s = disturbance
    a, c, f, b, r = coefficients
    return rk4_hold(xp.cos, xp.sin, state, tau_r, tau_l, a, c, f, b, r,
                    DISTURBANCE_CODES[kind], offset, amplitude, frequency_hz, phase_rad,
                    step_change, step_time_s, t0, step, substeps)


# Integer codes of the disturbance kinds, for ``rk4_hold`` (compiled code cannot branch on
# the kind's name cheaply): none 0, constant 1, sinusoid 2, step 3.
DISTURBANCE_CODES = {kind: code for code, kind in enumerate(KINDS)}
_NONE, _CONSTANT, _SINUSOID, _STEP = (DISTURBANCE_CODES[kind]
                                      for kind in ('none', 'constant', 'sinusoid', 'step'))


def rk4_hold(cos: Any, sin: Any, state: State, tau_r: Any, tau_l: Any, a: Mat2, c: Mat2,
             f: Mat2, b: Any, r: Any, disturbance_code: int, offset: Tuple[Any, Any],
             amplitude: Tuple[Any, Any], frequency_hz: Any, phase_rad: Any,
             step_change: Tuple[Any, Any], step_time_s: Any, t0: float, step: float,
             substeps: int) -> State:
    """The plant math of ``integrate_hold``, written once for every way it runs.

    ``substeps`` classical RK4 steps of ``step`` [s] from ``t0`` [s] of
    ``dynamics.state_derivative`` under the held wheel torques (tau_r, tau_l) [N·m], with
    the disturbance f(t) of ``Disturbance.at`` (NOTES §1): its kind as ``disturbance_code``
    (``DISTURBANCE_CODES``) and its fields as plain values, ``step_change`` being
    ``Disturbance.step``. ``a``, ``c``, ``f``, ``b``, ``r`` are ``PlantCoefficients``.

    Only arithmetic, comparisons and the ``cos`` and ``sin`` passed in, so that one
    definition serves Python floats (``math.cos``, ``math.sin``: the single run), numpy
    arrays of variants (``np.cos``, ``np.sin``) and numba's compiled batch loop
    (``twmr_sim.kernels``), which with the same expressions in the same order gives the
    float results to the last bit.

    Written out with local variables: the paper run takes 245 660 steps, and in pure Python
    the tuple and call overhead of the generic form would triple its cost (a test holds the
    two to 1e-12). Wheel angles are linear in (s, φ), so their RK4 increments are T applied
    to those of the travelled distance s = ∫v dt and of φ.
    """
    c11, c12, c21, c22 = c
    f11, f12, f21, f22 = f
    base_v = a[0] * tau_r + a[1] * tau_l
    base_w = a[2] * tau_r + a[3] * tau_l
    b_over_r = b / r
    inv_r = 1.0 / r
    half = 0.5 * step
    sixth = step / 6.0
    av0 = av1 = av2 = base_v
    aw0 = aw1 = aw2 = base_w
    sinusoid = stepped = False
    if disturbance_code != _NONE:
        offset1, offset2 = offset
        if disturbance_code == _CONSTANT:
            av0 = av1 = av2 = base_v - offset1
            aw0 = aw1 = aw2 = base_w - offset2
        elif disturbance_code == _SINUSOID:
            # f = offset + amplitude · sin θ, θ = 2π f t + phase. (sin θ, cos θ) at the stage
            # times t0 + k·step/2 by rotating by δ = 2π f step/2: two sin/cos pairs per hold
            # instead of three sin per step (which were a third of the batch kernel's time),
            # equal to sin(θ) to a few ulp.
            sinusoid = True
            gain1, gain2 = amplitude
            angle = 2.0 * math.pi * frequency_hz * t0 + phase_rad
            wave, wave_cos = sin(angle), cos(angle)
            turn = 2.0 * math.pi * frequency_hz * half
            turn_sin, turn_cos = sin(turn), cos(turn)
        else:  # f = offset + step · [t ≥ step time]
            stepped = True
            gain1, gain2 = step_change
    x, y, phi, v, w, theta_r, theta_l = state
    for i in range(substeps):
        if sinusoid:
            on0 = wave
            wave, wave_cos = (wave * turn_cos + wave_cos * turn_sin,
                              wave_cos * turn_cos - wave * turn_sin)
            on1 = wave
            wave, wave_cos = (wave * turn_cos + wave_cos * turn_sin,
                              wave_cos * turn_cos - wave * turn_sin)
            on2 = wave
        elif stepped:
            t = t0 + i * step
            on0 = (t >= step_time_s) * 1.0
            on1 = (t + half >= step_time_s) * 1.0
            on2 = (t + step >= step_time_s) * 1.0
        if sinusoid or stepped:
            av0, aw0 = base_v - (offset1 + gain1 * on0), base_w - (offset2 + gain2 * on0)
            av1, aw1 = base_v - (offset1 + gain1 * on1), base_w - (offset2 + gain2 * on1)
            av2, aw2 = base_v - (offset1 + gain1 * on2), base_w - (offset2 + gain2 * on2)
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
        self._integrate(*self.applied_torque, step, substeps)
        return self.state

    def _integrate(self, tau_r: float, tau_l: float, step_ns: int, substeps: int) -> None:
        """``integrate_hold`` from the current state and time; refuses a state that is no
        longer finite (huge torques make RK4 overflow, and cos(±inf) fails) with an error
        that says when and under which torque, instead of carrying NaN on."""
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
            f'this large are beyond the simulation: bound them with plant_node.torque_limit_nm')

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
        a, c, _, _ = inertia_entries(self.config.robot)
        return (a - abs(c)) / (2.0 * self._step_ns * 1e-9)

    def timeout_torque(self, action: str, brake_torque_nm: float) -> Tuple[float, float]:
        """The wheel torques [N·m] the timeout ``action`` applies at the current state.

        ``zero``: (0, 0). ``brake``: τ_i = −clip(k η_i, ±brake_torque_nm) with η = T z
        (Eq. 6) the true wheel speeds and k = ``brake_gain``; then the actuator limit.
        """
        if action == 'zero':
            return 0.0, 0.0
        _, _, _, v, omega = self.state[:5]
        r, b = self.config.robot.r, self.config.robot.b
        k, limit = self.brake_gain, brake_torque_nm
        clip = SCALAR.clip
        return self.limit(clip(-k * (v + b * omega) / r, -limit, limit),
                          clip(-k * (v - b * omega) / r, -limit, limit))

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
        choice('plant_node.timeout_action', action, TIMEOUT_ACTIONS)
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


TIMEOUT_ACTIONS = ('zero', 'brake')


@dataclass(frozen=True)
class WatchdogConfig:
    """What the plant does when commands stop arriving.

    Attributes:
        command_timeout_s: how long [s] the last command is held; 0 = forever (no watchdog).
            Rounded up to whole plant steps. The default, 0.1 s = ten periods of the paper's
            100 Hz controller, bounds what one held command does: the paper's sign()
            switching leaves ±15 N·m in a tracking command, which held for T changes the
            wheel speeds by M̄⁻¹ τ T (M̄'s eigenvalues 0.50 and 2.14 kg·m²) and the travel by
            half that times T. Measured in the network-partition test, the held command
            (15.5, −4.7) N·m took a wheel from ~0.3 to 0.93 rad/s in 0.1 s, and to 4.1 rad/s
            in 0.3 s; at the former default, 0.5 s, the robot had moved up to 0.15 m.
        timeout_action: ``brake`` (default) or ``zero`` torque after the timeout.
        brake_torque_nm: largest braking torque per wheel [N·m] (``brake``).
    """

    command_timeout_s: float = 0.1
    timeout_action: str = 'brake'
    brake_torque_nm: float = 20.0

    def __post_init__(self) -> None:
        non_negative('plant_node.command_timeout_s', self.command_timeout_s)
        choice('plant_node.timeout_action', self.timeout_action, TIMEOUT_ACTIONS)
        positive('plant_node.brake_torque_nm', self.brake_torque_nm)


def check_command_timeout(config: WatchdogConfig, control_period_ns: int) -> None:
    """A timeout shorter than the control period would expire between two commands of a
    healthy controller: refused, naming the parameter (its default is set in seconds, so
    below 1 / command_timeout_s Hz it must be set)."""
    if 0.0 < config.command_timeout_s * NS_PER_S < control_period_ns:
        raise ParameterError(
            f'plant_node.command_timeout_s: expected 0 (off) or at least one control period '
            f'({control_period_ns * 1e-9:g} s), got {config.command_timeout_s:g} (default '
            f'{WatchdogConfig().command_timeout_s:g} s: set it for a control rate below '
            f'{1.0 / WatchdogConfig().command_timeout_s:g} Hz)')


def watchdog_config_from_parameters(flat: Mapping[str, Any]) -> WatchdogConfig:
    """WatchdogConfig from the plant node's parameters (absent = the defaults)."""
    default = WatchdogConfig()
    return WatchdogConfig(
        command_timeout_s=non_negative('plant_node.command_timeout_s',
                                       flat.get('command_timeout_s', default.command_timeout_s)),
        timeout_action=choice('plant_node.timeout_action',
                              flat.get('timeout_action', default.timeout_action),
                              TIMEOUT_ACTIONS),
        brake_torque_nm=positive('plant_node.brake_torque_nm',
                                 flat.get('brake_torque_nm', default.brake_torque_nm)),
    )


class CommandWatchdog:
    """The plant's command watchdog: hold the last command, then the timeout action.

    Use, in the offline runner and in the ROS plant node alike::

        watchdog = CommandWatchdog(plant, config)
        watchdog.command(tau_r, tau_l)   # whenever a command arrives (stamped plant.t_ns)
        watchdog.advance(duration_ns)    # every plant tick, command or not

    ``advance`` holds the last command until it is ``command_timeout_s`` old and applies
    the timeout action for the rest of the interval (split at that plant step). Before the
    first command the "last command" is zero torque, given at ``reset`` time.
    ``timeout_periods`` counts the ``advance`` calls that applied the timeout action.

    Args:
        plant: the plant it guards.
        config: timeout, action and brake torque.
    """

    def __init__(self, plant: Plant, config: WatchdogConfig) -> None:
        self.plant = plant
        self.config = config
        step = plant.config.step_ns
        timeout = round(config.command_timeout_s * NS_PER_S)
        # None = no timeout; otherwise whole plant steps, rounded up
        self.timeout_ns: Optional[int] = (None if timeout == 0
                                          else -(-timeout // step) * step)
        self.reset()

    def reset(self) -> None:
        """Forget the last command: zero torque, given now."""
        self.command_torque: Tuple[float, float] = (0.0, 0.0)
        self.command_t_ns = self.plant.t_ns
        self.timeout_periods = 0

    def command(self, tau_r: float, tau_l: float) -> None:
        """A new command τ = [tau_r, tau_l] [N·m], valid from the plant's current time."""
        self.command_torque = (tau_r, tau_l)
        self.command_t_ns = self.plant.t_ns

    @property
    def deadline_ns(self) -> Optional[int]:
        """Plant time [ns] at which the last command expires (None: never)."""
        return None if self.timeout_ns is None else self.command_t_ns + self.timeout_ns

    @property
    def timed_out(self) -> bool:
        """True when the last command has expired at the plant's current time."""
        deadline = self.deadline_ns
        return deadline is not None and self.plant.t_ns >= deadline

    def torque(self) -> Tuple[float, float]:
        """The torque [N·m] in force from now: the command, or the timeout action's."""
        if self.timed_out:
            return self.plant.timeout_torque(self.config.timeout_action,
                                             self.config.brake_torque_nm)
        return self.command_torque

    def advance(self, duration_ns: int) -> State:
        """Advance the plant ``duration_ns`` (whole plant steps) under the watchdog."""
        plant, config = self.plant, self.config
        deadline = self.deadline_ns
        held = duration_ns if deadline is None else max(0, min(duration_ns,
                                                                deadline - plant.t_ns))
        if held:
            plant.advance(*self.command_torque, held)
        if held < duration_ns:
            held_torque = plant.applied_torque
            plant.advance_without_command(duration_ns - held, config.timeout_action,
                                          config.brake_torque_nm)
            self.timeout_periods += 1
            if held:  # report the mean over the whole interval
                share = held / duration_ns
                (held_r, held_l), (timeout_r, timeout_l) = held_torque, plant.applied_torque
                plant.applied_torque = (share * held_r + (1.0 - share) * timeout_r,
                                        share * held_l + (1.0 - share) * timeout_l)
        return plant.state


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
                         'seed', 'frame_id', 'child_frame_id', 'duration_s')
