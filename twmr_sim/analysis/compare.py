# Copyright 2026 twmr developers
# Licensed under the Apache License, Version 2.0 (see LICENSE).
"""``twmr compare``: every scenario under every control law, offline, side by side.

Each cell is one offline run of ``config/scenarios/SCENARIO.yaml`` (over config/paper.yaml)
with ``controller_node.law=LAW`` on top, and ``plant_node.engine=PLANT`` when plants are
given (else the scenario's own plant); the pseudo-law ``kc_twist`` is the kinematic
controller alone on cmd_vel to the velocity-servo plant (``velocity``), beside KC + ISMC on
torques. Each cell's metrics are those of ``metrics.json``, on the true state. Outputs:
``comparison.json`` (one entry per cell: the metrics plus ``scenario``, ``law`` and
``plant``), ``comparison.md`` (a table) and ``comparison.png`` (error RMS and torque total
variation per scenario, law and plant).
"""
from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any, Callable, Dict, List, Optional, Sequence, Tuple

from twmr_control.core.controller import LAWS
from twmr_control.core.errors import ParameterError
from twmr_sim.offline.outputs import staged_output
from twmr_sim.offline.runner import run_offline
from twmr_sim.offline.scenario import available_scenarios, Scenario

Cell = Dict[str, Any]
#: The kinematic controller alone (Eq. 18) on cmd_vel to a velocity-servo robot.
KC_TWIST = 'kc_twist'
TORQUE_INTERFACE = ('controller_node.output=torque', 'plant_node.input=torque')
VELOCITY_INTERFACE = ('controller_node.output=twist', 'plant_node.input=velocity')
#: What ``--laws`` takes: the control laws and ``KC_TWIST``.
COMPARE_LAWS = (*LAWS, KC_TWIST)


def scenario_label(name_or_file: str) -> str:
    """The name a scenario has in the tables: NAME, or a file's stem."""
    text = str(name_or_file)
    return Path(text).stem if '/' in text or text.endswith(('.yaml', '.yml')) else text


def parse_list(text: Optional[str], allowed: Sequence[str], option: str) -> List[str]:
    """The names of a comma-separated option.

    Args:
        text: ``a,b,c``; None: all of ``allowed``.
        allowed: The names it may hold.
        option: The option's name, for the error.

    Returns:
        ``['a', 'b', 'c']``, in the order given.

    Raises:
        ParameterError: ``text`` holds no name, or one not in ``allowed``.
    """
    if text is None:
        return list(allowed)
    names = [name.strip() for name in text.split(',') if name.strip()]
    if not names:
        raise ParameterError(f'{option}: expected a comma-separated list, got {text!r}')
    unknown = [name for name in names if name not in allowed]
    if unknown:
        raise ParameterError(f'{option}: unknown {", ".join(unknown)}; expected some of '
                             f'{", ".join(allowed)}, got {text!r}')
    return names


def parse_scenarios(text: Optional[str]) -> List[str]:
    """The scenarios of ``--scenarios``.

    Args:
        text: ``a,b,c`` of NAMEs or files; None: every scenario of ``config/scenarios``,
            ``nominal`` first (the row every other is read against).

    Returns:
        The scenario NAMEs or files.

    Raises:
        ParameterError: ``text`` holds no name.
    """
    if text is None:
        return sorted(available_scenarios(), key=lambda name: (name != 'nominal', name))
    scenarios = [name.strip() for name in text.split(',') if name.strip()]
    if not scenarios:
        raise ParameterError(f'--scenarios: expected a comma-separated list of scenario '
                             f'names, got {text!r}')
    return scenarios


def load_matrix(scenarios: Sequence[str], laws: Sequence[str],
                duration_s: Optional[float] = None,
                plants: Optional[Sequence[str]] = None) -> List[Tuple[str, str, Scenario]]:
    """Build (and so validate) every cell's Scenario before anything runs.

    Args:
        scenarios: Scenario NAMEs (config/scenarios) or files.
        laws: Names from ``controller.LAWS``.
        duration_s: Simulated time of every run [s] (default: the path's duration).
        plants: Engines (``plant_node.engine``) each cell runs on; None: the scenario's.

    Returns:
        ``[(scenario_name, law, Scenario), …]`` in table order (scenario, then plant, then
        law); the plant is ``Scenario.plant.engine``.
    """
    engines: Sequence[Optional[str]] = [None] if plants is None else plants
    cells = []
    for name in scenarios:
        for plant in engines:
            for law in laws:
                scenario = _cell_scenario(name, law, plant, duration_s)
                if scenario is not None:
                    cells.append((scenario_label(name), law, scenario))
    return cells


def _cell_scenario(name: str, law: str, plant: Optional[str],
                   duration_s: Optional[float]) -> Optional[Scenario]:
    """One cell's Scenario; None for ``KC_TWIST`` where a velocity servo cannot stand in.

    A law of ``controller.LAWS`` runs KC + ISMC on torques (``output: torque``, ``input:
    torque``); ``KC_TWIST`` the kinematic controller alone on cmd_vel to the velocity-servo
    plant (``output: twist``, ``input: velocity``), on the model engine, where the scenario's
    plant has no disturbance and no torque limit (both torques, which a servo would ignore).
    """
    engine = [] if plant is None else [f'plant_node.engine={plant}']
    if law != KC_TWIST:
        return Scenario.load(overrides=[f'controller_node.law={law}', *TORQUE_INTERFACE,
                                        *engine], duration_s=duration_s, scenario=name)
    if plant not in (None, 'model'):
        return None
    try:
        return Scenario.load(overrides=list(VELOCITY_INTERFACE), duration_s=duration_s,
                             scenario=name)
    except ParameterError as exc:
        if 'with input velocity' in str(exc):
            return None
        raise


