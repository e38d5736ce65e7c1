# Copyright 2026 twmr developers
# Licensed under the Apache License, Version 2.0 (see LICENSE).
"""The robustness cost of one set of gains over a sweep's Monte Carlo variants.

    cost = Q_q(m_1 … m_N) + w · mean_i(TV_right,i + TV_left,i)

m_i is the cost's metric of variant i (default ``error_rms``: the tracking error RMS over
t > 10 s [mm]), Q_q its q-quantile over the variants (default q = 0.95, linear
interpolation), TV the torque total variation per second over t > 10 s [N·m/s] of the
variants that ran through, and w the ``torque_tv_weight`` [metric unit per N·m/s] (default
1e-4: 10,000 N·m/s of chatter cost as much as 1 mm of error RMS). A variant that blows up
counts as the metric's ``failed`` value (1 m for the errors) and adds no TV; a variant whose
drawn parameters are rejected does not count (it is the spec's, whatever the gains).
"""
from __future__ import annotations

from dataclasses import dataclass
import math
from typing import Any, Callable, Dict, List, Mapping, NamedTuple, Optional

import numpy as np

from twmr_control.core.errors import ParameterError
from twmr_control.core.validation import choice, finite_float, known_keys
from twmr_sim.sweep.engines import status, SweepResult

COST_KEYS = ('name', 'quantile', 'torque_tv_weight')
DEFAULT_QUANTILE = 0.95
DEFAULT_TORQUE_TV_WEIGHT = 1.0e-4   # [metric unit per N·m/s]
FAILED_ERROR_MM = 1000.0            # a variant that blew up counts as 1 m of error


@dataclass(frozen=True)
class CostMetric:
    """One metric a cost can be built on.

    Attributes:
        read: the value from a variant's metrics (``compute_metrics``' keys); None when
            undefined (never settled).
        unit: its unit.
        description: what it is, for the summary.
        worst: the value of a variant that blew up or never settled, given the simulated
            time of a variant [s].
    """

    read: Callable[[Mapping[str, Any]], Optional[float]]
    unit: str
    description: str
    worst: Callable[[float], float]


COSTS: Dict[str, CostMetric] = {
    'error_rms': CostMetric(lambda m: m['error_rms_mm'], 'mm',
                            'tracking error RMS over t > 10 s', lambda _: FAILED_ERROR_MM),
    'error_max': CostMetric(lambda m: m['error_max_mm'], 'mm',
                            'largest tracking error over t > 10 s', lambda _: FAILED_ERROR_MM),
    'settling': CostMetric(lambda m: m['settling_time_s']['1mm_0.5deg'], 's',
                           'settling time into |e1|, |e2| < 1 mm and |e3| < 0.5 deg '
                           '(never settled or failed: the duration)', lambda duration: duration),
}


@dataclass(frozen=True)
class CostSpec:
    """The cost of a tune spec (module docstring).

    Attributes:
        name: one of ``COSTS``.
        quantile: q of the metric's quantile over the variants, in [0, 1].
        torque_tv_weight: w [metric unit per N·m/s], >= 0.
    """

    name: str = 'error_rms'
    quantile: float = DEFAULT_QUANTILE
    torque_tv_weight: float = DEFAULT_TORQUE_TV_WEIGHT

    @property
    def metric(self) -> CostMetric:
        """The metric the cost is built on."""
        return COSTS[self.name]

    def definition(self) -> str:
        """Return the cost's formula in words, with units, for the summary."""
        unit = self.metric.unit
        return (f'{100 * self.quantile:g}th percentile over the variants of the '
                f'{self.metric.description} [{unit}] + {self.torque_tv_weight:g} {unit} per '
                'N·m/s × the mean over the variants of the torque total variation per second '
                'over t > 10 s, both wheels summed [N·m/s]')


