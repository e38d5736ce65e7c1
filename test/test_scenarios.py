# Copyright 2026 twmr developers
# Licensed under the Apache License, Version 2.0 (see LICENSE).
"""Named scenarios, odometry faults and the command watchdog, on real offline runs.

Each scenario file in config/scenarios says what it shows; the tests below check it.
"""
from __future__ import annotations

import math
from typing import Callable, Dict, Tuple

import numpy as np
import pytest

from twmr_control.core.controller import control_step, ControllerState, Measurement
from twmr_control.core.dynamics import inertia_matrix, wheel_map
from twmr_control.core.errors import ConfigFileError, ParameterError
from twmr_sim.cli import main as cli
from twmr_sim.offline.runner import run_offline, RunResult
from twmr_sim.offline.scenario import available_scenarios, Scenario, scenario_dir
from twmr_sim.plant.odometry import (
    odometry_faults_from_parameters,
    OdometryChannel,
    OdometryFaults,
)
from twmr_sim.plant.simulator import Plant
from twmr_sim.plant.watchdog import CommandWatchdog, WatchdogConfig

SCENARIOS = ('nominal', 'smooth', 'disturbance_constant', 'disturbance_sinusoid',
             'disturbance_beyond_bound', 'mismatch', 'torque_limit', 'odom_noise',
             'odom_latency_dropout')

Runner = Callable[..., RunResult]


@pytest.fixture(scope='module')
def run() -> Runner:
    """``run(scenario, *overrides, duration=None)``: an offline run, each done once."""
    cache: Dict[Tuple, RunResult] = {}

    def runner(scenario: str, *overrides: str, duration: float = None) -> RunResult:
        key = (scenario, overrides, duration)
        if key not in cache:
            cache[key] = run_offline(Scenario.load(overrides=list(overrides),
                                                   duration_s=duration, scenario=scenario))
        return cache[key]
    return runner


# --- the scenario files -----------------------------------------------------------------

def test_every_scenario_is_there_and_says_what_it_shows():
    assert set(SCENARIOS) <= set(available_scenarios())
    for name in SCENARIOS:
        text = (scenario_dir() / f'{name}.yaml').read_text()
        assert text.startswith(f'# {name}:'), name
        Scenario.load(scenario=name)  # and every one is a valid layer over the paper


def test_unknown_scenario_names_the_available_ones():
    with pytest.raises(ParameterError, match=r"'no_such'.*available: .*disturbance_constant"):
        Scenario.load(scenario='no_such')


def test_missing_scenario_file_is_a_config_error(tmp_path):
    with pytest.raises(ConfigFileError, match='cannot read'):
        Scenario.load(scenario=str(tmp_path / 'absent.yaml'))


def test_scenario_file_is_layered_over_the_paper_and_set_goes_on_top(tmp_path):
    layer = tmp_path / 'mine.yaml'
    layer.write_text('plant_node:\n  ros__parameters:\n    torque_limit_nm: 7.0\n')
    scenario = Scenario.load(scenario=str(layer))
    assert scenario.plant.torque_limit_nm == 7.0
    assert scenario.controller.gains.Q == (15.0, 20.0)  # everything else from the paper
    scenario = Scenario.load(scenario='torque_limit',
                             overrides=['plant_node.torque_limit_nm=30.0'])
    assert (scenario.plant.torque_limit_nm, scenario.controller.torque_limit_nm) == (30.0, 20.0)


def test_scenario_carries_faults_and_watchdog():
    scenario = Scenario.load(scenario='odom_latency_dropout')
    assert scenario.odometry == OdometryFaults(latency_s=0.02, dropout=0.1, seed=2)
    assert scenario.watchdog == WatchdogConfig(0.5, 'brake', 20.0)
    assert not Scenario.load().odometry.active


