# Copyright 2026 twmr developers
# Licensed under the Apache License, Version 2.0 (see LICENSE).
"""The robot model, the computed-torque loop and the RK4 plant against closed-form answers.

Table 1 numbers and body-frame identities (NOTES §1), Eq. 11 under a perfect model, Eq. 19
for the kinematic controller, fourth-order convergence of ``integrate_hold``, its agreement
with a generic RK4 on ``dynamics.state_derivative`` (floats and numpy batches), and viscous
wheel friction.
"""
from __future__ import annotations

import math

import numpy as np
import pytest

from twmr_control.core.array_math import NUMPY, SCALAR
from twmr_control.core.controller import (
    control_step,
    ControllerConfig,
    ControllerState,
    Gains,
    Measurement,
)
from twmr_control.core.dynamics import coriolis_matrix, inertia_matrix, wheel_map
from twmr_control.core.pose import Pose2D
from twmr_control.core.robot import RobotParameters
from twmr_control.core.tracking import tracking_error_rate
from twmr_control.core.trajectory import ReferencePoint
from twmr_sim.plant.disturbance import Disturbance
from twmr_sim.plant.dynamics import PlantCoefficients, state_derivative
from twmr_sim.plant.integrator import integrate_hold
from twmr_sim.plant.simulator import Plant, PlantConfig

TABLE_1 = dict(b=0.39, r=0.16, d=0.45, l=1.2, m_c=32.67, m_w=2.75, I_c=17.85, I_w=0.0135,
               I_m=0.0068)
SINUSOID = Disturbance(kind='sinusoid', offset=(0.1, -0.2), amplitude=(0.8, 0.5),
                       frequency_hz=1.0, phase_rad=0.3)
START = (0.1, -0.2, 0.4, 0.3, 0.8, 0.0, 0.0)  # x, y, φ, v, ω, θ_r, θ_l


@pytest.fixture(scope='module')
def robot() -> RobotParameters:
    return RobotParameters(**TABLE_1)


def random_robot(rng: np.random.Generator) -> RobotParameters:
    """Table 1 with every field scaled by a factor in [0.5, 2]."""
    return RobotParameters(**{name: value * rng.uniform(0.5, 2.0)
                              for name, value in TABLE_1.items()})


def body_inertia(robot: RobotParameters) -> np.ndarray:
    """Tᵀ M̄ T in closed form (NOTES §1)."""
    return np.diag([robot.mass + 2.0 * robot.I_w / robot.r ** 2,
                    robot.inertia + 2.0 * robot.b ** 2 * robot.I_w / robot.r ** 2])


# --- Table 1 and the body-frame identities -------------------------------------------------

def test_table_1_mass_and_inertia(robot):
    np.testing.assert_allclose(robot.mass, 38.17, rtol=1e-12)
    np.testing.assert_allclose(robot.inertia, 25.315825, rtol=1e-12)
    np.testing.assert_allclose(robot.inertia, 25.3158, atol=5e-5)


def test_table_1_wheel_inertia_matrix(robot):
    np.testing.assert_allclose(inertia_matrix(robot),
                               [[1.3230, -0.8209], [-0.8209, 1.3230]], atol=5e-5)


def test_table_1_wheel_map(robot):
    np.testing.assert_allclose(wheel_map(robot), [[6.25, 2.4375], [6.25, -2.4375]], rtol=1e-12)


