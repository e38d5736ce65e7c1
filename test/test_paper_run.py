# Copyright 2026 twmr developers
# Licensed under the Apache License, Version 2.0 (see LICENSE).
"""The paper reproduced offline (paper §IV, NOTES §6) and the ``twmr run --offline`` outputs.

Also the metrics on synthetic series whose answers are known by construction.

Each full 245.66 s simulation runs once per module (module-scoped fixtures).
"""
from __future__ import annotations

import csv
import json
import math
import re

import numpy as np
import pytest

from twmr_sim.cli import main as cli
from twmr_sim.cli.run import summary
from twmr_sim.offline.metrics import compute_metrics, settling_time
from twmr_sim.offline.runner import run_offline, TIMESERIES_COLUMNS
from twmr_sim.offline.scenario import Scenario

METRIC_KEYS = {'settling_time_s', 'error_rms_mm', 'error_max_mm', 'heading_error_rms_deg',
               'v_mean_mm_s', 'v_std_mm_s', 'v_peak_mm_s', 'torque_peak_nm', 'torque_rms_nm',
               'torque_tv_nm_s', 'time_to_goal_s', 'duration_s', 'wall_s', 'real_time_factor'}
CSV_HEADER = 't,x,y,phi,v,omega,x_r,y_r,phi_r,v_r,omega_r,e1,e2,e3,s1,s2,tau_r,tau_l'


@pytest.fixture(scope='module')
def paper_metrics():
    """The paper's run: config/paper.yaml, sign() switching, 245.66 s."""
    return run_offline(Scenario.load()).metrics()


@pytest.fixture(scope='module')
def sat_metrics():
    """The same with a boundary layer sat(S/Φ), Φ = 0.01."""
    scenario = Scenario.load(overrides=['controller_node.switching=sat'])
    assert scenario.controller.switching == 'sat'
    assert scenario.controller.boundary_layer == 0.01
    return run_offline(scenario).metrics()


@pytest.fixture(params=['sign', 'sat'])
def metrics(request, paper_metrics, sat_metrics):
    return paper_metrics if request.param == 'sign' else sat_metrics


# --- the paper's claims -----------------------------------------------------------------------

def test_full_path_duration(metrics):
    np.testing.assert_allclose(metrics['duration_s'], 245.66, rtol=1e-12)


def test_errors_go_to_zero_from_4_5_seconds(metrics):
    settling = metrics['settling_time_s']
    assert settling['1cm_1deg'] is not None and settling['1cm_1deg'] <= 4.5
    assert settling['1mm_0.5deg'] is not None and settling['1mm_0.5deg'] <= 5.0
    assert settling['1cm_1deg'] <= settling['1mm_0.5deg']


def test_steady_tracking_error(metrics):
    assert metrics['error_rms_mm'] <= 0.2
    assert metrics['error_max_mm'] <= 1.0
    assert metrics['heading_error_rms_deg'] <= 0.05


def test_linear_velocity_near_50_mm_s(metrics):
    assert abs(metrics['v_mean_mm_s'] - 50.0) <= 0.5


def test_start_up_peaks(metrics):
    """The start-up peaks of NOTES §6, from v_d(0) ≈ 0.55 m/s.

    A speed peak near 0.34 m/s and a left-wheel torque peak near 92 N·m.
    """
    assert 320.0 <= metrics['v_peak_mm_s'] <= 360.0
    assert 85.0 <= metrics['torque_peak_nm'][1] <= 100.0


def test_sign_switching_chatters(paper_metrics):
    """NOTES §4: sampled sign() is a limit cycle of about ±9 mm/s in v."""
    assert 4.0 <= paper_metrics['v_std_mm_s'] <= 12.0


def test_boundary_layer_removes_the_chatter(paper_metrics, sat_metrics):
    assert sat_metrics['v_std_mm_s'] <= 0.5
    for wheel in range(2):
        assert sat_metrics['torque_tv_nm_s'][wheel] < 0.01 * paper_metrics['torque_tv_nm_s'][wheel]
        assert sat_metrics['torque_rms_nm'][wheel] < paper_metrics['torque_rms_nm'][wheel]


# --- twmr run --offline -----------------------------------------------------------------------

@pytest.fixture(scope='module')
def cli_run(tmp_path_factory):
    out = tmp_path_factory.mktemp('cli') / 'r'
    code = cli.main(['run', '--offline', '--out', str(out), '--duration', '20'])
    return code, out


