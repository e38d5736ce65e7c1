# Copyright 2026 twmr developers
# Licensed under the Apache License, Version 2.0 (see LICENSE).
"""``twmr sweep``: Monte Carlo sweeps of a scenario, on one machine or a Dask cluster.

A sweep spec (YAML, see ``config/sweeps/``) names a base parameter file, a variant count,
a seed, fixed settings and a distribution per swept parameter, with the dotted names of
``--set``::

    variants: 1000
    seed: 2026
    set:                                   # fixed for every variant, like --set
      plant_node.disturbance.kind: constant
    parameters:
      plant_node.robot.m_c: {uniform: [30.0, 36.0]}
      controller_node.model_scale.I_c: {normal: [1.0, 0.1]}
      plant_node.disturbance.offset: {uniform: [[-0.5, -0.5], [0.5, 0.5]]}

Distributions: ``uniform: [low, high]``, ``loguniform: [low, high]`` (0 < low),
``normal: [mean, std]`` (each bound a number or a list, for a vector parameter) and
``choice: [value, ...]``. Variant i's value of parameter K is drawn from a generator seeded
with (seed, K) as its i-th draw, so it depends only on (seed, K, i): not on the variant
count, the other parameters, the chunking or the engine.

Variants are simulated in chunks by ``twmr_sim.batch.run_batch``, in this process, in a
local process pool, or as tasks on a Dask distributed cluster (optional dependency).
"""
from __future__ import annotations

import argparse
import concurrent.futures
import csv
from dataclasses import dataclass, field
import json
import math
import multiprocessing
import os
from pathlib import Path
import queue
import resource
import sys
import time
from typing import Any, Callable, Dict, Iterable, List, Mapping, NamedTuple, Optional
from typing import Sequence, TextIO, Tuple
import zlib

import numpy as np
import yaml

from twmr_sim.batch.engine import DEFAULT_CHUNK, run_batch, VariantOutcome
from twmr_control.core.validation import integer
from twmr_control.core.errors import ConfigFileError, ParameterError, TwmrError
from twmr_sim.offline.outputs import default_run_dir, staged_output
from twmr_control.core.parameters import (
    default_config_dir,
    Flat,
    flatten,
    merge_files,
    NODES,
    paper_config_path,
    read_yaml,
    WILDCARD,
)
from twmr_sim.offline.scenario import Scenario, scenario_path
from twmr_control.core.validation import finite_float, positive

DISTRIBUTIONS = ('uniform', 'loguniform', 'normal', 'choice')
SPEC_KEYS = ('description', 'base', 'scenario', 'variants', 'seed', 'duration_s', 'set',
             'parameters')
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
# Metric columns of variants.csv: compute_metrics keys, flattened (pairs: right, left).
METRIC_COLUMNS = (
    'settling_time_s.1cm_1deg', 'settling_time_s.1mm_0.5deg', 'error_rms_mm',
    'error_max_mm', 'heading_error_rms_deg', 'v_mean_mm_s', 'v_std_mm_s', 'v_peak_mm_s',
    'torque_peak_nm.right', 'torque_peak_nm.left', 'torque_rms_nm.right',
    'torque_rms_nm.left', 'torque_tv_nm_s.right', 'torque_tv_nm_s.left', 'duration_s')
# Quantiles in summary.json / summary.md: name → how to read it from a variant's metrics.
SUMMARY_METRICS: Dict[str, Callable[[Mapping[str, Any]], Optional[float]]] = {
    'settling_time_s.1cm_1deg': lambda m: m['settling_time_s']['1cm_1deg'],
    'settling_time_s.1mm_0.5deg': lambda m: m['settling_time_s']['1mm_0.5deg'],
    'error_rms_mm': lambda m: m['error_rms_mm'],
    'error_max_mm': lambda m: m['error_max_mm'],
    'torque_peak_nm': lambda m: max(m['torque_peak_nm']),
}
QUANTILES = (0.05, 0.5, 0.95)

Values = Dict[str, Any]


# ---------------------------------------------------------------------------------------
# The spec

