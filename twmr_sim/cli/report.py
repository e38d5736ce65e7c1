# Copyright 2026 twmr developers
# Licensed under the Apache License, Version 2.0 (see LICENSE).
"""The command line of ``twmr_sim.analysis``'s report and replay.

The sub-commands ``twmr report`` and ``twmr replay-check``.
"""
from __future__ import annotations

import argparse
from pathlib import Path
import sys
from typing import Any

from twmr_sim.analysis.replay import replay_check, replay_parameters
from twmr_sim.analysis.report import default_report_dir, recorded_wall_s, write_report
from twmr_sim.analysis.run_data import RunData
from twmr_sim.cli.run import scenario_overrides


def handle_report(args: argparse.Namespace) -> int:
    """``twmr report``: write the report folder of a run or a bag."""
    data = RunData(args.run, args.namespace)
    out = args.out or default_report_dir(args.run)
    write_report(data, out, recorded_wall_s(args.run))
    print(f'report of {data.source} ({len(data.timeseries)} steps, from {data.truth_topic}) '
          f'in {out}/report.md')
    if data.warning:
        print(f'twmr report: warning: {data.warning}', file=sys.stderr)
    return 0


def handle_replay_check(args: argparse.Namespace) -> int:
    """``twmr replay-check``: 0 when every recorded torque is reproduced exactly, else 1."""
    files = replay_parameters(args.run, args.config, scenario_overrides(args))
    check = replay_check(args.run, files, args.namespace)
    if check.warning:
        print(f'twmr replay-check: warning: {check.warning}', file=sys.stderr)
    if check.first is not None:  # a first mismatch
        t_ns, replayed, recorded = check.first
        print(f'replay-check: {check.mismatches} of {check.compared} torques differ (max '
              f'|Δτ| = {check.worst_nm:.3g} N·m); first at t = {t_ns * 1e-9:.3f} s: replayed '
              f'{replayed}, recorded {recorded}')
        return 1
    print(f'replay-check: all {check.compared} torques reproduced exactly')
    return 0


def register(subparsers: Any) -> None:
    """Add ``twmr report`` and ``twmr replay-check`` to the command line."""
    report = subparsers.add_parser(
        'report', help="a bag's metrics and the paper's figures (Fig. 4-8)",
        description='From a run folder or a bag holding ground_truth (or odom), reference and '
                    'wheel_torques: metrics.json, PNG figures and report.md.')
    report.add_argument('run', type=Path, metavar='BAG_OR_RUN_DIR')
    report.add_argument('--out', type=Path, default=None, metavar='DIR',
                        help='output folder (default: <run>/report)')
    report.add_argument('--namespace', default='', help='robot namespace of the topics')
    report.set_defaults(handler=handle_report)

    check = subparsers.add_parser(
        'replay-check', help="replay a bag's odom and reference through a fresh controller",
        description='Regression by replay: the recorded odometry and reference go through a '
                    'fresh controller; its torques must equal the recorded ones exactly.')
    check.add_argument('run', type=Path, metavar='BAG_OR_RUN_DIR')
    check.add_argument('--config', type=Path, default=None,
                       help="parameter file (default: the run's parameters.yaml, else the "
                            'paper)')
    check.add_argument('--set', dest='overrides', action='append', default=[],
                       metavar='NODE.PARAM=VALUE')
    check.add_argument('--namespace', default='', help='robot namespace of the topics')
    check.set_defaults(handler=handle_replay_check, switching=None)
