# Copyright 2026 twmr developers
# Licensed under the Apache License, Version 2.0 (see LICENSE).
"""The MuJoCo plant, offline: the MJCF, agreement with the model, slip, faults, bad input.

Everything runs the real engine (the ``[mujoco]`` extra); the thresholds are the issue's
physics figures, never wall-clock time.
"""
from __future__ import annotations

import math
import sys
from typing import List, Tuple

import numpy as np
import pytest

from twmr_control.core.errors import ParameterError
from twmr_control.core.pose import Pose2D
from twmr_control.core.robot import RobotParameters
from twmr_sim.batch.engine import run_batch
from twmr_sim.cli import main as cli
from twmr_sim.errors import SimulationError
from twmr_sim.offline.runner import run_offline
from twmr_sim.offline.scenario import Scenario
from twmr_sim.plant.factory import make_plant
from twmr_sim.plant.simulator import Plant
from twmr_sim.plant.watchdog import CommandWatchdog, WatchdogConfig
from twmr_sim.plant.wheel_odometry import WheelOdometry

mujoco = pytest.importorskip('mujoco')
from twmr_sim.plant.mujoco_plant import MujocoPlant  # noqa: E402  (needs the engine)

MUJOCO = 'plant_node.engine=mujoco'
PERIOD_NS = 10_000_000
OPEN_LOOP_S = 5.0


def mujoco_scenario(*overrides: str, duration_s: float = OPEN_LOOP_S) -> Scenario:
    return Scenario.load(overrides=[MUJOCO, *overrides], duration_s=duration_s)


@pytest.fixture(scope='module')
def paper_torques() -> List[Tuple[float, float]]:
    """The torque sequence of the paper run's first 5 s (model plant, closed loop)."""
    result = run_offline(Scenario.load(duration_s=OPEN_LOOP_S))
    return list(zip(result.column('tau_r')[:-1], result.column('tau_l')[:-1]))


def open_loop(plant: Plant, torques: List[Tuple[float, float]]) -> np.ndarray:
    """The state after each held torque, from the initial state: (steps + 1) × 7."""
    states = [plant.state]
    for tau_r, tau_l in torques:
        states.append(plant.advance(tau_r, tau_l, PERIOD_NS))
    return np.array(states, dtype=float)


def deviation(measured: np.ndarray, reference: np.ndarray) -> float:
    """Largest |measured − reference| as a fraction of the reference's range."""
    return float(np.max(np.abs(measured - reference)) / np.ptp(reference))


# --- the MJCF --------------------------------------------------------------------------------

def test_the_generated_model_has_the_robot_of_table_1():
    scenario = mujoco_scenario()
    plant = make_plant(scenario.plant)
    assert isinstance(plant, MujocoPlant)
    robot, model = scenario.plant.robot, plant.model
    chassis, right, left = (model.body(name) for name in ('chassis', 'right_wheel', 'left_wheel'))
    assert chassis.mass[0] == robot.m_c and right.mass[0] == left.mass[0] == robot.m_w
    np.testing.assert_allclose(chassis.ipos, [robot.d, 0.0, 0.0])  # C a distance d ahead
    np.testing.assert_allclose(right.pos, [0.0, -robot.b, 0.0])
    np.testing.assert_allclose(left.pos, [0.0, robot.b, 0.0])
    np.testing.assert_allclose(right.inertia, [robot.I_m, robot.I_w, robot.I_m])
    # yaw inertia about the vertical through M: I_c at C plus the parallel-axis terms (Eq. 12)
    yaw = (chassis.inertia[2] + chassis.mass[0] * robot.d ** 2
           + sum(body.inertia[2] + body.mass[0] * robot.b ** 2 for body in (right, left)))
    assert yaw == pytest.approx(robot.inertia, rel=1e-12)
    assert model.opt.timestep == pytest.approx(1e-3)
    # wheels touch at one point (spheres), the caster's contact takes its own parameters
    assert model.geom('right_wheel').type == mujoco.mjtGeom.mjGEOM_SPHERE
    caster = model.geom('caster')
    assert caster.priority[0] > model.geom('floor').priority[0]
    assert caster.condim[0] == 1 and caster.friction[0] == 0.0
    assert model.geom('floor').friction[0] == scenario.plant.mujoco.friction == 3.0


def test_the_robot_starts_settled_at_the_initial_pose_at_rest():
    plant = make_plant(mujoco_scenario().plant)
    x, y, phi, v, omega, theta_r, theta_l = plant.state
    assert (x, y) == (0.22, 0.35) and phi == pytest.approx(math.radians(30.0), abs=1e-12)
    assert abs(v) < 1e-9 and abs(omega) < 1e-9 and theta_r == theta_l == 0.0
    assert plant.odometry[:3] == pytest.approx(plant.state[:3], abs=1e-12)
    # the loaded wheels' axle height: r less the contact's penetration (tens of µm)
    assert 0.1599 < plant.rolling_radius_m < 0.16


