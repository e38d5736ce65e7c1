# Copyright 2026 twmr developers
# Licensed under the Apache License, Version 2.0 (see LICENSE).
"""Velocity-interface robots: the limited Eq. 18 command, the velocity-servo plant, the runs."""
from __future__ import annotations

import math

import numpy as np
import pytest

from twmr_control.core.controller import VelocityLimits
from twmr_control.core.errors import ParameterError
from twmr_control.core.pose import Pose2D
from twmr_control.core.velocity_command import VelocityLimiter
from twmr_sim.offline.runner import run_offline
from twmr_sim.offline.scenario import Scenario
from twmr_sim.plant.factory import make_plant
from twmr_sim.plant.velocity_plant import VelocityPlant

TRANSIENT_S = 10.0


def test_limiter_bounds_speed_and_acceleration() -> None:
    limiter = VelocityLimiter(VelocityLimits(1.0, 2.0, 2.0, 4.0), 0.01)
    v, omega, limited = limiter.limit(0.0, 5.0, -5.0, 0.0, 0.0)
    assert (v, omega, limited) == pytest.approx((0.02, -0.04, True))
    v, omega, _ = limiter.limit(0.02, 5.0, -5.0, 0.0, 0.0)  # 20 ms on: 2 m/s^2 x 0.02 s more
    assert (v, omega) == pytest.approx((0.06, -0.12))
    for k in range(3, 200):
        v, omega, _ = limiter.limit(0.01 * k, 5.0, -5.0, 0.0, 0.0)
    assert (v, omega) == pytest.approx((1.0, -2.0))
    assert limiter.limit(20.0, 0.5, 0.1, 0.0, 0.0) == pytest.approx((0.5, 0.1, False))
    limiter.reset()  # from the measured velocity again
    assert limiter.limit(3.0, 0.9, 0.0, 0.8, 0.0)[0] == pytest.approx(0.82)


def test_no_limit_is_eq18_itself() -> None:
    limiter = VelocityLimiter(VelocityLimits(), 0.01)
    assert limiter.limit(0.0, 7.0, -3.0, 0.0, 0.0) == (7.0, -3.0, False)


def _scenario(*overrides: str) -> Scenario:
    return Scenario.load(scenario='velocity_interface', overrides=overrides, duration_s=20.0)


def test_servo_plant_follows_the_first_order_lag_exactly() -> None:
    scenario = _scenario('plant_node.initial_pose.phi_deg=0.0', 'plant_node.initial_pose.x=0.0',
                         'plant_node.initial_pose.y=0.0')
    plant = make_plant(scenario.plant)
    assert isinstance(plant, VelocityPlant)
    tau_s = scenario.plant.wheel_servo_tau_s
    for _ in range(10):
        plant.advance(0.3, 0.0, 10_000_000)
    t = plant.t
    x, y, phi, v, omega, theta_r, theta_l = plant.state
    assert v == pytest.approx(0.3 * (1.0 - math.exp(-t / tau_s)), rel=1e-12)
    assert x == pytest.approx(0.3 * (t - tau_s * (1.0 - math.exp(-t / tau_s))), rel=1e-9)
    assert (y, phi, omega) == (0.0, 0.0, 0.0)
    assert theta_r == pytest.approx(x / scenario.plant.robot.r) == theta_l
    # a pure turn: φ exact, the wheels in opposite directions
    plant.reset()
    plant.advance(0.0, 1.0, 500_000_000)
    assert plant.state[2] == pytest.approx(0.5 - tau_s * (1.0 - math.exp(-0.5 / tau_s)))
    assert plant.state[5] == pytest.approx(-plant.state[6])


def test_timeout_is_a_zero_velocity_command() -> None:
    plant = make_plant(_scenario().plant)
    plant.advance(0.5, 0.2, 100_000_000)
    plant.advance_without_command(1_000_000_000, 'zero')
    assert abs(plant.state[3]) < 0.5 * math.exp(-0.9 / 0.05)
    assert np.all(np.isfinite(plant.applied_torque))


@pytest.mark.parametrize('override, name', [
    ('plant_node.engine=mujoco', 'plant_node.engine'),
    ('plant_node.torque_limit_nm=20.0', 'plant_node.torque_limit_nm'),
    ('plant_node.disturbance.kind=constant', 'plant_node.disturbance.kind'),
    ('controller_node.output=torque', 'controller_node.output'),
    ('controller_node.max_speed=0.0', 'controller_node.max_speed'),
    ('plant_node.wheel_servo_tau_s=0.0', 'plant_node.wheel_servo_tau_s'),
])
def test_refused_combinations_name_the_parameter(override: str, name: str) -> None:
    with pytest.raises(ParameterError, match=f'^{name}: expected'):
        _scenario(override)


def test_twist_output_on_torque_plant_is_refused() -> None:
    with pytest.raises(ParameterError, match='^controller_node.output: expected .torque.'):
        Scenario.load(overrides=['controller_node.output=twist'], duration_s=1.0)


def test_paper_path_on_the_velocity_plant_within_1cm() -> None:
    """Done when: twist output, 50 ms servo lag, error <= 1 cm after the transient."""
    result = run_offline(Scenario.load(scenario='velocity_interface'))
    t = result.column('t')
    error = np.hypot(result.column('x') - result.column('x_r'),
                     result.column('y') - result.column('y_r'))
    after = t >= TRANSIENT_S
    assert error[after].max() < 0.01
    assert float(np.sqrt(np.mean(error[after] ** 2))) < 1e-3
    heading = np.abs(np.angle(np.exp(1j * (result.column('phi') - result.column('phi_r')))))
    assert heading[after].max() < math.radians(1.0)
    speed = np.abs(result.column('v'))
    assert speed.max() <= 1.0 + 1e-9  # max_speed, and the servo never overshoots it
    assert np.all(np.isfinite(result.column('tau_r')))
    assert np.isnan(result.column('s1')).all()  # no ISMC


def test_initial_pose_kept() -> None:
    assert _scenario().plant.initial_pose == Pose2D(0.22, 0.35, math.radians(30.0))


def test_compare_puts_kc_twist_beside_ismc_on_the_same_scenarios() -> None:
    from twmr_sim.analysis.compare import load_matrix, plant_label
    cells = load_matrix(['nominal', 'torque_limit'], ['ismc', 'kc_twist'], duration_s=1.0)
    assert [(name, law, plant_label(s)) for name, law, s in cells] == [
        ('nominal', 'ismc', 'model'), ('nominal', 'kc_twist', 'velocity'),
        ('torque_limit', 'ismc', 'model')]  # a servo cannot stand in for a torque limit
