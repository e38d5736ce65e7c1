# Copyright 2026 twmr developers
# Licensed under the Apache License, Version 2.0 (see LICENSE).
"""``twmr compare``: every scenario under every control law, offline, side by side.

Each cell of the matrix is one offline run of ``config/scenarios/SCENARIO.yaml`` (layered
over config/paper.yaml) with ``controller_node.law=LAW`` on top, so the laws share the
kinematic controller, the computed-torque structure and the gains (controller.py): a
difference between cells is the switching and integral terms, nothing else. Metrics are
those of ``metrics.json``, on the true state.

Outputs (written atomically into ``--out``): ``comparison.json`` (one entry per cell: the
metrics plus ``scenario`` and ``law``), ``comparison.md`` (a table) and ``comparison.png``
(error RMS and torque total variation per scenario and law).
"""
from __future__ import annotations

import argparse
import json
from pathlib import Path
from typing import Any, Callable, Dict, List, Optional, Sequence, Tuple

from twmr_control.core.controller import LAWS
from twmr_control.core.errors import ParameterError
from twmr_sim.offline.outputs import default_run_dir, staged_output
from twmr_sim.offline.runner import run_offline
from twmr_sim.offline.scenario import available_scenarios, Scenario

Cell = Dict[str, Any]


def scenario_label(name_or_file: str) -> str:
    """The name a scenario has in the tables: NAME, or a file's stem."""
    text = str(name_or_file)
    return Path(text).stem if '/' in text or text.endswith(('.yaml', '.yml')) else text


def parse_list(text: Optional[str], allowed: Sequence[str], option: str) -> List[str]:
    """``a,b,c`` → ['a', 'b', 'c'] (None → all ``allowed``); unknown names are an error."""
    if text is None:
        return list(allowed)
    names = [name.strip() for name in text.split(',') if name.strip()]
    if not names:
        raise ParameterError(f'{option}: expected a comma-separated list, got {text!r}')
    unknown = [name for name in names if name not in allowed]
    if unknown:
        raise ParameterError(f'{option}: unknown {", ".join(unknown)}; expected some of '
                             f'{", ".join(allowed)}')
    return names


def load_matrix(scenarios: Sequence[str], laws: Sequence[str],
                duration_s: Optional[float] = None) -> List[Tuple[str, str, Scenario]]:
    """Build (and so validate) every cell's Scenario before anything runs.

    Returns:
        ``[(scenario_name, law, Scenario), …]`` in table order (scenario-major).
    """
    return [(scenario_label(name), law,
             Scenario.load(overrides=[f'controller_node.law={law}'], duration_s=duration_s,
                           scenario=name))
            for name in scenarios for law in laws]


def run_matrix(scenarios: Sequence[str], laws: Sequence[str],
               duration_s: Optional[float] = None,
               progress: Optional[Callable[[Cell], None]] = None) -> List[Cell]:
    """Run every scenario under every law offline; one metrics dict per cell.

    Every cell's parameters are checked (``load_matrix``) before the first run starts.

    Args:
        scenarios: scenario NAMEs (config/scenarios) or files.
        laws: names from ``controller.LAWS``.
        duration_s: simulated time of every run [s] (default: the path's duration).
        progress: called with each finished cell.

    Returns:
        ``[{'scenario': …, 'law': …, **metrics}, …]``, metrics as in metrics.json.
    """
    cells: List[Cell] = []
    for name, law, scenario in load_matrix(scenarios, laws, duration_s):
        cell = {'scenario': name, 'law': law, **run_offline(scenario).metrics()}
        cells.append(cell)
        if progress is not None:
            progress(cell)
    return cells


def _fmt(value: Optional[float], spec: Optional[str] = None) -> str:
    """One table entry; None (no value) is ``—``.

    With ``spec``, ``format(value, spec)``; otherwise 3 significant digits without exponent
    over 0.01…10⁵ (whole numbers from 100 on) and an exponent outside.
    """
    if value is None:
        return '—'
    if spec is not None:
        return format(value, spec)
    size = abs(value)
    if size == 0.0:
        return '0'
    if size >= 1e5 or size < 0.01:
        return f'{value:.2e}'
    return f'{value:.0f}' if size >= 100.0 else f'{value:.3g}'


def _pair(values: Sequence[Optional[float]], spec: Optional[str] = None) -> str:
    return ' / '.join(_fmt(value, spec) for value in values)


MARKDOWN_COLUMNS = ('scenario', 'law', 'settling 1 cm/1° [s]', 'error RMS [mm]',
                    'error max [mm]', 'v std [mm/s]', 'torque peak R/L [N·m]',
                    'torque TV R/L [N·m/s]')


def comparison_markdown(cells: Sequence[Cell], command: str = '') -> str:
    """The readable table of ``comparison.md`` (one row per cell)."""
    duration = cells[0]['duration_s'] if cells else 0.0
    lines = ['# Scenario × control law comparison', '']
    if command:
        lines += [f'Command: `{command}`', '']
    lines += [f'Offline runs of {duration:g} s simulated time. Metrics on the true state '
              '(metrics.json); error RMS/max, v std and torque TV over t > 10 s; settling: '
              'first time after which |e1|, |e2| < 1 cm and |e3| < 1° hold to the end '
              '(— = not settled); TV = total variation of the commanded torque per second.',
              '',
              '| ' + ' | '.join(MARKDOWN_COLUMNS) + ' |',
              '|' + '|'.join(' --- ' if i < 2 else ' ---: ' for i in range(
                  len(MARKDOWN_COLUMNS))) + '|']
    for cell in cells:
        row = (cell['scenario'], cell['law'],
               _fmt(cell['settling_time_s']['1cm_1deg'], '.2f'),
               _fmt(cell['error_rms_mm']), _fmt(cell['error_max_mm']),
               _fmt(cell['v_std_mm_s']),
               _pair(cell['torque_peak_nm'], '.1f'), _pair(cell['torque_tv_nm_s']))
        lines.append('| ' + ' | '.join(row) + ' |')
    return '\n'.join(lines) + '\n'


