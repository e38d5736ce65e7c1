# Copyright 2026 twmr developers
# Licensed under the Apache License, Version 2.0 (see LICENSE).
"""What a wheel-odometry driver publishes: the true state, delayed, noisy, sometimes lost.

The plant integrates the truth; ``OdometryChannel`` turns the true state at each control
time t_k into the measurement the controller receives (or nothing). The offline runner and
the ROS plant node call the same class, so a faulty ROS run and a faulty offline run see
the same measurements for the same ``seed``. Metrics and ``ground_truth`` stay on the truth.

Fault model (all off by default; parameters of ``plant_node``):

- ``odom_latency_s`` L [s]: the measurement published at t_k is the state of t_k − L,
  stamped t_k − L. L is rounded to a whole number n of control periods Ts (see
  ``OdometryChannel``), so the sample is exactly the state at t_{k−n}.
- ``odom_noise.position_m`` σ_p [m], ``odom_noise.heading_rad`` σ_φ [rad]: white Gaussian
  noise, independent per sample, on x, y (each) and φ. This is measurement noise, not the
  random-walk drift of dead reckoning.
- ``odom_noise.wheel_speed_rad_s`` σ_η [rad/s]: white Gaussian noise n = [n_r, n_l] on each
  wheel speed η = T z (Eq. 6); the driver reports z = T⁻¹ η, so the noise on z is
  T⁻¹ n: v += r (n_r + n_l) / 2, ω += r (n_r − n_l) / (2 b).
- ``odom_dropout`` p: each sample is lost independently with probability p (Bernoulli).
- ``seed``: seed of the random stream (Python's ``random.Random``, Mersenne Twister: the
  same numbers on every platform). Every call draws the same count of numbers (one uniform
  and five normals) whatever is dropped or zero, so changing p or a σ does not reshuffle
  the noise of the other samples (common random numbers across scenarios).

Wheel angles (θ_r, θ_l) are passed delayed but without noise; the controller does not use
them.
"""
from __future__ import annotations

from collections import deque
from dataclasses import dataclass
import random
from typing import Any, Deque, Mapping, Optional, Tuple

from twmr_control.core.errors import ParameterError
from twmr_control.core.robot import RobotParameters
from twmr_control.core.time import NS_PER_S
from twmr_sim.plant.dynamics import State
from twmr_sim.plant.parameters import plant_parameters

Measurement = Tuple[int, State]  # (stamp [ns], state as in dynamics.State)


@dataclass(frozen=True)
class OdometryFaults:
    """The odometry fault model (module docstring).

    Attributes:
        position_sigma_m: σ of the noise on x and y [m] (``odom_noise.position_m``).
        heading_sigma_rad: σ of the noise on φ [rad] (``odom_noise.heading_rad``).
        wheel_speed_sigma_rad_s: σ of the noise on each wheel speed [rad/s]
            (``odom_noise.wheel_speed_rad_s``).
        latency_s: measurement latency [s] (``odom_latency_s``); rounded to whole control
            periods by the channel.
        dropout: probability that a sample is lost, in [0, 1] (``odom_dropout``).
        seed: seed of the random stream, an integer >= 0 (``seed``).
    """

    position_sigma_m: float = 0.0
    heading_sigma_rad: float = 0.0
    wheel_speed_sigma_rad_s: float = 0.0
    latency_s: float = 0.0
    dropout: float = 0.0
    seed: int = 0


    @property
    def active(self) -> bool:
        """True when any fault is on (the runner then takes its faulty-odometry path)."""
        return (self.position_sigma_m > 0.0 or self.heading_sigma_rad > 0.0
                or self.wheel_speed_sigma_rad_s > 0.0 or self.latency_s > 0.0
                or self.dropout > 0.0)


FAULT_PARAMETERS = ('odom_noise.position_m', 'odom_noise.heading_rad',
                    'odom_noise.wheel_speed_rad_s', 'odom_latency_s', 'odom_dropout', 'seed')


def odometry_faults_from_parameters(flat: Mapping[str, Any],
                                    prefix: str = 'plant_node') -> OdometryFaults:
    """OdometryFaults from the plant node's parameters (checked against ``PLANT_SCHEMA``).

    Args:
        flat: The plant node's parameters, e.g. ``{'odom_noise.position_m': 0.001, …}``;
            absent ones are no fault.
        prefix: What parameter names are reported under (the node's name).
    """
    values = plant_parameters(flat, prefix, FAULT_PARAMETERS)
    return OdometryFaults(
        position_sigma_m=values['odom_noise.position_m'],
        heading_sigma_rad=values['odom_noise.heading_rad'],
        wheel_speed_sigma_rad_s=values['odom_noise.wheel_speed_rad_s'],
        latency_s=values['odom_latency_s'], dropout=values['odom_dropout'],
        seed=values['seed'])