@dataclass(frozen=True)
class Distribution:
    """How one parameter varies across the variants.

    Attributes:
        name: the dotted ROS parameter name, e.g. ``plant_node.robot.m_c``.
        kind: one of ``DISTRIBUTIONS``.
        args: ``(low, high)`` or ``(mean, std)`` as float arrays of one shape, or the
            options of ``choice``.
        shape: ``()`` for a number, ``(k,)`` for a list of k numbers.
    """

    name: str
    kind: str
    args: Tuple[Any, ...]
    shape: Tuple[int, ...] = ()

    def draw(self, seed: int, count: int) -> List[Any]:
        """The values of variants 0 … count−1 (the i-th depends only on seed, name, i)."""
        rng = np.random.default_rng([seed, zlib.crc32(self.name.encode())])
        size = (count,) + self.shape
        if self.kind == 'choice':
            return [self.args[i] for i in rng.integers(0, len(self.args), size=count)]
        if self.kind == 'uniform':
            drawn = rng.uniform(self.args[0], self.args[1], size=size)
        elif self.kind == 'loguniform':
            drawn = np.exp(rng.uniform(np.log(self.args[0]), np.log(self.args[1]), size=size))
        else:
            drawn = rng.normal(self.args[0], self.args[1], size=size)
        return drawn.tolist()

    def representatives(self) -> List[Any]:
        """Values checked against the scenario's validation before anything runs."""
        if self.kind == 'choice':
            return list(self.args)
        if self.kind == 'normal':
            return [np.asarray(self.args[0]).tolist()]
        return [np.asarray(bound).tolist() for bound in self.args]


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

    def base_files(self) -> Dict[str, Flat]:
        """The base parameters (and scenario) with the fixed settings applied."""
        layers = [self.base] + ([self.scenario] if self.scenario is not None else [])
        return apply_values(merge_files(layers), self.fixed)

    def draw(self, count: Optional[int] = None) -> List[Values]:
        """The parameter values of variants 0 … count−1 (default: all)."""
        count = self.variants if count is None else count
        columns = {d.name: d.draw(self.seed, count) for d in self.parameters}
        return [{name: column[i] for name, column in columns.items()} for i in range(count)]

    def with_options(self, variants: Optional[int] = None, seed: Optional[int] = None,
                     duration_s: Optional[float] = None) -> 'SweepSpec':
        """A copy with command-line overrides."""
        return SweepSpec(
            base=self.base,
            variants=self.variants if variants is None else integer('--variants', variants,
                                                                    minimum=1),
            seed=self.seed if seed is None else _seed('--seed', seed),
            parameters=self.parameters, fixed=self.fixed,
            duration_s=(self.duration_s if duration_s is None
                        else positive('--duration', duration_s)),
            path=self.path, description=self.description, scenario=self.scenario)


def _seed(name: str, value: Any) -> int:
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < 0:
        raise ParameterError(f'{name}: expected an integer >= 0, got {value!r}')
    return int(value)


def _split_name(name: str, where: str) -> Tuple[str, str]:
    """``plant_node.robot.m_c`` → (``plant_node``, ``robot.m_c``), or an error naming it."""
    node, dot, rest = str(name).partition('.')
    if not dot or not rest or (node not in NODES and node != WILDCARD):
        raise ParameterError(f'{where}: expected NODE.PARAM with NODE one of '
                             f'{", ".join(NODES + (WILDCARD,))}, got {name!r}')
    return node, rest


def apply_values(files: Mapping[str, Flat], values: Mapping[str, Any]) -> Dict[str, Flat]:
    """Return ``files`` with dotted ``NODE.PARAM`` values set, as ``--set`` would.

    A mapping value sets every entry under it.
    """
    result = {node: dict(flat) for node, flat in files.items()}
    for name, value in values.items():
        node, rest = _split_name(name, name)
        if isinstance(value, Mapping):
            result.setdefault(node, {}).update(flatten(value, rest + '.'))
        else:
            result.setdefault(node, {})[rest] = value
    return result


def override_strings(values: Mapping[str, Any]) -> List[str]:
    """Return ``--set`` strings that reproduce ``values`` exactly (full float precision).

    ``twmr run --offline --set …`` with them (and the spec's ``set``) is the variant's
    single run.
    """
    texts = []
    for name, value in values.items():
        dumped = yaml.safe_dump(value, default_flow_style=True, width=1 << 16).strip()
        if dumped.endswith('\n...'):
            dumped = dumped[:-4].strip()
        elif dumped.endswith('...'):
            dumped = dumped[:-3].strip()
        texts.append(f'{name}={dumped}')
    return texts


def _numbers(where: str, value: Any) -> np.ndarray:
    """A number or a flat list of numbers as a float array, or an error naming ``where``."""
    items = value if isinstance(value, (list, tuple)) else None
    if items is not None:
        if not items or any(isinstance(item, (list, tuple, dict)) for item in items):
            raise ParameterError(f'{where}: expected a number or a list of numbers, '
                                 f'got {value!r}')
        return np.array([finite_float(f'{where}[{i}]', item) for i, item in enumerate(items)])
    return np.array(finite_float(where, value))


