# Copyright 2026 twmr developers
# Licensed under the Apache License, Version 2.0 (see LICENSE).
"""The batch's plant: every variant's RK4 hold, compiled by numba or on numpy arrays."""
from __future__ import annotations

from typing import Any, Callable

import numpy as np

from twmr_control.core.array_math import NUMPY
from twmr_sim.batch import kernels
from twmr_sim.plant.disturbance import Disturbance
from twmr_sim.plant.dynamics import PlantCoefficients
from twmr_sim.plant.integrator import CodedDisturbance, integrate_hold

PlantHold = Callable[[np.ndarray, Any, Any, float], None]


def plant_hold(coefficients: PlantCoefficients, disturbance: Disturbance, step: float,
               substeps: int) -> PlantHold:
    """Return the batch's plant, ``advance(state, tau_r, tau_l, t0)``.

    ``advance`` runs ``integrate_hold`` for every variant, in place on the (7, N) ``state``
    (rows as ``dynamics.State``), with (N,) held torques [N·m] from ``t0`` [s]: compiled
    (``kernels.hold_lanes``, equal to a single run's float path to the last bit) when numba
    is available, else ``integrate_hold`` on numpy arrays (equal to rounding: numpy's cos and
    sin may differ from libm's in the last bit).

    Args:
        coefficients: the variants' ``PlantCoefficients``, (N,) arrays as entries.
        disturbance: the variants' ``Disturbance`` of one kind, (N,) arrays as numbers.
        step: RK4 step [s].
        substeps: RK4 steps per hold.

    Returns:
        The ``advance`` function.
    """
    kernel = kernels.batch_hold()
    if kernel is None:
        def advance_numpy(state: np.ndarray, tau_r: Any, tau_l: Any, t0: float) -> None:
            state[:] = integrate_hold(tuple(state), tau_r, tau_l, t0, step, substeps,
                                      coefficients, disturbance, xp=NUMPY)
        return advance_numpy

    lanes = PlantCoefficients(*(np.array(entry, dtype=float) for entry in coefficients))
    coded = CodedDisturbance.from_disturbance(disturbance)
    lane_disturbance = CodedDisturbance(
        coded.code, *(np.array(value, dtype=float) for value in coded[1:]))

    def advance_compiled(state: np.ndarray, tau_r: Any, tau_l: Any, t0: float) -> None:
        kernel(state, np.ascontiguousarray(tau_r, dtype=float),
               np.ascontiguousarray(tau_l, dtype=float), lanes, lane_disturbance, t0, step,
               substeps)

    return advance_compiled
