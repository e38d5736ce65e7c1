# Copyright 2026 twmr developers
# Licensed under the Apache License, Version 2.0 (see LICENSE).
"""The batch engine and ``twmr sweep``.

Batch = single runs, online = offline metrics, failures isolated, results independent of
chunking and engine, specs validated.
"""
from __future__ import annotations

import json
from pathlib import Path
import sys

import numpy as np
import pytest
import yaml

from twmr_control.core.errors import ConfigFileError, ParameterError, TwmrError
from twmr_sim.batch.engine import run_batch, simulate_chunk
from twmr_sim.batch.online_metrics import OnlineMetrics
from twmr_sim.cli import progress as cli_progress
from twmr_sim.cli.main import main
from twmr_sim.errors import SimulationError
from twmr_sim.offline.metrics import compute_metrics
from twmr_sim.offline.runner import run_offline
from twmr_sim.offline.scenario import Scenario
from twmr_sim.sweep.engines import run_sweep
from twmr_sim.sweep.outputs import read_variants_csv, variant_table, write_sweep
from twmr_sim.sweep.overrides import apply_values, override_strings
from twmr_sim.sweep.spec import load_spec, parse_spec
from twmr_sim.sweep.summary import quantiles
from twmr_sim.sweep.throughput import bench_sweep

PROJECT_ROOT = Path(__file__).resolve().parents[1]
SWEEPS = PROJECT_ROOT / 'config' / 'sweeps'
SHORT = 12.0          # > 10 s, so the steady-state metrics exist
UNSTABLE_Q = [500.0, 500.0]   # Ts·Q = 5 > 2: the sampled ISMC loop diverges to inf/NaN


def flat_metrics(metrics, prefix=''):
    """compute_metrics' nested dict as (dotted key, value) pairs."""
    for key, value in metrics.items():
        if isinstance(value, dict):
            yield from flat_metrics(value, f'{prefix}{key}.')
        elif isinstance(value, list):
            for i, item in enumerate(value):
                yield f'{prefix}{key}[{i}]', item
        else:
            yield f'{prefix}{key}', value


def assert_metrics_close(expected, actual, rtol=1e-12):
    """Every key equal to ``rtol`` relative (None where None); wall-clock keys excluded."""
    expected, actual = dict(flat_metrics(expected)), dict(flat_metrics(actual))
    assert expected.keys() == actual.keys()
    for key, value in expected.items():
        if key in ('wall_s', 'real_time_factor'):
            continue
        if value is None or actual[key] is None:
            assert value is None and actual[key] is None, (key, value, actual[key])
        else:
            assert actual[key] == pytest.approx(value, rel=rtol, abs=0.0), key


def disturbance(**fields):
    """``--set`` strings for ``plant_node.disturbance``."""
    return [f'plant_node.disturbance.{name}={value}' for name, value in fields.items()]


def spec_document(**changes):
    document = {'variants': 8, 'seed': 3, 'duration_s': SHORT, 'parameters': {
        'plant_node.robot.m_c': {'uniform': [30.0, 36.0]},
        'controller_node.gains.C1': {'uniform': [8.0, 12.0]}}}
    document.update(changes)
    return document


@pytest.fixture(params=['compiled', 'numpy'])
def plant_path(request, monkeypatch):
    """The batch engine's plant: numba's compiled kernel, or the numpy fallback.

    The compiled kernel is skipped where numba is not installed; the fallback is
    ``integrate_hold``'s.
    """
    from twmr_sim.batch import kernels
    if request.param == 'numpy':
        monkeypatch.setattr(kernels, 'batch_hold', lambda: None)
    elif kernels.batch_hold() is None:
        pytest.skip('numba is not installed (or disabled): no compiled batch plant')
    return request.param


@pytest.fixture(scope='module')
def robustness_sweep():
    """The shipped robustness spec, shortened: 12 variants × 12 s, in ``exact`` precision."""
    spec = load_spec(SWEEPS / 'robustness.yaml').with_options(variants=12, duration_s=SHORT,
                                                              precision='exact')
    return run_sweep(spec, workers=1, chunk=5)


# --- online metrics ----------------------------------------------------------------------