@pytest.mark.parametrize('override, match', [
    ('plant_node.command_timeout_s=0.004', r'plant_node\.command_timeout_s: .*one control'),
    ('plant_node.timeout_action=coast', r'plant_node\.timeout_action: expected one of'),
    ('plant_node.brake_torque_nm=0.0', r'plant_node\.brake_torque_nm: expected a value > 0'),
    ('plant_node.odom_dropout=1.5', r'plant_node\.odom_dropout: expected a value <= 1'),
    ('plant_node.odom_noise.position_m=-1.0', r'plant_node\.odom_noise\.position_m'),
    ('plant_node.odom_noise.velocity=1.0',
     r'plant_node: expected .*, got unknown parameter\(s\) odom_noise\.velocity'),
    ('plant_node.seed=1.5', r'plant_node\.seed: expected an integer'),
    ('plant_node.odom_latency_s=.nan', r'plant_node\.odom_latency_s: expected a finite'),
])
def test_bad_fault_and_watchdog_parameters_are_named(override, match):
    with pytest.raises(ParameterError, match=match):
        Scenario.load(overrides=[override])


def test_cli_run_scenario(tmp_path, capsys):
    out = tmp_path / 'run'
    assert cli.main(['run', '--offline', '--scenario', 'odom_noise', '--duration', '2',
                     '--out', str(out)]) == 0
    assert (out / 'metrics.json').is_file() and (out / 'timeseries.csv').is_file()
    assert 'odometry: 0 samples dropped' in capsys.readouterr().out
    assert cli.main(['run', '--offline', '--scenario', 'nope', '--out', str(out)]) == 2
    assert 'available: disturbance_beyond_bound' in capsys.readouterr().err


# --- what the scenarios show ------------------------------------------------------------

def test_constant_disturbance_ismc_rejects_it_computed_torque_drifts(run):
    ismc = run('disturbance_constant').metrics()
    baseline = run('disturbance_constant', 'controller_node.law=computed_torque').metrics()
    assert ismc['error_rms_mm'] <= 0.2
    assert baseline['error_max_mm'] > 100.0 or baseline['error_rms_mm'] > 100.0


def test_beyond_bound_sliding_mode_is_lost_where_the_theory_says(run):
    """|f| > P: S leaves 0 and settles at (|f| − P)/Q (disturbance_beyond_bound.yaml).

    For a constant f the integral inside S still absorbs it, so tracking survives.
    """
    result = run('disturbance_beyond_bound', duration=60.0)
    steady = result.column('t') > 10.0
    s1, s2 = result.column('s1')[steady], result.column('s2')[steady]
    assert np.median(s1) == pytest.approx((2.5 - 1.5) / 15.0, rel=1e-3)
    assert np.median(s2) == pytest.approx((2.5 - 1.7) / 20.0, rel=1e-3)
    assert (s1 > 0.0).all()  # no more switching through S = 0: the sliding mode is gone
    assert result.metrics()['error_rms_mm'] < 1.0


@pytest.mark.parametrize('mass_scale, inertia_scale',
                         [(1.3, 0.7), (0.7, 1.3), (1.3, 1.3), (0.7, 0.7)])
def test_model_mismatch_30_percent_still_settles(run, mass_scale, inertia_scale):
    """Controller model m_c, I_c off by ±30 % (both signs; mismatch.yaml is 1.3, 0.7)."""
    metrics = run('mismatch', f'controller_node.model_scale='
                  f'{{m_c: {mass_scale}, I_c: {inertia_scale}}}').metrics()
    assert metrics['settling_time_s']['1cm_1deg'] <= 5.0


def test_torque_limit_keeps_tracking(run):
    result = run('torque_limit')
    metrics = result.metrics()
    assert metrics['error_rms_mm'] <= 0.5
    assert max(metrics['torque_peak_nm']) <= 20.0


def _instrumented_run(controller_limit: float, duration: float = 20.0) -> Dict[str, np.ndarray]:
    """The runner's loop, recording the controller's integral and both saturation flags."""
    scenario = Scenario.load(scenario='torque_limit', duration_s=duration,
                             overrides=[f'controller_node.torque_limit_nm={controller_limit}'])
    plant, state = Plant(scenario.plant), ControllerState()
    limit = scenario.plant.torque_limit_nm
    rows = []
    for _ in range(scenario.steps + 1):
        t = plant.t
        output = control_step(state, scenario.controller, t, Measurement(*plant.state[:5]),
                              scenario.trajectory.sample(t))
        plant_saturated = max(abs(output.tau_r), abs(output.tau_l)) >= limit
        rows.append((t, state.integral1, state.integral2, output.s1, output.s2,
                     plant_saturated))
        plant.advance(output.tau_r, output.tau_l, scenario.control_period_ns)
    table = np.array(rows, dtype=float)
    return {'t': table[:, 0], 'I': table[:, 1:3], 'S': table[:, 3:5],
            'saturated': table[:, 5] > 0, 'Q': np.array(scenario.controller.gains.Q)}


