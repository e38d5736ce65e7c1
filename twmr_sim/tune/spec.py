# Copyright 2026 twmr developers
# Licensed under the Apache License, Version 2.0 (see LICENSE).
"""The tune spec: a sweep spec (the Monte Carlo variants) plus a ``tune`` section.

::

    variants: 200                 # … the sweep spec: base, scenario, set, parameters, seed
    seed: 2026
    parameters:
      plant_node.robot.m_c: {uniform: [30.0, 36.0]}
    tune:
      trials: 60
      sampler: tpe                # tpe | cmaes, seeded with tune.seed (default: the spec's seed)
      cost: {name: error_rms, quantile: 0.95, torque_tv_weight: 1.0e-4}   # twmr_sim.tune.cost
      bounds:                     # controller_node parameters and their search ranges
        controller_node.gains.C1: [5.0, 20.0]                  # uniform in [low, high]
        controller_node.gains.Q: [[5.0, 5.0], [60.0, 60.0]]    # per element
        controller_node.gains.P: {loguniform: [0.5, 6.0]}      # log scale, every element

Every trial runs the same variants (common random numbers): variant i depends only on
(seed, parameter, i), and a candidate's values are fixed settings on top of the spec's.
"""
from __future__ import annotations

from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any, Dict, List, Mapping, Optional, Sequence, Tuple

from twmr_control.core.controller import CONTROLLER_SCHEMA
from twmr_control.core.errors import ConfigFileError, ParameterError
from twmr_control.core.parameters import node_parameters, read_yaml
from twmr_control.core.schema import Param
from twmr_control.core.validation import choice, finite_float, integer, known_keys
from twmr_sim.offline.metrics import STEADY_AFTER_S
from twmr_sim.sweep.overrides import split_name
from twmr_sim.sweep.spec import parse_spec, SweepSpec
from twmr_sim.tune.cost import CostSpec, parse_cost

TUNE_KEYS = ('bounds', 'trials', 'sampler', 'seed', 'cost')
SAMPLERS = ('tpe', 'cmaes')
SCALES = ('uniform', 'loguniform')
NODE = 'controller_node'
# Parameters that act only on a ROS node's message handling: no simulation reads them.
MESSAGE_HANDLING = ('odom_timeout_s', 'reference_timeout_s', 'reference_max_gap_s')
TUNABLE = tuple(p.name for p in CONTROLLER_SCHEMA
                if p.type in ('double', 'double_array') and not p.read_only
                and p.name not in MESSAGE_HANDLING)


@dataclass(frozen=True)
class Bound:
    """The search range of one controller parameter.

    Attributes:
        name: the dotted name, e.g. ``controller_node.gains.Q``.
        low: the lower bound of each element (one for a number).
        high: the upper bound of each element.
        log: search on a log scale (``loguniform``).
        size: None for a number, k for a list of k numbers.
    """

    name: str
    low: Tuple[float, ...]
    high: Tuple[float, ...]
    log: bool = False
    size: Optional[int] = None

    @property
    def keys(self) -> Tuple[str, ...]:
        """Return the sampler's name of each element: NAME, or NAME[0], NAME[1], …."""
        if self.size is None:
            return (self.name,)
        return tuple(f'{self.name}[{i}]' for i in range(self.size))

    def value(self, params: Mapping[str, float]) -> Any:
        """Return the parameter's value from the sampler's element values (float or list)."""
        if self.size is None:
            return float(params[self.name])
        return [float(params[key]) for key in self.keys]

    def params(self, value: Any) -> Dict[str, float]:
        """Return the sampler's element values of a parameter value (``value``'s inverse)."""
        if self.size is None:
            return {self.name: float(value)}
        return {key: float(element) for key, element in zip(self.keys, value)}

    def contains(self, value: Any) -> bool:
        """Return whether ``value`` lies within the range, element by element."""
        elements = self.params(value).values()
        return all(low <= element <= high
                   for element, low, high in zip(elements, self.low, self.high))

    def as_text(self) -> Dict[str, Any]:
        """Return the range as a spec writes it, e.g. ``{'uniform': [5.0, 20.0]}``.

        Numbers when every element has the same bounds, else per-element lists.
        """
        same = len(set(self.low)) == 1 and len(set(self.high)) == 1
        low: Any = self.low[0] if same else list(self.low)
        high: Any = self.high[0] if same else list(self.high)
        return {SCALES[self.log]: [low, high]}