@pytest.mark.parametrize('overrides, duration, block', [
    ([], SHORT, 128),                                      # the paper: both bands settle
    ([], SHORT, 7),                                        # windows not dividing the run
    (['controller_node.switching=sat'], 20.0, 10_000),     # smooth v: tiny std; one window
    (['controller_node.switching=sat'], 20.0, 64),         # std/mean ~ 2e-7 over windows
    (['plant_node.initial_pose.phi_deg=80.0'], SHORT, 50),  # bands not reached: None
    ([], 8.0, 128),                                        # no sample after 10 s: None
])
def test_online_metrics_equal_compute_metrics(overrides, duration, block):
    result = run_offline(Scenario.load(overrides=overrides, duration_s=duration))
    c = result.column
    online = OnlineMetrics(1)
    for start in range(0, result.timeseries.shape[0], block):
        window = slice(start, start + block)
        online.update(c('t')[window], c('x')[window], c('y')[window], c('phi')[window],
                      c('v')[window], c('x_r')[window], c('y_r')[window], c('phi_r')[window],
                      c('tau_r')[window], c('tau_l')[window])
    expected = compute_metrics(c('t'), c('x'), c('y'), c('phi'), c('v'), c('x_r'), c('y_r'),
                               c('phi_r'), c('tau_r'), c('tau_l'))
    (actual,) = online.results()
    assert actual == {**actual, 'wall_s': None, 'real_time_factor': None}
    assert_metrics_close(expected, actual)


# --- batch == single runs ----------------------------------------------------------------

def test_sweep_variants_equal_single_offline_runs(robustness_sweep):
    spec = robustness_sweep.spec
    picked = np.random.default_rng(11).choice(spec.variants, size=4, replace=False)
    for index in picked:
        outcome = robustness_sweep.outcomes[index]
        assert outcome.ok, outcome
        overrides = override_strings(spec.fixed) + override_strings(
            robustness_sweep.values[index])
        single = run_offline(Scenario.load(overrides=overrides, duration_s=SHORT))
        assert_metrics_close(single.metrics(), outcome.metrics)


def test_batch_of_mixed_structures_equals_single_runs(plant_path):
    """Variants that cannot share a batch are grouped; with either plant, each equals its run.

    What keeps variants out of one batch: law, switching, torque limit, disturbance kind. Each
    variant equals its single run.
    """
    overrides = [[], ['controller_node.switching=tanh'],
                 ['controller_node.torque_limit_nm=60.0', 'plant_node.torque_limit_nm=60.0'],
                 ['controller_node.law=computed_torque', 'plant_node.wheel_friction=0.05'],
                 disturbance(kind='constant', offset='[0.2, -0.1]'),
                 disturbance(kind='sinusoid', offset='[0.1, 0.0]', amplitude='[0.4, 0.3]',
                             frequency_hz=0.7, phase_rad=1.0),
                 disturbance(kind='step', step='[0.3, -0.2]', step_time_s=6.005),
                 ['plant_node.odom_noise.position_m=0.001']]   # odometry faults: run alone
    scenarios = [Scenario.load(overrides=o, duration_s=SHORT) for o in overrides]
    for scenario, outcome in zip(scenarios, run_batch(scenarios)):
        # np.tanh (SIMD) and math.tanh may differ in the last bit, and with a boundary
        # layer v_std is ~2e-7 of v: an ulp of v is ~1e-10 of v_std
        tanh = scenario.controller.switching == 'tanh'
        assert_metrics_close(run_offline(scenario).metrics(), outcome.metrics,
                             rtol=1e-8 if tanh else 1e-12)


def test_chunk_size_does_not_change_results(plant_path):
    values = [8.0, 10.0, 12.0, 14.0]
    scenarios = [Scenario.load(overrides=[f'controller_node.gains.C1={c1}',
                                          f'plant_node.initial_pose.phi_deg={3 * c1}'],
                               duration_s=SHORT) for c1 in values]
    reference = run_batch(scenarios, chunk_size=len(scenarios))
    for chunk_size in (1, 3):
        assert run_batch(scenarios, chunk_size=chunk_size) == reference


# --- failures ----------------------------------------------------------------------------

def test_unstable_variant_genuinely_diverges(plant_path):
    scenario = Scenario.load(overrides=[f'controller_node.gains.Q={UNSTABLE_Q}'],
                             duration_s=SHORT)
    with pytest.raises(SimulationError, match='plant_node.torque_limit_nm'):  # single run
        run_offline(scenario)
    (outcome,) = simulate_chunk([scenario])
    assert not outcome.ok and outcome.metrics is None
    assert outcome.failure.startswith('non-finite')
    assert 0.0 < outcome.failed_at_s < 2.0


