# Copyright 2026 twmr developers
# Licensed under the Apache License, Version 2.0 (see LICENSE).
"""``twmr tune``: controller gains tuned for a robustness cost over a sweep's variants."""
from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

from twmr_sim.cli.progress import on_terminal, progress
from twmr_sim.cli.sweep import add_run_options
from twmr_sim.offline.outputs import default_run_dir
from twmr_sim.sweep.summary import cell_text
from twmr_sim.tune.outputs import PARAMETER_FILE, value_text, write_tune
from twmr_sim.tune.spec import load_tune_spec, SAMPLERS
from twmr_sim.tune.study import run_tune, TrialRecord


def handle_tune(args: argparse.Namespace) -> int:
    """Run ``twmr tune``: the trials, their outputs and a short summary.

    Args:
        args: the parsed command line (``register``).

    Returns:
        The exit code, 0.

    Raises:
        TwmrError: a bad spec or option, Optuna or Dask missing, or a scheduler that
            cannot be reached; nothing is written then.
    """
    spec = load_tune_spec(args.spec).with_options(
        trials=args.trials, seed=args.seed, sampler=args.sampler, variants=args.variants,
        duration_s=args.duration)
    out = args.out or default_run_dir('tune')
    unit = spec.cost.metric.unit
    with progress(spec.trials + 1, 'trials', 'twmr tune',
                  enabled=not args.quiet and on_terminal()) as bar:
        def report(record: TrialRecord, best: TrialRecord) -> None:
            bar.reach(record.number + 1)
            bar.note(f'best {cell_text(best.cost.value)} {unit} (trial {best.number})')

        result = run_tune(spec, engine=args.engine, workers=args.workers,
                          scheduler=args.scheduler, chunk=args.chunk, progress=bar.advance,
                          on_trial=report)
    summary = write_tune(out, result)
    base, best = result.base.cost, result.best.cost
    change = summary['improvement_pct']
    print(f'{len(result.trials)} evaluations of {spec.sweep.variants} variants: best cost '
          f'{cell_text(best.value)} {unit} (trial {result.best.number}) against the base '
          f"gains' {cell_text(base.value)} {unit}"
          + (' (no trial beat them)' if result.best is result.base
             else f' ({change:.1f} % lower)' if change is not None else '')
          + f'; 95th percentile error RMS {cell_text(base.error_rms_p95_mm)} -> '
          f'{cell_text(best.error_rms_p95_mm)} mm; {result.wall_s:.1f} s')
    print('best: ' + ', '.join(f'{name}={value_text(value)}'
                               for name, value in result.best.values.items()))
    print(f'outputs in {out}/ (parameter file {out / PARAMETER_FILE})')
    return 0


def register(subparsers: Any) -> None:
    """Add the ``tune`` sub-command to ``subparsers``."""
    parser = subparsers.add_parser(
        'tune', help='tune controller gains on a Monte Carlo sweep (Optuna: TPE or CMA-ES)',
        description='Minimise a robustness cost (default: 95th percentile of the error RMS '
                    'over the variants + a weighted torque total variation) over the '
                    'controller_node parameters a tune spec bounds, every trial on the same '
                    'variants; write the best as a ROS 2 parameter file, trials.csv, '
                    'convergence.png and summary.json / summary.md.')
    parser.add_argument('spec', type=Path, metavar='SPEC.yaml',
                        help='a sweep spec with a tune section')
    parser.add_argument('--trials', type=int, default=None, metavar='N',
                        help="trials after the base gains (default: the spec's)")
    parser.add_argument('--sampler', choices=SAMPLERS, default=None,
                        help="Optuna sampler (default: the spec's, else tpe)")
    parser.add_argument('--seed', type=int, default=None, metavar='S',
                        help="the sampler's seed (default: the spec's tune.seed, else its seed)")
    parser.add_argument('--variants', type=int, default=None, metavar='N',
                        help="variants per trial (default: the spec's)")
    add_run_options(parser, 'tune')
    parser.set_defaults(handler=handle_tune)
