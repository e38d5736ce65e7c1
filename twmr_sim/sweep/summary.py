# Copyright 2026 twmr developers
# Licensed under the Apache License, Version 2.0 (see LICENSE).
"""The sweep's summary: counts, quantiles of the metrics, failures; as JSON and markdown."""
from __future__ import annotations

import math
from typing import Any, Callable, Dict, Mapping, Optional, Sequence

import numpy as np

from twmr_sim.offline.scenario import Scenario
from twmr_sim.sweep.engines import INVALID, status, SweepResult
from twmr_sim.sweep.overrides import override_strings

# Quantiles in summary.json / summary.md: name → how to read it from a variant's metrics.
SUMMARY_METRICS: Dict[str, Callable[[Mapping[str, Any]], Optional[float]]] = {
    'settling_time_s.1cm_1deg': lambda m: m['settling_time_s']['1cm_1deg'],
    'settling_time_s.1mm_0.5deg': lambda m: m['settling_time_s']['1mm_0.5deg'],
    'error_rms_mm': lambda m: m['error_rms_mm'],
    'error_max_mm': lambda m: m['error_max_mm'],
    'torque_peak_nm': lambda m: max(m['torque_peak_nm']),
}
QUANTILES = (0.05, 0.5, 0.95)


def quantiles(values: Sequence[Optional[float]]) -> Dict[str, Any]:
    """Summarise values by their 5, 50 and 95 % points (linear interpolation).

    Args:
        values: one metric of the variants; None counts as +∞ (e.g. never settled).

    Returns:
        ``n``, ``none`` (how many were None) and ``p5``, ``p50``, ``p95``; a quantile that
        falls among the None values is None.
    """
    data = np.sort(np.array([math.inf if v is None else float(v) for v in values]))
    summary: Dict[str, Any] = {'n': int(data.size),
                               'none': int(np.isinf(data).sum())}
    for q in QUANTILES:
        label = f'p{round(100 * q)}'
        if data.size == 0:
            summary[label] = None
            continue
        position = q * (data.size - 1)
        low, high = math.floor(position), math.ceil(position)
        fraction = position - low
        if fraction == 0.0 or not math.isfinite(data[high]):
            value = data[low] if fraction == 0.0 else math.inf
        else:
            value = data[low] + fraction * (data[high] - data[low])
        summary[label] = float(value) if math.isfinite(value) else None
    return summary


def sweep_summary(result: SweepResult) -> Dict[str, Any]:
    """Return summary.json's content.

    Args:
        result: the finished sweep.

    Returns:
        The spec and run settings, counts by status, ``quantiles`` of ``SUMMARY_METRICS``
        over the variants that ran through, and ``failures`` with the ``--set`` strings
        that reproduce each.
    """
    spec = result.spec
    ok = [o for o in result.outcomes if o.ok]
    failures = []
    for index, (values, outcome) in enumerate(zip(result.values, result.outcomes)):
        if not outcome.ok:
            failures.append({'index': index, 'status': status(outcome),
                             'reason': outcome.failure, 'failed_at_s': outcome.failed_at_s,
                             'parameters': values, 'set': override_strings(values)})
    duration = spec.duration_s
    if duration is None:  # the base scenario's path duration
        duration = Scenario.from_parameters(spec.base_files()).duration_s
    return {
        'spec': str(spec.path) if spec.path else None,
        'description': spec.description,
        'base': str(spec.base),
        'scenario': str(spec.scenario) if spec.scenario is not None else None,
        'variants': len(result.outcomes),
        'seed': spec.seed,
        'duration_s': duration,
        'precision': spec.precision,
        'engine': result.engine,
        'workers': result.workers,
        'chunk_size': result.chunk_size,
        'wall_s': result.wall_s,
        'variants_per_s': len(result.outcomes) / result.wall_s if result.wall_s > 0 else None,
        'peak_rss_mb': _finite_or_none(result.peak_rss_mb),
        'ok': len(ok),
        'failed': sum(status(o) == 'failed' for o in result.outcomes),
        'invalid': sum(status(o) == INVALID for o in result.outcomes),
        'quantiles': {name: quantiles([read(o.metrics) for o in ok])  # type: ignore[arg-type]
                      for name, read in SUMMARY_METRICS.items()},
        'parameters': {d.name: {d.kind: [np.asarray(a).tolist() if d.kind != 'choice' else a
                                         for a in d.args]} for d in spec.parameters},
        'fixed': spec.fixed,
        'failures': failures,
    }


def _finite_or_none(value: float) -> Optional[float]:
    """Return ``value`` as a float, or None when it is not finite."""
    return float(value) if math.isfinite(value) else None


def cell_text(value: Optional[float]) -> str:
    """Return a quantile as text, 4 significant digits; ``–`` for None."""
    return '–' if value is None else f'{value:.4g}'


def summary_markdown(summary: Mapping[str, Any]) -> str:
    """Return summary.md: the content of ``sweep_summary`` for people.

    Args:
        summary: ``sweep_summary``'s result.

    Returns:
        Markdown text.
    """
    lines = [f"# Sweep {summary['spec'] or ''}".rstrip(), '']
    if summary['description']:
        lines += [summary['description'].strip(), '']
    lines += [
        f"{summary['variants']} variants (seed {summary['seed']}, base {summary['base']}, "
        f"{summary['duration_s']:g} s each): {summary['ok']} ok, "
        f"{summary['failed']} failed, {summary['invalid']} invalid.",
        f"Engine {summary['engine']}, {summary['workers']} worker(s), chunks of "
        f"{summary['chunk_size']}, precision {summary['precision']}: "
        f"{summary['wall_s']:.1f} s wall ({summary['variants_per_s'] or 0:.1f} variants/s).",
        '',
        '| metric (variants that ran through) | 5 % | 50 % | 95 % | none |',
        '| --- | ---: | ---: | ---: | ---: |']
    for name, q in summary['quantiles'].items():
        lines.append(f"| {name} | {cell_text(q['p5'])} | {cell_text(q['p50'])} "
                     f"| {cell_text(q['p95'])} | {q['none']} |")
    lines += ['', '"none": not settled by the end (settling times; counted as +∞ in the '
              'quantiles).', '']
    if summary['failures']:
        if summary['precision'] == 'exact':
            how = ('Each reproduces alone with `twmr run --offline` and these `--set`s '
                   '(plus the spec\'s `set`).')
        else:
            how = ('Found in `fast` precision: a failure may not reproduce alone. Single runs '
                   '(`twmr run --offline` and these `--set`s, plus the spec\'s `set`) match '
                   '`--precision exact`.')
        lines += ['## Failures', '', how, '']
        for failure in summary['failures']:
            at = ('' if failure['failed_at_s'] is None
                  else f" at t = {failure['failed_at_s']:g} s")
            lines.append(f"- variant {failure['index']}: {failure['reason']}{at}: "
                         + ' '.join(f'`--set {text}`' for text in failure['set']))
        lines.append('')
    return '\n'.join(lines)