def test_anti_windup_bounds_the_integral():
    """Conditional integration (controller.py) against a controller unaware of the limit.

    Bound: while saturated, |I_i| may not grow, so it keeps its value at saturation onset
    (0 here: the robot starts in saturation). When saturation ends at t_e the sliding
    dynamics Ṡ = −Q S − P sign S make |S_i| ≤ |S_i(t_e)| e^{−Q_i (t − t_e)}, and
    İ = e_v = S − K_v I gives |I_i| ≤ |I_i(onset)| + |S_i(t_e)| / Q_i.
    """
    aware, unaware = _instrumented_run(20.0), _instrumented_run(0.0)
    for run_ in (aware, unaware):
        assert run_['saturated'][0]  # the start-up demand (≈ 92 N·m) exceeds 20 N·m
    first_exit = int(np.argmin(aware['saturated']))
    assert 0.05 < aware['t'][first_exit] < 0.5
    onset = np.abs(aware['I'][0])
    bound = onset + np.abs(aware['S'][first_exit]) / aware['Q']
    peak_aware = np.abs(aware['I']).max(axis=0)
    peak_unaware = np.abs(unaware['I']).max(axis=0)
    assert (peak_aware <= bound).all()
    assert (peak_unaware > bound).all()  # without anti-windup the bound does not hold
    assert (peak_unaware > 5.0 * peak_aware).all()
    # the mechanism, step by step: after a saturated step no channel grows in magnitude
    after = np.flatnonzero(aware['saturated'][:-1]) + 1
    assert after.size > 0
    assert (np.abs(aware['I'][after]) <= np.abs(aware['I'][after - 1]) + 1e-15).all()
    after = np.flatnonzero(unaware['saturated'][:-1]) + 1
    assert (np.abs(unaware['I'][after]) > np.abs(unaware['I'][after - 1])).any()


def test_smooth_removes_the_chatter(run):
    smooth, sign = run('smooth').metrics(), run('nominal').metrics()
    assert smooth['v_std_mm_s'] <= 0.5
    for wheel in range(2):
        assert 100.0 * smooth['torque_tv_nm_s'][wheel] <= sign['torque_tv_nm_s'][wheel]
    assert smooth['error_rms_mm'] <= 0.2


def test_nominal_scenario_is_the_paper_run(run):
    np.testing.assert_array_equal(run('nominal', duration=20.0).timeseries,
                                  run_offline(Scenario.load(duration_s=20.0)).timeseries)


# --- faulty odometry in the runner ------------------------------------------------------

@pytest.mark.parametrize('name', ['odom_noise', 'odom_latency_dropout'])
def test_faulty_odometry_run_completes_on_ground_truth(run, name):
    result = run(name)
    metrics = result.metrics()
    assert np.isfinite(result.column('tau_r')).all() and np.isfinite(result.column('tau_l')).all()
    assert set(metrics) == set(run('nominal', duration=20.0).metrics()) | {'faults'}
    assert metrics['settling_time_s']['1cm_1deg'] <= 5.0
    assert metrics['error_rms_mm'] < 5.0
    # rows hold the true state and the torque in force: replaying the torques through a
    # fresh plant gives the recorded states bit for bit (no timeouts here, so τ was held)
    faults = metrics['faults']
    assert faults['command_timeout_periods'] == 0
    scenario = Scenario.load(scenario=name)
    plant = Plant(scenario.plant)
    columns = [result.column(c) for c in ('x', 'y', 'phi', 'v', 'omega', 'tau_r', 'tau_l')]
    for k in range(3000):
        assert plant.state[:5] == tuple(column[k] for column in columns[:5])
        plant.advance(columns[5][k], columns[6][k], scenario.control_period_ns)
    assert faults['controller_steps'] == faults['odometry_published']
    if name == 'odom_latency_dropout':
        assert faults['odometry_latency_s'] == pytest.approx(0.02)
        assert 0.08 < faults['odometry_dropped'] / result.timeseries.shape[0] < 0.12