# --- Done when: open-loop agreement and slip ---------------------------------------------------

def test_open_loop_agrees_with_the_model_plant_within_half_a_percent(paper_torques):
    """With μ = 3 the wheels do not slip: the engine confirms Eq. 12 and the MJCF."""
    model = open_loop(make_plant(Scenario.load().plant), paper_torques)
    engine = open_loop(make_plant(mujoco_scenario().plant), paper_torques)
    for column, name in ((3, 'v'), (4, 'omega')):
        assert deviation(engine[:, column], model[:, column]) < 0.005, name
    assert np.max(np.abs(engine[:, :2] - model[:, :2])) < 1e-3  # the path, within 1 mm


def test_open_loop_slips_at_low_friction(paper_torques):
    """μ = 1 cannot carry the start-up's 92 N·m: the wheels spin, v is far off the model's."""
    model = open_loop(make_plant(Scenario.load().plant), paper_torques)
    plant = make_plant(mujoco_scenario('plant_node.mujoco.friction=1.0').plant)
    engine = open_loop(plant, paper_torques)
    assert deviation(engine[:, 3], model[:, 3]) > 0.5
    drift = plant.odometry_drift()
    assert drift is not None and drift['position_max_mm'] > 100.0


def test_slip_scenario_completes_with_finite_torques_and_a_visible_drift():
    result = run_offline(Scenario.load(scenario='slip', duration_s=3.0))
    torques = np.abs(result.timeseries[:, -2:])
    assert np.isfinite(result.timeseries).all() and torques.max() <= 20.0
    drift = result.metrics()['odometry_drift']
    assert abs(drift['heading_final_deg']) > 1.0  # the start-up slip turned odom off
    assert drift['position_final_mm'] > 5.0


def test_paper_controller_drives_a_slipping_wheel_unstable_and_the_plant_stops():
    """No torque limit at μ = 1: the engine flags the state, the run ends with one error."""
    scenario = mujoco_scenario('plant_node.mujoco.friction=1.0', duration_s=1.0)
    with pytest.raises(SimulationError, match='MuJoCo.*plant_node.torque_limit_nm'):
        run_offline(scenario)


# --- Plant's contract: divergence, watchdog and brake, faults, disturbance, batch -------------

@pytest.mark.parametrize('torque', [1e300, math.nan, math.inf])
def test_a_diverging_command_stops_with_an_error_and_nothing_half_integrated(torque):
    plant = make_plant(mujoco_scenario().plant)
    plant.advance(10.0, 10.0, PERIOD_NS)
    before, t_ns, odometry = plant.state, plant.t_ns, plant.odometry
    with pytest.raises(SimulationError, match='plant_node.torque_limit_nm'):
        plant.advance(torque, -torque, PERIOD_NS)
    assert plant.state == before and plant.t_ns == t_ns and plant.odometry == odometry
    after = plant.advance(10.0, 10.0, PERIOD_NS)  # and it goes on from there
    assert all(map(math.isfinite, after)) and plant.t_ns == t_ns + PERIOD_NS


def test_the_watchdog_brakes_the_mujoco_robot_to_standstill():
    plant = make_plant(mujoco_scenario().plant)
    watchdog = CommandWatchdog(plant, WatchdogConfig(command_timeout_s=0.1))
    for _ in range(20):
        watchdog.command(10.0, 10.0)
        watchdog.advance(PERIOD_NS)
    assert plant.state[3] > 0.05
    for _ in range(100):  # no command: held 0.1 s, then the brake
        watchdog.advance(PERIOD_NS)
    assert watchdog.timeout_periods >= 80
    assert max(map(abs, plant.wheel_speeds)) < 1e-3 and abs(plant.state[3]) < 1e-3


def test_odometry_faults_apply_to_the_dead_reckoning():
    result = run_offline(mujoco_scenario('plant_node.odom_noise.position_m=0.001',
                                         'plant_node.odom_dropout=0.1', 'plant_node.seed=3',
                                         duration_s=2.0))
    assert result.faults['odometry_dropped'] > 0
    assert np.isfinite(result.timeseries).all()
    assert result.metrics()['odometry_drift']['position_max_mm'] < 1.0  # truth vs dead reckoning


def test_a_constant_disturbance_acts_as_on_the_model_plant():
    """A push f = [0.5 m/s², 0.5 rad/s²] on a robot at rest: ż ≈ −f on both plants."""
    push = ['plant_node.disturbance.kind=constant', 'plant_node.disturbance.offset=[0.5, 0.5]']
    quiet = [(0.0, 0.0)] * 50
    model = open_loop(make_plant(Scenario.load(overrides=push).plant), quiet)
    engine = open_loop(make_plant(mujoco_scenario(*push).plant), quiet)
    assert model[-1, 3:5] == pytest.approx((-0.25, -0.25), rel=0.05)  # Coriolis aside
    for column in (3, 4):
        assert deviation(engine[:, column], model[:, column]) < 0.01


