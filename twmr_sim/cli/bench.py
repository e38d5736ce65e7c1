# Copyright 2026 twmr developers
# Licensed under the Apache License, Version 2.0 (see LICENSE).
"""``twmr bench``: the command line of ``twmr_sim.analysis.bench``."""
from __future__ import annotations

import argparse
import json
from pathlib import Path
from typing import Any

from twmr_sim.analysis.bench import BENCHES, run_benches
from twmr_sim.analysis.bench_table import format_table


def handle_bench(args: argparse.Namespace) -> int:
    """``twmr bench``: run the benches, print the table, write it as JSON with ``--out``."""
    result = run_benches(args.quick, args.only)
    print(format_table(result))
    if args.out:
        args.out.parent.mkdir(parents=True, exist_ok=True)
        args.out.write_text(json.dumps(result, indent=2) + '\n')
        print(f'written to {args.out}')
    return 0


def register(subparsers: Any) -> None:
    """Add ``twmr bench`` to the command line."""
    parser = subparsers.add_parser(
        'bench', help='measure every speed figure side by side',
        description='``twmr bench``: every speed figure of the project, measured side by side '
                    'in one run.')
    parser.add_argument('--quick', action='store_true', help='short runs (a smoke test)')
    parser.add_argument('--out', type=Path, default=None, metavar='FILE.json')
    parser.add_argument('--only', nargs='+', choices=sorted(BENCHES), default=None,
                        help='run only these rows')
    parser.set_defaults(handler=handle_bench)
