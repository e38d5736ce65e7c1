# Copyright 2026 twmr developers
# Licensed under the Apache License, Version 2.0 (see LICENSE).
"""The single run's math in its compiled uses, held together.

``integrator.rk4_hold``: Python floats (the single run) against numba's compiled lane loop
(``twmr_sim.batch.kernels``, bit for bit) and against numpy arrays (``integrate_hold(...,
xp=NUMPY)``, to 1e-12), for every disturbance kind, with and without wheel friction; its
disturbance against ``Disturbance.at`` through a textbook RK4. The chunk kernel (controller,
metrics and plant compiled into one loop) against ``run_offline``, sample by sample and bit
for bit, for every law, switching function, limit and disturbance kind; threads and slices
change no bit. The kernels' loading rules (numba missing or disabled, no writable cache
folder, cache names).
"""
from __future__ import annotations

import math
import sys

import numpy as np
import pytest

from twmr_control.core import controller
from twmr_control.core.array_math import NUMPY, SCALAR
from twmr_control.core.robot import RobotParameters
from twmr_sim.batch import kernels
from twmr_sim.batch.compiled import fault_streams, pack_chunk, pack_faults, simulate_compiled
from twmr_sim.batch.engine import (
    compiled_fits,
    needs_single_run,
    plant_steps,
    run_batch,
    run_single,
)
from twmr_sim.batch.plant import plant_hold
from twmr_sim.offline.runner import run_offline
from twmr_sim.offline.scenario import Scenario
from twmr_sim.offline.timeseries import TIMESERIES_COLUMNS
from twmr_sim.plant import integrator
from twmr_sim.plant.disturbance import Disturbance, KINDS
from twmr_sim.plant.dynamics import PlantCoefficients, state_derivative
from twmr_sim.plant.integrator import integrate_hold
from twmr_sim.plant.odometry import OdometryChannel, OdometryFaults

LANES = 12
HOLDS = 6          # control periods of 10 RK4 steps of 1 ms
STEP, SUBSTEPS = 1e-3, 10
TABLE_1 = dict(b=0.39, r=0.16, d=0.45, l=1.2, m_c=32.67, m_w=2.75, I_c=17.85, I_w=0.0135,
               I_m=0.0068)


def random_lanes(kind: str, friction: float, seed: int = 5):
    """Per-lane states, torques, plants and disturbances of ``kind``.

    Magnitudes are those of the paper's robot; step times fall inside the simulated window so
    the step switches on.
    """
    rng = np.random.default_rng(seed)
    t0 = 37.0
    states = np.stack([rng.uniform(-2.0, 2.0, LANES), rng.uniform(-2.0, 2.0, LANES),
                       rng.uniform(-4.0, 4.0, LANES), rng.uniform(-0.4, 0.4, LANES),
                       rng.uniform(-1.0, 1.0, LANES), rng.uniform(-9.0, 9.0, LANES),
                       rng.uniform(-9.0, 9.0, LANES)])
    torques = rng.uniform(-40.0, 40.0, (HOLDS, 2, LANES))
    def draw(low, high, size=None):  # Python floats, as a parsed scenario holds them
        drawn = rng.uniform(low, high, size)
        return tuple(drawn.tolist()) if size else float(drawn)

    plants = [PlantCoefficients.from_robot(
        RobotParameters(**{**TABLE_1, 'm_c': draw(28.0, 38.0), 'I_c': draw(15.0, 21.0),
                           'd': draw(0.3, 0.6)}),
        friction * draw(0.5, 1.5)) for _ in range(LANES)]
    disturbances = [Disturbance(
        kind=kind, offset=draw(-0.5, 0.5, 2), amplitude=draw(0.0, 0.8, 2),
        frequency_hz=draw(0.05, 3.0), phase_rad=draw(0.0, 2.0 * math.pi),
        step=draw(-1.0, 1.0, 2), step_time_s=t0 + draw(0.0, HOLDS * SUBSTEPS * STEP))
        for _ in range(LANES)]
    return t0, states, torques, plants, disturbances


def float_path(t0, states, torques, plants, disturbances):
    """Each lane alone through ``integrate_hold`` on Python floats, as ``Plant.advance``."""
    ends = []
    for lane in range(LANES):
        state = tuple(float(value) for value in states[:, lane])
        for hold in range(HOLDS):
            state = integrate_hold(state, float(torques[hold, 0, lane]),
                                   float(torques[hold, 1, lane]), t0 + hold * SUBSTEPS * STEP,
                                   STEP, SUBSTEPS, plants[lane], disturbances[lane])
        ends.append(state)
    return np.array(ends).T


