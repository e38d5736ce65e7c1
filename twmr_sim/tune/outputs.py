# Copyright 2026 twmr developers
# Licensed under the Apache License, Version 2.0 (see LICENSE).
"""The files of ``twmr tune``.

best_gains.yaml (a ROS 2 parameter file of the best parameters), trials.csv,
convergence.png, summary.json, summary.md, the variants of the base and the best
(variants_base.csv, variants_best.csv, as ``twmr sweep`` writes them) and the spec.
"""
from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any, Dict, List, Mapping, Tuple

from twmr_control.core.parameters import parameter_file_text
from twmr_sim.offline.outputs import staged_output
from twmr_sim.sweep.engines import SweepResult
from twmr_sim.sweep.outputs import variant_table, write_variants_csv
from twmr_sim.sweep.overrides import split_name
from twmr_sim.sweep.summary import cell_text, quantiles, SUMMARY_METRICS
from twmr_sim.tune.spec import bound_names
from twmr_sim.tune.study import TuneResult

PARAMETER_FILE = 'best_gains.yaml'
TRIAL_COLUMNS = ('trial', 'origin', 'cost', 'quantile_term', 'torque_tv_nm_s', 'ok', 'failed',
                 'invalid', 'error_rms_p50_mm', 'error_rms_p95_mm', 'best_cost', 'wall_s')


def value_text(value: Any) -> str:
    """Return a parameter value for people: 4 significant digits, lists element-wise."""
    if isinstance(value, (list, tuple)):
        return '[' + ', '.join(cell_text(float(v)) for v in value) + ']'
    return cell_text(float(value))


def best_parameter_text(result: TuneResult) -> str:
    """Return best_gains.yaml: the best values under ``controller_node``, with a header.

    The values are the ones the best trial ran, to the last bit; the file holds only the
    tuned parameters, to be layered over the spec's base (``--params-file`` twice).
    """
    spec, best = result.spec, result.best
    sweep = spec.sweep
    flat = {split_name(name, name)[1]: value for name, value in best.values.items()}
    unit = spec.cost.metric.unit
    layers = f'the base {sweep.base}' + (f' with the scenario {sweep.scenario}'
                                         if sweep.scenario is not None else '')
    header = [
        f'# twmr tune {spec.path or ""}: the best of {len(result.trials)} evaluations '
        f'(trial {best.number}, cost {cell_text(best.cost.value)} {unit}; the base gains: '
        f'{cell_text(result.base.cost.value)} {unit}).',
        f'# Tuned on {layers} and the spec\'s set; layer it over the same base:',
        f'#   controller_node --ros-args --params-file {sweep.base} --params-file '
        f'{PARAMETER_FILE}',
    ]
    return '\n'.join(header) + '\n' + parameter_file_text({'controller_node': flat})


def trial_table(result: TuneResult) -> Tuple[List[str], List[List[Any]]]:
    """Return trials.csv as a header and rows: ``TRIAL_COLUMNS``, then each element tuned.

    Args:
        result: the finished tuning run.

    Returns:
        The header and one row per trial (the base gains' first), None for empty.
    """
    keys = bound_names(result.spec.bounds)
    rows: List[List[Any]] = []
    best = math.inf
    for record in result.trials:
        best = min(best, record.cost.value)
        parts = record.cost
        elements: Dict[str, float] = {}
        for bound in result.spec.bounds:
            elements.update(bound.params(record.values[bound.name]))
        rows.append([record.number, record.origin, parts.value, parts.quantile_term,
                     parts.torque_tv_nm_s, parts.ok, parts.failed, parts.invalid,
                     parts.error_rms_p50_mm, parts.error_rms_p95_mm, best, record.wall_s]
                    + [elements[key] for key in keys])
    return list(TRIAL_COLUMNS) + keys, rows


def plot_convergence(result: TuneResult, path: Path) -> None:
    """Draw convergence.png: each trial's cost, the best so far and the base gains' cost."""
    from matplotlib.figure import Figure

    numbers = [record.number for record in result.trials]
    costs = [record.cost.value for record in result.trials]
    best_so_far = [min(costs[:i + 1]) for i in range(len(costs))]
    figure = Figure(figsize=(7.0, 4.0), layout='constrained')
    axes = figure.subplots()
    axes.plot(numbers, costs, 'o', color='0.6', markersize=4, label='trial')
    axes.step(numbers, best_so_far, where='post', color='tab:blue', label='best so far')
    axes.axhline(result.base.cost.value, color='tab:red', linestyle='--',
                 label='base gains')
    axes.plot([result.best.number], [result.best.cost.value], '*', color='tab:blue',
              markersize=12, label=f'best (trial {result.best.number})')
    finite = [cost for cost in costs if math.isfinite(cost) and cost > 0]
    if finite and max(finite) > 20 * min(finite):
        axes.set_yscale('log')
    axes.set_xlabel('trial (0: the base gains)')
    axes.set_ylabel(f'cost [{result.spec.cost.metric.unit}]')
    axes.set_title(f'twmr tune: {result.spec.sampler}, {result.spec.sweep.variants} variants '
                   'per trial')
    axes.grid(True, alpha=0.3)
    axes.legend()
    figure.savefig(path, dpi=100)


def _quantiles(sweep: SweepResult) -> Dict[str, Any]:
    """Return the sweep summary's quantiles of the variants that ran through."""
    ok = [outcome.metrics for outcome in sweep.outcomes if outcome.ok]
    return {name: quantiles([read(m) for m in ok if m is not None])
            for name, read in SUMMARY_METRICS.items()}