def test_cli_run_summary_is_rounded(tmp_path, capsys):
    code = cli.main(['run', '--offline', '--out', str(tmp_path / 'r'), '--duration', '20'])
    captured = capsys.readouterr()
    assert code == 0 and captured.err == ''  # not a terminal: no progress bar
    assert re.match(r'settling 1cm/1deg 3\.94 s, 1mm/0\.5deg 4\.72 s; error RMS \d\.\d{3} mm; '
                    r'v mean \d+\.\d\d mm/s \(std \d+\.\d{3}\); \d+x real time\n',
                    captured.out)
    assert summary({'settling_time_s': {'1cm_1deg': None, '1mm_0.5deg': None},
                    'error_rms_mm': None, 'v_mean_mm_s': None, 'v_std_mm_s': None,
                    'real_time_factor': None}).startswith(
        'settling 1cm/1deg not settled, 1mm/0.5deg not settled; error RMS n/a mm')


def test_cli_run_exit_code_and_files(cli_run):
    code, out = cli_run
    assert code == 0
    assert sorted(p.name for p in out.iterdir()) == ['metrics.json', 'parameters.yaml',
                                                     'timeseries.csv']
    assert not [p for p in out.parent.iterdir() if p.name.startswith('.')]  # no staging left


def test_cli_run_metrics_json(cli_run):
    _, out = cli_run
    metrics = json.loads((out / 'metrics.json').read_text())
    assert set(metrics) == METRIC_KEYS
    assert set(metrics['settling_time_s']) == {'1cm_1deg', '1mm_0.5deg'}
    for key in ('torque_peak_nm', 'torque_rms_nm', 'torque_tv_nm_s'):
        assert isinstance(metrics[key], list) and len(metrics[key]) == 2, key
    np.testing.assert_allclose(metrics['duration_s'], 20.0, rtol=1e-12)
    assert metrics['settling_time_s']['1mm_0.5deg'] <= 5.0
    assert metrics['wall_s'] > 0.0
    np.testing.assert_allclose(metrics['real_time_factor'], 20.0 / metrics['wall_s'],
                               rtol=1e-9)


def test_cli_run_timeseries_csv(cli_run):
    _, out = cli_run
    with open(out / 'timeseries.csv', newline='') as handle:
        rows = list(csv.reader(handle))
    assert ','.join(rows[0]) == CSV_HEADER
    assert tuple(rows[0]) == TIMESERIES_COLUMNS
    data = np.array(rows[1:], dtype=float)
    assert data.shape == (2001, 18)
    np.testing.assert_allclose(data[:, 0], np.arange(2001) * 0.01, rtol=0, atol=1e-9)
    np.testing.assert_allclose(data[0, 1:4], [0.22, 0.35, math.radians(30.0)], rtol=1e-12)
    np.testing.assert_allclose(data[0, 4:6], [0.0, 0.0], atol=0)
    np.testing.assert_allclose(data[0, 6:9], [0.25, 0.40, 0.0], atol=0)


def test_cli_run_matches_the_metrics_of_its_timeseries(cli_run):
    """metrics.json is what compute_metrics gives on the written time series."""
    _, out = cli_run
    metrics = json.loads((out / 'metrics.json').read_text())
    data = np.loadtxt(out / 'timeseries.csv', delimiter=',', skiprows=1)
    col = {name: data[:, i] for i, name in enumerate(TIMESERIES_COLUMNS)}
    again = compute_metrics(col['t'], col['x'], col['y'], col['phi'], col['v'], col['x_r'],
                            col['y_r'], col['phi_r'], col['tau_r'], col['tau_l'])
    for key in METRIC_KEYS - {'wall_s', 'real_time_factor'}:
        assert again[key] == metrics[key], key


# --- metrics on synthetic series --------------------------------------------------------------

def synthetic_run():
    """20 s at 100 Hz on a straight reference along x, robot heading 0.

    So e1 = x_r − x and e2 = y_r − y: |e| = 2 cm until 3 s, 5 mm until 6 s, then
    (0.3, 0.4) mm = 0.5 mm.
    """
    t = np.arange(2001) * 0.01
    x_r, y_r, phi_r = 0.05 * t, np.zeros_like(t), np.zeros_like(t)
    e1 = np.where(t < 3.0, 0.02, np.where(t < 6.0, 0.005, 0.0003))
    e2 = np.where(t < 6.0, 0.0, 0.0004)
    x, y, phi = x_r - e1, y_r - e2, np.zeros_like(t)
    v = 0.05 + 0.002 * (-1.0) ** np.arange(t.size)   # steady part: mean 50, std 2 mm/s
    tau_r = np.full_like(t, 3.0)
    tau_l = (-1.0) ** np.arange(t.size)               # ±1 N·m every sample
    return t, x, y, phi, v, x_r, y_r, phi_r, tau_r, tau_l