def _mean_or_nan(values: Sequence[Optional[float]]) -> float:
    finite = [value for value in values if value is not None]
    return sum(finite) / len(finite) if finite else float('nan')


def plot_comparison(cells: Sequence[Cell], path: Path) -> None:
    """Grouped bars per scenario and law: error RMS [mm] and torque TV [N·m/s], log scales."""
    import matplotlib
    matplotlib.use('Agg')
    from matplotlib.figure import Figure
    import numpy as np

    scenarios = list(dict.fromkeys(cell['scenario'] for cell in cells))
    laws = list(dict.fromkeys(cell['law'] for cell in cells))
    lookup = {(cell['scenario'], cell['law']): cell for cell in cells}
    figure = Figure(figsize=(max(6.0, 1.1 * len(scenarios) + 2.0), 7.0), layout='constrained')
    top, bottom = figure.subplots(2, 1, sharex=True)
    centres = np.arange(len(scenarios))
    width = 0.8 / max(1, len(laws))
    for i, law in enumerate(laws):
        offsets = centres + (i - (len(laws) - 1) / 2.0) * width
        rms = [float('nan') if (s, law) not in lookup or lookup[s, law]['error_rms_mm'] is None
               else lookup[s, law]['error_rms_mm'] for s in scenarios]
        tv = [_mean_or_nan(lookup[s, law]['torque_tv_nm_s']) if (s, law) in lookup
              else float('nan') for s in scenarios]
        top.bar(offsets, rms, width, label=law)
        bottom.bar(offsets, tv, width, label=law)
    duration = cells[0]['duration_s'] if cells else 0.0
    top.set_yscale('log')
    top.set_ylabel('error RMS [mm]')
    top.set_title(f'Position error RMS over t > 10 s ({duration:g} s offline runs)',
                  fontsize='medium')
    top.legend(title='law', fontsize='small')
    top.grid(axis='y', which='both', alpha=0.3)
    bottom.set_yscale('log')
    bottom.set_ylabel('torque TV [N·m/s]')
    bottom.set_title('Torque total variation per second over t > 10 s, mean of the two '
                     'wheels', fontsize='medium')
    bottom.set_xlabel('scenario')
    bottom.set_xticks(centres, scenarios, rotation=30, ha='right')
    bottom.grid(axis='y', which='both', alpha=0.3)
    figure.savefig(path, dpi=120)


def write_comparison(out: Path, cells: Sequence[Cell], command: str = '') -> None:
    """Write comparison.json, comparison.md and comparison.png into ``out`` (atomically)."""
    with staged_output(out) as staging:
        (staging / 'comparison.json').write_text(json.dumps(list(cells), indent=2) + '\n')
        (staging / 'comparison.md').write_text(comparison_markdown(cells, command))
        plot_comparison(cells, staging / 'comparison.png')


def handle_compare(args: argparse.Namespace) -> int:
    """``twmr compare``: check every cell, run the matrix, write the three files."""
    if args.scenarios is None:  # nominal first: the row every other is read against
        scenarios = sorted(available_scenarios(), key=lambda name: (name != 'nominal', name))
    else:
        scenarios = [name.strip() for name in args.scenarios.split(',') if name.strip()]
    if not scenarios:
        raise ParameterError(f'--scenarios: expected a comma-separated list of scenario '
                             f'names, got {args.scenarios!r}')
    laws = parse_list(args.laws, LAWS, '--laws')
    out = args.out or default_run_dir('compare')
    command = 'twmr compare' + ''.join(
        f' --{name} {value}' for name, value in (('scenarios', args.scenarios),
                                                ('laws', args.laws),
                                                ('duration', args.duration))
        if value is not None)

    def report(cell: Cell) -> None:
        print(f"{cell['scenario']:>26} × {cell['law']:<26} error RMS "
              f"{_fmt(cell['error_rms_mm'])} mm, {_fmt(cell['wall_s'], '.1f')} s wall",
              flush=True)

    cells = run_matrix(scenarios, laws, args.duration, progress=report)
    write_comparison(out, cells, command)
    print(f'outputs in {out}/')
    return 0


def register(subparsers: Any) -> None:
    """Add ``twmr compare`` to the command line (twmr_sim.cli)."""
    parser = subparsers.add_parser(
        'compare', help='run scenarios × control laws offline and tabulate their metrics',
        description='Run every scenario (config/scenarios) under every control law offline '
                    'and write comparison.json, comparison.md and comparison.png.')
    parser.add_argument('--scenarios', default=None, metavar='A,B,…',
                        help='scenario names or files (default: all in config/scenarios)')
    parser.add_argument('--laws', default=None, metavar='LAW,…',
                        help=f'control laws (default: all: {",".join(LAWS)})')
    parser.add_argument('--duration', type=float, default=None, metavar='S',
                        help="simulated time of each run [s] (default: the path's duration)")
    parser.add_argument('--out', type=Path, default=None, metavar='DIR',
                        help='output folder (default: runs/<time>-compare)')
    parser.set_defaults(handler=handle_compare)
