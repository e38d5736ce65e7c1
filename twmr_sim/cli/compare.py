# Copyright 2026 twmr developers
# Licensed under the Apache License, Version 2.0 (see LICENSE).
"""``twmr compare``: the command line of ``twmr_sim.analysis.compare``."""
from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

from twmr_sim.analysis.compare import (
    Cell,
    COMPARE_LAWS,
    format_value,
    KC_TWIST,
    load_matrix,
    parse_list,
    parse_scenarios,
    run_matrix,
    write_comparison,
)
from twmr_sim.cli.progress import progress
from twmr_sim.offline.outputs import default_run_dir
from twmr_sim.plant.parameters import ENGINES


def handle_compare(args: argparse.Namespace) -> int:
    """``twmr compare``: check every cell, run the matrix, write the three files."""
    scenarios = parse_scenarios(args.scenarios)
    laws = parse_list(args.laws, COMPARE_LAWS, '--laws')
    plants = None if args.plants is None else parse_list(args.plants, ENGINES, '--plants')
    out = args.out or default_run_dir('compare')
    command = 'twmr compare' + ''.join(
        f' --{name} {value}' for name, value in (('scenarios', args.scenarios),
                                                ('laws', args.laws),
                                                ('plants', args.plants),
                                                ('duration', args.duration))
        if value is not None)

    cell_count = len(load_matrix(scenarios, laws, args.duration, plants))
    with progress(cell_count, 'cells', 'twmr compare') as bar:
        def report(cell: Cell) -> None:
            bar.print(f"{cell['scenario']:>26} × {cell['law']:<26} on {cell['plant']:<6} "
                      f"error RMS {format_value(cell['error_rms_mm'])} mm, "
                      f"{format_value(cell['wall_s'], '.1f')} s wall")
            bar.advance(1)

        cells = run_matrix(scenarios, laws, args.duration, progress=report, plants=plants)
    write_comparison(out, cells, command)
    print(f'outputs in {out}/')
    return 0


def register(subparsers: Any) -> None:
    """Add ``twmr compare`` to the command line."""
    parser = subparsers.add_parser(
        'compare', help='run scenarios × control laws offline and tabulate their metrics',
        description='Run every scenario (config/scenarios) under every control law offline '
                    'and write comparison.json, comparison.md and comparison.png.')
    parser.add_argument('--scenarios', default=None, metavar='A,B,…',
                        help='scenario names or files (default: all in config/scenarios)')
    parser.add_argument('--laws', default=None, metavar='LAW,…',
                        help=f'control laws (default: all: {",".join(COMPARE_LAWS)}; '
                        f'{KC_TWIST}: the kinematic controller alone on cmd_vel to the '
                        f'velocity-servo plant)')
    parser.add_argument('--plants', default=None, metavar='PLANT,…',
                        help=f'run every cell on each of these plants ({",".join(ENGINES)}); '
                             "default: each scenario's own (plant_node.engine)")
    parser.add_argument('--duration', type=float, default=None, metavar='S',
                        help="simulated time of each run [s] (default: the path's duration)")
    parser.add_argument('--out', type=Path, default=None, metavar='DIR',
                        help='output folder (default: runs/<time>-compare)')
    parser.set_defaults(handler=handle_compare)
