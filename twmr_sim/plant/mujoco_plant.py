# Copyright 2026 twmr developers
# Licensed under the Apache License, Version 2.0 (see LICENSE).
"""The MuJoCo plant: the robot of ``mujoco_model`` on a physics engine, behind ``Plant``'s calls.

``MujocoPlant`` is a ``Plant`` whose state comes from the engine: wheel–floor contact with
Coulomb friction, a caster, slip. ``state`` is the engine's truth (the pose of M and its body
velocities, the hinge angles); ``odometry`` is what a wheel-odometry driver reports, dead
reckoning from the hinge angles and speeds (``wheel_odometry``), which drifts from the truth
when the wheels slip. Torque limit, watchdog, brake and odometry faults work as on the model
plant; a disturbance f acts on the chassis as the body-frame force and yaw torque
diag(m + 2 I_w/r², I + 2 b² I_w/r²) f, the generalised force that τ_d = M̄ T f (NOTES §1) is
in wheel coordinates.
"""
from __future__ import annotations

import math
from typing import Any, Dict, Optional, Tuple

import mujoco  # the [mujoco] extra: only ``factory.make_plant`` imports this module
import numpy as np

from twmr_control.core.errors import ParameterError
from twmr_sim.errors import SimulationError
from twmr_sim.plant.dynamics import State
from twmr_sim.plant.mujoco_model import robot_mjcf
from twmr_sim.plant.simulator import Plant, PlantConfig
from twmr_sim.plant.wheel_odometry import WheelOdometry

SETTLE_S = 0.5  # before t = 0 the robot settles on its contacts under zero torque [s]
MAX_VALUE = 1e10  # mjMAXVAL: MuJoCo zeroes a larger control, resets on a larger state
# Generated element → the parameters that shape it, for the engine's own refusals
_ELEMENTS = {'chassis': 'robot.m_c, robot.I_c, robot.d',
             'right_wheel': 'robot.m_w, robot.I_w, robot.I_m, robot.r, robot.b',
             'left_wheel': 'robot.m_w, robot.I_w, robot.I_m, robot.r, robot.b',
             'caster': 'mujoco.caster_x_m, mujoco.caster_radius_m'}


def _ignore_warning(text: Any) -> None:
    """Neither print nor log (MUJOCO_LOG.TXT) engine warnings: ``_integrate`` detects them."""


def compile_model(config: PlantConfig, prefix: str = 'plant_node') -> Any:
    """The ``mujoco.MjModel`` of ``config``'s robot.

    Raises:
        ParameterError: The engine refused the generated model; named by the parameters of
            the element its message names.
    """
    mujoco.set_mju_user_warning(_ignore_warning)
    text = robot_mjcf(config.robot, config.mujoco, config.step_ns * 1e-9,
                      config.wheel_friction)
    try:
        return mujoco.MjModel.from_xml_string(text)
    except ValueError as exc:
        message = ' '.join(str(exc).split())
        names = [params for element, params in _ELEMENTS.items() if f"'{element}'" in message]
        where = ', '.join(f'{prefix}.{name}' for name in
                          (names[0] if names else 'mujoco').split(', '))
        raise ParameterError(f'{where}: expected a robot MuJoCo accepts, got: {message}') \
            from None


def _yaw(quat: Any) -> float:
    """Heading [rad] in (−π, π] of the x axis of a body with quaternion (w, x, y, z)."""
    w, x, y, z = quat
    return math.atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))


