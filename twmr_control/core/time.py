# Copyright 2026 twmr developers
# Licensed under the Apache License, Version 2.0 (see LICENSE).
"""Time in integer nanoseconds, the unit of every stamp in the ROS graph and the runners."""
from __future__ import annotations

from twmr_control.core.errors import ParameterError
from twmr_control.core.validation import positive

NS_PER_S = 1_000_000_000


def period_ns(rate_hz: float, name: str) -> int:
    """The period of ``rate_hz`` in whole nanoseconds, or an error naming ``name``."""
    rate = positive(name, rate_hz)
    period = round(NS_PER_S / rate)
    if period <= 0 or abs(NS_PER_S / period - rate) > 1e-6 * rate:
        raise ParameterError(f'{name}: expected a rate with a whole number of nanoseconds per '
                             f'period, got {rate_hz:g}')
    return period