def test_a_sweep_runs_mujoco_variants_one_by_one_as_single_runs():
    scenario = mujoco_scenario(duration_s=1.0)
    (outcome,) = run_batch([scenario])
    single = run_offline(scenario).metrics()
    assert outcome.ok and outcome.metrics['error_max_mm'] == single['error_max_mm']


def test_a_mujoco_variant_that_goes_unstable_fails_alone_in_a_sweep():
    nominal = mujoco_scenario(duration_s=1.0)
    slipping = mujoco_scenario('plant_node.mujoco.friction=1.0', duration_s=1.0)  # unstable
    first, failed, last = run_batch([nominal, slipping, nominal])
    assert first == last and first.ok
    assert not failed.ok and failed.metrics is None
    assert failed.failure.startswith('unstable plant (MuJoCo): the engine found the state')
    assert 'torque_limit_nm' not in failed.failure   # the single run's advice, left out
    assert 0.0 < failed.failed_at_s < 1.0


# --- wheel odometry --------------------------------------------------------------------------

def test_wheel_odometry_dead_reckons_lines_and_arcs_exactly():
    robot = RobotParameters(b=0.39, r=0.16, d=0.45, l=1.2, m_c=32.67, m_w=2.75, I_c=17.85,
                            I_w=0.0135, I_m=0.0068)
    odometer = WheelOdometry(robot, Pose2D(1.0, 2.0, 0.0))
    x, y, phi, v, omega, _, _ = odometer.update(2.0 / robot.r, 2.0 / robot.r, 1.0, 1.0)
    assert (x, y, phi) == pytest.approx((3.0, 2.0, 0.0)) and (v, omega) == (0.16, 0.0)
    # a quarter circle of radius R in one update, then in 100: the same end point
    radius = 2.0
    right, left = [(radius + side * robot.b) * math.pi / 2 / robot.r for side in (1, -1)]
    for updates in (1, 100):
        odometer.reset(Pose2D(0.0, 0.0, 0.0))
        for k in range(1, updates + 1):
            end = odometer.update(right * k / updates, left * k / updates, 0.0, 0.0)
        assert end[:3] == pytest.approx((radius, radius, math.pi / 2), abs=1e-12)


# --- bad input -------------------------------------------------------------------------------

@pytest.mark.parametrize('override, name', [
    ('plant_node.robot.I_m=0.005', 'plant_node.robot.I_m'),
    ('plant_node.robot.m_w=0.0', 'plant_node.robot.m_w'),
    ('plant_node.mujoco.caster_x_m=0.3', 'plant_node.mujoco.caster_x_m'),
    ('plant_node.mujoco.caster_radius_m=0.2', 'plant_node.mujoco.caster_radius_m'),
    ('plant_node.mujoco.contact_time_constant_s=0.001',
     'plant_node.mujoco.contact_time_constant_s'),
    ('plant_node.mujoco.friction=0.0', 'plant_node.mujoco.friction'),
    ('plant_node.mujoco.integrator=verlet', 'plant_node.mujoco.integrator'),
    ('plant_node.engine=bullet', 'plant_node.engine'),
])
def test_bad_mujoco_parameters_are_named(override, name):
    with pytest.raises(ParameterError, match=name.replace('.', r'\.')):
        mujoco_scenario(override)


def test_a_model_the_engine_refuses_is_one_line_naming_its_parameters():
    scenario = mujoco_scenario('plant_node.robot.m_c=1e-20', 'plant_node.robot.I_c=1e-20')
    with pytest.raises(ParameterError) as refused:
        make_plant(scenario.plant)
    message = str(refused.value)
    assert '\n' not in message and 'plant_node.robot.m_c' in message
    assert 'mass and inertia' in message  # MuJoCo's own words


def test_without_the_engine_the_error_names_plant_node_engine(monkeypatch):
    monkeypatch.setitem(sys.modules, 'mujoco', None)  # as if the extra were not installed
    monkeypatch.delitem(sys.modules, 'twmr_sim.plant.mujoco_plant')
    with pytest.raises(ParameterError, match=r"plant_node\.engine.*twmr\[mujoco\]"):
        make_plant(mujoco_scenario().plant)


def test_cli_run_offline_on_mujoco_reports_the_drift(tmp_path, capsys):
    out = tmp_path / 'run'
    assert cli.main(['run', '--offline', '--plant', 'mujoco', '--duration', '1',
                     '--out', str(out)]) == 0
    printed = capsys.readouterr().out
    assert 'odom - ground_truth at the end' in printed
    assert "engine: mujoco" in (out / 'parameters.yaml').read_text()