@pytest.mark.parametrize('name', ['odom_noise', 'odom_latency_dropout'])
def test_faulty_odometry_is_deterministic_for_a_seed(name):
    first, second = (run_offline(Scenario.load(scenario=name, duration_s=30.0))
                     for _ in range(2))
    np.testing.assert_array_equal(first.timeseries, second.timeseries)
    other = run_offline(Scenario.load(scenario=name, duration_s=30.0,
                                      overrides=['plant_node.seed=99']))
    assert not np.array_equal(first.timeseries, other.timeseries, equal_nan=True)


def test_inert_faults_take_the_fault_path_and_reproduce_the_nominal_run():
    """One code path: a fault model that never acts gives the nominal run bit for bit."""
    inert = Scenario.load(overrides=['plant_node.odom_dropout=1e-300'], duration_s=20.0)
    assert inert.odometry.active
    faulty, nominal = run_offline(inert), run_offline(Scenario.load(duration_s=20.0))
    assert faulty.faults['odometry_dropped'] == 0
    np.testing.assert_array_equal(faulty.timeseries, nominal.timeseries)


def test_silent_controller_times_out_in_the_runner():
    scenario = Scenario.load(overrides=['plant_node.odom_dropout=1.0'], duration_s=3.0)
    result = run_offline(scenario)
    faults = result.metrics()['faults']
    assert faults['controller_steps'] == 0 and faults['odometry_published'] == 0
    periods = round(scenario.watchdog.command_timeout_s * 1e9 / scenario.control_period_ns)
    assert faults['command_timeout_periods'] == scenario.steps - periods
    assert np.isnan(result.column('s1')).all()
    assert (result.column('tau_r') == 0.0).all()  # at rest: the brake has nothing to do


# --- the odometry channel ---------------------------------------------------------------

def _robot():
    return Scenario.load().plant.robot


def _states(count: int):
    return [(0.1 * k, -0.2 * k, 0.01 * k, 0.05, 0.02, 0.3 * k, 0.2 * k) for k in range(count)]


def test_channel_without_faults_is_the_truth():
    channel = OdometryChannel(OdometryFaults(), 10_000_000, _robot())
    for k, state in enumerate(_states(5)):
        assert channel.measure(k * 10_000_000, state) == (k * 10_000_000, state)


@pytest.mark.parametrize('latency_s, periods', [(0.02, 2), (0.014, 1), (0.016, 2),
                                                (0.004, 0), (0.3, 30)])
def test_channel_latency_is_rounded_to_whole_periods(latency_s, periods):
    channel = OdometryChannel(OdometryFaults(latency_s=latency_s), 10_000_000, _robot())
    assert channel.latency_periods == periods and channel.latency_ns == periods * 10_000_000
    states = _states(40)
    for k, state in enumerate(states):
        measurement = channel.measure(k * 10_000_000, state)
        if k < periods:
            assert measurement is None
        else:
            assert measurement == ((k - periods) * 10_000_000, states[k - periods])


def test_channel_noise_and_dropout_statistics():
    robot = _robot()
    faults = OdometryFaults(position_sigma_m=0.001, heading_sigma_rad=0.002,
                            wheel_speed_sigma_rad_s=0.02, dropout=0.25, seed=7)
    channel = OdometryChannel(faults, 10_000_000, robot)
    truth = (1.0, 2.0, 0.5, 0.05, 0.1, 0.0, 0.0)
    samples = [channel.measure(k * 10_000_000, truth) for k in range(20_000)]
    kept = np.array([m[1] for m in samples if m is not None]) - np.array(truth)
    assert channel.dropped + channel.published == 20_000
    assert len(kept) == channel.published
    assert 1.0 - len(kept) / 20_000 == pytest.approx(0.25, abs=0.015)
    std = kept.std(axis=0)
    # v = r (n_r + n_l)/2, ω = r (n_r − n_l)/(2b): σ_v = r σ_η/√2, σ_ω = r σ_η/(√2 b)
    expected = [0.001, 0.001, 0.002, robot.r * 0.02 / math.sqrt(2.0),
                robot.r * 0.02 / (math.sqrt(2.0) * robot.b)]
    np.testing.assert_allclose(std[:5], expected, rtol=0.03)
    assert (np.abs(kept.mean(axis=0)[:5]) < 0.04 * np.array(expected)).all()  # ≈ 5 s.e.
    assert (kept[:, 5:] == 0.0).all()  # wheel angles: delayed, not noisy
    # v and ω noise come from the same wheel noises through T⁻¹: T (z̃ − z) is uncorrelated
    wheel_noise = kept[:, 3:5] @ wheel_map(robot).T
    assert abs(np.corrcoef(wheel_noise.T)[0, 1]) < 0.03


