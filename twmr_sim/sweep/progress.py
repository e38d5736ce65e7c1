# Copyright 2026 twmr developers
# Licensed under the Apache License, Version 2.0 (see LICENSE).
"""The progress bar of ``twmr sweep``."""
from __future__ import annotations

import math
import sys
import time
from typing import TextIO


class ProgressBar:
    """A one-line progress bar on a terminal stream; silent when disabled."""

    def __init__(self, total: float, enabled: bool, stream: TextIO = sys.stderr,
                 label: str = 'twmr sweep') -> None:
        """Start at zero.

        Args:
            total: the work in all, in variants.
            enabled: draw at all.
            stream: where to draw.
            label: the text before the bar.
        """
        self.total = max(float(total), 1e-9)
        self.enabled = enabled
        self.stream = stream
        self.label = label
        self.done = 0.0
        self.started = time.monotonic()
        self._drawn = 0.0

    def advance(self, amount: float) -> None:
        """Count ``amount`` variants (fractional) done; redraw at most every 0.2 s."""
        self.done = min(self.total, self.done + amount)
        now = time.monotonic()
        if self.enabled and (now - self._drawn > 0.2 or self.done >= self.total):
            self._drawn = now
            self._draw(now)

    def _draw(self, now: float) -> None:
        """Draw the bar, the count, the elapsed time and an estimate of the time left."""
        fraction = self.done / self.total
        width = 30
        filled = int(round(width * fraction))
        elapsed = now - self.started
        left = elapsed * (1 - fraction) / fraction if fraction > 0 else math.nan
        eta = f', ~{left:.0f} s left' if math.isfinite(left) and fraction < 1 else ''
        self.stream.write(f'\r{self.label} [{"#" * filled}{"." * (width - filled)}] '
                          f'{100 * fraction:5.1f}% {self.done:.0f}/{self.total:.0f} variants, '
                          f'{elapsed:.0f} s{eta}   ')
        self.stream.flush()

    def close(self) -> None:
        """End the bar's line, if one was drawn."""
        if self.enabled and self._drawn:
            self.stream.write('\n')
            self.stream.flush()