def test_failed_variant_is_reported_and_does_not_change_the_others(tmp_path):
    document = spec_document(variants=10, parameters={
        'controller_node.gains.C1': {'uniform': [8.0, 12.0]},
        'controller_node.gains.Q': {'choice': [[15.0, 20.0], [15.0, 20.0], UNSTABLE_Q]}})
    spec = parse_spec(document)
    with_it = run_sweep(spec, workers=1)
    failed = [i for i, o in enumerate(with_it.outcomes) if not o.ok]
    assert failed and len(failed) < spec.variants
    assert all(with_it.values[i]['controller_node.gains.Q'] == UNSTABLE_Q for i in failed)
    assert all(o.ok for i, o in enumerate(with_it.outcomes) if i not in failed)

    files = spec.base_files()
    stable = [i for i in range(spec.variants) if i not in failed]
    alone = run_batch([Scenario.from_parameters(apply_values(files, with_it.values[i]), SHORT)
                       for i in stable])
    assert [with_it.outcomes[i] for i in stable] == alone

    summary = write_sweep(tmp_path / 'out', with_it)
    assert summary['failed'] == len(failed) and summary['ok'] == len(stable)
    listed = {f['index']: f for f in summary['failures']}
    assert sorted(listed) == failed
    for index in failed:
        assert listed[index]['parameters'] == with_it.values[index]
        assert f'controller_node.gains.Q={UNSTABLE_Q}' in listed[index]['set']
    markdown = (tmp_path / 'out' / 'summary.md').read_text()
    assert f'variant {failed[0]}: non-finite' in markdown


def test_rejected_draws_are_invalid_variants():
    document = spec_document(variants=12, parameters={
        'plant_node.robot.m_c': {'normal': [5.0, 10.0]}})   # often negative
    result = run_sweep(parse_spec(document), workers=1)
    statuses = {o.failure.split(':')[0] if o.failure else 'ok' for o in result.outcomes}
    assert statuses == {'ok', 'invalid'}
    for values, outcome in zip(result.values, result.outcomes):
        assert outcome.ok == (values['plant_node.robot.m_c'] > 0.0)
        if not outcome.ok:
            assert 'plant_node.robot.m_c' in outcome.failure


# --- engines -----------------------------------------------------------------------------

def test_dask_and_process_pool_give_the_single_process_table(robustness_sweep):
    pytest.importorskip('distributed')
    spec = robustness_sweep.spec
    header, rows = variant_table(robustness_sweep)
    on_dask = run_sweep(spec, engine='dask', workers=2, chunk=4)
    assert on_dask.engine == 'dask' and on_dask.workers == 2
    assert variant_table(on_dask) == (header, rows)
    in_pool = run_sweep(spec, engine='local', workers=2, chunk=5)
    assert in_pool.workers == 2
    assert variant_table(in_pool) == (header, rows)


def test_bench_sweep_reports_throughput():
    row = bench_sweep(3, 1.0, workers=1)
    assert (row['variants'], row['ok'], row['workers'], row['duration_s']) == (3, 3, 1, 1.0)
    assert row['variants_per_s'] > 0.0 and row['cpu_s'] > 0.0
    assert row['cpu_s_per_variant'] == pytest.approx(row['cpu_s'] / 3)
    assert row['plant_kernel'] in ('numba', 'numpy')


def test_dask_missing_is_a_clear_error(monkeypatch):
    monkeypatch.setitem(sys.modules, 'distributed', None)   # import raises ImportError
    with pytest.raises(TwmrError, match=r"pip install '\.\[cluster\]'"):
        run_sweep(parse_spec(spec_document(variants=1)), engine='dask')


# --- spec --------------------------------------------------------------------------------

def test_draws_depend_only_on_seed_name_and_index():
    spec = parse_spec(spec_document(variants=10))
    assert spec.draw(4) == spec.draw()[:4]
    more = parse_spec(spec_document(variants=10, parameters={
        'plant_node.initial_pose.phi_deg': {'uniform': [0.0, 60.0]},
        **spec_document()['parameters']}))
    for a, b in zip(spec.draw(), more.draw()):
        assert a.items() <= b.items()
    other_seed = parse_spec(spec_document(variants=10, seed=4))
    assert other_seed.draw() != spec.draw()
    for values in spec.draw():
        assert 30.0 <= values['plant_node.robot.m_c'] < 36.0


