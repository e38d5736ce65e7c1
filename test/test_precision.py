# Copyright 2026 twmr developers
# Licensed under the Apache License, Version 2.0 (see LICENSE).
"""The batch engine's ``fast`` precision against ``exact``, and the option that picks it.

``fast`` integrates each control period in as few RK4 steps as keep them <= 10 ms (at the
paper's rates one step instead of ten). On the shipped robustness sweep (all 1000 variants,
the full path) every variant keeps its error RMS and max within 1 % and its settling times
within one control period of ``exact``, which is why that spec takes ``fast``. ``exact``
stays the engine's default: on gains.yaml a few variants near the sampled loop's stability
limit (Ts·Q ≈ 2) react to any change of the plant's steps by more than that, two of them
even to a one-ulp change of libm's sin and cos (README, "Monte Carlo sweeps").
"""
from __future__ import annotations

import json
from pathlib import Path

import pytest
import yaml

from twmr_control.core.errors import ParameterError
from twmr_sim.batch import kernels
from twmr_sim.batch.engine import plant_steps, run_batch
from twmr_sim.cli.main import main
from twmr_sim.offline.scenario import Scenario
from twmr_sim.sweep.engines import run_sweep
from twmr_sim.sweep.spec import load_spec, parse_spec

SWEEPS = Path(__file__).resolve().parents[1] / 'config' / 'sweeps'


def test_fast_keeps_every_robustness_variant_within_one_percent_of_exact():
    spec = load_spec(SWEEPS / 'robustness.yaml')
    assert spec.variants == 1000 and spec.duration_s is None and spec.precision == 'fast'
    period = Scenario.from_parameters(spec.base_files()).control_period_ns * 1e-9
    exact = run_sweep(spec.with_options(precision='exact'), workers=1)
    fast = run_sweep(spec, workers=1)
    for index, (reference, outcome) in enumerate(zip(exact.outcomes, fast.outcomes)):
        assert reference.ok and outcome.ok, (index, reference.failure, outcome.failure)
        for key in ('error_rms_mm', 'error_max_mm'):
            assert outcome.metrics[key] == pytest.approx(reference.metrics[key], rel=0.01), (
                index, key)
        for band, settled in reference.metrics['settling_time_s'].items():
            fast_settled = outcome.metrics['settling_time_s'][band]
            assert (settled is None) == (fast_settled is None), (index, band)
            if settled is not None:
                assert abs(fast_settled - settled) <= period + 1e-9, (index, band)


def test_fast_matches_on_numpy_and_compiled(monkeypatch):
    scenarios = [Scenario.load(overrides=['plant_node.disturbance.kind=sinusoid',
                                          'plant_node.disturbance.amplitude=[0.3, 0.2]',
                                          f'controller_node.gains.C1={c1}'], duration_s=11.0)
                 for c1 in (8.0, 12.0)]
    compiled = run_batch(scenarios, precision='fast')
    exact = run_batch(scenarios)
    monkeypatch.setattr(kernels, 'batch_hold', lambda: None)   # the numpy path
    on_numpy = run_batch(scenarios, precision='fast')
    for fast, numpy_fast, reference in zip(compiled, on_numpy, exact):
        assert numpy_fast.metrics['error_rms_mm'] == pytest.approx(
            fast.metrics['error_rms_mm'], rel=1e-12)
        assert fast.metrics != reference.metrics     # fewer plant steps: other last bits
        assert fast.metrics['error_rms_mm'] == pytest.approx(
            reference.metrics['error_rms_mm'], rel=1e-6)


@pytest.mark.parametrize('overrides, expected', [
    ([], ((1_000_000, 10), (10_000_000, 1))),               # the paper: 100 Hz control, 1 kHz
    (['/**.control_rate_hz=20.0'], ((1_000_000, 50), (10_000_000, 5))),
    (['plant_node.rate_hz=500.0'], ((2_000_000, 5), (10_000_000, 1))),
])
def test_plant_steps(overrides, expected):
    scenario = Scenario.load(overrides=overrides, duration_s=1.0)
    assert (plant_steps(scenario), plant_steps(scenario, 'fast')) == expected


def test_precision_is_exact_unless_asked():
    scenario = Scenario.load(duration_s=1.0)
    assert run_batch([scenario]) == run_batch([scenario], precision='exact')
    assert parse_spec({'variants': 2, 'parameters': {
        'controller_node.gains.C1': {'uniform': [8.0, 12.0]}}}).precision == 'exact'
    with pytest.raises(ParameterError, match="precision: expected one of exact, fast, got 'r"):
        run_batch([scenario], precision='rough')


def test_spec_and_command_line_take_the_precision(tmp_path, capsys):
    document = {'variants': 2, 'duration_s': 11.0, 'precision': 'fast', 'parameters': {
        'controller_node.gains.C1': {'uniform': [8.0, 12.0]}}}
    assert parse_spec(document).precision == 'fast'
    assert parse_spec(document).with_options(precision='exact').precision == 'exact'
    with pytest.raises(ParameterError, match=r"sweep spec: precision: expected one of exact, "
                                             r"fast, got 'rough'"):
        parse_spec({**document, 'precision': 'rough'})
    spec_path = tmp_path / 'spec.yaml'
    spec_path.write_text(yaml.safe_dump({**document, 'precision': 'exact'}))
    assert main(['sweep', str(spec_path), '--precision', 'fast', '--workers', '1', '--quiet',
                 '--out', str(tmp_path / 'out')]) == 0
    assert '2 variants: 2 ok' in capsys.readouterr().out
    summary = json.loads((tmp_path / 'out' / 'summary.json').read_text())
    assert summary['precision'] == 'fast'
    with pytest.raises(SystemExit):
        main(['sweep', str(spec_path), '--precision', 'rough'])