def test_channel_reset_replays_the_stream():
    channel = OdometryChannel(OdometryFaults(position_sigma_m=0.01, dropout=0.3, seed=3),
                              10_000_000, _robot())
    first = [channel.measure(k * 10_000_000, s) for k, s in enumerate(_states(50))]
    channel.reset()
    assert [channel.measure(k * 10_000_000, s) for k, s in enumerate(_states(50))] == first


def test_faults_from_parameters():
    faults = odometry_faults_from_parameters({
        'odom_noise.position_m': 0.001, 'odom_noise.heading_rad': 0.002,
        'odom_noise.wheel_speed_rad_s': 0.03, 'odom_latency_s': 0.05, 'odom_dropout': 0.2,
        'seed': 4, 'rate_hz': 1000.0})
    assert faults == OdometryFaults(0.001, 0.002, 0.03, 0.05, 0.2, 4)
    assert odometry_faults_from_parameters({}) == OdometryFaults()


# --- the command watchdog ---------------------------------------------------------------

def _wheel_speeds(plant: Plant) -> np.ndarray:
    return wheel_map(plant.config.robot) @ np.array(plant.state[3:5])


def _kinetic_energy(plant: Plant) -> float:
    eta = _wheel_speeds(plant)
    return 0.5 * float(eta @ inertia_matrix(plant.config.robot) @ eta)


def _moving_plant(action: str) -> Tuple[Plant, CommandWatchdog, Scenario]:
    """The paper's closed loop for 30 s (robot on the first arc), then the controller stops."""
    scenario = Scenario.load(duration_s=30.0, overrides=[f'plant_node.timeout_action={action}'])
    plant = Plant(scenario.plant)
    watchdog = CommandWatchdog(plant, scenario.watchdog)
    state = ControllerState()
    for _ in range(scenario.steps):
        output = control_step(state, scenario.controller, plant.t,
                              Measurement(*plant.state[:5]), scenario.trajectory.sample(plant.t))
        watchdog.command(output.tau_r, output.tau_l)
        watchdog.advance(scenario.control_period_ns)
    return plant, watchdog, scenario


def test_brake_stops_the_wheels_after_the_timeout():
    """Brake after the timeout: no chatter, energy only removed, stopped within a bound.

    While the faster wheel's brake is saturated, dE/dt = −Σ η_i sat(k η_i) ≤ −B |η|_∞
    ≤ −B √(E/μ_max) (E = ½ ηᵀ M̄ η, B the brake torque), so √E reaches the linear regime
    within √(E₀ μ_max) / (B/2); there every plant step multiplies the slow mode by
    1 − μ_min/(2 μ_max) (Plant.brake_gain).
    """
    plant, watchdog, scenario = _moving_plant('brake')
    assert np.abs(_wheel_speeds(plant)).min() > 0.2  # both wheels turning (on the arc)
    deadline = watchdog.deadline_ns * 1e-9
    step = scenario.plant.step_ns
    speeds, energies, torques, times = [], [], [], []
    while plant.t < deadline + 2.0:
        watchdog.advance(step)
        speeds.append(_wheel_speeds(plant))
        energies.append(_kinetic_energy(plant))
        torques.append(plant.applied_torque)
        times.append(plant.t)
    speeds, energies, times = np.array(speeds), np.array(energies), np.array(times)
    holding, braking = times <= deadline + 1e-9, times > deadline + 1e-9
    assert np.abs(speeds[holding]).min() > 0.2  # the last command is held until the timeout
    assert np.abs(np.array(torques)[braking]).max() <= 20.0 + 1e-12
    assert (np.diff(energies[braking]) <= 1e-12).all()  # the brake only removes energy
    for wheel in range(2):  # no chatter: a wheel speed changes sign at most once
        signs = np.sign(speeds[braking, wheel])
        assert np.count_nonzero(np.diff(signs[signs != 0])) <= 1
    mu = np.linalg.eigvalsh(inertia_matrix(scenario.plant.robot))
    saturated_phase = math.sqrt(energies[holding][-1] * mu[1]) / (20.0 / 2.0)
    linear_phase = step * 1e-9 * math.log(1e9 * 20.0 / plant.brake_gain) / -math.log(
        1.0 - mu[0] / (2.0 * mu[1]))
    stopped = times > deadline + saturated_phase + linear_phase
    assert stopped.any()
    assert np.abs(speeds[stopped]).max() < 1e-9
    assert watchdog.timed_out