class CostParts(NamedTuple):
    """A cost and what it is made of; see ``cost_of``.

    Attributes:
        value: the cost [metric unit].
        quantile_term: Q_q of the metric [metric unit].
        torque_tv_nm_s: mean torque total variation of the variants that ran through,
            both wheels summed [N·m/s]; None if none did.
        ok: variants that ran through.
        failed: variants that blew up.
        invalid: variants whose drawn parameters were rejected (not counted).
        error_rms_p50_mm: median error RMS of the variants that ran through [mm].
        error_rms_p95_mm: its 95th percentile, failed variants at ``FAILED_ERROR_MM`` [mm].
    """

    value: float
    quantile_term: float
    torque_tv_nm_s: Optional[float]
    ok: int
    failed: int
    invalid: int
    error_rms_p50_mm: Optional[float]
    error_rms_p95_mm: Optional[float]


class _Counted(NamedTuple):
    """The variants a cost counts: the metric (worst when undefined) and the TVs."""

    metric: List[float]
    torque_tv: List[float]
    error_rms: List[float]
    ok: int
    failed: int
    invalid: int


def _count(metric: CostMetric, result: SweepResult, duration_s: float) -> _Counted:
    """Read each variant's metric, TV and error RMS; failed ones at their worst."""
    values: List[float] = []
    torque_tv: List[float] = []
    error_rms: List[float] = []
    ok = failed = invalid = 0
    for outcome in result.outcomes:
        kind = status(outcome)
        if kind == 'ok' and outcome.metrics is not None:
            ok += 1
            value = metric.read(outcome.metrics)
            values.append(metric.worst(duration_s) if value is None else float(value))
            tv = outcome.metrics['torque_tv_nm_s']
            if tv[0] is not None and tv[1] is not None:
                torque_tv.append(float(tv[0]) + float(tv[1]))
            if outcome.metrics['error_rms_mm'] is not None:
                error_rms.append(float(outcome.metrics['error_rms_mm']))
        elif kind == 'failed':
            failed += 1
            values.append(metric.worst(duration_s))
        else:
            invalid += 1
    return _Counted(values, torque_tv, error_rms, ok, failed, invalid)


def cost_of(cost: CostSpec, result: SweepResult, duration_s: float) -> CostParts:
    """Return the cost of one sweep's variants (module docstring).

    Args:
        cost: the cost's definition.
        result: the sweep of one set of gains.
        duration_s: simulated time of a variant [s] (the ``settling`` cost's worst value).

    Returns:
        The cost and its parts; the cost is +inf when no variant counts (all invalid).
    """
    counted = _count(cost.metric, result, duration_s)
    if not counted.metric:
        term = math.inf
    else:
        term = float(np.quantile(np.array(counted.metric), cost.quantile))
    tv = float(np.mean(counted.torque_tv)) if counted.torque_tv else None
    value = term + cost.torque_tv_weight * (tv or 0.0)
    error_rms = counted.error_rms + [FAILED_ERROR_MM] * counted.failed
    return CostParts(
        value=value, quantile_term=term, torque_tv_nm_s=tv, ok=counted.ok,
        failed=counted.failed, invalid=counted.invalid,
        error_rms_p50_mm=(float(np.quantile(counted.error_rms, 0.5)) if counted.error_rms
                          else None),
        error_rms_p95_mm=float(np.quantile(error_rms, 0.95)) if error_rms else None)


def parse_cost(text: Any, where: str) -> CostSpec:
    """Parse a tune spec's ``cost``: a name, or ``{name, quantile, torque_tv_weight}``.

    Args:
        text: the entry as read from YAML; None: the default cost.
        where: its place, for messages (file and key).

    Returns:
        The validated cost.

    Raises:
        ParameterError: an unknown key or cost name, or a value out of range, naming it.
    """
    if text is None:
        return CostSpec()
    if isinstance(text, str):
        text = {'name': text}
    if not isinstance(text, Mapping):
        raise ParameterError(f'{where}: expected a cost name ({", ".join(COSTS)}) or a '
                             f'mapping with keys {", ".join(COST_KEYS)}, got {text!r}')
    known_keys(where, text, COST_KEYS)
    name = choice(f'{where}.name', text.get('name', 'error_rms'), tuple(COSTS))
    quantile = finite_float(f'{where}.quantile', text.get('quantile', DEFAULT_QUANTILE),
                            minimum=0.0, maximum=1.0)
    weight = finite_float(f'{where}.torque_tv_weight',
                          text.get('torque_tv_weight', DEFAULT_TORQUE_TV_WEIGHT), minimum=0.0)
    return CostSpec(name, quantile, weight)
