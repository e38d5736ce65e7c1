# Copyright 2026 twmr developers
# Licensed under the Apache License, Version 2.0 (see LICENSE).
"""Disturbance models f(t) = [f1, f2] in [m/s², rad/s²]; the plant sees τ_d = M̄ T f (NOTES §1).

One formula covers every kind:

    f_i(t) = offset_i + amplitude_i · sin(2π frequency t + phase) + step_i · [t ≥ step_time]

``none`` has everything zero; ``constant`` uses ``offset``; ``sinusoid`` uses ``amplitude``,
``frequency_hz`` and ``phase_rad`` (and may add ``offset``); ``step`` uses ``step`` and
``step_time_s``. Fields may hold numpy arrays for a batch of variants.
"""
from __future__ import annotations

import math
from typing import Any, Mapping, NamedTuple, Tuple

from twmr_control.core.array_math import SCALAR
from twmr_control.core.errors import ParameterError
from twmr_control.core.validation import choice, finite_float, float_pair, non_negative

KINDS = ('none', 'constant', 'sinusoid', 'step')


class Disturbance(NamedTuple):
    """A disturbance f(t) (module docstring). Units: offset, amplitude, step [m/s², rad/s²]."""

    kind: str = 'none'
    offset: Tuple[Any, Any] = (0.0, 0.0)
    amplitude: Tuple[Any, Any] = (0.0, 0.0)
    frequency_hz: Any = 0.0
    phase_rad: Any = 0.0
    step: Tuple[Any, Any] = (0.0, 0.0)
    step_time_s: Any = 0.0

    def at(self, t: float, xp: Any = SCALAR) -> Tuple[Any, Any]:
        """f(t) at time t [s]."""
        if self.kind == 'none':
            return 0.0, 0.0
        f1, f2 = self.offset
        if self.kind == 'sinusoid':
            wave = xp.sin(2.0 * math.pi * self.frequency_hz * t + self.phase_rad)
            f1 = f1 + self.amplitude[0] * wave
            f2 = f2 + self.amplitude[1] * wave
        elif self.kind == 'step':
            on = xp.where(t >= self.step_time_s, 1.0, 0.0)
            f1 = f1 + self.step[0] * on
            f2 = f2 + self.step[1] * on
        return f1, f2

    @classmethod
    def from_mapping(cls, values: Mapping[str, Any],
                     prefix: str = 'disturbance') -> 'Disturbance':
        """Build from parameters named as the fields (absent: the default, unknown: refused).

        The fields: ``kind``, ``offset``, ``amplitude``, ``frequency_hz``, ``phase_rad``,
        ``step``, ``step_time_s``.
        """
        kind = choice(f'{prefix}.kind', values.get('kind', 'none'), KINDS)
        known = set(cls._fields)
        unknown = sorted(set(values) - known)
        if unknown:
            raise ParameterError(f'{prefix}: unknown field(s) {", ".join(unknown)}; '
                                 f'expected {", ".join(cls._fields)}')
        return cls(
            kind=kind,
            offset=float_pair(f'{prefix}.offset', values.get('offset', (0.0, 0.0))),
            amplitude=float_pair(f'{prefix}.amplitude', values.get('amplitude', (0.0, 0.0))),
            frequency_hz=non_negative(f'{prefix}.frequency_hz', values.get('frequency_hz', 0.0)),
            phase_rad=finite_float(f'{prefix}.phase_rad', values.get('phase_rad', 0.0)),
            step=float_pair(f'{prefix}.step', values.get('step', (0.0, 0.0))),
            step_time_s=non_negative(f'{prefix}.step_time_s', values.get('step_time_s', 0.0)),
        )