def stacked(plants, disturbances):
    """The lanes' coefficients and disturbances with one (LANES,) array per number."""
    def column(values):
        return np.array(values, dtype=float)

    coefficients = PlantCoefficients(
        *(tuple(column(entries) for entries in zip(*(p[i] for p in plants))) for i in range(3)),
        column([p.b for p in plants]), column([p.r for p in plants]))
    first = disturbances[0]
    disturbance = Disturbance(
        kind=first.kind,
        offset=tuple(column(pair) for pair in zip(*(d.offset for d in disturbances))),
        amplitude=tuple(column(pair) for pair in zip(*(d.amplitude for d in disturbances))),
        frequency_hz=column([d.frequency_hz for d in disturbances]),
        phase_rad=column([d.phase_rad for d in disturbances]),
        step=tuple(column(pair) for pair in zip(*(d.step for d in disturbances))),
        step_time_s=column([d.step_time_s for d in disturbances]))
    return coefficients, disturbance


def require(load):
    """The kernel ``load()`` gives, for the three kernel fixtures.

    Skips only where numba is absent or disabled on purpose (``make venv`` installs the
    ``fast`` extra, so ``make test`` runs these tests).
    """
    pytest.importorskip('numba')
    kernel = load()
    if kernel is None:
        pytest.skip('the compiled kernel is disabled here (TWMR_NUMBA=0 or NUMBA_DISABLE_JIT)')
    return kernel


@pytest.fixture(scope='module')
def compiled():
    return require(kernels.batch_hold)


@pytest.mark.parametrize('friction', [0.0, 0.6])
@pytest.mark.parametrize('kind', KINDS)
def test_compiled_lanes_equal_the_float_path_bit_for_bit(compiled, kind, friction):
    t0, states, torques, plants, disturbances = random_lanes(kind, friction)
    expected = float_path(t0, states, torques, plants, disturbances)
    coefficients, disturbance = stacked(plants, disturbances)
    advance = plant_hold(coefficients, disturbance, STEP, SUBSTEPS)
    state = states.copy()
    for hold in range(HOLDS):
        advance(state, torques[hold, 0], torques[hold, 1], t0 + hold * SUBSTEPS * STEP)
    assert np.array_equal(state, expected), np.abs(state - expected).max()
    assert np.all(np.isfinite(state)) and not np.array_equal(state, states)


@pytest.mark.parametrize('friction', [0.0, 0.6])
@pytest.mark.parametrize('kind', KINDS)
def test_numpy_path_matches_the_float_path(kind, friction):
    t0, states, torques, plants, disturbances = random_lanes(kind, friction, seed=8)
    expected = float_path(t0, states, torques, plants, disturbances)
    coefficients, disturbance = stacked(plants, disturbances)
    state = tuple(states)
    for hold in range(HOLDS):
        state = integrate_hold(state, torques[hold, 0], torques[hold, 1],
                               t0 + hold * SUBSTEPS * STEP, STEP, SUBSTEPS, coefficients,
                               disturbance, NUMPY)
    np.testing.assert_allclose(np.array(state), expected, rtol=1e-12, atol=1e-12)


def textbook_rk4(state, tau_r, tau_l, t0, step, substeps, c, disturbance):
    """RK4 on ``dynamics.state_derivative`` with f(t) from ``Disturbance.at``."""
    a = c.A
    base_v, base_w = a[0] * tau_r + a[1] * tau_l, a[2] * tau_r + a[3] * tau_l

    def rate(t, s):
        f1, f2 = disturbance.at(t, SCALAR)
        return state_derivative(s, base_v - f1, base_w - f2, c, SCALAR)

    for i in range(substeps):
        t = t0 + i * step
        k1 = rate(t, state)
        k2 = rate(t + 0.5 * step, tuple(s + 0.5 * step * k for s, k in zip(state, k1)))
        k3 = rate(t + 0.5 * step, tuple(s + 0.5 * step * k for s, k in zip(state, k2)))
        k4 = rate(t + step, tuple(s + step * k for s, k in zip(state, k3)))
        state = tuple(s + step / 6.0 * (p + 2.0 * q + 2.0 * r + w)
                      for s, p, q, r, w in zip(state, k1, k2, k3, k4))
    return state