def tune_summary(result: TuneResult) -> Dict[str, Any]:
    """Return summary.json's content: the settings, the cost, the base and the best."""
    spec = result.spec
    base, best = result.base.cost.value, result.best.cost.value
    return {
        'spec': str(spec.path) if spec.path else None,
        'description': spec.sweep.description,
        'base': str(spec.sweep.base),
        'scenario': str(spec.sweep.scenario) if spec.sweep.scenario is not None else None,
        'variants': spec.sweep.variants,
        'variant_seed': spec.sweep.seed,
        'duration_s': result.duration_s,
        'sampler': spec.sampler,
        'seed': spec.seed,
        'trials': spec.trials,
        'cost': {'name': spec.cost.name, 'quantile': spec.cost.quantile,
                 'torque_tv_weight': spec.cost.torque_tv_weight,
                 'unit': spec.cost.metric.unit, 'definition': spec.cost.definition()},
        'bounds': {bound.name: bound.as_text() for bound in spec.bounds},
        'base_trial': {'values': result.base.values, **result.base.cost._asdict(),
                       'quantiles': _quantiles(result.base_sweep)},
        'best_trial': {'trial': result.best.number, 'values': result.best.values,
                       **result.best.cost._asdict(),
                       'quantiles': _quantiles(result.best_sweep)},
        'improvement_pct': (100.0 * (base - best) / base
                            if math.isfinite(base) and base > 0 else None),
        'engine': result.engine,
        'workers': result.workers,
        'wall_s': result.wall_s,
        'cpu_s': result.cpu_s,
        'parameter_file': PARAMETER_FILE,
    }


def _row(label: str, base: Any, best: Any) -> str:
    """Return one row of the base-vs-best table."""
    def text(value: Any) -> str:
        return value if isinstance(value, str) else cell_text(value)
    return f'| {label} | {text(base)} | {text(best)} |'


def summary_markdown(summary: Mapping[str, Any]) -> str:
    """Return summary.md: ``tune_summary``'s content for people."""
    base, best = summary['base_trial'], summary['best_trial']
    unit = summary['cost']['unit']
    improvement = summary['improvement_pct']
    lines = [f"# Tuning {summary['spec'] or ''}".rstrip(), '']
    if summary['description']:
        lines += [summary['description'].strip(), '']
    lines += [
        f"{summary['variants']} variants per trial (seed {summary['variant_seed']}, "
        f"{summary['duration_s']:g} s each, the same in every trial); sampler "
        f"{summary['sampler']} (seed {summary['seed']}): the base gains, then "
        f"{summary['trials']} trials. Engine {summary['engine']}, {summary['workers']} "
        f"worker(s): {summary['wall_s']:.1f} s wall, {summary['cpu_s']:.1f} s CPU.", '',
        f"Cost [{unit}]: {summary['cost']['definition']}.", '',
        f"| | base gains | best (trial {best['trial']}) |", '| --- | ---: | ---: |',
        _row(f'cost [{unit}]', base['value'], best['value']),
        _row(f"{100 * summary['cost']['quantile']:g}th percentile of the metric [{unit}]",
             base['quantile_term'], best['quantile_term']),
        _row('mean torque TV, both wheels [N·m/s]', base['torque_tv_nm_s'],
             best['torque_tv_nm_s']),
        _row('error RMS, median [mm]', base['error_rms_p50_mm'], best['error_rms_p50_mm']),
        _row('error RMS, 95th percentile [mm]', base['error_rms_p95_mm'],
             best['error_rms_p95_mm']),
        _row('settling 1 cm / 1°, median [s]',
             base['quantiles']['settling_time_s.1cm_1deg']['p50'],
             best['quantiles']['settling_time_s.1cm_1deg']['p50']),
        _row('variants failed', str(base['failed']), str(best['failed'])), '',
        (f"Best cost {cell_text(best['value'])} {unit} against the base gains' "
         f"{cell_text(base['value'])} {unit}"
         + (': no trial beat them.' if best['trial'] == 0
            else f': {improvement:.1f} % lower.' if improvement is not None else '.')), '',
        '| parameter | bounds | base gains | best |', '| --- | --- | ---: | ---: |']
    for name, bound in summary['bounds'].items():
        scale, (low, high) = next(iter(bound.items()))
        lines.append(f"| {name} | {scale} [{value_text(low)}, {value_text(high)}] | "
                     f"{value_text(base['values'][name])} | "
                     f"{value_text(best['values'][name])} |")
    lines += ['', f"The best values are in `{summary['parameter_file']}`: "
              f"`controller_node --ros-args --params-file {summary['base']} --params-file "
              f"{summary['parameter_file']}`.", '']
    return '\n'.join(lines)


def _write_variants(path: Path, sweep: SweepResult) -> None:
    """Write one sweep's variants.csv."""
    header, rows = variant_table(sweep)
    write_variants_csv(path, header, rows)


def write_tune(out: Path, result: TuneResult) -> Dict[str, Any]:
    """Write the tuning run's files into ``out``, atomically (``staged_output``).

    Args:
        out: the output folder.
        result: the finished tuning run.

    Returns:
        The summary, as written to summary.json.
    """
    summary = tune_summary(result)
    header, rows = trial_table(result)
    with staged_output(out) as staging:
        (staging / PARAMETER_FILE).write_text(best_parameter_text(result))
        write_variants_csv(staging / 'trials.csv', header, rows)
        plot_convergence(result, staging / 'convergence.png')
        (staging / 'summary.json').write_text(json.dumps(summary, indent=2) + '\n')
        (staging / 'summary.md').write_text(summary_markdown(summary))
        _write_variants(staging / 'variants_base.csv', result.base_sweep)
        _write_variants(staging / 'variants_best.csv', result.best_sweep)
        path = result.spec.path
        if path is not None and Path(path).is_file():
            (staging / 'spec.yaml').write_text(Path(path).read_text())
    return summary

