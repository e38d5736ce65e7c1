# Copyright 2026 twmr developers
# Licensed under the Apache License, Version 2.0 (see LICENSE).
"""The sweep spec: reading and validating ``config/sweeps/*.yaml``.

A spec names a base parameter file, a variant count, a seed, fixed settings and a
distribution per swept parameter, with the dotted names of ``--set``::

    variants: 1000
    seed: 2026
    precision: exact                       # or fast (twmr_sim.batch.engine.plant_steps)
    set:                                   # fixed for every variant, like --set
      plant_node.disturbance.kind: constant
    parameters:
      plant_node.robot.m_c: {uniform: [30.0, 36.0]}
      controller_node.model_scale.I_c: {normal: [1.0, 0.1]}
      plant_node.disturbance.offset: {uniform: [[-0.5, -0.5], [0.5, 0.5]]}
"""
from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Dict, List, Mapping, Optional, Tuple

from twmr_control.core.errors import ConfigFileError, ParameterError, TwmrError
from twmr_control.core.parameters import (
    default_config_dir,
    Flat,
    merge_files,
    paper_config_path,
    read_yaml,
)
from twmr_control.core.validation import choice, integer, known_keys, positive
from twmr_sim.batch.engine import PRECISIONS
from twmr_sim.offline.scenario import Scenario, scenario_path
from twmr_sim.sweep.distributions import Distribution, parse_distribution
from twmr_sim.sweep.overrides import apply_values, split_name, Values

SPEC_KEYS = ('description', 'base', 'scenario', 'variants', 'seed', 'duration_s', 'precision',
             'set', 'parameters')
# Parameters that may take a different value in every variant: those the batch engine holds
# as per-variant arrays, and the odometry faults (a variant with faults runs alone through
# run_offline, see twmr_sim.batch). Any other parameter (rates, path, law, switching,
# boundary layer, torque limits, disturbance kind) splits the sweep into one batch per
# distinct value, so only ``choice`` may vary it.
BATCHED_PREFIXES = ('plant_node.robot.', '/**.robot.', 'controller_node.robot.',
                    'controller_node.model_scale.', 'controller_node.gains.',
                    'plant_node.initial_pose.', 'plant_node.odom_noise.')
BATCHED_NAMES = ('plant_node.wheel_friction', 'plant_node.disturbance.offset',
                 'plant_node.disturbance.amplitude', 'plant_node.disturbance.frequency_hz',
                 'plant_node.disturbance.phase_rad', 'plant_node.disturbance.step',
                 'plant_node.disturbance.step_time_s', 'plant_node.odom_latency_s',
                 'plant_node.odom_dropout', 'plant_node.command_timeout_s',
                 'plant_node.brake_torque_nm')


@dataclass(frozen=True)
class SweepSpec:
    """A parsed, validated sweep spec (module docstring).

    Attributes:
        path: where it was read from (for messages); None if built in code.
        base: the base ROS 2 parameter file.
        scenario: a named scenario (``config/scenarios/NAME.yaml``) or file layered over
            ``base``, as ``twmr run --scenario``; None for none.
        variants: number of variants.
        seed: the seed every draw derives from.
        duration_s: simulated time per variant [s]; None = the path's duration.
        fixed: dotted name → value applied to every variant (the spec's ``set``).
        parameters: the swept parameters, in spec order.
        description: free text.
    """

    base: Path
    variants: int
    seed: int
    parameters: Tuple[Distribution, ...]
    fixed: Dict[str, Any] = field(default_factory=dict)
    duration_s: Optional[float] = None
    path: Optional[Path] = None
    description: str = ''
    scenario: Optional[Path] = None
    precision: str = 'exact'

    def base_files(self) -> Dict[str, Flat]:
        """Return the base parameters (and scenario) with the fixed settings applied.

        Returns:
            Node name → flat parameters.
        """
        layers = [self.base] + ([self.scenario] if self.scenario is not None else [])
        return apply_values(merge_files(layers), self.fixed)

    def draw(self, count: Optional[int] = None) -> List[Values]:
        """Return the swept parameter values of variants 0 … count−1.

        Args:
            count: number of variants; None: all of the spec's.

        Returns:
            One dotted name → value mapping per variant.
        """
        count = self.variants if count is None else count
        columns = {d.name: d.draw(self.seed, count) for d in self.parameters}
        return [{name: column[i] for name, column in columns.items()} for i in range(count)]

    def with_options(self, variants: Optional[int] = None, seed: Optional[int] = None,
                     duration_s: Optional[float] = None,
                     precision: Optional[str] = None) -> 'SweepSpec':
        """Return a copy with command-line overrides; None keeps the spec's value.

        Args:
            variants: number of variants (>= 1).
            seed: the seed (>= 0).
            duration_s: simulated time per variant [s] (> 0).
            precision: ``exact`` or ``fast``.

        Returns:
            The overridden spec.

        Raises:
            ParameterError: an override out of range, naming its option.
        """
        return SweepSpec(
            base=self.base,
            variants=(self.variants if variants is None
                      else integer('--variants', variants, minimum=1)),
            seed=self.seed if seed is None else integer('--seed', seed, minimum=0),
            parameters=self.parameters, fixed=self.fixed,
            duration_s=(self.duration_s if duration_s is None
                        else positive('--duration', duration_s)),
            path=self.path, description=self.description, scenario=self.scenario,
            precision=(self.precision if precision is None
                       else choice('--precision', precision, PRECISIONS)))