@pytest.mark.parametrize('changes, message', [
    ({'variant': 5}, r'unknown key\(s\) variant'),
    ({'variants': 0}, r'variants: expected a value >= 1, got 0'),
    ({'seed': -1}, r'seed: expected a value >= 0, got -1'),
    ({'duration_s': -3.0}, r'duration_s'),
    ({'parameters': {'plant_node.robot.mc': {'uniform': [1.0, 2.0]}}},
     r'parameters\.plant_node\.robot\.mc: .*unknown parameter\(s\) robot\.mc'),
    ({'parameters': {'plant.robot.m_c': {'uniform': [1.0, 2.0]}}},
     r'parameters\.plant\.robot\.m_c: expected NODE\.PARAM'),
    ({'parameters': {'plant_node.robot.m_c': {'uniform': [36.0, 30.0]}}},
     r'parameters\.plant_node\.robot\.m_c\.uniform: expected low <= high'),
    ({'parameters': {'plant_node.robot.m_c': {'uniform': [-1.0, 30.0]}}},
     r'parameters\.plant_node\.robot\.m_c: -1\.0 is rejected: .*robot\.m_c'),
    ({'parameters': {'plant_node.robot.m_c': {'gauss': [30.0, 1.0]}}},
     r"parameters\.plant_node\.robot\.m_c: expected one of uniform, loguniform, normal, "
     r"choice, got 'gauss'"),
    ({'parameters': {'controller_node.model_scale.I_c': {'normal': [1.0, -0.1]}}},
     r'parameters\.controller_node\.model_scale\.I_c\.normal\.std'),
    ({'parameters': {'controller_node.gains.P': {'loguniform': [[0.0, 1.0], [2.0, 2.0]]}}},
     r'parameters\.controller_node\.gains\.P\.loguniform\.low'),
    ({'parameters': {'plant_node.disturbance.offset': {'uniform': [[0.0, 0.0], [1.0]]}}},
     r'parameters\.plant_node\.disturbance\.offset\.uniform: expected low and high of one '
     r'length, got 2 and 1'),
    ({'parameters': {'plant_node.disturbance.offset': {'uniform': [['a', 0], [1, 1]]}}},
     r'parameters\.plant_node\.disturbance\.offset\.uniform\.low\[0\]'),
    ({'parameters': {'plant_node.rate_hz': {'uniform': [500.0, 2000.0]}}},
     r'parameters\.plant_node\.rate_hz: expected \{choice: \[\.\.\.\]\}.*got a uniform '
     r'distribution'),
    ({'parameters': {'controller_node.switching': {'choice': ['sign', 'sigmoid']}}},
     r"parameters\.controller_node\.switching: 'sigmoid' is rejected"),
    ({'parameters': {}}, r'parameters: expected a mapping'),
    ({'set': {'controller_node.gains.C9': 1.0}},
     r'set/base: controller_node: .*unknown parameter\(s\) gains\.C9'),
])
def test_spec_errors_name_the_key(changes, message):
    with pytest.raises(ParameterError, match=message):
        parse_spec(spec_document(**changes))


def test_spec_file_errors(tmp_path):
    missing_base = tmp_path / 'base.yaml'
    missing_base.write_text(yaml.safe_dump(spec_document(base='nowhere.yaml')))
    with pytest.raises(ConfigFileError,
                       match=r'base: expected an existing parameter file, got .nowhere\.yaml.'):
        load_spec(missing_base)
    broken = tmp_path / 'broken.yaml'
    broken.write_text('variants: [1,\n')
    with pytest.raises(ConfigFileError, match='not valid YAML'):
        load_spec(broken)
    with pytest.raises(ConfigFileError, match='cannot read'):
        load_spec(tmp_path / 'absent.yaml')


@pytest.mark.parametrize('name', ['robustness.yaml', 'gains.yaml'])
def test_shipped_specs_load(name):
    spec = load_spec(SWEEPS / name)
    assert spec.variants == 1000 and spec.parameters
    assert len(spec.draw(3)) == 3


# --- outputs and the command -------------------------------------------------------------