class MujocoPlant(Plant):
    """The robot simulated by MuJoCo, with ``Plant``'s interface (module docstring).

    Args:
        config: The plant's configuration; ``config.mujoco`` holds the engine's settings.
        prefix: What parameter names are reported under (the node's name).

    Raises:
        ParameterError: The engine refused the generated model (``compile_model``).
    """

    def __init__(self, config: PlantConfig, prefix: str = 'plant_node') -> None:
        self.model = compile_model(config, prefix)
        self.data = mujoco.MjData(self.model)
        joints = [self.model.joint(f'{side}_wheel_joint') for side in ('right', 'left')]
        self._hinge_qpos = [int(joint.qposadr[0]) for joint in joints]
        self._hinge_qvel = [int(joint.dofadr[0]) for joint in joints]
        self._chassis = int(self.model.body('chassis').id)
        robot = config.robot
        # τ_d = M̄ T f as a body force [N] along the heading and a yaw torque [N·m] per f
        spin = 2.0 * robot.I_w / robot.r ** 2
        self._force_gain = robot.mass + spin
        self._torque_gain = robot.inertia + robot.b ** 2 * spin
        self._settled = self._settle()
        self._odometer = WheelOdometry(robot, config.initial_pose, radius=self.rolling_radius_m)
        super().__init__(config)

    def _settle(self) -> Tuple[np.ndarray, np.ndarray]:
        """Let the robot come to rest on its contacts; its resting (qpos, warm start).

        Also sets ``rolling_radius_m``: the loaded wheels' axle height [m], a little below r
        (the soft contact's penetration), which the odometry driver is calibrated with.
        """
        model, data = self.model, self.data
        mujoco.mj_resetData(model, data)
        mujoco.mj_step(model, data, nstep=max(1, round(SETTLE_S / model.opt.timestep)))
        mujoco.mj_forward(model, data)
        self.rolling_radius_m = float(np.mean([data.xpos[model.body(f'{side}_wheel').id][2]
                                               for side in ('right', 'left')]))
        return data.qpos.copy(), data.qacc_warmstart.copy()

    def reset(self) -> None:
        """Back to the initial pose at rest, settled on the floor, at t = 0."""
        model, data = self.model, self.data
        pose = self.config.initial_pose
        qpos, warmstart = self._settled
        mujoco.mj_resetData(model, data)
        data.qpos[:] = qpos
        data.qpos[0:2] = (pose.x, pose.y)
        heading = np.array([math.cos(0.5 * pose.phi), 0.0, 0.0, math.sin(0.5 * pose.phi)])
        mujoco.mju_mulQuat(data.qpos[3:7], heading, qpos[3:7].copy())
        data.qpos[self._hinge_qpos] = 0.0
        data.qacc_warmstart[:] = warmstart
        mujoco.mj_forward(model, data)
        self._phi = pose.phi
        self._odometer.reset(pose)
        self._drift_max = (0.0, 0.0)  # largest |Δp| [m] and |Δφ| [rad], odometry − truth
        self.t_ns = 0
        self.applied_torque: Tuple[float, float] = (0.0, 0.0)
        self.state = self._read_state()

    @property
    def odometry(self) -> State:
        """What the wheel-odometry driver reports: dead reckoning (``WheelOdometry``)."""
        return self._odometer.state

    def odometry_drift(self) -> Optional[Dict[str, float]]:
        """Odometry − truth after each advance: the largest and the latest, in mm and degrees.

        Returns:
            ``position_max_mm``, ``position_final_mm`` (distance between the two poses of M),
            ``heading_max_deg``, ``heading_final_deg`` (φ_odom − φ_true, signed at the end).
        """
        x, y, phi = self.state[:3]
        x_o, y_o, phi_o = self.odometry[:3]
        return {'position_max_mm': 1e3 * self._drift_max[0],
                'position_final_mm': 1e3 * math.hypot(x_o - x, y_o - y),
                'heading_max_deg': math.degrees(self._drift_max[1]),
                'heading_final_deg': math.degrees(phi_o - phi)}

    @property
    def wheel_speeds(self) -> Tuple[float, float]:
        """The hinge speeds (η_r, η_l) [rad/s], as the encoders measure them."""
        return self._wheel_speeds

    def _read_state(self) -> State:
        """The engine's truth as a ``State``; the heading unwrapped from the last one.

        Also keeps the hinge speeds (``wheel_speeds``).
        """
        qpos, qvel = self.data.qpos.tolist(), self.data.qvel.tolist()
        w, x, y, z = qpos[3:7]
        yaw = math.atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))
        phi = self._phi + math.remainder(yaw - self._phi, 2.0 * math.pi)
        self._phi = phi
        speed = math.cos(yaw) * qvel[0] + math.sin(yaw) * qvel[1]
        # yaw rate: the world z component of the body-frame angular velocity
        yaw_rate = (2.0 * (x * z - w * y) * qvel[3] + 2.0 * (y * z + w * x) * qvel[4]
                    + (1.0 - 2.0 * (x * x + y * y)) * qvel[5])
        (right, left), (right_dof, left_dof) = self._hinge_qpos, self._hinge_qvel
        self._wheel_speeds = (qvel[right_dof], qvel[left_dof])
        return (qpos[0], qpos[1], phi, speed, yaw_rate, qpos[right], qpos[left])

    def timeout_torque(self, action: str, brake_torque_nm: float) -> Tuple[float, float]:
        """As ``Plant.timeout_torque``, the brake acting on the measured hinge speeds."""
        if action == 'zero':
            return 0.0, 0.0
        k, limit = self.brake_gain, brake_torque_nm
        eta_r, eta_l = self.wheel_speeds
        clip = np.clip
        return self.limit(float(clip(-k * eta_r, -limit, limit)),
                          float(clip(-k * eta_l, -limit, limit)))

    def _integrate(self, tau_r: float, tau_l: float, step_ns: int, substeps: int) -> None:
        """Hold τ for ``substeps`` engine steps; refuse a hold the engine finds unstable.

        The engine's state before the hold is restored when it fails, so nothing is half
        integrated.
        """
        model, data = self.model, self.data
        if step_ns != self.config.step_ns:
            raise ParameterError(f'plant: the MuJoCo plant steps {self.config.step_ns} ns '
                                 f'(plant_node.rate_hz), got a step of {step_ns} ns')
        duration_s = step_ns * substeps * 1e-9
        if not (abs(tau_r) < MAX_VALUE and abs(tau_l) < MAX_VALUE):  # also NaN
            raise self._diverged(tau_r, tau_l, duration_s)  # the engine would zero them
        saved = (data.time, data.qpos.copy(), data.qvel.copy(), data.qacc_warmstart.copy())
        end = data.time + duration_s
        data.ctrl[:] = (tau_r, tau_l)
        disturbance = self.config.disturbance
        if disturbance.kind == 'none':
            mujoco.mj_step(model, data, nstep=substeps)
        else:
            force = data.xfrc_applied[self._chassis]
            for k in range(substeps):
                f_v, f_w = disturbance.at((self.t_ns + k * step_ns) * 1e-9)
                heading = _yaw(data.qpos[3:7])
                push = -self._force_gain * f_v
                force[:] = (push * math.cos(heading), push * math.sin(heading), 0.0, 0.0,
                            0.0, -self._torque_gain * f_w)
                mujoco.mj_step(model, data)
        # On a non-finite or huge position, speed or acceleration MuJoCo warns and resets
        # the data (time back to 0) and goes on: a clock that is not where it should be
        phi = self._phi
        state = self._read_state() if abs(data.time - end) < 0.5 * step_ns * 1e-9 else None
        if state is None or not all(map(math.isfinite, state)):
            self._phi = phi
            data.time, data.qpos[:], data.qvel[:], data.qacc_warmstart[:] = saved
            mujoco.mj_forward(model, data)
            self._read_state()
            raise self._diverged(tau_r, tau_l, duration_s)
        self.state = state
        odometry = self._odometer.update(state[5], state[6], *self._wheel_speeds)
        self._drift_max = (max(self._drift_max[0], math.hypot(odometry[0] - state[0],
                                                              odometry[1] - state[1])),
                           max(self._drift_max[1], abs(odometry[2] - state[2])))
        self.t_ns += step_ns * substeps

    def _diverged(self, tau_r: float, tau_l: float, duration_s: float) -> SimulationError:
        return SimulationError(
            f'plant (MuJoCo): the engine found the state unstable (a non-finite or huge '
            f'acceleration, speed, position or torque) between t = {self.t:.3f} s and '
            f'{self.t + duration_s:.3f} s under wheel torques [{tau_r:.6g}, {tau_l:.6g}] N·m; '
            f'torques this large are beyond the simulation: bound them with '
            f'plant_node.torque_limit_nm', self.t)