@pytest.mark.parametrize('kind', KINDS)
def test_rk4_hold_disturbance_is_disturbance_at(kind):
    """rk4_hold's f(t) is Disturbance.at at the RK4 stage times.

    rk4_hold evaluates f(t) its own way (a rotated sinusoid, integer kind codes); the check
    runs over a hold long enough to see it.
    """
    t0, states, _, plants, disturbances = random_lanes(kind, 0.3, seed=13)
    for lane in range(3):
        state = tuple(float(value) for value in states[:, lane])
        disturbance = disturbances[lane]._replace(step_time_s=t0 + 0.1234)
        fast = integrate_hold(state, 12.0, -7.0, t0, STEP, 400, plants[lane], disturbance)
        reference = textbook_rk4(state, 12.0, -7.0, t0, STEP, 400, plants[lane], disturbance)
        np.testing.assert_allclose(fast, reference, rtol=1e-12, atol=1e-12)


def test_disturbance_codes_cover_every_kind():
    assert sorted(integrator.DISTURBANCE_CODES) == sorted(KINDS)
    assert len(set(integrator.DISTURBANCE_CODES.values())) == len(KINDS)


# --- loading -----------------------------------------------------------------------------

@pytest.fixture
def fresh_loader(monkeypatch):
    """``kernels.batch_hold`` as in a new process (restored afterwards)."""
    monkeypatch.setattr(kernels, '_loaded', False)
    monkeypatch.setattr(kernels, '_kernel', None)
    monkeypatch.setattr(kernels, '_rk4_hold', kernels._rk4_hold)


def test_without_numba_the_batch_keeps_the_numpy_plant(fresh_loader, monkeypatch):
    monkeypatch.setitem(sys.modules, 'numba', None)   # as if not installed
    assert kernels.batch_hold() is None


def test_twmr_numba_0_disables_the_kernel(fresh_loader, monkeypatch):
    monkeypatch.setenv('TWMR_NUMBA', '0')
    assert kernels.batch_hold() is None


def test_cache_is_named_after_plant_source(compiled):
    """The lane loop's cache entry's name carries a digest of integrator.py.

    Numba does not see edits of integrator.py in the lane loop's cache (kernels.py docstring).
    """
    digest = kernels._source_digest(integrator.__file__)
    assert digest and compiled.py_func.__qualname__ == f'hold_lanes_{digest}'
    assert kernels._source_digest('/nonexistent/plant.py') is None


def square(value):
    return value * value


def test_no_writable_cache_folder_compiles_without_cache(monkeypatch):
    numba = pytest.importorskip('numba')
    from numba.core import caching
    monkeypatch.setattr(caching.CacheImpl, '_locator_classes', [])   # nowhere to write
    monkeypatch.setattr(numba.config, 'CACHE_LOCATOR_CLASSES', '', raising=False)
    with pytest.warns(RuntimeWarning, match='no writable cache folder.*NUMBA_CACHE_DIR'):
        compiled_square = kernels._jit(numba, square)
    assert compiled_square(3.0) == 9.0


# --- the chunk kernel: controller, metrics and plant of a chunk in one compiled loop ------

STRUCTURES = [
    [],                                                    # the paper: ISMC, sign
    ['controller_node.switching=tanh'],
    ['controller_node.switching=sat'],
    ['controller_node.torque_limit_nm=30.0', 'plant_node.torque_limit_nm=25.0'],
    ['controller_node.law=computed_torque', 'plant_node.wheel_friction=0.05'],
    ['controller_node.law=computed_torque_high_gain'],
    ['plant_node.disturbance.kind=constant', 'plant_node.disturbance.offset=[0.2, -0.1]'],
    ['plant_node.disturbance.kind=sinusoid', 'plant_node.disturbance.offset=[0.1, 0.0]',
     'plant_node.disturbance.amplitude=[0.4, 0.3]', 'plant_node.disturbance.frequency_hz=0.7',
     'plant_node.disturbance.phase_rad=1.0'],
    ['plant_node.disturbance.kind=step', 'plant_node.disturbance.step=[0.3, -0.2]',
     'plant_node.disturbance.step_time_s=1.005'],
]
# a second variant of each structure in the same chunk: other robot, gains and start
OTHER = ['plant_node.robot.m_c=35.0', 'controller_node.model_scale.I_c=1.1',
         'controller_node.gains.C1=8.0', 'controller_node.gains.Q=[12.0, 25.0]',
         'plant_node.initial_pose.phi_deg=50.0']