@dataclass(frozen=True)
class TuneSpec:
    """A parsed, validated tune spec (module docstring).

    Attributes:
        sweep: the Monte Carlo variants every trial runs.
        bounds: the tuned parameters, in spec order.
        trials: trials the sampler proposes (the base gains' evaluation comes on top).
        sampler: one of ``SAMPLERS``.
        seed: the sampler's seed.
        cost: what a trial minimises.
        path: where it was read from; None if built in code.
    """

    sweep: SweepSpec
    bounds: Tuple[Bound, ...]
    trials: int
    sampler: str = 'tpe'
    seed: int = 0
    cost: CostSpec = CostSpec()
    path: Optional[Path] = None

    def base_values(self) -> Dict[str, Any]:
        """Return each tuned parameter's value in the spec's base (with its ``set``)."""
        values = CONTROLLER_SCHEMA.check(node_parameters(self.sweep.base_files(), NODE), NODE)
        return {bound.name: values[split_name(bound.name, bound.name)[1]]
                for bound in self.bounds}

    def candidate(self, values: Mapping[str, Any]) -> SweepSpec:
        """Return the sweep of one trial: the spec's, with ``values`` as fixed settings."""
        return replace(self.sweep, fixed={**self.sweep.fixed, **values})

    def with_options(self, trials: Optional[int] = None, seed: Optional[int] = None,
                     sampler: Optional[str] = None, variants: Optional[int] = None,
                     duration_s: Optional[float] = None) -> 'TuneSpec':
        """Return a copy with command-line overrides; None keeps the spec's value.

        Raises:
            ParameterError: an override out of range, naming its option.
        """
        sweep = self.sweep.with_options(variants=variants, duration_s=duration_s)
        if duration_s is not None:
            check_duration(sweep, self.cost, '--duration')
        return replace(
            self, sweep=sweep,
            trials=self.trials if trials is None else integer('--trials', trials, minimum=1),
            seed=self.seed if seed is None else integer('--seed', seed, minimum=0),
            sampler=self.sampler if sampler is None else choice('--sampler', sampler,
                                                                SAMPLERS))


def check_duration(sweep: SweepSpec, cost: CostSpec, where: str) -> None:
    """Refuse a duration without a steady window for an error cost.

    Raises:
        ParameterError: the errors' window t > 10 s would be empty.
    """
    if (cost.name.startswith('error') and sweep.duration_s is not None
            and sweep.duration_s <= STEADY_AFTER_S):
        raise ParameterError(f'{where}: expected a duration > {STEADY_AFTER_S:g} s for the '
                             f'{cost.name} cost (its window is t > {STEADY_AFTER_S:g} s), got '
                             f'{sweep.duration_s:g} s')


def load_tune_spec(path: Path) -> TuneSpec:
    """Read and validate a tune spec.

    Args:
        path: the spec's YAML file.

    Returns:
        The validated spec.

    Raises:
        ConfigFileError: the file cannot be read or parsed.
        ParameterError: a bad key or value; every message names the file and the key.
    """
    path = Path(path)
    return parse_tune_spec(read_yaml(path), path)


def parse_tune_spec(document: Any, path: Optional[Path] = None) -> TuneSpec:
    """Validate a tune spec document: the sweep spec, then its ``tune`` section.

    Args:
        document: the parsed YAML.
        path: the file it came from, for messages and the sweep's relative paths.

    Returns:
        The validated spec.

    Raises:
        ConfigFileError: ``document`` is not a mapping.
        ParameterError: a bad key or value, naming it.
    """
    label = str(path) if path is not None else 'tune spec'
    if not isinstance(document, Mapping):
        raise ConfigFileError(f'{label}: expected a sweep spec with a tune section, got '
                              f'{type(document).__name__}')
    section = document.get('tune')
    if not isinstance(section, Mapping):
        raise ParameterError(f'{label}: tune: expected a mapping with keys '
                             f'{", ".join(TUNE_KEYS)}, got {section!r}')
    known_keys(f'{label}: tune', section, TUNE_KEYS)
    sweep = parse_spec({key: value for key, value in document.items() if key != 'tune'}, path)
    cost = parse_cost(section.get('cost'), f'{label}: tune.cost')
    check_duration(sweep, cost, f'{label}: duration_s')
    if 'trials' not in section:
        raise ParameterError(f'{label}: tune.trials: expected the number of trials, got none')
    bounds = section.get('bounds')
    if not isinstance(bounds, Mapping) or not bounds:
        raise ParameterError(f'{label}: tune.bounds: expected a mapping of controller_node '
                             'parameters to [low, high], e.g. controller_node.gains.C1: '
                             f'[5.0, 20.0], got {bounds!r}')
    swept = {distribution.name for distribution in sweep.parameters}
    parsed = []
    for name, text in bounds.items():
        where = f'{label}: tune.bounds.{name}'
        bound = parse_bound(str(name), text, where)
        if name in swept or name in sweep.fixed:
            raise ParameterError(f'{where}: expected a parameter the sweep leaves alone, got '
                                 f'one it {"draws" if name in swept else "sets"}')
        parsed.append(bound)
    return TuneSpec(
        sweep=sweep, bounds=tuple(parsed),
        trials=integer(f'{label}: tune.trials', section['trials'], minimum=1),
        sampler=choice(f'{label}: tune.sampler', section.get('sampler', 'tpe'), SAMPLERS),
        seed=integer(f'{label}: tune.seed', section.get('seed', sweep.seed), minimum=0),
        cost=cost, path=path)