def plant_label(scenario: Scenario) -> str:
    """The plant column: the engine, or ``velocity`` for the velocity-servo plant."""
    return 'velocity' if scenario.plant.input == 'velocity' else scenario.plant.engine


def run_matrix(scenarios: Sequence[str], laws: Sequence[str],
               duration_s: Optional[float] = None,
               progress: Optional[Callable[[Cell], None]] = None,
               plants: Optional[Sequence[str]] = None) -> List[Cell]:
    """Run every scenario under every law (on every plant) offline; one dict per cell.

    Every cell's parameters are checked (``load_matrix``) before the first run starts.

    Args:
        scenarios: Scenario NAMEs (config/scenarios) or files.
        laws: Names from ``controller.LAWS``.
        duration_s: Simulated time of every run [s] (default: the path's duration).
        progress: Called with each finished cell.
        plants: Engines each cell runs on (``model``, ``mujoco``); None: the scenario's.

    Returns:
        ``[{'scenario': …, 'law': …, 'plant': …, **metrics}, …]``, metrics as in
        metrics.json.
    """
    cells: List[Cell] = []
    for name, law, scenario in load_matrix(scenarios, laws, duration_s, plants):
        cell = {'scenario': name, 'law': law, 'plant': plant_label(scenario),
                **run_offline(scenario).metrics()}
        cells.append(cell)
        if progress is not None:
            progress(cell)
    return cells


def format_value(value: Optional[float], spec: Optional[str] = None) -> str:
    """One table entry.

    Args:
        value: The number; None (no value) is ``—``.
        spec: A ``format`` spec; None: 3 significant digits without exponent over
            0.01…10⁵ (whole numbers from 100 on) and an exponent outside.

    Returns:
        The text of the entry.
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
    """The entries of the two wheels, ``right / left``."""
    return ' / '.join(format_value(value, spec) for value in values)


MARKDOWN_COLUMNS = ('scenario', 'law', 'plant', 'settling 1 cm/1° [s]', 'error RMS [mm]',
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
              '|' + '|'.join(' --- ' if i < 3 else ' ---: ' for i in range(
                  len(MARKDOWN_COLUMNS))) + '|']
    for cell in cells:
        row = (cell['scenario'], cell['law'], cell.get('plant', 'model'),
               format_value(cell['settling_time_s']['1cm_1deg'], '.2f'),
               format_value(cell['error_rms_mm']), format_value(cell['error_max_mm']),
               format_value(cell['v_std_mm_s']),
               _pair(cell['torque_peak_nm'], '.1f'), _pair(cell['torque_tv_nm_s']))
        lines.append('| ' + ' | '.join(row) + ' |')
    return '\n'.join(lines) + '\n'


def _mean_or_nan(values: Sequence[Optional[float]]) -> float:
    """The mean of the values that are not None; NaN when none is."""
    finite = [value for value in values if value is not None]
    return sum(finite) / len(finite) if finite else float('nan')


def plot_comparison(cells: Sequence[Cell], path: Path) -> None:
    """Grouped bars per scenario and law: error RMS [mm] and torque TV [N·m/s], log scales."""
    import matplotlib
    matplotlib.use('Agg')
    from matplotlib.figure import Figure
    import numpy as np

    scenarios = list(dict.fromkeys(cell['scenario'] for cell in cells))
    several = len({cell.get('plant', 'model') for cell in cells}) > 1

    def series(cell: Cell) -> str:  # one bar per law, per law and plant on several plants
        return f"{cell['law']} ({cell.get('plant', 'model')})" if several else cell['law']

    laws = list(dict.fromkeys(series(cell) for cell in cells))
    lookup = {(cell['scenario'], series(cell)): cell for cell in cells}
    figure = Figure(figsize=(max(6.0, 1.1 * len(scenarios) + 2.0), 7.0), layout='constrained')
    top, bottom = figure.subplots(2, 1, sharex=True)
    centres = np.arange(len(scenarios))
    width = 0.8 / max(1, len(laws))
    plotted: Dict[Any, List[float]] = {top: [], bottom: []}
    for i, law in enumerate(laws):
        offsets = centres + (i - (len(laws) - 1) / 2.0) * width
        rms = [float('nan') if (s, law) not in lookup or lookup[s, law]['error_rms_mm'] is None
               else lookup[s, law]['error_rms_mm'] for s in scenarios]
        tv = [_mean_or_nan(lookup[s, law]['torque_tv_nm_s']) if (s, law) in lookup
              else float('nan') for s in scenarios]
        top.bar(offsets, rms, width, label=law)
        bottom.bar(offsets, tv, width, label=law)
        plotted[top] += rms
        plotted[bottom] += tv
    duration = cells[0]['duration_s'] if cells else 0.0
    for axis, values in plotted.items():  # log scales need a positive bar
        if any(value > 0.0 for value in values if math.isfinite(value)):
            axis.set_yscale('log')
        else:
            axis.text(0.5, 0.5, 'no samples after t = 10 s' if duration <= 10.0
                      else 'nothing above 0', transform=axis.transAxes, ha='center')
    top.set_ylabel('error RMS [mm]')
    top.set_title(f'Position error RMS over t > 10 s ({duration:g} s offline runs)',
                  fontsize='medium')
    top.legend(title='law (plant)' if several else 'law', fontsize='small')
    top.grid(axis='y', which='both', alpha=0.3)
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
