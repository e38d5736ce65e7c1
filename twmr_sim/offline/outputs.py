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
from typing import Any, Iterator, Mapping, Sequence

import numpy as np

from twmr_control.core.errors import TwmrError


def default_run_dir(kind: str, root: Path = Path('runs')) -> Path:
    """``runs/<YYYYmmdd-HHMMSS>-<kind>``."""
    return root / f'{datetime.now().strftime("%Y%m%d-%H%M%S")}-{kind}'


@contextlib.contextmanager
def staged_output(target: Path) -> Iterator[Path]:
    """Yield a staging folder; on success move its entries into ``target``."""
    target = Path(target)
    if target.exists() and not target.is_dir():
        raise TwmrError(f'--out {target}: exists and is not a directory')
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
    path.write_text(json.dumps(metrics, indent=2) + '\n')


def write_timeseries(path: Path, columns: Sequence[str], rows: np.ndarray) -> None:
    """CSV with full float precision (repr), so runs compare to the last bit."""
    with open(path, 'w') as handle:
        handle.write(','.join(columns) + '\n')
        for row in rows.tolist():
            handle.write(','.join(map(repr, row)) + '\n')
