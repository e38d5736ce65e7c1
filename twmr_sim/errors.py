# Copyright 2026 twmr developers
# Licensed under the Apache License, Version 2.0 (see LICENSE).
"""Errors of the simulation and bag tools (the core's are in ``twmr_control.core.errors``)."""
from __future__ import annotations

from twmr_control.core.errors import TwmrError


class BagError(TwmrError):
    """A bag cannot be opened, is incomplete, or lacks what the caller needs."""


class SimulationError(TwmrError):
    """The simulated plant cannot go on: its state left the finite numbers."""