def test_zero_torque_coasts_after_the_timeout():
    plant, watchdog, scenario = _moving_plant('zero')
    while not watchdog.timed_out:
        watchdog.advance(scenario.plant.step_ns)
    energy = _kinetic_energy(plant)
    for _ in range(150):  # 1.5 s more
        watchdog.advance(scenario.control_period_ns)
    assert plant.applied_torque == (0.0, 0.0) and watchdog.torque() == (0.0, 0.0)
    assert np.abs(_wheel_speeds(plant)).min() > 0.2  # frictionless: it never stops
    assert _kinetic_energy(plant) == pytest.approx(energy, rel=1e-9)


def test_watchdog_splits_the_period_at_the_deadline():
    scenario = Scenario.load()
    plant = Plant(scenario.plant)
    watchdog = CommandWatchdog(plant, WatchdogConfig(0.0055, 'zero', 20.0))
    assert watchdog.timeout_ns == 6_000_000  # rounded up to whole 1 ms plant steps
    watchdog.command(3.0, -1.0)
    assert watchdog.torque() == (3.0, -1.0)
    watchdog.advance(10_000_000)
    assert watchdog.timed_out and watchdog.timeout_periods == 1
    assert plant.applied_torque == pytest.approx((1.8, -0.6))  # 6 ms of (3, −1), 4 ms of 0
    assert watchdog.torque() == (0.0, 0.0)
    watchdog.command(1.0, 1.0)
    assert not watchdog.timed_out and watchdog.deadline_ns == 16_000_000


def test_watchdog_off_never_times_out():
    plant = Plant(Scenario.load().plant)
    watchdog = CommandWatchdog(plant, WatchdogConfig(command_timeout_s=0.0))
    watchdog.command(2.0, 2.0)
    watchdog.advance(2_000_000_000)
    assert not watchdog.timed_out and plant.applied_torque == (2.0, 2.0)
    assert plant.state[3] > 0.0


def test_brake_holds_against_a_disturbance_with_a_small_creep():
    """A velocity brake has no integral: against f it settles at η = (M̄ T f) / k."""
    scenario = Scenario.load(scenario='disturbance_constant')
    plant = Plant(scenario.plant)
    plant.advance_without_command(2_000_000_000, 'brake', 20.0)
    robot = scenario.plant.robot
    held = inertia_matrix(robot) @ wheel_map(robot) @ np.array([0.5, 0.5])  # M̄ T f [N·m]
    assert np.abs(held).max() < 20.0  # within the brake's torque
    np.testing.assert_allclose(_wheel_speeds(plant), -held / plant.brake_gain, rtol=1e-3)
    assert np.abs(plant.state[3]) < 2e-3  # under 2 mm/s


def test_timeout_action_is_checked():
    plant = Plant(Scenario.load().plant)
    with pytest.raises(ParameterError, match='timeout_action'):
        plant.advance_without_command(10_000_000, 'coast')
    with pytest.raises(ParameterError, match='whole number'):
        plant.advance_without_command(1_500_000, 'brake')