def _tunable_names() -> str:
    """Return the tunable parameters for messages, groups of many as ``robot.*``."""
    groups: Dict[str, List[str]] = {}
    for name in TUNABLE:
        groups.setdefault(name.split('.')[0] if '.' in name else name, []).append(name)
    return ', '.join(names[0] if len(names) == 1 else
                     (f'{group}.*' if len(names) > 6 else ', '.join(names))
                     for group, names in groups.items())


def _param(name: str, where: str) -> Param:
    """Return the schema entry of a tunable ``controller_node.*`` name.

    Raises:
        ParameterError: another node, an unknown name or one no simulation reads.
    """
    node, rest = split_name(name, where)
    if node != NODE or rest not in TUNABLE:
        what = 'a parameter of another node' if node != NODE else (
            'a parameter no simulation reads' if rest in CONTROLLER_SCHEMA
            else 'an unknown parameter')
        raise ParameterError(f'{where}: expected a numeric controller_node parameter '
                             f'({_tunable_names()}), got {what}, {name!r}')
    return CONTROLLER_SCHEMA[rest]


def _elements(where: str, value: Any, size: Optional[int]) -> Tuple[float, ...]:
    """Return a bound's elements: a number (every element) or one number per element.

    Raises:
        ParameterError: not a number or a list of ``size`` numbers.
    """
    if isinstance(value, (list, tuple)):
        if size is None or len(value) != size:
            expected = 'a number' if size is None else f'a number or a list of {size} numbers'
            raise ParameterError(f'{where}: expected {expected}, got {value!r}')
        return tuple(finite_float(f'{where}[{i}]', item) for i, item in enumerate(value))
    return (finite_float(where, value),) * (size or 1)


def _interval(param: Param) -> str:
    """Return the schema's range of ``param`` as an interval, e.g. ``(0, 1e+06]``."""
    low = '-inf' if param.low is None else f'{param.low:g}'
    high = 'inf' if param.high is None else f'{param.high:g}'
    return f'{"(" if param.low_open or param.low is None else "["}{low}, {high}]'


def parse_bound(name: str, text: Any, where: str) -> Bound:
    """Parse one ``tune.bounds`` entry: ``[low, high]`` or ``{uniform|loguniform: [low, high]}``.

    Args:
        name: the dotted parameter name.
        text: the entry as read from YAML; low and high are numbers, or per-element lists
            for an array parameter.
        where: the entry's place, for messages.

    Returns:
        The validated bound, within the schema's range of the parameter.

    Raises:
        ParameterError: an unknown parameter, a malformed, empty or inverted range, or one
            outside the schema's, naming ``where``.
    """
    param = _param(name, where)
    scale, args = 'uniform', text
    if isinstance(text, Mapping):
        if len(text) != 1 or next(iter(text)) not in SCALES:
            raise ParameterError(f'{where}: expected [low, high], {{uniform: [low, high]}} or '
                                 f'{{loguniform: [low, high]}}, got {text!r}')
        scale, args = next(iter(text.items()))
    if not isinstance(args, (list, tuple)) or len(args) != 2:
        raise ParameterError(f'{where}: expected [low, high], got {args!r}')
    size = param.size if param.type == 'double_array' else None
    low = _elements(f'{where}.low', args[0], size)
    high = _elements(f'{where}.high', args[1], size)
    for i, (lo, hi) in enumerate(zip(low, high)):
        at = where if size is None else f'{where}[{i}]'
        if lo >= hi:
            kind = 'an empty' if lo == hi else 'an inverted'
            raise ParameterError(f'{at}: expected low < high, got {kind} range [{lo:g}, {hi:g}]')
        outside_low = param.low is not None and (lo < param.low
                                                 or (param.low_open and lo <= param.low))
        if outside_low or (param.high is not None and hi > param.high):
            raise ParameterError(f'{at}: expected bounds within {name}\'s range '
                                 f'{_interval(param)}, got [{lo:g}, {hi:g}]')
        if scale == 'loguniform' and lo <= 0.0:
            raise ParameterError(f'{at}: expected low > 0 on a log scale, got {lo:g}')
    return Bound(name, low, high, scale == 'loguniform', size)


def bound_names(bounds: Sequence[Bound]) -> List[str]:
    """Return the sampler's names of every element of ``bounds``, in order."""
    return [key for bound in bounds for key in bound.keys]