@pytest.fixture(scope='module')
def chunk_kernel():
    return require(kernels.chunk_kernel)


@pytest.mark.parametrize('overrides', STRUCTURES)
def test_chunk_kernel_follows_each_single_run_bit_for_bit(chunk_kernel, overrides):
    """Sample by sample, each variant's state equals its run_offline row to the last bit."""
    scenarios = [Scenario.load(overrides=overrides + extra, duration_s=3.0)
                 for extra in ([], OTHER)]
    singles = [run_offline(scenario).timeseries for scenario in scenarios]
    columns = [TIMESERIES_COLUMNS.index(name) for name in ('x', 'y', 'phi', 'v', 'omega')]
    chunk = pack_chunk(scenarios, *plant_steps(scenarios[0]))
    for k in range(chunk.last + 1):
        for lane, single in enumerate(singles):
            assert np.array_equal(chunk.plant_state[:5, lane], single[k, columns]), (k, lane)
        chunk_kernel(k, k + 1, *chunk)
    assert np.all(chunk.failure == -1)
    assert not np.array_equal(singles[0][-1], singles[1][-1])


def test_parallel_kernel_and_slices_change_no_bit(chunk_kernel, monkeypatch):
    scenarios = [Scenario.load(overrides=[f'controller_node.gains.C1={c1}',
                                          f'plant_node.initial_pose.phi_deg={4 * c1}'],
                               duration_s=11.0) for c1 in (6.0, 9.0, 12.0, 15.0, 18.0)]
    steps = plant_steps(scenarios[0])
    serial = simulate_compiled(chunk_kernel, scenarios, *steps)
    monkeypatch.setattr('twmr_sim.batch.compiled.SLICE_STEPS', 7)
    parallel = simulate_compiled(kernels.chunk_kernel(parallel=True), scenarios, *steps)
    assert np.array_equal(serial[0], parallel[0]) and serial[2] == parallel[2]
    assert all(m['error_rms_mm'] is not None for m in serial[2])


def test_control_step_copy_compares_codes():
    assert kernels._coded_names() == {'ISMC': 0, 'COMPUTED_TORQUE': 1, 'SIGN': 0, 'SAT': 1}
    assert [kernels.STRUCTURE_CODES[name] for name in controller.LAWS] == [0, 1, 2]
    assert [kernels.STRUCTURE_CODES[name] for name in controller.SWITCHING] == [0, 1, 2]


def test_a_literal_law_name_in_control_step_is_refused(monkeypatch):
    def control_step(state, config, t, measured, reference, xp):
        return config.law == 'ismc'

    monkeypatch.setattr(controller, 'control_step', control_step)
    with pytest.raises(RuntimeError, match='literal.*ismc.*module constants'):
        kernels._coded_names()


def test_chunk_kernel_cache_is_named_after_its_sources(chunk_kernel):
    digest = kernels.kernel_digest()
    assert digest and chunk_kernel.py_func.__qualname__ == f'simulate_lanes_serial_{digest}'
    assert digest == kernels._sources_digest(
        [module.__file__ for module in kernels.KERNEL_SOURCES] + [kernels.__file__])
    assert kernels._sources_digest([integrator.__file__, '/nonexistent/plant.py']) is None


def test_without_numba_there_is_no_chunk_kernel(fresh_loader, monkeypatch):
    monkeypatch.setitem(sys.modules, 'numba', None)
    monkeypatch.setattr(kernels, '_chunk_kernels', {})
    assert kernels.chunk_kernel() is None


