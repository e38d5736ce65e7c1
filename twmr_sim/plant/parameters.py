# Copyright 2026 twmr developers
# Licensed under the Apache License, Version 2.0 (see LICENSE).
"""The plant node's parameter schema: the simulated robot, its faults and its motor driver."""
from __future__ import annotations

from dataclasses import replace
from typing import Any, Dict, Iterable, Mapping, Optional

from twmr_control.core.robot import ROBOT_PARAMS
from twmr_control.core.schema import FROM_CONFIG, group, Param, Schema
from twmr_sim.plant.disturbance import KINDS

TIMEOUT_ACTIONS = ('zero', 'brake')
ENGINES = ('model', 'mujoco')
INPUTS = ('torque', 'velocity')
MUJOCO_INTEGRATORS = ('implicitfast', 'Euler', 'RK4', 'implicit')

_DISTURBANCE = (
    Param('kind', 'string', FROM_CONFIG, 'disturbance f(t)', choices=KINDS),
    Param('offset', 'double_array', FROM_CONFIG, 'constant part of f [m/s^2, rad/s^2]', size=2),
    Param('amplitude', 'double_array', FROM_CONFIG, 'sinusoid amplitude [m/s^2, rad/s^2]',
          size=2),
    Param('frequency_hz', 'double', FROM_CONFIG, 'sinusoid frequency [Hz]', 0.0),
    Param('phase_rad', 'double', FROM_CONFIG, 'sinusoid phase [rad]'),
    Param('step', 'double_array', FROM_CONFIG, 'step height [m/s^2, rad/s^2]', size=2),
    Param('step_time_s', 'double', FROM_CONFIG, 'time of the step [s]', 0.0),
)
_NOISE = (
    Param('position_m', 'double', 0.0, 'odometry position noise sigma [m]', 0.0, 1.0e3),
    Param('heading_rad', 'double', 0.0, 'odometry heading noise sigma [rad]', 0.0, 1.0e3),
    Param('wheel_speed_rad_s', 'double', 0.0, 'odometry wheel-speed noise sigma [rad/s]', 0.0,
          1.0e3),
)
_MUJOCO = (
    Param('friction', 'double', 3.0, 'wheel-floor sliding friction coefficient mu (Coulomb)',
          0.0, 1.0e3, low_open=True),
    Param('caster_x_m', 'double', 1.2,
          'axle midpoint M forward to the frictionless caster [m]; beyond robot.d', 0.0, 1.0e3,
          low_open=True),
    Param('caster_radius_m', 'double', 0.05, 'caster sphere radius [m]; below robot.r', 0.0,
          1.0e3, low_open=True),
    Param('contact_time_constant_s', 'double', 0.01,
          'soft-contact time constant (solref) [s]; at least 2 / rate_hz', 0.0, 10.0,
          low_open=True),
    Param('integrator', 'string', 'implicitfast', 'MuJoCo integrator',
          choices=MUJOCO_INTEGRATORS),
)

PLANT_SCHEMA = Schema('plant_node', tuple(replace(param, read_only=True) for param in (
    Param('control_rate_hz', 'double', FROM_CONFIG,
          'control rate: the plant holds each torque one period [Hz]', 1.0, 10000.0),
    Param('rate_hz', 'double', FROM_CONFIG, 'RK4 integration rate [Hz]', 1.0, 1.0e6),
    Param('engine', 'string', 'model',
          'physics of the simulated robot: model (Eq. 12, RK4) or mujoco (MuJoCo: contact, '
          'friction, slip; odom by dead reckoning)', choices=ENGINES),
    *group('mujoco', _MUJOCO),
    Param('input', 'string', 'torque',
          'what the robot takes: torque (wheel_torques) or velocity (cmd_vel, per-wheel '
          'velocity servos with a first-order lag; engine model only)', choices=INPUTS),
    Param('wheel_servo_tau_s', 'double', 0.05,
          'input velocity: time constant of the wheel velocity servos [s]', 0.0, 10.0,
          low_open=True),
    *group('robot', (replace(param, description='true robot: ' + param.description)
                     for param in ROBOT_PARAMS)),
    Param('initial_pose.x', 'double', FROM_CONFIG, 'start of M, at rest: x [m]'),
    Param('initial_pose.y', 'double', FROM_CONFIG, 'start of M, at rest: y [m]'),
    Param('initial_pose.phi_deg', 'double', FROM_CONFIG, 'start heading of M [deg]'),
    *group('disturbance', _DISTURBANCE),
    Param('torque_limit_nm', 'double', FROM_CONFIG, 'actuator limit per wheel [N m], 0 = none',
          0.0, 1.0e4),
    Param('wheel_friction', 'double', FROM_CONFIG, 'viscous wheel friction [N m s/rad]', 0.0,
          1.0e4),
    Param('lockstep', 'bool', True, 'wait for one torque reply per control period'),
    Param('real_time_factor', 'double', 1.0, 'free-running: sim seconds per wall second', 1e-3,
          1e3),
    Param('command_timeout_s', 'double', 0.1,
          'hold the last command this long [s] (sim time); 0 = forever', 0.0, 3600.0),
    Param('timeout_action', 'string', 'brake', 'what the motor driver does on timeout',
          choices=TIMEOUT_ACTIONS),
    Param('brake_torque_nm', 'double', 20.0, 'largest braking torque per wheel [N m]', 0.0,
          1.0e4, low_open=True),
    *group('odom_noise', _NOISE),
    Param('odom_latency_s', 'double', 0.0, 'odometry latency [s] (whole control periods)', 0.0,
          60.0),
    Param('odom_dropout', 'double', 0.0, 'probability that an odometry sample is lost', 0.0,
          1.0),
    Param('seed', 'integer', 0, 'seed of the odometry noise and dropout', 0, 2 ** 62),
    Param('frame_id', 'string', 'odom', 'odometry frame'),
    Param('child_frame_id', 'string', 'base_link', 'body frame'),
    Param('duration_s', 'double', 0.0, 'stop advancing at this sim time [s]; 0 = run forever',
          0.0, 1e9),
)))


def plant_parameters(flat: Mapping[str, Any], prefix: str = 'plant_node',
                     names: Optional[Iterable[str]] = None) -> Dict[str, Any]:
    """The plant node's parameters checked against ``PLANT_SCHEMA``, normalised.

    Args:
        flat: Dotted names to values.
        prefix: What parameter names are reported under (the node's name).
        names: Check only these (absent ones take their default); None: the complete set.

    Raises:
        ParameterError: An unknown, missing or bad parameter, named ``PREFIX.NAME``.
    """
    if names is None:
        return PLANT_SCHEMA.check(flat, prefix)
    return PLANT_SCHEMA.pick(flat, names, prefix)
