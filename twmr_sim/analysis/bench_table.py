# Copyright 2026 twmr developers
# Licensed under the Apache License, Version 2.0 (see LICENSE).
"""The rows of ``twmr bench`` and the table it prints."""
from __future__ import annotations

import statistics
from typing import Any, Dict, Sequence

Row = Dict[str, Any]


def summary_row(name: str, unit: str, values: Sequence[float], **extra: Any) -> Row:
    """One measurement's row: the median of ``values`` with their min and max.

    Args:
        name: What was measured.
        unit: The unit of ``values``.
        values: One value per repeat.
        **extra: More entries of the row.

    Returns:
        ``{'name', 'unit', 'median', 'min', 'max', 'repeats', **extra}``.
    """
    return {'name': name, 'unit': unit, 'median': statistics.median(values),
            'min': min(values), 'max': max(values), 'repeats': len(values), **extra}


def format_table(result: Dict[str, Any]) -> str:
    """The rows of a ``run_benches`` result as a text table, one line per row."""
    lines = [f"{'measurement':<78} {'median':>12} {'min':>12} {'max':>12}  unit"]
    for row in result['rows']:
        if 'error' in row:
            lines.append(f"{row['name']:<78} {'failed: ' + row['error']}")
            continue
        extra = f" (p99 {row['p99']:.3g})" if 'p99' in row else ''
        lines.append(f"{row['name']:<78} {row['median']:>12.4g} {row['min']:>12.4g} "
                     f"{row['max']:>12.4g}  {row['unit']}{extra}")
    return '\n'.join(lines)
