# Copyright 2026 twmr developers
# Licensed under the Apache License, Version 2.0 (see LICENSE).
"""The robot as a MuJoCo model: MJCF text generated from the ``robot.*`` parameters (Table 1).

Pure text, no engine: ``robot_mjcf`` writes the model, ``check_mujoco_robot`` refuses what the
engine would refuse, naming the parameter. Bodies and frames (x forward, y left, z up):

- ``chassis``: free joint; its frame is at the axle midpoint M, a wheel radius r above the
  floor; mass m_c with its centre C a distance d ahead of M, inertia I_c about the vertical
  axis through C (NOTES §5), so about M it is I_c + m_c d² as Eq. 12 adds.
- ``right_wheel``, ``left_wheel``: at y = ∓b, hinge joints ``right_wheel_joint`` and
  ``left_wheel_joint`` about +y (positive = rolling forward), mass m_w, inertia I_w about the
  axle and I_m about a diameter; a sphere of radius r touches the floor at one point.
- a frictionless caster sphere fixed to the chassis ``caster_x_m`` ahead of M, which carries
  part of the weight; its contact takes its own parameters (``priority``).
- torque motors ``right_wheel_motor``, ``left_wheel_motor`` on the hinges (gear 1, N·m).
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from twmr_control.core.errors import ParameterError
from twmr_control.core.robot import RobotParameters
from twmr_sim.plant.parameters import PLANT_SCHEMA

GRAVITY_M_S2 = 9.81


def _default(name: str) -> Any:
    return PLANT_SCHEMA[f'mujoco.{name}'].default


@dataclass(frozen=True)
class MujocoConfig:
    """The MuJoCo plant's own settings (``plant_node.mujoco.*``).

    Attributes:
        friction: Wheel–floor sliding friction coefficient μ (Coulomb, elliptic cone).
        caster_x_m: Distance from M forward to the caster's contact point [m]; beyond the
            centre of mass C (d), so the robot stands on wheels and caster.
        caster_radius_m: Radius of the caster sphere [m].
        contact_time_constant_s: Time constant of the soft contacts (MuJoCo ``solref``) [s];
            at least two engine steps.
        integrator: MuJoCo's integrator (``parameters.MUJOCO_INTEGRATORS``).
    """

    friction: float = _default('friction')
    caster_x_m: float = _default('caster_x_m')
    caster_radius_m: float = _default('caster_radius_m')
    contact_time_constant_s: float = _default('contact_time_constant_s')
    integrator: str = _default('integrator')


def check_mujoco_robot(robot: RobotParameters, config: MujocoConfig, step_s: float,
                       prefix: str = 'plant_node') -> None:
    """Refuse a robot or setting that MuJoCo would refuse or that cannot stand.

    Args:
        robot: The true robot.
        config: The MuJoCo settings.
        step_s: The engine step [s] (1 / ``rate_hz``).
        prefix: What parameter names are reported under (the node's name).

    Raises:
        ParameterError: ``PREFIX.NAME: expected X, got Y`` for the first parameter at fault.
    """
    if robot.m_w <= 0.0:
        raise ParameterError(f'{prefix}.robot.m_w: expected > 0 on the MuJoCo plant (a wheel '
                             f'is a moving body), got {robot.m_w:g}')
    if robot.I_w > 2.0 * robot.I_m:
        raise ParameterError(f'{prefix}.robot.I_m: expected at least I_w / 2 = '
                             f'{robot.I_w / 2.0:g} kg m^2 on the MuJoCo plant (a rigid wheel '
                             f'has I_w <= 2 I_m), got {robot.I_m:g}')
    if config.caster_x_m <= max(robot.d, 0.0):
        raise ParameterError(f'{prefix}.mujoco.caster_x_m: expected a caster ahead of the '
                             f'centre of mass (> robot.d = {robot.d:g} m), got '
                             f'{config.caster_x_m:g}')
    if config.caster_radius_m >= robot.r:
        raise ParameterError(f'{prefix}.mujoco.caster_radius_m: expected less than the wheel '
                             f'radius robot.r = {robot.r:g} m, got {config.caster_radius_m:g}')
    if config.contact_time_constant_s < 2.0 * step_s:
        raise ParameterError(f'{prefix}.mujoco.contact_time_constant_s: expected at least two '
                             f'engine steps (2 / rate_hz = {2.0 * step_s:g} s), got '
                             f'{config.contact_time_constant_s:g}')


def _wheel(name: str, side: float, robot: RobotParameters, friction: float,
           damping: float) -> str:
    return (f'      <body name="{name}" pos="0 {side * robot.b!r} 0">\n'
            f'        <joint name="{name}_joint" type="hinge" axis="0 1 0" '
            f'damping="{damping!r}"/>\n'
            f'        <inertial pos="0 0 0" mass="{robot.m_w!r}" '
            f'diaginertia="{robot.I_m!r} {robot.I_w!r} {robot.I_m!r}"/>\n'
            f'        <geom name="{name}" type="sphere" size="{robot.r!r}" '
            f'friction="{friction!r} 0 0" condim="3"/>\n'
            '      </body>\n')


def robot_mjcf(robot: RobotParameters, config: MujocoConfig, step_s: float,
               wheel_friction: float = 0.0) -> str:
    """The MJCF text of the robot on a flat floor, M at the world origin, heading +x.

    Args:
        robot: The true robot (Table 1).
        config: The MuJoCo settings.
        step_s: The engine step [s].
        wheel_friction: Viscous friction c_f of each wheel hinge [N·m·s/rad] (joint damping).

    Returns:
        A complete ``<mujoco>`` document (module docstring).
    """
    mu = float(config.friction)
    caster_z = config.caster_radius_m - robot.r
    inertia = robot.I_c  # yaw about C; roll and pitch do not enter the planar dynamics
    return (
        '<mujoco model="twmr">\n'
        '  <compiler angle="radian" inertiafromgeom="false" autolimits="true"/>\n'
        f'  <option timestep="{step_s!r}" integrator="{config.integrator}" cone="elliptic" '
        f'gravity="0 0 {-GRAVITY_M_S2!r}"/>\n'
        '  <default>\n'
        f'    <geom contype="1" conaffinity="0" '
        f'solref="{config.contact_time_constant_s!r} 1"/>\n'
        '  </default>\n'
        '  <worldbody>\n'
        '    <geom name="floor" type="plane" size="0 0 1" contype="0" conaffinity="1" '
        f'friction="{mu!r} 0 0" condim="3"/>\n'
        f'    <body name="chassis" pos="0 0 {robot.r!r}">\n'
        '      <freejoint name="base"/>\n'
        f'      <inertial pos="{robot.d!r} 0 0" mass="{robot.m_c!r}" '
        f'diaginertia="{inertia!r} {inertia!r} {inertia!r}"/>\n'
        f'      <geom name="caster" type="sphere" size="{config.caster_radius_m!r}" '
        f'pos="{config.caster_x_m!r} 0 {caster_z!r}" friction="0 0 0" condim="1" '
        'priority="1"/>\n'
        + _wheel('right_wheel', -1.0, robot, mu, wheel_friction)
        + _wheel('left_wheel', 1.0, robot, mu, wheel_friction)
        + '    </body>\n'
        '  </worldbody>\n'
        '  <actuator>\n'
        '    <motor name="right_wheel_motor" joint="right_wheel_joint" gear="1"/>\n'
        '    <motor name="left_wheel_motor" joint="left_wheel_joint" gear="1"/>\n'
        '  </actuator>\n'
        '</mujoco>\n')
