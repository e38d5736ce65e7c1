# Copyright 2026 twmr developers
# Licensed under the Apache License, Version 2.0 (see LICENSE).
"""The tuning loop: Optuna proposes gains, the sweep engine runs them on the spec's variants.

The base gains are evaluated first and, when they lie within the bounds, handed to the
sampler as a finished trial (CMA-ES starts from the middle of the bounds: Optuna deprecates
its ``x0``). Then the sampler proposes
``trials`` candidates one after the other (ask, run the sweep, tell), so a seeded sampler
proposes the same candidates every time and, the sweep being exact, the same costs follow.
"""
from __future__ import annotations

import contextlib
from dataclasses import dataclass
import importlib.util
import resource
import time
from typing import Any, Callable, Dict, Iterator, List, NamedTuple, Optional, Tuple
import warnings

from twmr_control.core.errors import TwmrError
from twmr_control.core.validation import integer
from twmr_sim.offline.scenario import Scenario
from twmr_sim.sweep.engines import (
    check_engine,
    import_distributed,
    local_pool,
    run_sweep,
    SweepResult,
)
from twmr_sim.tune.cost import cost_of, CostParts
from twmr_sim.tune.spec import TuneSpec

SCHEDULER_TIMEOUT_S = 3.0  # longest wait for a Dask scheduler to answer [s]


class TrialRecord(NamedTuple):
    """One evaluated set of parameters.

    Attributes:
        number: 0 for the base gains, then 1, 2, … in the order the sampler proposed them.
        origin: ``base`` or the sampler's name.
        values: dotted name → value of every tuned parameter.
        cost: the cost over the variants and its parts.
        wall_s: wall-clock time of its sweep [s].
    """

    number: int
    origin: str
    values: Dict[str, Any]
    cost: CostParts
    wall_s: float


# Called after each trial with it and the best so far.
TrialCallback = Callable[[TrialRecord, TrialRecord], None]


@dataclass
class TuneResult:
    """A finished tuning run.

    Attributes:
        spec: the spec it ran (command-line overrides applied).
        trials: every trial, the base gains' first.
        base: the base gains' trial.
        best: the trial of least cost (the earliest of equals; the base if none beat it).
        base_sweep: the base gains' sweep.
        best_sweep: the best trial's sweep.
        duration_s: simulated time of a variant [s].
        engine: ``local`` or ``dask``.
        workers: processes a sweep used.
        wall_s: wall-clock time of the whole run [s].
        cpu_s: CPU time of this process and its finished child processes [s].
    """

    spec: TuneSpec
    trials: List[TrialRecord]
    base: TrialRecord
    best: TrialRecord
    base_sweep: SweepResult
    best_sweep: SweepResult
    duration_s: float
    engine: str
    workers: int
    wall_s: float
    cpu_s: float


def _cpu_s() -> float:
    """Return the CPU time of this process and its finished children [s]."""
    own = resource.getrusage(resource.RUSAGE_SELF)
    children = resource.getrusage(resource.RUSAGE_CHILDREN)
    return own.ru_utime + own.ru_stime + children.ru_utime + children.ru_stime


def _import_optuna(sampler: str) -> Any:
    """Return the optuna module (and check that CMA-ES's package is there when asked for).

    Raises:
        TwmrError: the ``tune`` extra is not installed.
    """
    # Optuna's CmaEsSampler imports cmaes only when it samples: check it now.
    for name in ('optuna', 'cmaes') if sampler == 'cmaes' else ('optuna',):
        if importlib.util.find_spec(name) is None:
            raise TwmrError(f"twmr tune needs {name}: pip install '.[tune]' "
                            '(or pip install optuna cmaes)')
    import optuna
    return optuna


def check_scheduler(address: str, timeout_s: float = SCHEDULER_TIMEOUT_S) -> None:
    """Connect to a Dask scheduler once, quickly, so that a wrong address fails at once.

    Args:
        address: e.g. ``tcp://10.0.0.5:8786``.
        timeout_s: longest wait [s].

    Raises:
        TwmrError: Dask is missing, or the scheduler does not answer, naming the address.
    """
    distributed = import_distributed()
    try:
        client = distributed.Client(address, timeout=timeout_s)
    except (OSError, TimeoutError, ValueError, TypeError) as exc:
        reason = ' '.join(str(exc).split()) or type(exc).__name__
        raise TwmrError(f'--scheduler {address}: cannot connect within {timeout_s:g} s '
                        f'({reason})') from None
    client.close()


@contextlib.contextmanager
def _dask_scheduler(scheduler: Optional[str], workers: Optional[int]) -> Iterator[str]:
    """Yield the address of the scheduler every trial's sweep runs on.

    ``scheduler`` once it has answered, else a LocalCluster started here for the whole
    run (its workers then keep their imports and compiled kernels from trial to trial).
    """
    if scheduler:
        check_scheduler(scheduler)
        yield scheduler
        return
    cluster = import_distributed().LocalCluster(
        n_workers=2 if workers is None else integer('--workers', workers, minimum=1),
        processes=True, threads_per_worker=1, dashboard_address=None)
    try:
        yield str(cluster.scheduler_address)
    finally:
        cluster.close()


