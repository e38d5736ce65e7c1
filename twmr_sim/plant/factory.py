# Copyright 2026 twmr developers
# Licensed under the Apache License, Version 2.0 (see LICENSE).
"""The one place that turns a ``PlantConfig`` into a plant: the model or the MuJoCo engine.

The offline runner and ``plant_node`` both call ``make_plant``; ``input`` velocity gives the
velocity-servo robot (``velocity_plant``); MuJoCo (the ``[mujoco]``
extra) is imported only when ``engine`` is ``mujoco``.
"""
from __future__ import annotations

from twmr_control.core.errors import ParameterError
from twmr_sim.plant.simulator import Plant, PlantConfig
from twmr_sim.plant.velocity_plant import VelocityPlant


def make_plant(config: PlantConfig, prefix: str = 'plant_node') -> Plant:
    """The plant of ``config``: ``Plant`` (Eq. 12, RK4), ``MujocoPlant`` or ``VelocityPlant``.

    Args:
        config: The plant's configuration.
        prefix: What parameter names are reported under (the node's name).

    Raises:
        ParameterError: ``PREFIX.engine`` is ``mujoco`` and MuJoCo is not installed, or the
            engine refused the generated model.
    """
    if config.input == 'velocity':
        return VelocityPlant(config)
    if config.engine == 'model':
        return Plant(config)
    try:
        from twmr_sim.plant.mujoco_plant import MujocoPlant
    except ModuleNotFoundError as exc:
        if exc.name != 'mujoco':
            raise
        raise ParameterError(f"{prefix}.engine: expected 'model', or 'mujoco' with MuJoCo "
                             "installed, got 'mujoco' without it: pip install "
                             "'twmr[mujoco]' (mujoco==4.0.0)") from None
    return MujocoPlant(config, prefix)
