# Copyright 2026 twmr developers
# Licensed under the Apache License, Version 2.0 (see LICENSE).
"""Errors of the simulation and bag tools (the core's are in ``twmr_control.core.errors``)."""
from __future__ import annotations

from typing import Optional

from twmr_control.core.errors import TwmrError


class BagError(TwmrError):
    """A bag cannot be opened, is incomplete, or lacks what the caller needs."""


class SimulationError(TwmrError):
    """The simulated plant cannot go on: its state left the finite numbers.

    Args:
        message: what happened, and what to do.
        at_s: the plant's time when it happened [s], where known.
    """

    def __init__(self, message: str, at_s: Optional[float] = None) -> None:
        super().__init__(message)
        self.at_s = at_s
