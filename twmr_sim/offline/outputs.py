# Copyright 2026 twmr developers
# Licensed under the Apache License, Version 2.0 (see LICENSE).
"""Writing a run's outputs so that nothing is ever half-written.

Every file is first written into a hidden staging folder beside the target and then
renamed into place; an error before that leaves the target as it was.
"""
from __future__ import annotations

import contextlib
from datetime import datetime
import json
import os
from pathlib import Path
import shutil
import tempfile
from typing import Any, Dict, Iterator, Mapping, Sequence, TYPE_CHECKING

import numpy as np

from twmr_control.core.errors import TwmrError
from twmr_control.core.parameters import parameter_file_text
from twmr_sim.offline.timeseries import TIMESERIES_COLUMNS

if TYPE_CHECKING:
    from twmr_sim.offline.runner import RunResult
    from twmr_sim.offline.scenario import Scenario


def default_run_dir(kind: str, root: Path = Path('runs')) -> Path:
    """The default output folder of a command.

    Args:
        kind: What ran (``offline``, ``ros``, ``compare``, …).
        root: The folder of all runs.

    Returns:
        ``<root>/<YYYYmmdd-HHMMSS>-<kind>``.
    """
    return root / f'{datetime.now().strftime("%Y%m%d-%H%M%S")}-{kind}'


@contextlib.contextmanager
def staged_output(target: Path) -> Iterator[Path]:
    """A staging folder whose entries move into ``target`` when the block ends without error.

    Args:
        target: The output folder; created if missing, entries of the same name replaced.

    Yields:
        The staging folder, beside ``target``; removed in any case.

    Raises:
        TwmrError: ``target`` exists and is not a folder.
    """
    target = Path(target)
    if target.exists() and not target.is_dir():
        raise TwmrError(f'--out: expected a directory, got the file {target}')
    target.parent.mkdir(parents=True, exist_ok=True)
    staging = Path(tempfile.mkdtemp(prefix=f'.{target.name}.partial-', dir=target.parent))
    try:
        yield staging
        target.mkdir(exist_ok=True)
        for entry in staging.iterdir():
            destination = target / entry.name
            if destination.is_dir() and not destination.is_symlink():
                shutil.rmtree(destination)
            os.replace(entry, destination)
    finally:
        shutil.rmtree(staging, ignore_errors=True)


def write_metrics(path: Path, metrics: Mapping[str, Any]) -> None:
    """Write ``metrics`` as indented JSON (``metrics.json``)."""
    path.write_text(json.dumps(metrics, indent=2) + '\n')


def write_timeseries(path: Path, columns: Sequence[str], rows: np.ndarray) -> None:
    """Write ``rows`` under a header of ``columns`` as CSV, each float as its ``repr``.

    The ``repr`` of a float reads back to the same bits, so two runs compare to the last bit.
    """
    with open(path, 'w') as handle:
        handle.write(','.join(columns) + '\n')
        for row in rows.tolist():
            handle.write(','.join(map(repr, row)) + '\n')


def write_run_files(folder: Path, result: RunResult, scenario: Scenario) -> Dict[str, Any]:
    """Write a run's ``metrics.json``, ``timeseries.csv`` and ``parameters.yaml``.

    Args:
        folder: Where to write (an existing folder).
        result: The finished run.
        scenario: The set-up it ran; its parameter file repeats the run with ``--config``.

    Returns:
        The metrics written.
    """
    metrics = result.metrics()
    write_metrics(folder / 'metrics.json', metrics)
    (folder / 'parameters.yaml').write_text(parameter_file_text(scenario.parameters))
    write_timeseries(folder / 'timeseries.csv', TIMESERIES_COLUMNS, result.timeseries)
    return metrics


def write_run(out: Path, result: RunResult, scenario: Scenario) -> Dict[str, Any]:
    """``write_run_files`` into ``out`` through a staging folder (``staged_output``)."""
    with staged_output(out) as staging:
        return write_run_files(staging, result, scenario)
