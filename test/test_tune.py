# Copyright 2026 twmr developers
# Licensed under the Apache License, Version 2.0 (see LICENSE).
"""``twmr tune``: a short tuning run beats the paper's gains, reproducibly.

Its parameter file configures a real controller node; bad specs and options are refused
before anything runs.
"""
from __future__ import annotations

import csv
import json
from pathlib import Path
import time

import pytest
import yaml

from twmr_control.core.errors import ParameterError
from twmr_control.core.parameters import read_parameter_file
from twmr_sim.batch.engine import VariantOutcome
from twmr_sim.cli.main import main
from twmr_sim.sweep import engines
from twmr_sim.sweep.engines import run_sweep, SweepResult
from twmr_sim.tune.cost import cost_of, CostSpec, FAILED_ERROR_MM
from twmr_sim.tune.spec import load_tune_spec, parse_tune_spec
from twmr_sim.tune.study import run_tune

PROJECT_ROOT = Path(__file__).resolve().parents[1]
PAPER_CONFIG = PROJECT_ROOT / 'config' / 'paper.yaml'
PAPER_P, PAPER_Q = [1.5, 1.7], [15.0, 20.0]


def tune_document(**tune):
    """A spec where the paper's gains are not optimal: |f| = 3 > P, so S leaves zero."""
    section = {'trials': 10, 'sampler': 'tpe', 'seed': 1, 'bounds': {
        'controller_node.gains.P': {'loguniform': [0.5, 8.0]},
        'controller_node.gains.Q': [[5.0, 5.0], [60.0, 60.0]]}}
    section.update(tune)
    return {
        'description': 'a matched sinusoid beyond the paper P', 'variants': 4, 'seed': 5,
        'duration_s': 12.0,
        'set': {'plant_node.disturbance.kind': 'sinusoid',
                'plant_node.disturbance.amplitude': [3.0, 3.0],
                'plant_node.disturbance.frequency_hz': 0.5},
        'parameters': {'plant_node.robot.m_c': {'uniform': [30.0, 36.0]},
                       'plant_node.disturbance.phase_rad': {'uniform': [0.0, 6.28]}},
        'tune': section}


def write_spec(folder: Path, document) -> Path:
    path = folder / 'tune.yaml'
    path.write_text(yaml.safe_dump(document, sort_keys=False))
    return path


def read_trials(path: Path):
    """trials.csv without its wall-clock column."""
    with open(path, newline='') as handle:
        return [{k: v for k, v in row.items() if k != 'wall_s'} for row in csv.DictReader(handle)]


@pytest.fixture(scope='module')
def tuned(tmp_path_factory):
    """Two identical short tuning runs through the command line (~1.5 s of CPU)."""
    folder = tmp_path_factory.mktemp('tune')
    spec = write_spec(folder, tune_document())
    outs = [folder / 'first', folder / 'second']
    for out in outs:
        assert main(['tune', str(spec), '--workers', '1', '--out', str(out)]) == 0
    return spec, outs


def test_tuning_lowers_the_cost_below_the_paper_gains(tuned):
    _, (out, _) = tuned
    summary = json.loads((out / 'summary.json').read_text())
    base, best = summary['base_trial'], summary['best_trial']
    assert base['values'] == {'controller_node.gains.P': PAPER_P,
                              'controller_node.gains.Q': PAPER_Q}
    assert best['value'] < 0.5 * base['value']
    assert best['error_rms_p95_mm'] < 0.5 * base['error_rms_p95_mm']
    assert summary['improvement_pct'] == pytest.approx(
        100 * (base['value'] - best['value']) / base['value'])
    assert summary['cost']['name'] == 'error_rms' and summary['cost']['unit'] == 'mm'
    assert sorted(p.name for p in out.iterdir()) == [
        'best_gains.yaml', 'convergence.png', 'spec.yaml', 'summary.json', 'summary.md',
        'trials.csv', 'variants_base.csv', 'variants_best.csv']
    assert (out / 'convergence.png').read_bytes()[:8] == b'\x89PNG\r\n\x1a\n'
    assert not list(out.parent.glob('.first.partial-*'))
    trials = read_trials(out / 'trials.csv')
    assert len(trials) == 11 and trials[0]['origin'] == 'base'
    assert min(float(t['cost']) for t in trials) == best['value']
    assert 'lower' in (out / 'summary.md').read_text()


def test_two_runs_with_one_seed_give_the_same_trials(tuned):
    _, (first, second) = tuned
    assert read_trials(first / 'trials.csv') == read_trials(second / 'trials.csv')
    assert (first / 'best_gains.yaml').read_text() == (second / 'best_gains.yaml').read_text()