def parse_distribution(name: str, text: Any, where: str) -> Distribution:
    """One ``parameters`` entry, e.g. ``{uniform: [30, 36]}``."""
    if not isinstance(text, Mapping) or len(text) != 1:
        raise ParameterError(f'{where}: expected one of {{{", ".join(DISTRIBUTIONS)}: ...}}, '
                             f'got {text!r}')
    kind, args = next(iter(text.items()))
    where = f'{where}.{kind}'
    if kind not in DISTRIBUTIONS:
        raise ParameterError(f'{where}: unknown distribution; expected one of '
                             f'{", ".join(DISTRIBUTIONS)}')
    if not isinstance(args, (list, tuple)):
        raise ParameterError(f'{where}: expected a list, got {args!r}')
    if kind == 'choice':
        if not args:
            raise ParameterError(f'{where}: expected at least one option')
        return Distribution(name, kind, tuple(args))
    first_name, second_name = ('mean', 'std') if kind == 'normal' else ('low', 'high')
    if len(args) != 2:
        raise ParameterError(f'{where}: expected [{first_name}, {second_name}], '
                             f'got {args!r}')
    first = _numbers(f'{where}.{first_name}', args[0])
    second = _numbers(f'{where}.{second_name}', args[1])
    if first.shape != second.shape:
        raise ParameterError(f'{where}: {first_name} and {second_name} differ in length '
                             f'({first.size} vs {second.size})')
    if kind == 'normal':
        if np.any(second < 0.0):
            raise ParameterError(f'{where}.std: expected values >= 0, got {args[1]!r}')
    else:
        if np.any(first > second):
            raise ParameterError(f'{where}: expected low <= high, got {args!r}')
        if kind == 'loguniform' and np.any(first <= 0.0):
            raise ParameterError(f'{where}.low: expected values > 0, got {args[0]!r}')
    return Distribution(name, kind, (first, second), first.shape)


def is_batched(name: str) -> bool:
    """Whether the batch engine can hold ``name`` as a per-variant array."""
    return name.startswith(BATCHED_PREFIXES) or name in BATCHED_NAMES


def _resolve_base(text: Any, spec_dir: Path, where: str) -> Path:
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
    raise ConfigFileError(f'{where}: parameter file {text!r} not found (looked in '
                          + ', '.join(str(o) for o in options) + ')')


def load_spec(path: Path) -> SweepSpec:
    """Read and validate a sweep spec; every error names the file and the key."""
    path = Path(path)
    return parse_spec(read_yaml(path), path)


def parse_spec(document: Any, path: Optional[Path] = None) -> SweepSpec:
    """Validate a spec document (the YAML's mapping).

    ``path`` is for messages and for resolving a relative ``base``.
    """
    label = str(path) if path is not None else 'sweep spec'
    if not isinstance(document, Mapping):
        raise ConfigFileError(f'{label}: expected a mapping with keys {", ".join(SPEC_KEYS)}')
    unknown = sorted(str(key) for key in document if key not in SPEC_KEYS)
    if unknown:
        raise ParameterError(f'{label}: unknown key(s) {", ".join(unknown)}; expected '
                             f'{", ".join(SPEC_KEYS)}')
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
        raise ParameterError(f'{label}: variants: missing (the number of variants)')
    variants = integer(f'{label}: variants', document['variants'], minimum=1)
    seed = _seed(f'{label}: seed', document.get('seed', 0))
    duration = document.get('duration_s')
    if duration is not None:
        duration = positive(f'{label}: duration_s', duration)
    fixed = document.get('set') or {}
    if not isinstance(fixed, Mapping):
        raise ParameterError(f'{label}: set: expected a mapping of NODE.PARAM to values')
    for name in fixed:
        _split_name(name, f'{label}: set.{name}')
    swept = document.get('parameters') or {}
    if not isinstance(swept, Mapping) or not swept:
        raise ParameterError(f'{label}: parameters: expected a mapping of NODE.PARAM to '
                             f'distributions, e.g. plant_node.robot.m_c: {{uniform: [30, 36]}}')
    distributions = []
    for name, text in swept.items():
        where = f'{label}: parameters.{name}'
        _split_name(name, where)
        if name in fixed:
            raise ParameterError(f'{where}: also fixed under set')
        distribution = parse_distribution(str(name), text, where)
        if distribution.kind != 'choice' and not is_batched(distribution.name):
            raise ParameterError(
                f'{where}: a {distribution.kind} distribution would give every variant a '
                'run structure of its own (rates, path, law, switching, boundary layer, '
                'torque limits and disturbance kind are shared within a batch); use '
                '{choice: [...]}')
        distributions.append(distribution)
    spec = SweepSpec(base=base, variants=variants, seed=seed, parameters=tuple(distributions),
                     fixed=dict(fixed), duration_s=duration, path=path,
                     description=str(document.get('description') or ''), scenario=scenario)
    _check_against_scenario(spec, label)
    return spec