def is_batched(name: str) -> bool:
    """Return whether the batch engine can hold parameter ``name`` as a per-variant array."""
    return name.startswith(BATCHED_PREFIXES) or name in BATCHED_NAMES


def _resolve_base(text: Any, spec_dir: Path, where: str) -> Path:
    """Return the base parameter file: absolute, or beside the spec, or in the config folder.

    Raises:
        ParameterError: ``text`` is not a path.
        ConfigFileError: no such file.
    """
    if not isinstance(text, str) or not text:
        raise ParameterError(f'{where}: expected a parameter file path, got {text!r}')
    candidate = Path(text).expanduser()
    if candidate.is_absolute():
        options = [candidate]
    else:
        options = [spec_dir / candidate, default_config_dir() / candidate]
    for option in options:
        if option.is_file():
            return option
    raise ConfigFileError(f'{where}: expected an existing parameter file, got {text!r} '
                          '(looked in ' + ', '.join(str(o) for o in options) + ')')


def load_spec(path: Path) -> SweepSpec:
    """Read and validate a sweep spec.

    Args:
        path: the spec's YAML file.

    Returns:
        The validated spec.

    Raises:
        ConfigFileError: the file cannot be read or parsed, or its base is missing.
        ParameterError: a bad key or value; every message names the file and the key.
    """
    path = Path(path)
    return parse_spec(read_yaml(path), path)


def parse_spec(document: Any, path: Optional[Path] = None) -> SweepSpec:
    """Validate a spec document (the YAML's mapping).

    Args:
        document: the parsed YAML.
        path: the file it came from, for messages and for resolving a relative ``base``;
            None: relative to the current folder.

    Returns:
        The validated spec, checked against the scenario's own validation.

    Raises:
        ConfigFileError: ``document`` is not a mapping, or its base file is missing.
        ParameterError: a bad key or value, naming it.
    """
    label = str(path) if path is not None else 'sweep spec'
    if not isinstance(document, Mapping):
        raise ConfigFileError(f'{label}: expected a mapping with keys {", ".join(SPEC_KEYS)}, '
                              f'got {type(document).__name__}')
    known_keys(label, document, SPEC_KEYS)
    spec_dir = path.parent if path is not None else Path.cwd()
    base = (_resolve_base(document['base'], spec_dir, f'{label}: base')
            if document.get('base') is not None else paper_config_path())
    scenario = None
    if document.get('scenario') is not None:
        try:
            scenario = scenario_path(str(document['scenario']))
        except TwmrError as exc:
            raise ParameterError(f'{label}: scenario: {exc}') from None
        if not scenario.is_absolute() and not scenario.is_file():
            scenario = spec_dir / scenario
    if 'variants' not in document:
        raise ParameterError(f'{label}: variants: expected the number of variants, got none')
    variants = integer(f'{label}: variants', document['variants'], minimum=1)
    seed = integer(f'{label}: seed', document.get('seed', 0), minimum=0)
    duration = document.get('duration_s')
    if duration is not None:
        duration = positive(f'{label}: duration_s', duration)
    precision = choice(f'{label}: precision', document.get('precision', 'exact'), PRECISIONS)
    fixed = document.get('set') or {}
    if not isinstance(fixed, Mapping):
        raise ParameterError(f'{label}: set: expected a mapping of NODE.PARAM to values, '
                             f'got {fixed!r}')
    for name in fixed:
        split_name(name, f'{label}: set.{name}')
    swept = document.get('parameters') or {}
    if not isinstance(swept, Mapping) or not swept:
        raise ParameterError(f'{label}: parameters: expected a mapping of NODE.PARAM to '
                             'distributions, e.g. plant_node.robot.m_c: {uniform: [30, 36]}, '
                             f'got {swept!r}')
    distributions = []
    for name, text in swept.items():
        where = f'{label}: parameters.{name}'
        split_name(name, where)
        if name in fixed:
            raise ParameterError(f'{where}: expected either a set value or a distribution, '
                                 'got both')
        distribution = parse_distribution(str(name), text, where)
        if distribution.kind != 'choice' and not is_batched(distribution.name):
            raise ParameterError(
                f'{where}: expected {{choice: [...]}} for a parameter shared within a batch '
                '(rates, path, law, switching, boundary layer, torque limits, disturbance '
                f'kind), got a {distribution.kind} distribution')
        distributions.append(distribution)
    spec = SweepSpec(base=base, variants=variants, seed=seed, parameters=tuple(distributions),
                     fixed=dict(fixed), duration_s=duration, path=path,
                     description=str(document.get('description') or ''), scenario=scenario,
                     precision=precision)
    _check_against_scenario(spec, label)
    return spec


def _check_against_scenario(spec: SweepSpec, label: str) -> None:
    """Check the spec against the scenario's own validation, before anything runs.

    Builds the scenario with the fixed settings, then with each swept parameter at its
    ``representatives``, so that a wrong name or range fails now and names its key.

    Raises:
        TwmrError: of the scenario's kind, naming ``label`` and the key.
    """
    try:
        files = spec.base_files()
        Scenario.from_parameters(files, spec.duration_s)
    except TwmrError as exc:
        raise type(exc)(f'{label}: set/base: {exc}') from None
    for distribution in spec.parameters:
        for value in distribution.representatives():
            try:
                Scenario.from_parameters(apply_values(files, {distribution.name: value}),
                                         spec.duration_s)
            except TwmrError as exc:
                raise ParameterError(f'{label}: parameters.{distribution.name}: {value!r} is '
                                     f'rejected: {exc}') from None
