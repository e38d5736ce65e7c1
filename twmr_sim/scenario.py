# Copyright 2026 twmr developers
# Licensed under the Apache License, Version 2.0 (see LICENSE).
"""A complete simulation set-up, built from the same parameters the three nodes read."""
from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Dict, Iterable, Optional

from twmr_control.controller import ControllerConfig, controller_config_from_parameters
from twmr_control.trajectory import Trajectory, trajectory_from_parameters
from twmr_sim.errors import ParameterError
from twmr_sim.parameters import Flat, load_parameters, node_parameters
from twmr_sim.plant import PlantConfig, period_ns, plant_config_from_parameters
from twmr_sim.validation import positive


@dataclass(frozen=True)
class Scenario:
    """Plant, controller, reference and timing of one run.

    Attributes:
        control_period_ns: controller period [ns]; the plant holds each torque this long.
        duration_s: simulated time [s]; default the path's duration (245.66 s for the paper).
        parameters: the node parameters it was built from (for the ROS graph).
    """

    plant: PlantConfig
    controller: ControllerConfig
    trajectory: Trajectory
    control_period_ns: int
    duration_s: float
    parameters: Dict[str, Flat]

    @property
    def steps(self) -> int:
        """Number of control periods in the run (samples are steps + 1, from t = 0)."""
        return round(self.duration_s * 1e9 / self.control_period_ns)

    @classmethod
    def from_parameters(cls, files: Dict[str, Flat],
                        duration_s: Optional[float] = None) -> 'Scenario':
        plant_flat = node_parameters(files, 'plant_node')
        controller_flat = node_parameters(files, 'controller_node')
        plant = plant_config_from_parameters(plant_flat)
        controller = controller_config_from_parameters(controller_flat)
        trajectory = trajectory_from_parameters(node_parameters(files, 'path_node'))
        period = period_ns(controller_flat.get('control_rate_hz', 100.0),
                           'controller_node.control_rate_hz')
        plant_period = period_ns(plant_flat.get('control_rate_hz', 100.0),
                                 'plant_node.control_rate_hz')
        if plant_period != period or period % plant.step_ns:
            raise ParameterError(
                'control_rate_hz: plant and controller must share one control period that is '
                f'a whole number of plant steps (plant_node.rate_hz = {plant.rate_hz:g})')
        duration = trajectory.duration if duration_s is None else positive(
            '--duration', duration_s)
        return cls(plant, controller, trajectory, period, duration, files)

    @classmethod
    def load(cls, config: Optional[Path] = None, overrides: Iterable[str] = (),
             duration_s: Optional[float] = None) -> 'Scenario':
        """From a parameter file (default config/paper.yaml) and ``NODE.PARAM=VALUE``s."""
        return cls.from_parameters(load_parameters(config, overrides), duration_s)