def test_cli_writes_csv_summary_and_parquet(tmp_path):
    spec_path = tmp_path / 'spec.yaml'
    spec_path.write_text(yaml.safe_dump(spec_document(variants=5, parameters={
        'controller_node.gains.C1': {'uniform': [8.0, 12.0]},
        'controller_node.gains.Q': {'choice': [[15.0, 20.0], UNSTABLE_Q]},
        'plant_node.disturbance.offset': {'uniform': [[-0.2, -0.2], [0.2, 0.2]]}},
        set={'plant_node.disturbance.kind': 'constant'})))
    out = tmp_path / 'out'
    assert main(['sweep', str(spec_path), '--duration', '11', '--seed', '5', '--out', str(out),
                 '--workers', '1', '--chunk', '2', '--quiet']) == 0
    header, rows = read_variants_csv(out / 'variants.csv')
    assert header[:4] == ['index', 'status', 'failure', 'failed_at_s']
    assert 'plant_node.disturbance.offset[1]' in header and 'error_rms_mm' in header
    assert len(rows) == 5
    summary = json.loads((out / 'summary.json').read_text())
    assert summary['seed'] == 5 and summary['duration_s'] == 11.0
    assert summary['precision'] == 'exact'
    assert 'precision exact' in (out / 'summary.md').read_text()
    assert summary['ok'] + summary['failed'] == 5
    assert set(summary['quantiles']['error_rms_mm']) == {'n', 'none', 'p5', 'p50', 'p95'}
    assert (out / 'summary.md').read_text().startswith('# Sweep')
    assert (out / 'spec.yaml').read_text() == spec_path.read_text()

    # the CSV holds full precision: a row's parameters rerun alone give its metrics
    ok_row = next(row for row in rows if row['status'] == 'ok')
    overrides = ['plant_node.disturbance.kind=constant',
                 f"controller_node.gains.C1={ok_row['controller_node.gains.C1']}",
                 f"controller_node.gains.Q={[float(v) for v in ok_row_q(ok_row)]}",
                 'plant_node.disturbance.offset=[{}, {}]'.format(
                     ok_row['plant_node.disturbance.offset[0]'],
                     ok_row['plant_node.disturbance.offset[1]'])]
    single = run_offline(Scenario.load(overrides=overrides, duration_s=11.0)).metrics()
    assert float(ok_row['error_rms_mm']) == pytest.approx(single['error_rms_mm'], rel=1e-12)
    assert float(ok_row['torque_tv_nm_s.left']) == pytest.approx(single['torque_tv_nm_s'][1],
                                                                 rel=1e-12)
    try:
        import pyarrow.parquet
    except ImportError:
        assert summary['parquet'] is False
    else:
        table = pyarrow.parquet.read_table(out / 'variants.parquet').to_pylist()
        assert [row['error_rms_mm'] for row in table] == [
            float(row['error_rms_mm']) if row['error_rms_mm'] else None for row in rows]


def ok_row_q(row):
    return json.loads(row['controller_node.gains.Q'])


def test_cli_errors_exit_2(tmp_path, capsys):
    spec_path = tmp_path / 'spec.yaml'
    spec_path.write_text(yaml.safe_dump(spec_document(variants=2)))
    assert main(['sweep', str(spec_path), '--scheduler', 'tcp://127.0.0.1:1', '--quiet',
                 '--out', str(tmp_path / 'out')]) == 2
    assert '--scheduler: expected --engine dask, got --engine local' in capsys.readouterr().err
    assert main(['sweep', str(spec_path), '--variants', '0', '--quiet']) == 2
    assert '--variants' in capsys.readouterr().err
    assert not (tmp_path / 'out').exists()


def test_quantiles_count_none_as_never():
    assert quantiles([3.0, 1.0, 2.0]) == {'n': 3, 'none': 0, 'p5': 1.1, 'p50': 2.0, 'p95': 2.9}
    q = quantiles([1.0, None, 2.0, None])
    assert q['none'] == 2 and q['p5'] == pytest.approx(1.15) and q['p50'] is None
    assert quantiles([])['p50'] is None


def test_progress_bar_draws_only_when_enabled(monkeypatch, capsys):
    monkeypatch.setattr(cli_progress, 'DELAY_S', 0.0)
    with cli_progress.progress(4, 'variants', 'twmr sweep', enabled=True) as bar:
        bar.advance(1.5)
        bar.advance(2.5)
        bar.print('a line')
    captured = capsys.readouterr()
    assert '4/4 variants' in captured.err and captured.out == 'a line\n'
    assert not cli_progress.on_terminal()  # captured: not a terminal, so no bar by default
    with cli_progress.progress(4, 'variants', 'twmr sweep') as bar:
        assert not bar.enabled
        bar.advance(4)
        bar.note('best 1.0')
        bar.print('a line')
    assert capsys.readouterr() == ('a line\n', '')


def test_sweep_prints_no_progress_when_not_on_a_terminal(tmp_path, capsys):
    spec_path = tmp_path / 'spec.yaml'
    spec_path.write_text(yaml.safe_dump(spec_document(variants=2, duration_s=10.5)))
    assert main(['sweep', str(spec_path), '--workers', '1', '--out', str(tmp_path / 'o')]) == 0
    assert capsys.readouterr().err == ''