def test_the_parameter_file_holds_the_best_values_to_the_last_bit(tuned):
    spec_path, (out, _) = tuned
    summary = json.loads((out / 'summary.json').read_text())
    files = read_parameter_file(out / 'best_gains.yaml')
    assert list(files) == ['controller_node']
    values = {f'controller_node.{name}': value for name, value in files['controller_node'].items()}
    assert values == summary['best_trial']['values']
    spec = load_tune_spec(spec_path)
    again = cost_of(spec.cost, run_sweep(spec.candidate(values), workers=1), 12.0)
    assert again.value == summary['best_trial']['value']


@pytest.mark.parametrize('with_paper', [False, True], ids=['alone', 'over-paper.yaml'])
def test_a_controller_node_takes_the_parameter_file(tuned, with_paper):
    import rclpy
    from rclpy.context import Context

    from twmr_control.ros.controller_node import ControllerNode

    _, (out, _) = tuned
    best = json.loads((out / 'summary.json').read_text())['best_trial']['values']
    files = (['--params-file', str(PAPER_CONFIG)] if with_paper else []) + [
        '--params-file', str(out / 'best_gains.yaml')]
    context = Context()
    rclpy.init(args=['--ros-args', *files], context=context)
    try:
        node = ControllerNode(context=context)
        try:
            gains = node.config.gains
            assert list(gains.P) == best['controller_node.gains.P']
            assert list(gains.Q) == best['controller_node.gains.Q']
            assert (gains.C1, gains.C2, gains.C3, list(gains.K_v)) == (10.0, 16.0, 0.9,
                                                                      [1.5, 1.5])
        finally:
            node.destroy_node()
    finally:
        rclpy.try_shutdown(context=context)


def test_cmaes_is_seeded_too():
    spec = parse_tune_spec(tune_document(sampler='cmaes', trials=3)).with_options(variants=2)
    runs = [run_tune(spec, workers=1) for _ in range(2)]
    assert [[t.values, t.cost] for t in runs[0].trials] == [
        [t.values, t.cost] for t in runs[1].trials]
    assert [t.origin for t in runs[0].trials] == ['base', 'cmaes', 'cmaes', 'cmaes']


def test_trials_on_one_pool_of_two_workers_equal_those_in_this_process(monkeypatch):
    started = []
    original = engines.WorkerPool.__init__

    def counted(self, workers):
        started.append(workers)
        original(self, workers)

    monkeypatch.setattr(engines.WorkerPool, '__init__', counted)
    spec = parse_tune_spec(tune_document(trials=2)).with_options(variants=4)
    done = []
    pooled, alone = run_tune(spec, workers=2, progress=done.append), run_tune(spec, workers=1)
    assert started == [2]    # one pool for the base and both trials
    assert sum(done) == pytest.approx(3.0)   # each trial's progress, all of it
    assert pooled.workers == 2 and alone.workers == 1
    assert [[t.values, t.cost] for t in pooled.trials] == [
        [t.values, t.cost] for t in alone.trials]


def test_failed_variants_count_as_one_metre_and_invalid_ones_not_at_all():
    def metrics(rms, tv):
        return {'error_rms_mm': rms, 'torque_tv_nm_s': [tv, tv],
                'settling_time_s': {'1mm_0.5deg': None}}
    outcomes = [VariantOutcome(metrics(1.0, 10.0)), VariantOutcome(metrics(3.0, 30.0)),
                VariantOutcome(None, 'non-finite tau_r', 2.0),
                VariantOutcome(None, 'invalid: robot.m_c: expected a value > 0, got -1')]
    result = SweepResult(None, [{}] * 4, outcomes, 0.0, 'local', 1, 4)
    parts = cost_of(CostSpec(quantile=0.5, torque_tv_weight=0.01), result, 12.0)
    assert (parts.ok, parts.failed, parts.invalid) == (2, 1, 1)
    assert parts.quantile_term == 3.0  # median of 1, 3 and the failed 1000
    assert parts.torque_tv_nm_s == 40.0 and parts.value == 3.0 + 0.01 * 40.0
    assert parts.error_rms_p95_mm == pytest.approx(3.0 + 0.9 * (FAILED_ERROR_MM - 3.0))
    settling = cost_of(CostSpec('settling', 1.0, 0.0), result, 12.0)
    assert settling.value == 12.0  # never settled, or failed: the duration