class OdometryChannel:
    """The odometry a driver publishes, from the true plant state at each control time.

    Call ``measure`` once per control period, at t_k, with the true state at t_k; it returns
    ``(stamp_ns, state)`` or None (sample lost, or no sample old enough yet). Feed the
    controller ``state`` with ``t = stamp_ns`` (the stamp, not t_k: a stamped message says
    when it was measured).

    Why the latency is rounded to whole control periods: in this simulator the plant state
    exists only at control instants (the plant integrates a whole zero-order hold in one
    call) and the controller only acts when a measurement arrives at one of its ticks, in
    the offline runner and in the lockstep ROS graph alike. A latency of, say, 1.5 periods
    would need either states between ticks (splitting every hold: slower, and a second time
    grid) or a measurement arriving between ticks that nobody reads until the next tick,
    which is a latency of 2 periods anyway. Rounding to n = round(L / Ts) periods keeps one
    time grid, makes the sample exactly the state at t_{k−n}, and changes L by at most Ts/2;
    ``latency_ns`` reports the latency actually simulated.

    Args:
        faults: the fault model.
        control_period_ns: Ts [ns], the interval between calls.
        robot: the true robot (r, b map wheel-speed noise to v, ω through T⁻¹, Eq. 6).
    """

    def __init__(self, faults: OdometryFaults, control_period_ns: int,
                 robot: RobotParameters) -> None:
        if control_period_ns <= 0:
            raise ParameterError(f'control period: expected > 0 ns, got {control_period_ns}')
        self.faults = faults
        self.control_period_ns = int(control_period_ns)
        self.latency_periods = int(faults.latency_s * NS_PER_S / control_period_ns + 0.5)
        self.latency_ns = self.latency_periods * self.control_period_ns
        # T⁻¹ n for n = σ_η [g_r, g_l]: v += r/2 (n_r + n_l), ω += r/(2b) (n_r − n_l); public
        # for the batch kernel, which adds the same noise (twmr_sim.batch.fault_lanes)
        self.v_gain = 0.5 * robot.r * faults.wheel_speed_sigma_rad_s
        self.w_gain = 0.5 * robot.r / robot.b * faults.wheel_speed_sigma_rad_s
        self.reset()

    def reset(self) -> None:
        """Forget the history and restart the random stream from ``seed``."""
        self._random = random.Random(self.faults.seed)
        self._history: Deque[Measurement] = deque()
        self._last_stamp_ns: Optional[int] = None
        self.published = 0
        self.dropped = 0

    def measure(self, t_ns: int, state: State) -> Optional[Measurement]:
        """The measurement published at ``t_ns``, or None.

        Args:
            t_ns: the current time [ns] (a control instant).
            state: the true plant state at ``t_ns`` (dynamics.State: x, y [m], φ [rad] in
                odom; v [m/s], ω [rad/s] body frame; θ_r, θ_l [rad]).

        Returns:
            ``(stamp_ns, measured_state)`` with stamp_ns = t_ns − latency_ns, or None when
            the sample is dropped or t_ns < latency_ns (nothing measured long enough ago).
        """
        gauss, faults = self._random.gauss, self.faults
        lost = self._random.random() < faults.dropout
        g_x, g_y, g_phi, g_r, g_l = gauss(0.0, 1.0), gauss(0.0, 1.0), gauss(0.0, 1.0), \
            gauss(0.0, 1.0), gauss(0.0, 1.0)
        history = self._history
        history.append((t_ns, state))
        due = t_ns - self.latency_ns
        while len(history) > 1 and history[1][0] <= due:
            history.popleft()
        stamp, true = history[0]
        if stamp > due or (self._last_stamp_ns is not None and stamp <= self._last_stamp_ns):
            return None
        if lost:
            self.dropped += 1
            return None
        self._last_stamp_ns = stamp
        self.published += 1
        x, y, phi, v, omega, theta_r, theta_l = true
        sigma_p = faults.position_sigma_m
        return stamp, (x + sigma_p * g_x, y + sigma_p * g_y,
                       phi + faults.heading_sigma_rad * g_phi,
                       v + self.v_gain * (g_r + g_l), omega + self.w_gain * (g_r - g_l),
                       theta_r, theta_l)
