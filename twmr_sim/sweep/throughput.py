# Copyright 2026 twmr developers
# Licensed under the Apache License, Version 2.0 (see LICENSE).
"""Throughput of ``twmr sweep``, for ``twmr bench``."""
from __future__ import annotations

import resource
from typing import Any, Dict, Optional

from twmr_control.core.parameters import default_config_dir
from twmr_control.core.validation import integer
from twmr_sim.batch import kernels
from twmr_sim.offline.scenario import Scenario
from twmr_sim.sweep.engines import run_sweep
from twmr_sim.sweep.spec import load_spec


def bench_sweep(variants: int, duration_s: Optional[float] = None,
                workers: Optional[int] = None, precision: str = 'exact') -> Dict[str, Any]:
    """Measure the throughput of ``twmr sweep`` on the shipped robustness spec.

    ``config/sweeps/robustness.yaml`` with ``variants`` variants, in a local pool as the
    command runs it.

    Args:
        variants: number of variants (>= 1).
        duration_s: simulated time per variant [s]; None = the full path (245.66 s).
        workers: local worker processes; None = the CPU count, as ``twmr sweep``.
        precision: the batch engine's ``exact`` or ``fast``.

    Returns:
        ``variants``, ``duration_s`` (simulated per variant [s]), ``workers``, ``wall_s``,
        ``cpu_s`` (user + system of this process and its workers [s]), ``variants_per_s``
        (wall), ``cpu_s_per_variant``, ``plant_kernel`` (``numba`` when the compiled batch
        plant is available here, else ``numpy``), ``ok`` (variants that ran through),
        ``precision``.
    """
    spec = load_spec(default_config_dir() / 'sweeps' / 'robustness.yaml').with_options(
        variants=integer('variants', variants, minimum=1), duration_s=duration_s,
        precision=precision)
    duration = spec.duration_s
    if duration is None:
        duration = Scenario.from_parameters(spec.base_files()).duration_s
    cpu_before = _cpu_seconds()
    result = run_sweep(spec, workers=workers)
    cpu = _cpu_seconds() - cpu_before
    return {'variants': variants, 'duration_s': duration, 'workers': result.workers,
            'wall_s': result.wall_s, 'cpu_s': cpu,
            'variants_per_s': variants / result.wall_s if result.wall_s > 0 else None,
            'cpu_s_per_variant': cpu / variants,
            'plant_kernel': 'numba' if kernels.batch_hold() is not None else 'numpy',
            'ok': sum(outcome.ok for outcome in result.outcomes), 'precision': spec.precision}


def _cpu_seconds() -> float:
    """Return the user + system time [s] of this process and its waited-for children."""
    own = resource.getrusage(resource.RUSAGE_SELF)
    children = resource.getrusage(resource.RUSAGE_CHILDREN)
    return own.ru_utime + own.ru_stime + children.ru_utime + children.ru_stime