# (overrides, the second variant's, whether the first's watchdog times out)
FAULTS = [
    (['plant_node.odom_noise.position_m=0.002', 'plant_node.odom_noise.heading_rad=0.003',
      'plant_node.odom_noise.wheel_speed_rad_s=0.05'], ['plant_node.seed=4'], False),
    (['plant_node.odom_latency_s=0.02', 'plant_node.odom_dropout=0.4',
      'plant_node.command_timeout_s=0.03'], ['plant_node.odom_latency_s=0.05'], True),  # brake
    (['plant_node.odom_dropout=0.5', 'plant_node.command_timeout_s=0.02',
      'plant_node.timeout_action=zero', 'plant_node.torque_limit_nm=40.0'],
     ['plant_node.seed=7', 'plant_node.command_timeout_s=0.05'], True),
    (['plant_node.odom_dropout=0.6', 'plant_node.command_timeout_s=0.02',
      'plant_node.brake_torque_nm=5.0', 'plant_node.disturbance.kind=sinusoid',
      'plant_node.disturbance.amplitude=[0.4, 0.3]', 'plant_node.disturbance.frequency_hz=0.7'],
     ['plant_node.command_timeout_s=0.0', 'plant_node.seed=2'], True),  # the second: no timeout
]


@pytest.fixture(scope='module')
def fault_kernel():
    return require(lambda: kernels.chunk_kernel(faults=True))


@pytest.mark.parametrize('overrides, second, times_out', FAULTS)
def test_fault_kernel_follows_each_faulty_single_run_bit_for_bit(fault_kernel, overrides,
                                                                   second, times_out):
    """Noisy, late, lost odometry and the watchdog: each state equals run_offline's."""
    scenarios = [Scenario.load(overrides=overrides + extra, duration_s=3.0)
                 for extra in ([], OTHER + second)]
    singles = [run_offline(scenario) for scenario in scenarios]
    columns = [TIMESERIES_COLUMNS.index(name) for name in ('x', 'y', 'phi', 'v', 'omega')]
    chunk = pack_chunk(scenarios, *plant_steps(scenarios[0]))
    faults = pack_faults(scenarios, scenarios[0].plant.step_ns)
    for k in range(chunk.last + 1):
        for lane, single in enumerate(singles):
            assert np.array_equal(chunk.plant_state[:5, lane],
                                  single.timeseries[k, columns]), (k, lane)
        fault_kernel(k, k + 1, chunk.last, faults.period_ns, faults.step_ns, *chunk[1:],
                     *faults[2:-1])
    assert np.all(chunk.failure == -1)
    for lane, single in enumerate(singles):
        counts = single.faults
        assert faults.counts[:, lane].tolist() == [
            counts['odometry_published'], counts['odometry_dropped'],
            counts['command_timeout_periods']]
    assert (singles[0].faults['command_timeout_periods'] > 0) == times_out


def test_fault_streams_are_the_channels_draws():
    channel = OdometryChannel(OdometryFaults(position_sigma_m=1.0, heading_sigma_rad=1.0,
                                             seed=11), 10_000_000, RobotParameters(**TABLE_1))
    (stream,) = fault_streams([11], 5)
    for k in range(5):
        stamp, measured = channel.measure(k * 10_000_000, (0.0,) * 7)
        assert list(measured[:3]) == list(stream[k, 1:4])


def test_a_faulty_variant_that_blows_up_fails_alone(fault_kernel):
    noisy = ['plant_node.odom_noise.position_m=0.001']
    scenarios = [Scenario.load(overrides=noisy + extra, duration_s=3.0)
                 for extra in (['controller_node.gains.Q=[500.0, 500.0]'], [])]
    blown, fine = run_batch(scenarios)
    assert not blown.ok and blown.failure.startswith('non-finite') and blown.failed_at_s < 2.0
    assert fine == run_batch(scenarios[1:])[0] and fine.ok


def test_accelerations_and_a_resting_reference_leave_the_compiled_kernel():
    paper = Scenario.load(None, [], 12.0)
    eight = Scenario.load(None, [], 12.0, scenario='figure_eight_1p0')
    resting = Scenario.load(None, ['controller_node.accel_feedforward=false'],
                            eight.trajectory.duration + 2.0, scenario='figure_eight_1p0')
    assert compiled_fits(paper)
    assert not compiled_fits(eight)        # its accelerations are fed forward
    assert not compiled_fits(resting)      # time to goal within the run
    [outcome] = run_batch([resting])
    assert outcome.metrics is not None and outcome.metrics['time_to_goal_s'] is not None
    assert outcome.metrics['time_to_goal_s'] == run_single(resting).metrics['time_to_goal_s']


def test_velocity_input_variants_run_alone():
    scenario = Scenario.load(None, [], 5.0, scenario='velocity_interface')
    assert needs_single_run(scenario) and not needs_single_run(Scenario.load(None, [], 5.0))
    assert run_batch([scenario]) == [run_single(scenario)]