@contextlib.contextmanager
def _quiet(optuna: Any) -> Iterator[None]:
    """Keep Optuna's per-trial log lines and experimental-feature warnings off stderr."""
    verbosity = optuna.logging.get_verbosity()
    optuna.logging.set_verbosity(optuna.logging.WARNING)
    try:
        with warnings.catch_warnings():
            warnings.simplefilter('ignore', optuna.exceptions.ExperimentalWarning)
            yield
    finally:
        optuna.logging.set_verbosity(verbosity)


def startup_trials(trials: int) -> int:
    """Return the TPE sampler's random trials before it models: a third, 1 to 10."""
    return min(10, max(1, trials // 3))


def _sampler(optuna: Any, spec: TuneSpec) -> Any:
    """Return the spec's seeded sampler."""
    if spec.sampler == 'tpe':
        return optuna.samplers.TPESampler(seed=spec.seed, multivariate=True,
                                          n_startup_trials=startup_trials(spec.trials))
    return optuna.samplers.CmaEsSampler(seed=spec.seed)


def run_tune(spec: TuneSpec, engine: str = 'local', workers: Optional[int] = None,
             scheduler: Optional[str] = None, chunk: Optional[int] = None,
             progress: Optional[Callable[[float], None]] = None,
             on_trial: Optional[TrialCallback] = None) -> TuneResult:
    """Tune the spec's parameters: the base gains, then ``spec.trials`` proposed ones.

    Args:
        spec: the tune spec.
        engine: ``local`` or ``dask``, as ``run_sweep``'s.
        workers: as ``run_sweep``'s; dask without ``scheduler``: the LocalCluster's workers.
        scheduler: address of a running Dask scheduler (dask engine only).
        chunk: at most this many variants per task (results never depend on it).
        progress: called with the trials (fractional) just done.
        on_trial: called after each trial with it and the best so far.

    Returns:
        Every trial and the best.

    Raises:
        ParameterError: a bad engine, worker count, chunk or scheduler option.
        TwmrError: Optuna or Dask is missing, the scheduler cannot be reached, or no
            variant of the spec can run.
    """
    check_engine(engine, scheduler)
    optuna = _import_optuna(spec.sampler)
    duration = spec.sweep.duration_s
    if duration is None:
        duration = Scenario.from_parameters(spec.sweep.base_files()).duration_s
    started, started_cpu = time.perf_counter(), _cpu_s()
    with contextlib.ExitStack() as stack:
        address = stack.enter_context(_dask_scheduler(scheduler, workers)) \
            if engine == 'dask' else None
        # local: one pool for every trial (its workers keep their kernels loaded)
        pool = stack.enter_context(local_pool(workers)) if engine == 'local' else None
        stack.enter_context(_quiet(optuna))
        trials: List[TrialRecord] = []

        def evaluate(values: Dict[str, Any], origin: str) -> Tuple[TrialRecord, SweepResult]:
            began = time.perf_counter()
            scale = 1.0 / spec.sweep.variants
            result = run_sweep(spec.candidate(values), engine=engine,
                               workers=workers if address is None else None,
                               scheduler=address, chunk=chunk, pool=pool,
                               progress=None if progress is None
                               else (lambda amount: progress(amount * scale)))
            return (TrialRecord(len(trials), origin, dict(values),
                                cost_of(spec.cost, result, duration),
                                time.perf_counter() - began), result)

        base_values = spec.base_values()
        base, base_sweep = evaluate(base_values, 'base')
        if base.cost.ok + base.cost.failed == 0:
            raise TwmrError(f'{spec.path or "tune spec"}: expected variants to tune on, got '
                            'every variant\'s drawn parameters rejected')
        trials.append(base)
        best, best_sweep = base, base_sweep
        if on_trial is not None:
            on_trial(base, best)
        distributions = {key: optuna.distributions.FloatDistribution(low, high, log=bound.log)
                         for bound in spec.bounds
                         for key, low, high in zip(bound.keys, bound.low, bound.high)}
        inside = all(bound.contains(base_values[bound.name]) for bound in spec.bounds)
        base_params = {key: value for bound in spec.bounds
                       for key, value in bound.params(base_values[bound.name]).items()}
        study = optuna.create_study(direction='minimize', sampler=_sampler(optuna, spec))
        if inside:
            study.add_trial(optuna.trial.create_trial(
                params=base_params, distributions=distributions, value=base.cost.value))
        for _ in range(spec.trials):
            asked = study.ask(distributions)
            record, result = evaluate({bound.name: bound.value(asked.params)
                                       for bound in spec.bounds}, spec.sampler)
            study.tell(asked, record.cost.value)
            trials.append(record)
            if record.cost.value < best.cost.value:
                best, best_sweep = record, result
            if on_trial is not None:
                on_trial(record, best)
    return TuneResult(spec, trials, base, best, base_sweep, best_sweep, duration, engine,
                      base_sweep.workers, time.perf_counter() - started,
                      _cpu_s() - started_cpu)
