# Copyright 2026 twmr developers
# Licensed under the Apache License, Version 2.0 (see LICENSE).
"""The motor driver's command watchdog: hold the last command, then a timeout action.

``CommandWatchdog`` holds the last command for at most ``command_timeout_s`` and then applies
the timeout action (``WatchdogConfig``): ``zero`` torque, or ``brake`` to standstill.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Mapping, Optional, Tuple

from twmr_control.core.errors import ParameterError
from twmr_control.core.time import NS_PER_S
from twmr_sim.plant.dynamics import State
from twmr_sim.plant.parameters import plant_parameters, PLANT_SCHEMA
from twmr_sim.plant.simulator import Plant


@dataclass(frozen=True)
class WatchdogConfig:
    """What the plant does when commands stop arriving.

    Attributes:
        command_timeout_s: how long [s] the last command is held; 0 = forever (no watchdog).
            Rounded up to whole plant steps. Default 0.1 s, ten periods of the paper's 100 Hz
            controller.
        timeout_action: ``brake`` (default) or ``zero`` torque after the timeout.
        brake_torque_nm: largest braking torque per wheel [N·m] (``brake``).
    """

    command_timeout_s: float = PLANT_SCHEMA['command_timeout_s'].default
    timeout_action: str = PLANT_SCHEMA['timeout_action'].default
    brake_torque_nm: float = PLANT_SCHEMA['brake_torque_nm'].default


def check_command_timeout(config: WatchdogConfig, control_period_ns: int,
                          prefix: str = 'plant_node') -> None:
    """Refuse a command timeout shorter than the control period, naming the parameter.

    Such a timeout would expire between two commands of a healthy controller. Its default is
    set in seconds, so below 1 / command_timeout_s Hz it must be set.
    """
    if 0.0 < config.command_timeout_s * NS_PER_S < control_period_ns:
        raise ParameterError(
            f'{prefix}.command_timeout_s: expected 0 (off) or at least one control period '
            f'({control_period_ns * 1e-9:g} s), got {config.command_timeout_s:g} (default '
            f'{WatchdogConfig().command_timeout_s:g} s: set it for a control rate below '
            f'{1.0 / WatchdogConfig().command_timeout_s:g} Hz)')


def watchdog_config_from_parameters(flat: Mapping[str, Any],
                                    prefix: str = 'plant_node') -> WatchdogConfig:
    """WatchdogConfig from the plant node's parameters (absent ones: the defaults)."""
    values = plant_parameters(flat, prefix,
                              ('command_timeout_s', 'timeout_action', 'brake_torque_nm'))
    return WatchdogConfig(command_timeout_s=values['command_timeout_s'],
                          timeout_action=values['timeout_action'],
                          brake_torque_nm=values['brake_torque_nm'])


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
        return self.plant.command_effort(*self.command_torque)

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
