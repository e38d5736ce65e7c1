# Copyright 2026 twmr developers
# Licensed under the Apache License, Version 2.0 (see LICENSE).
"""``twmr report``: a recorded run's metrics, time series, figures and ``report.md``."""
from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any, Dict, List, Tuple

from twmr_sim.analysis.figures import draw_figures
from twmr_sim.analysis.odometry_drift import draw_odometry_drift, read_odometry_drift
from twmr_sim.analysis.run_data import RunData
from twmr_sim.offline.outputs import staged_output, write_metrics, write_timeseries
from twmr_sim.offline.timeseries import TIMESERIES_COLUMNS


def recorded_wall_s(run: Path) -> float:
    """The wall time [s] in a run folder's ``metrics.json``; NaN for a bare bag."""
    run_metrics = Path(run) / 'metrics.json'
    if run_metrics.is_file():
        return json.loads(run_metrics.read_text()).get('wall_s') or math.nan
    return math.nan


def default_report_dir(run: Path) -> Path:
    """``<run>/report``, for a run folder or a bag folder; beside an ``.mcap`` file."""
    run = Path(run)
    return (run if run.is_dir() else run.parent) / 'report'


def _cell(value: Any) -> str:
    """A metric as table text: 4 significant digits, lists with ``/``, None as ``n/a``."""
    if value is None:
        return 'n/a'
    if isinstance(value, list):
        return ' / '.join(_cell(v) for v in value)
    if isinstance(value, dict):
        return ', '.join(f'{k}: {_cell(v)}' for k, v in value.items())
    if isinstance(value, float):
        return f'{value:.4g}'
    return str(value)


def report_markdown(source: Path, metrics: Dict[str, Any],
                    figures: List[Tuple[str, str]], warning: str = '') -> str:
    """The text of ``report.md``.

    Args:
        source: The bag reported on.
        metrics: Its metrics (``RunData.metrics``).
        figures: ``[(file name, caption), …]`` (``draw_figures``).
        warning: What of the bag could not be read as recorded (``RunData.warning``),
            noted under the title.

    Returns:
        Markdown: the metrics table, then each figure under its caption.
    """
    lines = [f'# Run report: `{source}`', '']
    if warning:
        lines += [f'**The bag is damaged:** {warning}.', '']
    lines += ['| metric | value |', '| --- | --- |']
    lines += [f'| {name} | {_cell(value)} |' for name, value in metrics.items()]
    lines += ['', 'Errors on the true state; steady-state figures after 10 s; torques as '
              '[right, left].', '']
    for name, caption in figures:
        lines += [f'## {caption}', '', f'![{caption}]({name})', '']
    return '\n'.join(lines)


def write_report(data: RunData, out: Path, wall_s: float = math.nan) -> Dict[str, Any]:
    """Write a run's report folder: ``metrics.json``, ``timeseries.csv``, figures, report.md.

    The figures are the paper's (``draw_figures``) and, when ``odom`` drifted from
    ``ground_truth``, ``odometry_drift.png``.

    Args:
        data: The run.
        out: The report folder, written through a staging folder (``staged_output``).
        wall_s: The run's wall time [s] (``recorded_wall_s``), for the real-time factor.

    Returns:
        The metrics written; with ``odometry_drift`` when the bag's ``odom`` differs from its
        ``ground_truth`` (the MuJoCo plant's dead reckoning, or odometry faults).
    """
    metrics = data.metrics(wall_s)
    drift = read_odometry_drift(data.source, data.truth_topic)
    if drift is not None:
        metrics['odometry_drift'] = drift.metrics()
    with staged_output(out) as staging:
        figures = draw_figures(data, staging)
        if drift is not None:
            figures.append(draw_odometry_drift(drift, staging))
        write_metrics(staging / 'metrics.json', metrics)
        write_timeseries(staging / 'timeseries.csv', TIMESERIES_COLUMNS, data.timeseries)
        (staging / 'report.md').write_text(report_markdown(data.source, metrics, figures,
                                                              data.warning))
    return metrics