BAD_SPECS = [
    ({'bounds': {'controller_node.gains.C9': [1.0, 2.0]}},
     "tune.bounds.controller_node.gains.C9: expected a numeric controller_node parameter "),
    ({'bounds': {'plant_node.robot.m_c': [30.0, 36.0]}},
     'got a parameter of another node'),
    ({'bounds': {'controller_node.odom_timeout_s': [0.1, 1.0]}},
     'got a parameter no simulation reads'),
    ({'bounds': {'controller_node.gains.C1': [5.0, 5.0]}},
     'tune.bounds.controller_node.gains.C1: expected low < high, got an empty range [5, 5]'),
    ({'bounds': {'controller_node.gains.C1': []}},
     'tune.bounds.controller_node.gains.C1: expected [low, high], got []'),
    ({'bounds': {'controller_node.gains.C1': [20.0, 5.0]}},
     'expected low < high, got an inverted range [20, 5]'),
    ({'bounds': {'controller_node.gains.Q': [[5.0, 60.0], [60.0, 5.0]]}},
     'tune.bounds.controller_node.gains.Q[1]: expected low < high, got an inverted range'),
    ({'bounds': {'controller_node.gains.C1': [-1.0, 5.0]}},
     "expected bounds within controller_node.gains.C1's range (0, 1e+06], got [-1, 5]"),
    ({'bounds': {'controller_node.gains.P': {'loguniform': [0.0, 5.0]}}},
     'expected low > 0 on a log scale, got 0'),
    ({'bounds': {'controller_node.gains.P': {'normal': [1.0, 0.1]}}},
     'expected [low, high], {uniform: [low, high]} or {loguniform: [low, high]}'),
    ({'bounds': {'controller_node.gains.Q': [[5.0], [60.0]]}},
     'gains.Q.low: expected a number or a list of 2 numbers, got [5.0]'),
    ({'bounds': {'plant_node.disturbance.phase_rad': [0.0, 1.0]}},
     'got a parameter of another node'),
    ({'cost': {'name': 'energy'}},
     "tune.cost.name: expected one of error_rms, error_max, settling, got 'energy'"),
    ({'cost': {'name': 'error_rms', 'weight': 1.0}},
     'tune.cost: expected keys among name, quantile, torque_tv_weight'),
    ({'sampler': 'grid'}, "tune.sampler: expected one of tpe, cmaes, got 'grid'"),
    ({'trials': 0}, 'tune.trials: expected a value >= 1'),
    ({'budget': 3}, 'tune: expected keys among bounds, trials, sampler, seed, cost'),
]


@pytest.mark.parametrize('changes, message', BAD_SPECS)
def test_bad_specs_are_one_line_naming_it_and_nothing_is_written(tmp_path, capsys, changes,
                                                                 message):
    spec = write_spec(tmp_path, tune_document(**changes))
    out = tmp_path / 'out'
    assert main(['tune', str(spec), '--workers', '1', '--out', str(out)]) == 2
    err = capsys.readouterr().err
    assert message in err and err.count('\n') == 1, err
    assert str(spec) in err
    assert not out.exists() and not list(tmp_path.glob('.out.partial-*'))


def test_a_tuned_parameter_cannot_be_swept_or_set_too():
    document = tune_document()
    document['parameters']['controller_node.gains.Q'] = {'uniform': [[10, 10], [20, 20]]}
    with pytest.raises(ParameterError, match='leaves alone, got one it draws'):
        parse_tune_spec(document)
    document = tune_document()
    document['set']['controller_node.gains.P'] = [2.0, 2.0]
    with pytest.raises(ParameterError, match='leaves alone, got one it sets'):
        parse_tune_spec(document)
    with pytest.raises(ParameterError, match=r'duration_s: expected a duration > 10 s'):
        parse_tune_spec({**tune_document(), 'duration_s': 8.0})


@pytest.mark.parametrize('options, message', [
    (['--trials', '0'], '--trials: expected a value >= 1'),
    (['--duration', '9'], '--duration: expected a duration > 10 s for the error_rms cost'),
    (['--scheduler', 'tcp://127.0.0.1:1'], '--scheduler: expected --engine dask'),
])
def test_bad_options_are_refused_before_anything_runs(tmp_path, capsys, options, message):
    spec = write_spec(tmp_path, tune_document())
    out = tmp_path / 'out'
    assert main(['tune', str(spec), *options, '--out', str(out)]) == 2
    assert message in capsys.readouterr().err
    assert not out.exists()


def test_an_unreachable_scheduler_is_one_line_with_its_address(tmp_path, capsys):
    pytest.importorskip('distributed')
    spec = write_spec(tmp_path, tune_document())
    out = tmp_path / 'out'
    started = time.monotonic()
    assert main(['tune', str(spec), '--engine', 'dask', '--scheduler', 'tcp://127.0.0.1:1',
                 '--out', str(out)]) == 2
    assert time.monotonic() - started < 15.0
    err = capsys.readouterr().err
    assert err.startswith('twmr tune: error: --scheduler tcp://127.0.0.1:1: cannot connect')
    assert err.count('\n') == 1
    assert not out.exists()


def test_no_progress_bar_when_not_on_a_terminal(tuned, tmp_path, capsys):
    spec, _ = tuned
    assert main(['tune', str(spec), '--trials', '1', '--variants', '1', '--workers', '1',
                 '--out', str(tmp_path / 'o')]) == 0
    captured = capsys.readouterr()
    assert captured.err == ''
    assert captured.out.startswith('2 evaluations of 1 variants: best cost ')
