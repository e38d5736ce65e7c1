# Copyright 2026 twmr developers
# Licensed under the Apache License, Version 2.0 (see LICENSE).
"""Running a sweep: variants in chunks, in this process, a local process pool or on Dask."""
from __future__ import annotations

import concurrent.futures
import contextlib
from dataclasses import dataclass
import math
import multiprocessing
import os
import queue
import resource
import time
from typing import Any, ContextManager, Dict, List, NamedTuple, Optional, Sequence, Tuple

from twmr_control.core.errors import ParameterError, TwmrError
from twmr_control.core.parameters import Flat
from twmr_control.core.validation import choice, integer
from twmr_sim.batch.engine import DEFAULT_CHUNK, ProgressCallback, run_batch, VariantOutcome
from twmr_sim.offline.scenario import Scenario
from twmr_sim.sweep.overrides import apply_values, Values
from twmr_sim.sweep.spec import SweepSpec

ENGINES = ('local', 'dask')
# Prefix of the failure of a variant whose drawn values the scenario rejects.
INVALID = 'invalid'


class ChunkTask(NamedTuple):
    """One unit of work for a worker: small, picklable, self-contained.

    Attributes:
        files: base parameters with the spec's fixed settings applied.
        duration_s: simulated time [s] or None (the path's).
        indices: the variants' numbers.
        values: each variant's swept parameter values.
        chunk_size: the batch size ``run_batch`` uses inside the task.
        precision: the batch engine's ``exact`` or ``fast`` (the spec's).
    """

    files: Dict[str, Flat]
    duration_s: Optional[float]
    indices: Tuple[int, ...]
    values: Tuple[Values, ...]
    chunk_size: int
    precision: str = 'exact'


def run_chunk(task: ChunkTask, progress: Optional[ProgressCallback] = None
              ) -> List[Tuple[int, VariantOutcome]]:
    """Build and simulate one task's variants.

    Args:
        task: the variants.
        progress: called with the work just done, in variants (fractional).

    Returns:
        (variant number, outcome) per variant, in the task's order. A variant whose drawn
        values the scenario rejects (e.g. a negative mass from a wide normal) comes back
        failed, as ``invalid: …``.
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
            results[index] = VariantOutcome(None, f'{INVALID}: {exc}', None)
            if progress is not None:
                progress(1.0)
    if scenarios:
        for index, outcome in zip(runnable, run_batch(scenarios, task.chunk_size, progress,
                                                      task.precision)):
            results[index] = outcome
    return [(index, results[index]) for index in task.indices]


_progress_queue: Any = None


def _init_pool_worker(progress_queue: Any) -> None:
    """Keep the pool's progress queue in this worker process."""
    global _progress_queue
    _progress_queue = progress_queue


def _run_pool_task(task: ChunkTask, run: int) -> List[Tuple[int, VariantOutcome]]:
    """Run ``run_chunk`` in a pool worker, reporting progress through the shared queue.

    Progress goes as ``(run, amount)``, then ``(run, None)`` once the task is over (also
    when it raised), so that ``WorkerPool.run`` takes all of its sweep's and none of another.
    """
    pending = [0.0]
    last = [time.monotonic()]

    def report(amount: float) -> None:
        pending[0] += amount
        now = time.monotonic()
        if now - last[0] > 0.25 and _progress_queue is not None:
            _progress_queue.put((run, pending[0]))
            pending[0], last[0] = 0.0, now

    try:
        return run_chunk(task, report)
    finally:
        if _progress_queue is not None:
            if pending[0]:
                _progress_queue.put((run, pending[0]))
            _progress_queue.put((run, None))


