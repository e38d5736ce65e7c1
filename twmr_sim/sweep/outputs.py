# Copyright 2026 twmr developers
# Licensed under the Apache License, Version 2.0 (see LICENSE).
"""The sweep's files: variants.csv (and .parquet), summary.json, summary.md, the spec."""
from __future__ import annotations

import csv
import json
from pathlib import Path
from typing import Any, Dict, Iterable, List, Mapping, Optional, Sequence, Tuple

from twmr_sim.offline.outputs import staged_output
from twmr_sim.sweep.engines import status, SweepResult
from twmr_sim.sweep.spec import SweepSpec
from twmr_sim.sweep.summary import summary_markdown, sweep_summary

# Metric columns of variants.csv: compute_metrics keys, flattened (pairs: right, left).
METRIC_COLUMNS = (
    'settling_time_s.1cm_1deg', 'settling_time_s.1mm_0.5deg', 'error_rms_mm',
    'error_max_mm', 'heading_error_rms_deg', 'v_mean_mm_s', 'v_std_mm_s', 'v_peak_mm_s',
    'torque_peak_nm.right', 'torque_peak_nm.left', 'torque_rms_nm.right',
    'torque_rms_nm.left', 'torque_tv_nm_s.right', 'torque_tv_nm_s.left', 'duration_s')


def _flat_metrics(metrics: Optional[Mapping[str, Any]]) -> Dict[str, Optional[float]]:
    """Return a variant's metrics by ``METRIC_COLUMNS``; all None for a failed variant."""
    if metrics is None:
        return {name: None for name in METRIC_COLUMNS}
    row: Dict[str, Optional[float]] = {}
    for name in METRIC_COLUMNS:
        key, _, part = name.partition('.')
        value = metrics[key]
        if part in ('right', 'left'):
            value = value[0 if part == 'right' else 1]
        elif part:
            value = value[part]
        row[name] = value
    return row


def _parameter_columns(spec: SweepSpec) -> List[Tuple[str, str, Optional[int]]]:
    """Return (column, parameter, element) per swept parameter, vectors element-wise."""
    columns: List[Tuple[str, str, Optional[int]]] = []
    for distribution in spec.parameters:
        if distribution.shape:
            columns.extend((f'{distribution.name}[{i}]', distribution.name, i)
                           for i in range(distribution.shape[0]))
        else:
            columns.append((distribution.name, distribution.name, None))
    return columns


def variant_table(result: SweepResult) -> Tuple[List[str], List[List[Any]]]:
    """Return variants.csv as a header and rows of Python values.

    Args:
        result: the finished sweep.

    Returns:
        The header (index, status, failure, failed_at_s, the swept parameters with vectors
        element-wise, ``METRIC_COLUMNS``) and one row per variant, None for empty.
    """
    parameter_columns = _parameter_columns(result.spec)
    header = (['index', 'status', 'failure', 'failed_at_s']
              + [column for column, _, _ in parameter_columns] + list(METRIC_COLUMNS))
    rows = []
    for index, (values, outcome) in enumerate(zip(result.values, result.outcomes)):
        row: List[Any] = [index, status(outcome), outcome.failure, outcome.failed_at_s]
        for _, name, element in parameter_columns:
            value = values[name]
            row.append(value if element is None else value[element])
        metrics = _flat_metrics(outcome.metrics)
        row.extend(metrics[name] for name in METRIC_COLUMNS)
        rows.append(row)
    return header, rows


def _csv_text(value: Any) -> str:
    """Return a cell's text: floats at full precision (repr), lists as JSON, None empty."""
    if value is None:
        return ''
    if isinstance(value, float):
        return repr(value)
    if isinstance(value, (list, tuple, dict)):
        return json.dumps(value)
    return str(value)


def write_variants_csv(path: Path, header: Sequence[str], rows: Iterable[Sequence[Any]]
                       ) -> None:
    """Write variants.csv.

    Args:
        path: the file.
        header: the column names.
        rows: rows of Python values: floats at full precision (repr), None empty.
    """
    with open(path, 'w', newline='') as handle:
        writer = csv.writer(handle)
        writer.writerow(header)
        for row in rows:
            writer.writerow([_csv_text(value) for value in row])


def read_variants_csv(path: Path) -> Tuple[List[str], List[Dict[str, str]]]:
    """Read variants.csv back.

    Args:
        path: the file.

    Returns:
        The header and one dict of strings per row.
    """
    with open(path, newline='') as handle:
        reader = csv.DictReader(handle)
        return list(reader.fieldnames or []), list(reader)


def _write_parquet(path: Path, header: Sequence[str], rows: Sequence[Sequence[Any]]) -> bool:
    """Write variants.parquet when pyarrow is installed.

    Returns:
        Whether it was written.
    """
    try:
        import pyarrow
        import pyarrow.parquet
    except ImportError:
        return False
    columns: Dict[str, Any] = {}
    for j, name in enumerate(header):
        column = [row[j] for row in rows]
        present = [value for value in column if value is not None]
        if present and all(isinstance(v, (int, float)) and not isinstance(v, bool)
                           for v in present):
            kind = (pyarrow.int64() if all(isinstance(v, int) for v in present)
                    else pyarrow.float64())
            columns[name] = pyarrow.array(column, type=kind)
        else:
            columns[name] = pyarrow.array([None if v is None else _csv_text(v)
                                           for v in column], type=pyarrow.string())
    pyarrow.parquet.write_table(pyarrow.table(columns), path)
    return True


def write_sweep(out: Path, result: SweepResult) -> Dict[str, Any]:
    """Write the sweep's outputs into ``out``, atomically.

    variants.csv (and variants.parquet when pyarrow is installed), summary.json,
    summary.md and a copy of the spec.

    Args:
        out: the output folder; replaced as a whole.
        result: the finished sweep.

    Returns:
        The summary, as written to summary.json.
    """
    header, rows = variant_table(result)
    summary = sweep_summary(result)
    with staged_output(out) as staging:
        write_variants_csv(staging / 'variants.csv', header, rows)
        summary['parquet'] = _write_parquet(staging / 'variants.parquet', header, rows)
        (staging / 'summary.json').write_text(json.dumps(summary, indent=2) + '\n')
        (staging / 'summary.md').write_text(summary_markdown(summary))
        if result.spec.path is not None and Path(result.spec.path).is_file():
            (staging / 'spec.yaml').write_text(Path(result.spec.path).read_text())
    return summary
