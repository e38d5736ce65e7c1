# Copyright 2026 twmr developers
# Licensed under the Apache License, Version 2.0 (see LICENSE).
"""Stacking of variants: one parameter set whose numbers are (N,) arrays of the variants'."""
from __future__ import annotations

from typing import Any, overload, Sequence, Tuple

import numpy as np

from twmr_control.core.controller import ControllerConfig, Gains
from twmr_control.core.dynamics import TorqueMap
from twmr_sim.offline.scenario import Scenario
from twmr_sim.plant.disturbance import Disturbance
from twmr_sim.plant.dynamics import PlantCoefficients


def _stack(values: Sequence[Any]) -> np.ndarray:
    """Return the variants' numbers as one (N,) float array."""
    return np.array(values, dtype=float)


@overload
def _stack_entries(entries: Sequence[Tuple[Any, Any]]) -> Tuple[np.ndarray, np.ndarray]: ...


@overload
def _stack_entries(entries: Sequence[Tuple[Any, Any, Any, Any]]
                   ) -> Tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]: ...


def _stack_entries(entries: Sequence[Tuple[Any, ...]]) -> Tuple[np.ndarray, ...]:
    """Return ``[(a1, b1), (a2, b2)]`` as ``(array([a1, a2]), array([b1, b2]))``."""
    return tuple(_stack(column) for column in zip(*entries))


def _stack_gains(gains: Sequence[Gains]) -> Gains:
    """Return the variants' gains as one ``Gains`` of (N,) arrays.

    ``Gains`` declares one robot's floats; the controller's arithmetic runs on (N,) arrays
    just as well (``twmr_control.core.array_math``), so the arrays go in typed ``Any``.
    """
    def lanes(values: Sequence[float]) -> Any:
        return _stack(values)

    def pairs(values: Sequence[Tuple[float, float]]) -> Tuple[Any, Any]:
        return _stack_entries(values)

    return Gains(C1=lanes([g.C1 for g in gains]), C2=lanes([g.C2 for g in gains]),
                 C3=lanes([g.C3 for g in gains]), Q=pairs([g.Q for g in gains]),
                 P=pairs([g.P for g in gains]), K_v=pairs([g.K_v for g in gains]))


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
    return ControllerConfig(
        gains=_stack_gains([s.controller.gains for s in scenarios]), model=first.model,
        law=first.law, switching=first.switching,
        boundary_layer=first.boundary_layer, torque_limit_nm=first.torque_limit_nm,
        rate_hz=first.rate_hz, accel_feedforward=first.accel_feedforward, goal=first.goal,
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
        offset=_stack_entries([d.offset for d in each]),
        amplitude=_stack_entries([d.amplitude for d in each]),
        frequency_hz=_stack([d.frequency_hz for d in each]),
        phase_rad=_stack([d.phase_rad for d in each]),
        step=_stack_entries([d.step for d in each]),
        step_time_s=_stack([d.step_time_s for d in each]))