@dataclass
class SweepResult:
    """A finished sweep.

    Attributes:
        spec: the spec it ran (command-line overrides applied).
        values: each variant's swept parameter values.
        outcomes: each variant's outcome, in variant order.
        wall_s: wall-clock time of the simulation [s].
        engine: ``local`` or ``dask``.
        workers: processes used.
        chunk_size: variants per task.
        peak_rss_mb: peak resident memory of this process or a worker [MB].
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
    """Split the variants into consecutive tasks.

    Args:
        spec: the sweep.
        values: every variant's swept parameter values.
        chunk_size: at most this many variants per task.

    Returns:
        The tasks, in variant order.
    """
    files = spec.base_files()
    return [ChunkTask(files, spec.duration_s, tuple(range(start, min(start + chunk_size,
                                                                     len(values)))),
                      tuple(values[start:start + chunk_size]), chunk_size, spec.precision)
            for start in range(0, len(values), chunk_size)]


def _balanced_chunk(count: int, chunk: Optional[int], workers: int) -> int:
    """Return the task size: at most ``chunk``, small enough for every worker to get one.

    Args:
        count: number of variants.
        chunk: the largest task (``--chunk``); None: ``DEFAULT_CHUNK``. Results never
            depend on it.
        workers: number of workers.

    Returns:
        Variants per task, >= 1.
    """
    chunk = DEFAULT_CHUNK if chunk is None else integer('--chunk', chunk, minimum=1)
    return max(1, min(chunk, math.ceil(count / max(1, workers))))


def run_sweep(spec: SweepSpec, engine: str = 'local', workers: Optional[int] = None,
              scheduler: Optional[str] = None, chunk: Optional[int] = None,
              progress: Optional[ProgressCallback] = None,
              pool: Optional[WorkerPool] = None) -> SweepResult:
    """Run every variant of ``spec``.

    Args:
        spec: the sweep.
        engine: ``local`` (this process, or a process pool when ``workers`` > 1) or ``dask``.
        workers: local: processes (default: the CPU count; 1 = in this process); dask: the
            LocalCluster's worker processes when no ``scheduler`` is given (default 2).
        scheduler: address of a running Dask scheduler (dask engine only).
        chunk: at most this many variants per task and batch (default 1000).
        progress: called with the number of variants (fractional) just completed.
        pool: local: run on these workers (``workers`` is then theirs) instead of starting
            a pool for this sweep.

    Returns:
        The variants' values and outcomes, in variant order.

    Raises:
        ParameterError: a bad engine, worker count, chunk or scheduler option.
        TwmrError: Dask is missing, or its scheduler cannot be reached.
    """
    check_engine(engine, scheduler)
    values = spec.draw()
    started = time.perf_counter()
    if engine == 'local':
        count = pool.workers if pool is not None else local_workers(workers)
        chunk_size = _balanced_chunk(len(values), chunk, count)
        tasks = make_tasks(spec, values, chunk_size)
        count = min(count, len(tasks))
        with (contextlib.nullcontext(pool) if pool is not None
              else local_pool(count)) as workers_pool:
            if workers_pool is None:
                pairs = [pair for task in tasks for pair in run_chunk(task, progress)]
            else:
                pairs = workers_pool.run(tasks, progress)
    else:
        if pool is not None:
            raise ParameterError('pool: expected --engine local, got --engine dask')
        pairs, count, chunk_size = _run_dask(spec, values, workers, scheduler, chunk, progress)
    wall = time.perf_counter() - started
    outcomes: List[Optional[VariantOutcome]] = [None] * len(values)
    for index, outcome in pairs:
        outcomes[index] = outcome
    peak = max(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss,
               resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss) / 1024.0
    return SweepResult(spec, values, outcomes, wall, engine, count,  # type: ignore[arg-type]
                       chunk_size, peak)


class WorkerPool:
    """Spawned worker processes that run the chunks of one sweep after another.

    Kept over several sweeps (a tuner's trials), its workers keep their imports and loaded
    kernels (~0.7 s of start per sweep otherwise). A context manager; ``run_sweep(pool=)``.
    A pool whose worker died stays broken: every later ``run`` raises
    ``concurrent.futures.process.BrokenProcessPool``.

    Args:
        workers: processes, >= 1.
    """

    def __init__(self, workers: int) -> None:
        self.workers = integer('--workers', workers, minimum=1)
        context = multiprocessing.get_context('spawn')
        self._progress = context.Queue()
        self._runs = 0
        self._executor = concurrent.futures.ProcessPoolExecutor(
            max_workers=self.workers, mp_context=context, initializer=_init_pool_worker,
            initargs=(self._progress,))

    def __enter__(self) -> 'WorkerPool':
        return self

    def __exit__(self, *exc: Any) -> None:
        self.close()

    def close(self) -> None:
        """Stop the workers (tasks not started are cancelled)."""
        self._executor.shutdown(cancel_futures=True)

    def run(self, tasks: Sequence[ChunkTask], progress: Optional[ProgressCallback]
            ) -> List[Tuple[int, VariantOutcome]]:
        """Run the tasks on the workers; ``progress`` gets all of their progress.

        Returns:
            (variant number, outcome) pairs, in task order.
        """
        self._runs += 1
        run, ended = self._runs, [0]

        def drain(block: bool = False) -> None:
            while True:
                try:
                    sender, amount = self._progress.get(timeout=1.0) if block \
                        else self._progress.get_nowait()
                except queue.Empty:
                    return
                if sender != run:  # a task of an earlier run that raised
                    continue
                if amount is None:
                    ended[0] += 1
                    if block:
                        return
                elif progress is not None:
                    progress(amount)

        futures = [self._executor.submit(_run_pool_task, task, run) for task in tasks]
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
        pairs = [pair for future in futures for pair in future.result()]
        while ended[0] < len(tasks):  # every task's last progress, queued before its end
            drain(block=True)
        return pairs


def local_workers(workers: Optional[int]) -> int:
    """Return the local engine's process count: ``workers``, or the CPU count for None.

    Raises:
        ParameterError: ``workers`` < 1, naming ``--workers``.
    """
    return (os.cpu_count() or 1) if workers is None else integer('--workers', workers,
                                                                 minimum=1)


def local_pool(workers: Optional[int]) -> ContextManager[Optional[WorkerPool]]:
    """Return a ``WorkerPool`` of ``local_workers(workers)`` processes, or None for one.

    With one process the local engine runs the chunks in this one (numba's threads).
    """
    count = local_workers(workers)
    return WorkerPool(count) if count > 1 else contextlib.nullcontext()


def check_engine(engine: str, scheduler: Optional[str]) -> None:
    """Refuse an engine that is not one of ``ENGINES``, or a scheduler without ``dask``.

    Raises:
        ParameterError: naming ``--engine`` or ``--scheduler``.
    """
    choice('--engine', engine, ENGINES)
    if scheduler and engine != 'dask':
        raise ParameterError(f'--scheduler: expected --engine dask, got --engine {engine}')


def import_distributed() -> Any:
    """Return Dask's distributed module.

    Raises:
        TwmrError: it is not installed.
    """
    try:
        import distributed
    except ImportError:
        raise TwmrError("--engine dask needs Dask's distributed scheduler: "
                        "pip install '.[cluster]' (or pip install 'dask[distributed]')") from None
    return distributed


def _run_dask(spec: SweepSpec, values: Sequence[Values], workers: Optional[int],
              scheduler: Optional[str], chunk: Optional[int],
              progress: Optional[ProgressCallback]
              ) -> Tuple[List[Tuple[int, VariantOutcome]], int, int]:
    """Run the tasks on a Dask cluster: ``scheduler``'s, or a LocalCluster started here.

    Returns:
        (variant number, outcome) pairs, the number of workers and the task size.

    Raises:
        TwmrError: ``distributed`` is not installed, or the scheduler cannot be reached.
    """
    distributed = import_distributed()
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


def status(outcome: VariantOutcome) -> str:
    """Return how a variant ended.

    Args:
        outcome: the variant's outcome.

    Returns:
        ``ok``, ``failed`` (blew up) or ``invalid`` (parameters rejected, see ``run_chunk``).
    """
    if outcome.ok:
        return 'ok'
    return INVALID if str(outcome.failure).startswith(INVALID) else 'failed'
