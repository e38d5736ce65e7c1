# Copyright 2026 twmr developers
# Licensed under the Apache License, Version 2.0 (see LICENSE).
"""``twmr sweep``: Monte Carlo sweeps of a scenario, on one machine or a Dask cluster."""
from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

from twmr_sim.batch.engine import DEFAULT_CHUNK, PRECISIONS
from twmr_sim.cli.progress import on_terminal, progress
from twmr_sim.offline.outputs import default_run_dir
from twmr_sim.sweep.engines import check_engine, ENGINES, run_sweep
from twmr_sim.sweep.outputs import write_sweep
from twmr_sim.sweep.spec import load_spec
from twmr_sim.sweep.summary import cell_text


def handle_sweep(args: argparse.Namespace) -> int:
    """Run ``twmr sweep``: the spec's variants, their outputs and a one-line summary.

    Args:
        args: the parsed command line (``register``).

    Returns:
        The exit code, 0.

    Raises:
        TwmrError: a bad spec or option, or an engine that cannot run.
    """
    spec = load_spec(args.spec).with_options(args.variants, args.seed, args.duration,
                                             args.precision)
    check_engine(args.engine, args.scheduler)
    out = args.out or default_run_dir('sweep')
    with progress(spec.variants, 'variants', 'twmr sweep',
                  enabled=not args.quiet and on_terminal()) as bar:
        result = run_sweep(spec, engine=args.engine, workers=args.workers,
                           scheduler=args.scheduler, chunk=args.chunk, progress=bar.advance)
        bar.reach(spec.variants)  # the engines' fractional counts may fall short of it
    summary = write_sweep(out, result)
    q = summary['quantiles']
    print(f"{summary['variants']} variants: {summary['ok']} ok, {summary['failed']} failed, "
          f"{summary['invalid']} invalid; median settling 1cm/1deg "
          f"{cell_text(q['settling_time_s.1cm_1deg']['p50'])} s, median error RMS "
          f"{cell_text(q['error_rms_mm']['p50'])} mm; {result.wall_s:.1f} s "
          f"({summary['variants_per_s'] or 0:.1f} variants/s, {spec.precision})")
    print(f'outputs in {out}/')
    return 0


def register(subparsers: Any) -> None:
    """Add the ``sweep`` sub-command to ``subparsers``."""
    parser = subparsers.add_parser(
        'sweep', help='Monte Carlo sweep of a scenario (batch engine, optionally on Dask)',
        description='Simulate many variants of a scenario, drawn from the distributions of '
                    'a sweep spec (config/sweeps/*.yaml), and write per-variant metrics '
                    '(variants.csv) and their quantiles (summary.json, summary.md).')
    parser.add_argument('spec', type=Path, metavar='SPEC.yaml', help='the sweep spec')
    parser.add_argument('--variants', type=int, default=None, metavar='N',
                        help="number of variants (default: the spec's)")
    parser.add_argument('--seed', type=int, default=None, metavar='S',
                        help="seed of every draw (default: the spec's)")
    add_run_options(parser, 'sweep')
    parser.add_argument('--precision', choices=PRECISIONS, default=None,
                        help="exact: each variant equals its single run to the last bit; "
                             "fast: each control period in as few RK4 steps as keep them "
                             "<= 10 ms (one instead of ten at the paper's rates), 3.5x less "
                             "CPU, off by more than 1 %% near stability limits (README) "
                             "(default: the spec's, else exact)")
    parser.set_defaults(handler=handle_sweep)


def add_run_options(parser: Any, command: str) -> None:
    """Add the options of a command that runs sweeps (``sweep``, ``tune``) to ``parser``.

    --duration, --out, --chunk, --engine, --scheduler, --workers and --quiet, as
    ``run_sweep`` takes them.
    """
    parser.add_argument('--duration', type=float, default=None, metavar='S',
                        help="simulated time per variant [s] (default: the spec's, else the "
                             "path's duration)")
    parser.add_argument('--out', type=Path, default=None, metavar='DIR',
                        help=f'output folder (default: runs/<time>-{command})')
    parser.add_argument('--chunk', type=int, default=None, metavar='K',
                        help=f'at most K variants per task and batch (default {DEFAULT_CHUNK}; '
                             'memory ~40 kB per variant of a batch)')
    parser.add_argument('--engine', choices=ENGINES, default='local',
                        help='local: this machine (default; with --workers > 1 one process '
                             'pool for the whole run); dask: a Dask distributed cluster (pip '
                             'install .[cluster])')
    parser.add_argument('--scheduler', default=None, metavar='ADDRESS',
                        help='dask: address of a running scheduler, e.g. tcp://10.0.0.5:8786 '
                             '(default: one LocalCluster on this machine for the whole run)')
    parser.add_argument('--workers', type=int, default=None, metavar='W',
                        help='local: worker processes (default: the CPU count; 1 = this '
                             'process); dask LocalCluster: workers (default 2)')
    parser.add_argument('--quiet', action='store_true', help='no progress bar')
