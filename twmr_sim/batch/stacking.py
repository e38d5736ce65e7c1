# Copyright 2026 twmr developers
# Licensed under the Apache License, Version 2.0 (see LICENSE).
"""Stacking of variants: one parameter set whose numbers are (N,) arrays of the variants'."""
from __future__ import annotations

from typing import Any, Sequence, Tuple

import numpy as np

from twmr_control.core.controller import ControllerConfig, Gains
from twmr_control.core.dynamics import TorqueMap
from twmr_sim.offline.scenario import Scenario
from twmr_sim.plant.disturbance import Disturbance
from twmr_sim.plant.dynamics import PlantCoefficients


def _stack(values: Sequence[Any]) -> np.ndarray:
    """Return the variants' numbers as one (N,) float array."""
    return np.array(values, dtype=float)


def _stack_entries(entries: Sequence[Tuple[Any, ...]]) -> Tuple[np.ndarray, ...]:
    """Return ``[(a1, b1), (a2, b2)]`` as ``(array([a1, a2]), array([b1, b2]))``."""
    return tuple(_stack(column) for column in zip(*entries))


def stack_plant_coefficients(scenarios: Sequence[Scenario]) -> PlantCoefficients:
    """Return the plants' ``PlantCoefficients`` with one (N,) array per matrix element.

    Args:
        scenarios: the variants.

    Returns:
        ``A``, ``C``, ``F`` as 4-tuples of (N,) arrays; ``b``, ``r`` [m] as (N,) arrays.
    """
    each = [PlantCoefficients.from_robot(s.plant.robot, s.plant.wheel_friction)
            for s in scenarios]
    return PlantCoefficients(_stack_entries([c.A for c in each]),
                             _stack_entries([c.C for c in each]),
                             _stack_entries([c.F for c in each]),
                             _stack([c.b for c in each]), _stack([c.r for c in each]))


def stack_controllers(scenarios: Sequence[Scenario]) -> ControllerConfig:
    """Return one ``ControllerConfig`` whose gains and torque map hold the variants' arrays.

    Args:
        scenarios: the variants, of one ``batch_key`` (law, switching, limits: the first's).

    Returns:
        The first variant's config with (N,) arrays as gains and torque-map entries.
    """
    first = scenarios[0].controller
    maps = [TorqueMap.from_robot(s.controller.model) for s in scenarios]
    gains = [s.controller.gains for s in scenarios]
    stacked_gains = Gains(
        C1=_stack([g.C1 for g in gains]), C2=_stack([g.C2 for g in gains]),
        C3=_stack([g.C3 for g in gains]),
        Q=_stack_entries([g.Q for g in gains]),  # type: ignore[arg-type]
        P=_stack_entries([g.P for g in gains]),  # type: ignore[arg-type]
        K_v=_stack_entries([g.K_v for g in gains]))  # type: ignore[arg-type]
    return ControllerConfig(
        gains=stacked_gains, model=first.model, law=first.law, switching=first.switching,
        boundary_layer=first.boundary_layer, torque_limit_nm=first.torque_limit_nm,
        rate_hz=first.rate_hz,
        torque_map=TorqueMap(_stack_entries([m.G for m in maps]),
                             _stack_entries([m.H for m in maps])))


def stack_disturbances(scenarios: Sequence[Scenario]) -> Disturbance:
    """Return one ``Disturbance`` of the shared kind whose numbers are the variants' arrays.

    Args:
        scenarios: the variants, of one disturbance kind.

    Returns:
        The disturbance with (N,) arrays as numbers ([m/s², rad/s²], [Hz], [rad], [s]).
    """
    each = [s.plant.disturbance for s in scenarios]
    return Disturbance(
        kind=each[0].kind,
        offset=_stack_entries([d.offset for d in each]),  # type: ignore[arg-type]
        amplitude=_stack_entries([d.amplitude for d in each]),  # type: ignore[arg-type]
        frequency_hz=_stack([d.frequency_hz for d in each]),
        phase_rad=_stack([d.phase_rad for d in each]),
        step=_stack_entries([d.step for d in each]),  # type: ignore[arg-type]
        step_time_s=_stack([d.step_time_s for d in each]))
