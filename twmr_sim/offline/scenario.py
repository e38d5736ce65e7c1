# Copyright 2026 twmr developers
# Licensed under the Apache License, Version 2.0 (see LICENSE).
"""A complete simulation set-up, built from the same parameters the three nodes read.

Named scenarios live in ``config/scenarios/NAME.yaml``: ROS 2 parameter files layered over
``config/paper.yaml`` (``twmr run --scenario NAME|FILE``), so each states only what it
changes.
"""
from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Dict, Iterable, List, Optional, Union

from twmr_control.core.controller import controller_config_from_parameters, ControllerConfig
from twmr_control.core.errors import ParameterError
from twmr_control.core.parameters import (
    apply_overrides,
    default_config_dir,
    Flat,
    load_parameters,
    merge_files,
    node_parameters,
    paper_config_path,
)
from twmr_control.core.time import NS_PER_S, period_ns
from twmr_control.core.trajectory import AnyTrajectory, trajectory_from_parameters
from twmr_control.core.validation import positive
from twmr_sim.plant.odometry import odometry_faults_from_parameters, OdometryFaults
from twmr_sim.plant.simulator import plant_config_from_parameters, PlantConfig
from twmr_sim.plant.watchdog import (
    check_command_timeout,
    watchdog_config_from_parameters,
    WatchdogConfig,
)


def scenario_dir() -> Path:
    """The folder of the named scenarios (``config/scenarios``)."""
    return default_config_dir() / 'scenarios'


def available_scenarios() -> List[str]:
    """Names of the scenarios in ``config/scenarios`` (file names without ``.yaml``)."""
    folder = scenario_dir()
    return sorted(path.stem for path in folder.glob('*.yaml')) if folder.is_dir() else []


def scenario_path(name_or_file: Union[str, Path]) -> Path:
    """The file of a scenario.

    Args:
        name_or_file: A NAME of ``config/scenarios/NAME.yaml``, or a file: anything with a
            path separator or a ``.yaml``/``.yml`` suffix, or an existing file.

    Returns:
        The scenario's parameter file.

    Raises:
        ParameterError: An unknown NAME; the message lists the available ones.
    """
    text = str(name_or_file)
    if '/' in text or text.endswith(('.yaml', '.yml')) or Path(text).is_file():
        return Path(text)
    path = scenario_dir() / f'{text}.yaml'
    if not path.is_file():
        raise ParameterError(f'scenario {text!r}: no such scenario in config/scenarios; '
                             f'available: {", ".join(available_scenarios()) or "none"}')
    return path


@dataclass(frozen=True)
class Scenario:
    """Plant, controller, reference and timing of one run.

    Attributes:
        plant: The plant's configuration.
        controller: The controller's configuration.
        trajectory: The reference trajectory of the path node.
        control_period_ns: Controller period [ns]; the plant holds each torque this long.
        duration_s: Simulated time [s]; default the path's duration (245.66 s for the paper).
        parameters: The node parameters it was built from (for the ROS graph).
        odometry: Odometry faults between plant and controller (default: none).
        watchdog: The plant's command timeout and timeout action.
    """

    plant: PlantConfig
    controller: ControllerConfig
    trajectory: AnyTrajectory
    control_period_ns: int
    duration_s: float
    parameters: Dict[str, Flat]
    odometry: OdometryFaults = OdometryFaults()
    watchdog: WatchdogConfig = WatchdogConfig()

    @property
    def steps(self) -> int:
        """Number of control periods in the run (samples are steps + 1, from t = 0)."""
        return round(self.duration_s * NS_PER_S / self.control_period_ns)

    @classmethod
    def from_parameters(cls, files: Dict[str, Flat],
                        duration_s: Optional[float] = None) -> 'Scenario':
        """From parameter files' content (``load_parameters``).

        Args:
            files: The node parameters by node.
            duration_s: Simulated time [s] (default: the path's duration).

        Raises:
            ParameterError: A parameter is missing or out of range, plant and controller
                do not share a control period, or the controller's output is not what the
                plant's input takes.
        """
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
                'control_rate_hz: expected one control period for plant and controller, a '
                f'whole number of plant steps (plant_node.rate_hz = {plant.rate_hz:g}), got '
                f'{plant_period} ns for the plant and {period} ns for the controller')
        wanted = {'torque': 'torque', 'velocity': 'twist'}[plant.input]
        if controller.output != wanted:
            raise ParameterError(
                f'controller_node.output: expected {wanted!r} for plant_node.input '
                f'{plant.input!r} (twist drives a velocity input), got {controller.output!r}')
        watchdog = watchdog_config_from_parameters(plant_flat)
        check_command_timeout(watchdog, period)
        duration = trajectory.duration if duration_s is None else positive(
            '--duration', duration_s)
        return cls(plant, controller, trajectory, period, duration, files,
                   odometry_faults_from_parameters(plant_flat), watchdog)

    @classmethod
    def load(cls, config: Optional[Path] = None, overrides: Iterable[str] = (),
             duration_s: Optional[float] = None,
             scenario: Union[str, Path, None] = None) -> 'Scenario':
        """From a parameter file (default config/paper.yaml) and ``NODE.PARAM=VALUE``s.

        Args:
            config: The base parameter file (default: config/paper.yaml).
            overrides: ``NODE.PARAM=VALUE`` strings, applied last.
            duration_s: Simulated time [s] (default: the path's duration).
            scenario: A scenario NAME or file layered over ``config`` (``scenario_path``).

        Raises:
            ParameterError: A parameter is missing or out of range, or no such scenario.
            ConfigFileError: A parameter file cannot be read.
        """
        if scenario is None:
            return cls.from_parameters(load_parameters(config, overrides), duration_s)
        files = merge_files([config or paper_config_path(), scenario_path(scenario)])
        return cls.from_parameters(apply_overrides(files, overrides), duration_s)