def test_table_1_body_inertia(robot):
    T = wheel_map(robot)
    np.testing.assert_allclose(T.T @ inertia_matrix(robot) @ T, body_inertia(robot),
                               rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(np.diag(body_inertia(robot)), [39.2247, 25.4762], atol=5e-5)


@pytest.mark.parametrize('seed', range(5))
def test_body_inertia_identity_any_robot(seed):
    robot = random_robot(np.random.default_rng(seed))
    T = wheel_map(robot)
    np.testing.assert_allclose(T.T @ inertia_matrix(robot) @ T, body_inertia(robot),
                               rtol=1e-12, atol=1e-12 * robot.mass)


@pytest.mark.parametrize('omega', [-1.3, 0.0, 0.25, 2.0])
def test_body_coriolis_identity(robot, omega):
    T = wheel_map(robot)
    expected = robot.m_c * robot.d * omega * np.array([[0.0, -1.0], [1.0, 0.0]])
    np.testing.assert_allclose(T.T @ coriolis_matrix(robot, omega) @ T, expected,
                               rtol=1e-12, atol=1e-12)


def test_coriolis_does_no_work(robot):
    """Tᵀ V̄ T is skew, so zᵀ Tᵀ V̄ T z = 0 for every z: the Coriolis term moves no energy."""
    T = wheel_map(robot)
    for z in np.random.default_rng(3).normal(size=(20, 2)):
        np.testing.assert_allclose(z @ T.T @ coriolis_matrix(robot, z[1]) @ T @ z, 0.0,
                                   atol=1e-12)


def test_plant_coefficients_solve_the_wheel_equation(robot):
    """A = (M̄ T)⁻¹ and C = A V̄₀ T, as the dynamics docstring states."""
    c = PlantCoefficients.from_robot(robot)
    T, M = wheel_map(robot), inertia_matrix(robot)
    np.testing.assert_allclose(np.reshape(c.A, (2, 2)) @ M @ T, np.eye(2), atol=1e-12)
    expected_c = np.linalg.solve(M @ T, coriolis_matrix(robot, 1.0) @ T)
    np.testing.assert_allclose(np.reshape(c.C, (2, 2)), expected_c, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(c.F, 0.0, atol=0.0)


# --- Eq. 11 with a perfect model ------------------------------------------------------------

def wrap(angle: float) -> float:
    """(−π, π], independently of array_math."""
    wrapped = math.atan2(math.sin(angle), math.cos(angle))
    return math.pi if wrapped == -math.pi else wrapped


def random_case(rng: np.random.Generator):
    robot = random_robot(rng) if rng.uniform() < 0.5 else RobotParameters(**TABLE_1)
    gains = Gains(C1=rng.uniform(0.5, 20.0), C2=rng.uniform(0.5, 30.0), C3=rng.uniform(0.1, 3.0),
                  Q=tuple(rng.uniform(0.0, 30.0, 2)), P=tuple(rng.uniform(0.0, 3.0, 2)),
                  K_v=tuple(rng.uniform(0.1, 3.0, 2)))
    x, y = rng.uniform(-3.0, 3.0, 2)
    phi = rng.uniform(-4.0, 4.0)
    v, omega = rng.uniform(-0.6, 0.6), rng.uniform(-1.5, 1.5)
    x_r, y_r = x + rng.uniform(-0.5, 0.5), y + rng.uniform(-0.5, 0.5)
    phi_r = phi + rng.uniform(-3.0, 3.0)
    v_r, omega_r = rng.uniform(0.0, 0.5), rng.uniform(-0.5, 0.5)
    f = rng.uniform(-2.0, 2.0, 2)
    return robot, gains, (x, y, phi, v, omega), (x_r, y_r, phi_r, v_r, omega_r), f


@pytest.mark.parametrize('seed', range(50))
def test_perfect_model_gives_eq_11(seed):
    """ż = ż_d + u − f when the controller's model is the plant's (NOTES §1, Eq. 11)."""
    rng = np.random.default_rng(1000 + seed)
    robot, gains, (x, y, phi, v, omega), (x_r, y_r, phi_r, v_r, omega_r), f = random_case(rng)
    config = ControllerConfig(gains=gains, model=robot, law='ismc')
    out = control_step(ControllerState(), config, 0.0, Measurement(x, y, phi, v, omega),
                       ReferencePoint(x_r, y_r, phi_r, v_r, omega_r))

    # Eq. 13, 18 and the chain rule through Eq. 14 (NOTES §2-3), written out here.
    e1 = math.cos(phi) * (x_r - x) + math.sin(phi) * (y_r - y)
    e2 = -math.sin(phi) * (x_r - x) + math.cos(phi) * (y_r - y)
    e3 = wrap(phi_r - phi)
    de1 = -v + e2 * omega + v_r * math.cos(e3)
    de2 = -e1 * omega + v_r * math.sin(e3)
    de3 = omega_r - omega
    v_d = v_r * math.cos(e3) + gains.C1 * e1
    omega_d = omega_r + gains.C2 * v_r * e2 + gains.C3 * math.sin(e3)
    dv_d = -v_r * math.sin(e3) * de3 + gains.C1 * de1
    domega_d = gains.C2 * v_r * de2 + gains.C3 * math.cos(e3) * de3
    np.testing.assert_allclose([out.e1, out.e2, out.e3], [e1, e2, e3], rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose([out.v_d, out.omega_d], [v_d, omega_d], rtol=1e-12, atol=1e-12)

    # Fresh state: the integral is 0, so S = e_v and u = (Q + K_v) e_v + P sign(e_v) (Eq. 24).
    e_v = np.array([v_d - v, omega_d - omega])
    np.testing.assert_allclose([out.s1, out.s2], e_v, rtol=1e-12, atol=1e-12)
    u_expected = ((np.array(gains.Q) + np.array(gains.K_v)) * e_v
                  + np.array(gains.P) * np.sign(e_v))
    u = np.array([out.u1, out.u2])
    np.testing.assert_allclose(u, u_expected, rtol=1e-12, atol=1e-12)

    c = PlantCoefficients.from_robot(robot)
    a = c.A
    accel_v = a[0] * out.tau_r + a[1] * out.tau_l - f[0]
    accel_w = a[2] * out.tau_r + a[3] * out.tau_l - f[1]
    derivative = state_derivative((x, y, phi, v, omega, 0.0, 0.0), accel_v, accel_w, c, SCALAR)
    z_dot = np.array(derivative[3:5])
    expected = np.array([dv_d, domega_d]) + u - f
    coriolis = omega * (np.reshape(c.C, (2, 2)) @ [v, omega])
    scale = max(np.abs(expected).max(), np.abs(f).max(), np.abs(coriolis).max(), 1e-3)
    np.testing.assert_allclose(z_dot, expected, rtol=1e-9, atol=1e-9 * scale)
    # The kinematic part of the derivative is Eq. 2, 5, 6.
    np.testing.assert_allclose(derivative[:3], [v * math.cos(phi), v * math.sin(phi), omega],
                               rtol=1e-12, atol=1e-15)
    np.testing.assert_allclose(derivative[5:], wheel_map(robot) @ [v, omega], rtol=1e-12)


# --- Eq. 19 -----------------------------------------------------------------------------------

@pytest.mark.parametrize('seed', range(20))
def test_lyapunov_derivative_eq_19(seed):
    """With z = z_d (Eq. 18), V1 of Eq. 16 has V̇1 = −C1 e1² − (C3/C2) sin² e3."""
    rng = np.random.default_rng(2000 + seed)
    c1, c2, c3 = rng.uniform(0.5, 20.0), rng.uniform(0.5, 30.0), rng.uniform(0.1, 3.0)
    gains = Gains(C1=c1, C2=c2, C3=c3, Q=(15.0, 20.0), P=(1.5, 1.7), K_v=(1.5, 1.5))
    config = ControllerConfig(gains=gains, model=RobotParameters(**TABLE_1))
    e1, e2 = rng.uniform(-1.0, 1.0, 2)
    e3 = rng.uniform(-3.0, 3.0)
    v_r, omega_r = rng.uniform(0.0, 0.5), rng.uniform(-0.5, 0.5)
    # A robot pose whose errors to the reference are (e1, e2, e3).
    x, y, phi = rng.uniform(-2.0, 2.0), rng.uniform(-2.0, 2.0), rng.uniform(-3.0, 3.0)
    x_r = x + math.cos(phi) * e1 - math.sin(phi) * e2
    y_r = y + math.sin(phi) * e1 + math.cos(phi) * e2
    out = control_step(ControllerState(), config, 0.0, Measurement(x, y, phi, 0.0, 0.0),
                       ReferencePoint(x_r, y_r, phi + e3, v_r, omega_r))
    np.testing.assert_allclose([out.e1, out.e2, out.e3], [e1, e2, e3], rtol=1e-9, atol=1e-12)
    de1, de2, de3 = tracking_error_rate(e1, e2, e3, out.v_d, out.omega_d, v_r, omega_r)
    v1_dot = e1 * de1 + e2 * de2 + math.sin(e3) * de3 / c2
    expected = -c1 * e1 ** 2 - c3 / c2 * math.sin(e3) ** 2
    np.testing.assert_allclose(v1_dot, expected, rtol=1e-10, atol=1e-12)
    assert v1_dot <= 1e-12


# --- the RK4 plant ----------------------------------------------------------------------------

def generic_rk4(state, tau_r, tau_l, t0, step, substeps, c, disturbance, xp):
    """Textbook RK4 on dynamics.state_derivative with the torque held."""
    a = c.A
    base_v, base_w = a[0] * tau_r + a[1] * tau_l, a[2] * tau_r + a[3] * tau_l

    def rate(t, s):
        f1, f2 = disturbance.at(t, xp)
        return state_derivative(s, base_v - f1, base_w - f2, c, xp)

    def shifted(s, k, h):
        return tuple(si + h * ki for si, ki in zip(s, k))

    for i in range(substeps):
        t = t0 + i * step
        k1 = rate(t, state)
        k2 = rate(t + 0.5 * step, shifted(state, k1, 0.5 * step))
        k3 = rate(t + 0.5 * step, shifted(state, k2, 0.5 * step))
        k4 = rate(t + step, shifted(state, k3, step))
        state = tuple(s + step / 6.0 * (p + 2.0 * q + 2.0 * r + w)
                      for s, p, q, r, w in zip(state, k1, k2, k3, k4))
    return state


@pytest.mark.parametrize('disturbance', [Disturbance(), SINUSOID], ids=['none', 'sinusoid'])
def test_rk4_fourth_order_convergence(robot, disturbance):
    """Halving h divides the error over 1 s by 2⁴ = 16 (± 20 %)."""
    c = PlantCoefficients.from_robot(robot)
    h = 0.1

    def final(step):
        return np.array(integrate_hold(START, 20.0, -5.0, 0.0, step, round(1.0 / step), c,
                                       disturbance))

    reference = final(h / 64)
    error_h = np.abs(final(h) - reference).max()
    error_h2 = np.abs(final(h / 2) - reference).max()
    assert error_h > 1e-9  # well above round-off, so the ratio means something
    assert 16.0 * 0.8 <= error_h / error_h2 <= 16.0 * 1.2


@pytest.mark.parametrize('disturbance', [Disturbance(), SINUSOID], ids=['none', 'sinusoid'])
@pytest.mark.parametrize('friction', [0.0, 0.7])
def test_integrate_hold_matches_generic_rk4(robot, disturbance, friction):
    c = PlantCoefficients.from_robot(robot, friction)
    fast = integrate_hold(START, 12.0, -7.0, 0.3, 1e-3, 250, c, disturbance)
    generic = generic_rk4(START, 12.0, -7.0, 0.3, 1e-3, 250, c, disturbance, SCALAR)
    np.testing.assert_allclose(fast, generic, rtol=1e-12, atol=1e-12)


@pytest.mark.parametrize('disturbance', [Disturbance(), SINUSOID], ids=['none', 'sinusoid'])
def test_integrate_hold_numpy_batch_matches_scalar_calls(robot, disturbance):
    rng = np.random.default_rng(7)
    c = PlantCoefficients.from_robot(robot, 0.2)
    states = np.column_stack([rng.uniform(-1.0, 1.0, 5), rng.uniform(-1.0, 1.0, 5),
                              rng.uniform(-3.0, 3.0, 5), rng.uniform(-0.5, 0.5, 5),
                              rng.uniform(-1.0, 1.0, 5), rng.uniform(-5.0, 5.0, 5),
                              rng.uniform(-5.0, 5.0, 5)])
    tau_r, tau_l = rng.uniform(-30.0, 30.0, 5), rng.uniform(-30.0, 30.0, 5)
    batch = integrate_hold(tuple(states.T), tau_r, tau_l, 0.1, 1e-3, 100, c, disturbance, NUMPY)
    batch = np.array(batch)
    assert batch.shape == (7, 5)
    for k in range(5):
        single = integrate_hold(tuple(float(s) for s in states[k]), float(tau_r[k]),
                                float(tau_l[k]), 0.1, 1e-3, 100, c, disturbance)
        np.testing.assert_allclose(batch[:, k], single, rtol=1e-12, atol=1e-12)
        generic = generic_rk4(tuple(float(s) for s in states[k]), float(tau_r[k]),
                              float(tau_l[k]), 0.1, 1e-3, 100, c, disturbance, SCALAR)
        np.testing.assert_allclose(batch[:, k], generic, rtol=1e-12, atol=1e-12)


class BatchRobot:
    """RobotParameters' fields with array values (RobotParameters validates scalars only).

    ``mass`` and ``inertia`` are RobotParameters' own formulas.
    """

    mass = property(RobotParameters.mass.fget)
    inertia = property(RobotParameters.inertia.fget)

    def __init__(self, **values):
        self.__dict__.update(values)


def test_integrate_hold_batch_of_robots():
    """Coefficients built from array-valued parameters serve a batch of different robots.

    That is the dynamics module's promise: operators only.
    """
    m_c = np.array([20.0, 32.67, 45.0])
    c = PlantCoefficients.from_robot(BatchRobot(**{**TABLE_1, 'm_c': m_c}))
    batch = np.array(integrate_hold(tuple(np.full(3, s) for s in START), 10.0, 4.0, 0.0, 1e-3,
                                    100, c, SINUSOID, NUMPY))
    for k, mass in enumerate(m_c):
        single = PlantCoefficients.from_robot(RobotParameters(**{**TABLE_1, 'm_c': mass}))
        np.testing.assert_allclose(batch[:, k],
                                   integrate_hold(START, 10.0, 4.0, 0.0, 1e-3, 100, single,
                                                  SINUSOID),
                                   rtol=1e-12, atol=1e-12)


# --- energy and friction ----------------------------------------------------------------------

def kinetic_energy(robot: RobotParameters, state) -> float:
    z = np.array(state[3:5])
    return 0.5 * z @ body_inertia(robot) @ z


def test_zero_torque_frictionless_conserves_energy(robot):
    c = PlantCoefficients.from_robot(robot)
    end = integrate_hold(START, 0.0, 0.0, 0.0, 1e-3, 2000, c, Disturbance())
    np.testing.assert_allclose(kinetic_energy(robot, end), kinetic_energy(robot, START),
                               rtol=1e-9)


def test_viscous_friction_decelerates(robot):
    plant = Plant(PlantConfig(robot=robot, initial_pose=Pose2D(0.0, 0.0, 0.0),
                              wheel_friction=0.5))
    plant.state = (0.0, 0.0, 0.0, 0.4, 0.6, 0.0, 0.0)
    energies = [kinetic_energy(robot, plant.state)]
    for _ in range(20):
        plant.advance(0.0, 0.0, 100_000_000)
        energies.append(kinetic_energy(robot, plant.state))
    assert np.all(np.diff(energies) < 0.0)
    assert energies[-1] < 0.5 * energies[0]
    assert 0.0 < plant.state[3] < 0.4
    assert 0.0 < plant.state[4] < 0.6


def test_viscous_friction_straight_line_decay(robot):
    """With ω = 0 and τ = 0: v̇ = −(2 c_f / r²) / (m + 2 I_w / r²) v, an exponential."""
    friction = 0.8
    c = PlantCoefficients.from_robot(robot, friction)
    state = (0.0, 0.0, 0.0, 0.5, 0.0, 0.0, 0.0)
    end = integrate_hold(state, 0.0, 0.0, 0.0, 1e-3, 2000, c, Disturbance())
    rate = 2.0 * friction / robot.r ** 2 / body_inertia(robot)[0, 0]
    np.testing.assert_allclose(end[3], 0.5 * math.exp(-rate * 2.0), rtol=1e-9)
    np.testing.assert_allclose(end[4], 0.0, atol=1e-15)
    np.testing.assert_allclose(end[0], 0.5 / rate * (1.0 - math.exp(-rate * 2.0)), rtol=1e-9)
    np.testing.assert_allclose(end[5:], end[0] / robot.r, rtol=1e-9)