def _check_against_scenario(spec: SweepSpec, label: str) -> None:
    """Check the spec against the scenario's own validation, before anything runs.

    Builds the scenario with the fixed settings, then with each swept parameter at its
    bounds (or mean, or each option), so that a wrong name or range fails now and names
    its key.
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


# ---------------------------------------------------------------------------------------
# Running

class ChunkTask(NamedTuple):
    """One unit of work for a worker: small, picklable, self-contained.

    Attributes:
        files: base parameters with the spec's fixed settings applied.
        duration_s: simulated time [s] or None (the path's).
        indices: the variants' numbers.
        values: each variant's swept parameter values.
        chunk_size: the batch size ``run_batch`` uses inside the task.
    """

    files: Dict[str, Flat]
    duration_s: Optional[float]
    indices: Tuple[int, ...]
    values: Tuple[Values, ...]
    chunk_size: int


def run_chunk(task: ChunkTask, progress: Optional[Callable[[float], None]] = None
              ) -> List[Tuple[int, VariantOutcome]]:
    """Build and simulate one task's variants.

    A variant whose drawn values the scenario rejects (e.g. a negative mass from a wide
    normal) comes back failed, as ``invalid: …``.
    """
    scenarios: List[Scenario] = []
    runnable: List[int] = []
    results: Dict[int, VariantOutcome] = {}
    for index, values in zip(task.indices, task.values):
        try:
            scenarios.append(Scenario.from_parameters(apply_values(task.files, values),
                                                      task.duration_s))
            runnable.append(index)
        except TwmrError as exc:
            results[index] = VariantOutcome(None, f'invalid: {exc}', None)
            if progress is not None:
                progress(1.0)
    if scenarios:
        for index, outcome in zip(runnable, run_batch(scenarios, task.chunk_size, progress)):
            results[index] = outcome
    return [(index, results[index]) for index in task.indices]


_progress_queue: Any = None


def _init_pool_worker(progress_queue: Any) -> None:
    global _progress_queue
    _progress_queue = progress_queue


def _run_pool_task(task: ChunkTask) -> List[Tuple[int, VariantOutcome]]:
    """``run_chunk`` in a pool worker, reporting progress through the shared queue."""
    pending = [0.0]
    last = [time.monotonic()]

    def report(amount: float) -> None:
        pending[0] += amount
        now = time.monotonic()
        if now - last[0] > 0.25 and _progress_queue is not None:
            _progress_queue.put(pending[0])
            pending[0], last[0] = 0.0, now

    results = run_chunk(task, report)
    if pending[0] and _progress_queue is not None:
        _progress_queue.put(pending[0])
    return results


@dataclass
class SweepResult:
    """A finished sweep.

    Attributes:
        spec: the spec it ran (command-line overrides applied).
        values: each variant's swept parameter values.
        outcomes: each variant's outcome, in variant order.
        wall_s: wall-clock time of the simulation [s].
        engine: ``local`` or ``dask``; workers: processes used; chunk_size: variants a task.
    """

    spec: SweepSpec
    values: List[Values]
    outcomes: List[VariantOutcome]
    wall_s: float
    engine: str
    workers: int
    chunk_size: int
    peak_rss_mb: float = math.nan


def make_tasks(spec: SweepSpec, values: Sequence[Values], chunk_size: int) -> List[ChunkTask]:
    """Split the variants into consecutive tasks of at most ``chunk_size``."""
    files = spec.base_files()
    return [ChunkTask(files, spec.duration_s, tuple(range(start, min(start + chunk_size,
                                                                     len(values)))),
                      tuple(values[start:start + chunk_size]), chunk_size)
            for start in range(0, len(values), chunk_size)]


def _balanced_chunk(count: int, chunk: Optional[int], workers: int) -> int:
    """Pick the task size: at most ``chunk``, and small enough for every worker to get one.

    ``chunk`` defaults to ``DEFAULT_CHUNK``. Results never depend on it.
    """
    chunk = DEFAULT_CHUNK if chunk is None else integer('--chunk', chunk, minimum=1)
    return max(1, min(chunk, math.ceil(count / max(1, workers))))


def run_sweep(spec: SweepSpec, engine: str = 'local', workers: Optional[int] = None,
              scheduler: Optional[str] = None, chunk: Optional[int] = None,
              progress: Optional[Callable[[float], None]] = None) -> SweepResult:
    """Run every variant of ``spec``.

    Args:
        spec: the sweep.
        engine: ``local`` (this process, or a process pool when ``workers`` > 1) or ``dask``.
        workers: local: processes (default: the CPU count; 1 = in this process); dask: the
            LocalCluster's worker processes when no ``scheduler`` is given (default 2).
        scheduler: address of a running Dask scheduler (dask engine only).
        chunk: at most this many variants per task and batch (default 1000).
        progress: called with the number of variants (fractional) just completed.
    """
    values = spec.draw()
    started = time.perf_counter()
    if engine == 'local':
        if scheduler:
            raise ParameterError('--scheduler: only with --engine dask')
        count = (os.cpu_count() or 1) if workers is None else integer('--workers', workers,
                                                                      minimum=1)
        chunk_size = _balanced_chunk(len(values), chunk, count)
        tasks = make_tasks(spec, values, chunk_size)
        count = min(count, len(tasks))
        if count == 1:
            pairs = [pair for task in tasks for pair in run_chunk(task, progress)]
        else:
            pairs = _run_pool(tasks, count, progress)
    elif engine == 'dask':
        pairs, count, chunk_size = _run_dask(spec, values, workers, scheduler, chunk, progress)
    else:
        raise ParameterError(f'--engine: expected local or dask, got {engine!r}')
    wall = time.perf_counter() - started
    outcomes: List[Optional[VariantOutcome]] = [None] * len(values)
    for index, outcome in pairs:
        outcomes[index] = outcome
    peak = max(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss,
               resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss) / 1024.0
    return SweepResult(spec, values, outcomes, wall, engine, count,  # type: ignore[arg-type]
                       chunk_size, peak)


def _run_pool(tasks: Sequence[ChunkTask], workers: int,
              progress: Optional[Callable[[float], None]]) -> List[Tuple[int, VariantOutcome]]:
    context = multiprocessing.get_context('spawn')
    progress_queue = context.Queue()
    pairs: List[Tuple[int, VariantOutcome]] = []

    def drain() -> None:
        while True:
            try:
                amount = progress_queue.get_nowait()
            except queue.Empty:
                return
            if progress is not None:
                progress(amount)

    with concurrent.futures.ProcessPoolExecutor(
            max_workers=workers, mp_context=context, initializer=_init_pool_worker,
            initargs=(progress_queue,)) as pool:
        futures = [pool.submit(_run_pool_task, task) for task in tasks]
        try:
            pending = set(futures)
            while pending:
                done, pending = concurrent.futures.wait(pending, timeout=0.2)
                drain()
                for future in done:
                    future.result()  # a worker's exception surfaces here
        except BaseException:
            for future in futures:
                future.cancel()
            raise
        for future in futures:
            pairs.extend(future.result())
    drain()
    return pairs


def _run_dask(spec: SweepSpec, values: Sequence[Values], workers: Optional[int],
              scheduler: Optional[str], chunk: Optional[int],
              progress: Optional[Callable[[float], None]]
              ) -> Tuple[List[Tuple[int, VariantOutcome]], int, int]:
    """Run the tasks on a Dask cluster: ``scheduler``'s, or a LocalCluster started here."""
    try:
        import distributed
    except ImportError:
        raise TwmrError("--engine dask needs Dask's distributed scheduler: "
                        "pip install '.[cluster]' (or pip install 'dask[distributed]')") from None
    cluster = None
    try:
        if scheduler:
            client = distributed.Client(scheduler)
        else:
            cluster = distributed.LocalCluster(
                n_workers=2 if workers is None else integer('--workers', workers, minimum=1),
                processes=True, threads_per_worker=1, dashboard_address=None)
            client = distributed.Client(cluster)
    except (OSError, TimeoutError, ValueError) as exc:
        if cluster is not None:
            cluster.close()
        raise TwmrError(f'--scheduler {scheduler}: cannot connect ({exc})') from None
    try:
        count = max(1, len(client.scheduler_info().get('workers', {})))
        chunk_size = _balanced_chunk(len(values), chunk, count)
        tasks = make_tasks(spec, values, chunk_size)
        futures = [client.submit(run_chunk, task, pure=False) for task in tasks]
        sizes = {future.key: len(task.indices) for future, task in zip(futures, tasks)}
        pairs: List[Tuple[int, VariantOutcome]] = []
        for future in distributed.as_completed(futures):
            pairs.extend(future.result())
            if progress is not None:
                progress(float(sizes[future.key]))
        return pairs, count, chunk_size
    finally:
        client.close()
        if cluster is not None:
            cluster.close()


def bench_sweep(variants: int, duration_s: Optional[float] = None,
                workers: Optional[int] = None) -> Dict[str, Any]:
    """Throughput of ``twmr sweep``: the shipped robustness spec (``config/sweeps/
    robustness.yaml``) with ``variants`` variants, in a local pool as the command runs it.

    Args:
        variants: number of variants (>= 1).
        duration_s: simulated time per variant [s]; None = the full path (245.66 s).
        workers: local worker processes; None = the CPU count, as ``twmr sweep``.

    Returns:
        ``variants``, ``duration_s`` (simulated per variant [s]), ``workers``, ``wall_s``,
        ``cpu_s`` (user + system of this process and its workers [s]), ``variants_per_s``
        (wall), ``cpu_s_per_variant``, ``plant_kernel`` (``numba`` when the compiled batch
        plant is available here, else ``numpy``), ``ok`` (variants that ran through).
    """
    from twmr_sim.batch import kernels
    spec = load_spec(default_config_dir() / 'sweeps' / 'robustness.yaml').with_options(
        variants=integer('variants', variants, minimum=1), duration_s=duration_s)
    duration = spec.duration_s
    if duration is None:
        duration = Scenario.from_parameters(spec.base_files()).duration_s
    cpu_before = _cpu_seconds()
    result = run_sweep(spec, workers=workers)
    cpu = _cpu_seconds() - cpu_before
    return {'variants': variants, 'duration_s': duration, 'workers': result.workers,
            'wall_s': result.wall_s, 'cpu_s': cpu,
            'variants_per_s': variants / result.wall_s if result.wall_s > 0 else None,
            'cpu_s_per_variant': cpu / variants,
            'plant_kernel': 'numba' if kernels.batch_hold() is not None else 'numpy',
            'ok': sum(outcome.ok for outcome in result.outcomes)}


def _cpu_seconds() -> float:
    """User + system time [s] of this process and of its finished (waited-for) children."""
    own = resource.getrusage(resource.RUSAGE_SELF)
    children = resource.getrusage(resource.RUSAGE_CHILDREN)
    return own.ru_utime + own.ru_stime + children.ru_utime + children.ru_stime


# ---------------------------------------------------------------------------------------
# Outputs

def _flat_metrics(metrics: Optional[Mapping[str, Any]]) -> Dict[str, Optional[float]]:
    if metrics is None:
        return {name: None for name in METRIC_COLUMNS}
    row: Dict[str, Optional[float]] = {}
    for name in METRIC_COLUMNS:
        key, _, part = name.partition('.')
        value = metrics[key]
        if part in ('right', 'left'):
            value = value[0 if part == 'right' else 1]
        elif part:
            value = value[part]
        row[name] = value
    return row


def _parameter_columns(spec: SweepSpec) -> List[Tuple[str, str, Optional[int]]]:
    """(column, parameter, element) for every swept parameter, vectors element-wise."""
    columns: List[Tuple[str, str, Optional[int]]] = []
    for distribution in spec.parameters:
        if distribution.shape:
            columns.extend((f'{distribution.name}[{i}]', distribution.name, i)
                           for i in range(distribution.shape[0]))
        else:
            columns.append((distribution.name, distribution.name, None))
    return columns


def status(outcome: VariantOutcome) -> str:
    """``ok``, ``failed`` (blew up) or ``invalid`` (parameters rejected)."""
    if outcome.ok:
        return 'ok'
    return 'invalid' if str(outcome.failure).startswith('invalid') else 'failed'


def variant_table(result: SweepResult) -> Tuple[List[str], List[List[Any]]]:
    """variants.csv as a header and rows of Python values (None = empty)."""
    parameter_columns = _parameter_columns(result.spec)
    header = (['index', 'status', 'failure', 'failed_at_s']
              + [column for column, _, _ in parameter_columns] + list(METRIC_COLUMNS))
    rows = []
    for index, (values, outcome) in enumerate(zip(result.values, result.outcomes)):
        row: List[Any] = [index, status(outcome), outcome.failure, outcome.failed_at_s]
        for _, name, element in parameter_columns:
            value = values[name]
            row.append(value if element is None else value[element])
        metrics = _flat_metrics(outcome.metrics)
        row.extend(metrics[name] for name in METRIC_COLUMNS)
        rows.append(row)
    return header, rows


def _csv_text(value: Any) -> str:
    if value is None:
        return ''
    if isinstance(value, float):
        return repr(value)
    if isinstance(value, (list, tuple, dict)):
        return json.dumps(value)
    return str(value)


def write_variants_csv(path: Path, header: Sequence[str], rows: Iterable[Sequence[Any]]
                       ) -> None:
    """Full float precision (repr), empty for None."""
    with open(path, 'w', newline='') as handle:
        writer = csv.writer(handle)
        writer.writerow(header)
        for row in rows:
            writer.writerow([_csv_text(value) for value in row])


def read_variants_csv(path: Path) -> Tuple[List[str], List[Dict[str, str]]]:
    """variants.csv back as its header and one dict of strings per row."""
    with open(path, newline='') as handle:
        reader = csv.DictReader(handle)
        return list(reader.fieldnames or []), list(reader)


def _write_parquet(path: Path, header: Sequence[str], rows: Sequence[Sequence[Any]]) -> bool:
    """variants.parquet when pyarrow is installed; returns whether it was written."""
    try:
        import pyarrow
        import pyarrow.parquet
    except ImportError:
        return False
    columns: Dict[str, Any] = {}
    for j, name in enumerate(header):
        column = [row[j] for row in rows]
        present = [value for value in column if value is not None]
        if present and all(isinstance(v, (int, float)) and not isinstance(v, bool)
                           for v in present):
            kind = (pyarrow.int64() if all(isinstance(v, int) for v in present)
                    else pyarrow.float64())
            columns[name] = pyarrow.array(column, type=kind)
        else:
            columns[name] = pyarrow.array([None if v is None else _csv_text(v)
                                           for v in column], type=pyarrow.string())
    pyarrow.parquet.write_table(pyarrow.table(columns), path)
    return True


def quantiles(values: Sequence[Optional[float]]) -> Dict[str, Any]:
    """Summarise values by their 5, 50 and 95 % points (linear interpolation).

    None counts as +∞ (e.g. never settled); a quantile that falls among those is None.
    """
    data = np.sort(np.array([math.inf if v is None else float(v) for v in values]))
    summary: Dict[str, Any] = {'n': int(data.size),
                               'none': int(np.isinf(data).sum())}
    for q in QUANTILES:
        label = f'p{round(100 * q)}'
        if data.size == 0:
            summary[label] = None
            continue
        position = q * (data.size - 1)
        low, high = math.floor(position), math.ceil(position)
        fraction = position - low
        if fraction == 0.0 or not math.isfinite(data[high]):
            value = data[low] if fraction == 0.0 else math.inf
        else:
            value = data[low] + fraction * (data[high] - data[low])
        summary[label] = float(value) if math.isfinite(value) else None
    return summary


def sweep_summary(result: SweepResult) -> Dict[str, Any]:
    """summary.json: counts, quantiles over the variants that ran through, failures."""
    spec = result.spec
    ok = [o for o in result.outcomes if o.ok]
    failures = []
    for index, (values, outcome) in enumerate(zip(result.values, result.outcomes)):
        if not outcome.ok:
            failures.append({'index': index, 'status': status(outcome),
                             'reason': outcome.failure, 'failed_at_s': outcome.failed_at_s,
                             'parameters': values, 'set': override_strings(values)})
    duration = spec.duration_s
    if duration is None:  # the base scenario's path duration
        duration = Scenario.from_parameters(spec.base_files()).duration_s
    return {
        'spec': str(spec.path) if spec.path else None,
        'description': spec.description,
        'base': str(spec.base),
        'scenario': str(spec.scenario) if spec.scenario is not None else None,
        'variants': len(result.outcomes),
        'seed': spec.seed,
        'duration_s': duration,
        'engine': result.engine,
        'workers': result.workers,
        'chunk_size': result.chunk_size,
        'wall_s': result.wall_s,
        'variants_per_s': len(result.outcomes) / result.wall_s if result.wall_s > 0 else None,
        'peak_rss_mb': _finite_or_none(result.peak_rss_mb),
        'ok': len(ok),
        'failed': sum(status(o) == 'failed' for o in result.outcomes),
        'invalid': sum(status(o) == 'invalid' for o in result.outcomes),
        'quantiles': {name: quantiles([read(o.metrics) for o in ok])  # type: ignore[arg-type]
                      for name, read in SUMMARY_METRICS.items()},
        'parameters': {d.name: {d.kind: [np.asarray(a).tolist() if d.kind != 'choice' else a
                                         for a in d.args]} for d in spec.parameters},
        'fixed': spec.fixed,
        'failures': failures,
    }


def _finite_or_none(value: float) -> Optional[float]:
    return float(value) if math.isfinite(value) else None


def _cell(value: Optional[float]) -> str:
    return '–' if value is None else f'{value:.4g}'


def summary_markdown(summary: Mapping[str, Any]) -> str:
    """summary.md: the same content for people."""
    lines = [f"# Sweep {summary['spec'] or ''}".rstrip(), '']
    if summary['description']:
        lines += [summary['description'].strip(), '']
    lines += [
        f"{summary['variants']} variants (seed {summary['seed']}, base {summary['base']}, "
        f"{summary['duration_s']:g} s each): {summary['ok']} ok, "
        f"{summary['failed']} failed, {summary['invalid']} invalid.",
        f"Engine {summary['engine']}, {summary['workers']} worker(s), chunks of "
        f"{summary['chunk_size']}: {summary['wall_s']:.1f} s wall "
        f"({summary['variants_per_s'] or 0:.1f} variants/s).", '',
        '| metric (variants that ran through) | 5 % | 50 % | 95 % | none |',
        '| --- | ---: | ---: | ---: | ---: |']
    for name, q in summary['quantiles'].items():
        lines.append(f"| {name} | {_cell(q['p5'])} | {_cell(q['p50'])} | {_cell(q['p95'])} "
                     f"| {q['none']} |")
    lines += ['', '"none": not settled by the end (settling times; counted as +∞ in the '
              'quantiles).', '']
    if summary['failures']:
        lines += ['## Failures', '',
                  'Each reproduces alone with `twmr run --offline` and these `--set`s '
                  '(plus the spec\'s `set`).', '']
        for failure in summary['failures']:
            at = ('' if failure['failed_at_s'] is None
                  else f" at t = {failure['failed_at_s']:g} s")
            lines.append(f"- variant {failure['index']}: {failure['reason']}{at}: "
                         + ' '.join(f'`--set {text}`' for text in failure['set']))
        lines.append('')
    return '\n'.join(lines)


def write_sweep(out: Path, result: SweepResult) -> Dict[str, Any]:
    """Write the sweep's outputs into ``out``, atomically.

    variants.csv (and variants.parquet when pyarrow is installed), summary.json,
    summary.md and a copy of the spec.
    """
    header, rows = variant_table(result)
    summary = sweep_summary(result)
    with staged_output(out) as staging:
        write_variants_csv(staging / 'variants.csv', header, rows)
        summary['parquet'] = _write_parquet(staging / 'variants.parquet', header, rows)
        (staging / 'summary.json').write_text(json.dumps(summary, indent=2) + '\n')
        (staging / 'summary.md').write_text(summary_markdown(summary))
        if result.spec.path is not None and Path(result.spec.path).is_file():
            (staging / 'spec.yaml').write_text(Path(result.spec.path).read_text())
    return summary


# ---------------------------------------------------------------------------------------
# Progress and the command

class ProgressBar:
    """A one-line progress bar on a terminal stream; silent when disabled."""

    def __init__(self, total: float, enabled: bool, stream: TextIO = sys.stderr,
                 label: str = 'twmr sweep') -> None:
        self.total = max(float(total), 1e-9)
        self.enabled = enabled
        self.stream = stream
        self.label = label
        self.done = 0.0
        self.started = time.monotonic()
        self._drawn = 0.0

    def advance(self, amount: float) -> None:
        self.done = min(self.total, self.done + amount)
        now = time.monotonic()
        if self.enabled and (now - self._drawn > 0.2 or self.done >= self.total):
            self._drawn = now
            self._draw(now)

    def _draw(self, now: float) -> None:
        fraction = self.done / self.total
        width = 30
        filled = int(round(width * fraction))
        elapsed = now - self.started
        left = elapsed * (1 - fraction) / fraction if fraction > 0 else math.nan
        eta = f', ~{left:.0f} s left' if math.isfinite(left) and fraction < 1 else ''
        self.stream.write(f'\r{self.label} [{"#" * filled}{"." * (width - filled)}] '
                          f'{100 * fraction:5.1f}% {self.done:.0f}/{self.total:.0f} variants, '
                          f'{elapsed:.0f} s{eta}   ')
        self.stream.flush()

    def close(self) -> None:
        if self.enabled and self._drawn:
            self.stream.write('\n')
            self.stream.flush()


def handle_sweep(args: argparse.Namespace) -> int:
    spec = load_spec(args.spec).with_options(args.variants, args.seed, args.duration)
    if args.scheduler and args.engine != 'dask':
        raise ParameterError('--scheduler: only with --engine dask')
    out = args.out or default_run_dir('sweep')
    bar = ProgressBar(spec.variants, enabled=not args.quiet and sys.stderr.isatty())
    try:
        result = run_sweep(spec, engine=args.engine, workers=args.workers,
                           scheduler=args.scheduler, chunk=args.chunk, progress=bar.advance)
    finally:
        bar.close()
    summary = write_sweep(out, result)
    q = summary['quantiles']
    print(f"{summary['variants']} variants: {summary['ok']} ok, {summary['failed']} failed, "
          f"{summary['invalid']} invalid; median settling 1cm/1deg "
          f"{_cell(q['settling_time_s.1cm_1deg']['p50'])} s, median error RMS "
          f"{_cell(q['error_rms_mm']['p50'])} mm; {result.wall_s:.1f} s "
          f"({summary['variants_per_s'] or 0:.1f} variants/s)")
    print(f'outputs in {out}/')
    return 0


def register(subparsers: Any) -> None:
    parser = subparsers.add_parser(
        'sweep', help='Monte Carlo sweep of a scenario (batch engine, optionally on Dask)',
        description='Simulate many variants of a scenario, drawn from the distributions of '
                    'a sweep spec (config/sweeps/*.yaml), and write per-variant metrics '
                    '(variants.csv) and their quantiles (summary.json, summary.md).')
    parser.add_argument('spec', type=Path, metavar='SPEC.yaml', help='the sweep spec')
    parser.add_argument('--variants', type=int, default=None, metavar='N',
                        help="number of variants (default: the spec's)")
    parser.add_argument('--seed', type=int, default=None, metavar='S',
                        help="seed of every draw (default: the spec's)")
    parser.add_argument('--duration', type=float, default=None, metavar='S',
                        help="simulated time per variant [s] (default: the spec's, else the "
                             "path's duration)")
    parser.add_argument('--out', type=Path, default=None, metavar='DIR',
                        help='output folder (default: runs/<time>-sweep)')
    parser.add_argument('--chunk', type=int, default=None, metavar='K',
                        help=f'at most K variants per task and batch (default {DEFAULT_CHUNK}; '
                             'memory ~40 kB per variant of a batch)')
    parser.add_argument('--engine', choices=('local', 'dask'), default='local',
                        help='local: this machine (default); dask: a Dask distributed '
                             'cluster (pip install .[cluster])')
    parser.add_argument('--scheduler', default=None, metavar='ADDRESS',
                        help='dask: address of a running scheduler, e.g. tcp://10.0.0.5:8786 '
                             '(default: a LocalCluster on this machine)')
    parser.add_argument('--workers', type=int, default=None, metavar='W',
                        help='local: worker processes (default: the CPU count; 1 = this '
                             'process); dask LocalCluster: workers (default 2)')
    parser.add_argument('--quiet', action='store_true', help='no progress bar')
    parser.set_defaults(handler=handle_sweep)