def test_metrics_known_by_construction():
    t, x, y, phi, v, x_r, y_r, phi_r, tau_r, tau_l = synthetic_run()
    metrics = compute_metrics(t, x, y, phi, v, x_r, y_r, phi_r, tau_r, tau_l, wall_s=2.0)
    assert set(metrics) == METRIC_KEYS
    np.testing.assert_allclose(metrics['settling_time_s']['1cm_1deg'], 3.0, rtol=1e-12)
    np.testing.assert_allclose(metrics['settling_time_s']['1mm_0.5deg'], 6.0, rtol=1e-12)
    np.testing.assert_allclose(metrics['error_rms_mm'], 0.5, rtol=1e-9)
    np.testing.assert_allclose(metrics['error_max_mm'], 0.5, rtol=1e-9)
    np.testing.assert_allclose(metrics['heading_error_rms_deg'], 0.0, atol=1e-12)
    # the steady part is t > 10 s: 1000 samples, alternating ±2 mm/s
    np.testing.assert_allclose(metrics['v_mean_mm_s'], 50.0, rtol=1e-12)
    np.testing.assert_allclose(metrics['v_std_mm_s'], 2.0, rtol=1e-9)
    np.testing.assert_allclose(metrics['v_peak_mm_s'], 52.0, rtol=1e-12)
    np.testing.assert_allclose(metrics['torque_peak_nm'], [3.0, 1.0], rtol=1e-12)
    np.testing.assert_allclose(metrics['torque_rms_nm'], [3.0, 1.0], rtol=1e-12)
    # total variation over the steady span: 999 jumps of 2 N·m in 9.99 s
    np.testing.assert_allclose(metrics['torque_tv_nm_s'], [0.0, 999 * 2.0 / 9.99], rtol=1e-9)
    np.testing.assert_allclose(metrics['duration_s'], 20.0, rtol=1e-12)
    np.testing.assert_allclose(metrics['wall_s'], 2.0, rtol=0)
    np.testing.assert_allclose(metrics['real_time_factor'], 10.0, rtol=1e-12)


def test_metrics_heading_rms_and_frame():
    """A heading error of 0.7° everywhere and a robot turned 90°: e1, e2 are in its frame.

    Each of |e1|, |e2| < 1 mm is inside the 1 mm band, the heading is outside 0.5°.
    """
    t = np.arange(2001) * 0.01
    zeros = np.zeros_like(t)
    phi = np.full_like(t, math.pi / 2)
    phi_r = phi + math.radians(0.7)
    # reference 0.8 mm ahead of the robot (along +y in odom) and 0.6 mm to its left (−x)
    x_r, y_r = -0.0006 + zeros, 0.0008 + zeros
    metrics = compute_metrics(t, zeros, zeros, phi, zeros + 0.05, x_r, y_r, phi_r, zeros, zeros)
    np.testing.assert_allclose(metrics['heading_error_rms_deg'], 0.7, rtol=1e-9)
    np.testing.assert_allclose(metrics['error_rms_mm'], 1.0, rtol=1e-9)
    assert metrics['settling_time_s'] == {'1cm_1deg': 0.0, '1mm_0.5deg': None}
    assert metrics['wall_s'] is None and metrics['real_time_factor'] is None


def test_metrics_null_when_not_settled_at_the_end():
    t, x, y, phi, v, x_r, y_r, phi_r, tau_r, tau_l = synthetic_run()
    x = x.copy()
    x[-1] = x_r[-1] - 0.02   # the last sample leaves both bands
    metrics = compute_metrics(t, x, y, phi, v, x_r, y_r, phi_r, tau_r, tau_l)
    assert metrics['settling_time_s'] == {'1cm_1deg': None, '1mm_0.5deg': None}
    json.dumps(metrics, allow_nan=False)  # nulls, not NaN, in metrics.json


@pytest.mark.parametrize('e1, expected', [
    ([0.5, 0.5, 0.0, 0.0, 0.0], 2.0),        # settles at the first sample inside
    ([0.0, 0.0, 0.0, 0.0, 0.0], 0.0),        # inside from the start
    ([0.0, 0.5, 0.0, 0.5, 0.0], 4.0),        # re-entries: the last one counts
    ([0.0, 0.0, 0.0, 0.0, 0.5], None),       # outside at the end
    ([0.5, 0.5, 0.5, 0.5, 0.5], None),       # never inside
    ([0.0, 0.0, 0.1, 0.0, 0.0], 3.0),        # the band is strict: |e| = band is outside
])
def test_settling_time_cases(e1, expected):
    t = np.arange(5.0)
    e1 = np.array(e1)
    zeros = np.zeros_like(t)
    assert settling_time(t, e1, zeros, zeros, 0.1, 0.1) == expected
    # the same by e2 and by e3
    assert settling_time(t, zeros, e1, zeros, 0.1, 0.1) == expected
    assert settling_time(t, zeros, zeros, -e1, 0.1, 0.1) == expected


def test_settling_time_empty_series():
    empty = np.array([])
    assert settling_time(empty, empty, empty, empty, 0.1, 0.1) is None
