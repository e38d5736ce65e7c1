# Copyright 2026 twmr developers
# Licensed under the Apache License, Version 2.0 (see LICENSE).
"""The batch engine: many variants of a scenario simulated together.

Variants that share a ``batch_key`` are simulated as a chunk: with numba, by one compiled
kernel (``twmr_sim.batch.compiled``: the single run's ``control_step``, ``rk4_hold`` and the
metrics' ``fold_sample`` compiled into one loop, variants spread over the cores); without,
stacked along a leading batch dimension through the same functions on numpy arrays
(``control_step`` with ``xp=NUMPY``, the plant of ``twmr_sim.batch.plant``). In the
``exact`` precision each variant's outcome equals its ``run_offline`` run (to the last bit
compiled, to rounding on numpy); ``fast`` integrates each control period in fewer RK4 steps
(``plant_steps``). No outcome depends on the batch a variant runs in. Variants with odometry
faults take a compiled kernel of their own (``fault_lanes``), or without numba run one by one
through ``run_offline``. Chunks the kernels do not cover (``compiled_fits``: reference
accelerations fed forward, a reference that comes to rest) take the numpy path; MuJoCo,
velocity-input and twist-output variants (``needs_single_run``) run through ``run_offline``.
"""
from __future__ import annotations

from typing import Any, Callable, cast, Dict, List, NamedTuple, Optional, Sequence, Tuple

import numpy as np

from twmr_control.core.array_math import NUMPY
from twmr_control.core.controller import control_step, ControllerState, Measurement
from twmr_control.core.errors import ParameterError
from twmr_control.core.validation import choice, integer
from twmr_sim.batch import kernels
from twmr_sim.batch.compiled import S_PER_NS, simulate_compiled, spread_over_threads
from twmr_sim.batch.lanes import WATCHED
from twmr_sim.batch.online_metrics import OnlineMetrics
from twmr_sim.batch.plant import plant_hold
from twmr_sim.batch.stacking import stack_controllers, stack_disturbances, stack_plant_coefficients
from twmr_sim.errors import SimulationError
from twmr_sim.offline.metrics import final_rest_start
from twmr_sim.offline.runner import run_offline
from twmr_sim.offline.scenario import Scenario
from twmr_sim.offline.timeseries import TIMESERIES_COLUMNS

DEFAULT_CHUNK = 1000
# exact: the scenario's plant steps, each variant equals its single run; fast: each control
# period in as few RK4 steps as divide it and are at most FAST_STEP_NS long.
PRECISIONS = ('exact', 'fast')
FAST_STEP_NS = 10_000_000
# Control samples the numpy path buffers between failure checks and metric updates: 128 ×
# 1000 variants × 8 B × 10 buffers ≈ 10 MB per chunk (the metrics fold sample by sample, so
# no bit depends on it).
BLOCK_STEPS = 128

ProgressCallback = Callable[[float], None]


class VariantOutcome(NamedTuple):
    """What one variant of a batch gave.

    Attributes:
        metrics: the keys of ``compute_metrics`` (``wall_s`` and ``real_time_factor`` are
            None: a batch has no per-variant wall time); None when the variant failed.
        failure: why it failed, e.g. ``non-finite tau_r``; None when it ran through.
        failed_at_s: simulated time of the first non-finite sample [s]; None if none.
    """

    metrics: Optional[Dict[str, Any]]
    failure: Optional[str] = None
    failed_at_s: Optional[float] = None

    @property
    def ok(self) -> bool:
        """Whether the variant ran through."""
        return self.failure is None


def batch_key(scenario: Scenario) -> Tuple[Any, ...]:
    """Return what variants that run in one batch must share.

    That is everything the core treats as a Python scalar or branches on: timing, path,
    law, switching, boundary layer, torque limits, disturbance kind, and whether odometry
    faults are on. Robot, model, gains, initial pose, friction, the disturbance's numbers and
    the faults' (noise, latency, dropout, seed, watchdog) may differ from variant to variant.

    Args:
        scenario: one variant.

    Returns:
        A hashable key; variants with equal keys can be simulated together.
    """
    plant, controller = scenario.plant, scenario.controller
    return (scenario.control_period_ns, scenario.steps, plant.step_ns, scenario.trajectory,
            plant.torque_limit_nm, plant.disturbance.kind, controller.law,
            controller.switching, controller.boundary_layer, controller.torque_limit_nm,
            controller.rate_hz, controller.accel_feedforward, controller.goal,
            scenario.odometry.active)


def plant_steps(scenario: Scenario, precision: str = 'exact') -> Tuple[int, int]:
    """Return the RK4 step [ns] and the steps per control period that a batch takes.

    Args:
        scenario: the variant.
        precision: ``exact``: the plant's own (``plant_node.rate_hz``); ``fast``: the fewest
            that divide the period into steps of a whole number of plant steps and at most
            ``FAST_STEP_NS`` (at the paper's 100 Hz control and 1 kHz plant, one 10 ms step).

    Returns:
        (step_ns, substeps) with step_ns · substeps = the control period.

    Raises:
        ParameterError: ``precision`` is not one of ``PRECISIONS``.
    """
    choice('precision', precision, PRECISIONS)
    period_ns, step_ns = scenario.control_period_ns, scenario.plant.step_ns
    substeps = period_ns // step_ns
    if precision == 'fast':
        substeps = next(count for count in range(1, substeps + 1)
                        if substeps % count == 0 and period_ns // count <= FAST_STEP_NS)
    return period_ns // substeps, substeps


def run_batch(scenarios: Sequence[Scenario], chunk_size: int = DEFAULT_CHUNK,
              progress: Optional[ProgressCallback] = None,
              precision: str = 'exact') -> List[VariantOutcome]:
    """Simulate every scenario and return their outcomes, in the order given.

    Args:
        scenarios: one validated single-run scenario per variant.
        chunk_size: at most this many variants are simulated together; memory grows
            linearly with it (numpy path: about 40 kB per variant; compiled: under 1 kB).
        progress: called now and then with the amount of work just done, in variants
            (fractional: 500 variants a quarter through report 125 in all).
        precision: ``exact`` or ``fast`` (``plant_steps``); variants with odometry faults
            always run exact (their watchdog acts at plant steps).

    Returns:
        One ``VariantOutcome`` per scenario. The outcome of a variant does not depend on
        which other variants it ran with, nor on ``chunk_size``.

    Raises:
        ParameterError: a bad ``chunk_size`` or ``precision``.
    """
    chunk_size = integer('chunk_size', chunk_size, minimum=1)
    choice('precision', precision, PRECISIONS)
    groups: Dict[Tuple[Any, ...], List[int]] = {}
    outcomes: List[Optional[VariantOutcome]] = [None] * len(scenarios)
    for index, scenario in enumerate(scenarios):
        if needs_single_run(scenario):
            outcomes[index] = run_single(scenario)
            if progress is not None:
                progress(1.0)
        else:
            groups.setdefault(batch_key(scenario), []).append(index)
    for indices in groups.values():
        for start in range(0, len(indices), chunk_size):
            part = indices[start:start + chunk_size]
            for index, outcome in zip(part, simulate_chunk([scenarios[i] for i in part],
                                                           progress, precision)):
                outcomes[index] = outcome
    return outcomes  # type: ignore[return-value]


def needs_single_run(scenario: Scenario) -> bool:
    """Return whether a variant runs alone through ``run_single`` instead of in a batch.

    The batch paths simulate the model plant (Eq. 12) under torque commands; the MuJoCo
    engine, the velocity-input plant and the controller's twist output are ``run_offline``'s
    alone.

    Args:
        scenario: one variant.

    Returns:
        True for ``plant.engine`` other than ``model``, ``plant.input`` other than
        ``torque`` or ``controller.output`` other than ``torque``.
    """
    return (scenario.plant.engine != 'model' or scenario.plant.input != 'torque'
            or scenario.controller.output != 'torque')


def compiled_fits(scenario: Scenario) -> bool:
    """Return whether the compiled kernels give this ``batch_key``'s outcomes.

    They pass no reference accelerations to ``control_step`` and fold no time to goal: a
    variant whose controller feeds forward its path's accelerations, or whose reference
    comes to rest within the run (so that ``time_to_goal_s`` can be reached), takes the
    numpy path (with odometry faults: ``run_single``). When the reference never rests,
    ``time_to_goal_s`` is None for every variant (``metrics.time_to_goal``).

    Args:
        scenario: one variant of the chunk.

    Returns:
        True when the compiled kernels apply.
    """
    trajectory = scenario.trajectory
    if scenario.controller.accel_feedforward and trajectory.has_accel:
        return False
    period_ns = scenario.control_period_ns
    reference = np.array([tuple(trajectory.sample((k * period_ns) * S_PER_NS))
                          for k in range(scenario.steps + 1)], dtype=float).T
    return final_rest_start(*reference) > scenario.steps


def run_single(scenario: Scenario) -> VariantOutcome:
    """Run one variant through ``run_offline``, with the batch's outcome rules.

    Args:
        scenario: the variant (used for those with odometry faults or the MuJoCo plant).

    Returns:
        Failed at the first non-finite state or torque, when the scalar math raises on
        one (``math.cos(inf)``), or when the plant refuses to go on (``SimulationError``:
        the MuJoCo engine's instability, a diverged RK4 state); else its metrics,
        ``wall_s`` and ``real_time_factor`` None as in a batch.
    """
    with np.errstate(all='ignore'):
        try:
            result = run_offline(scenario)
        except (ArithmeticError, ValueError) as exc:
            return VariantOutcome(None, f'non-finite state ({type(exc).__name__}: {exc})')
        except SimulationError as exc:  # the plant's own check (its advice left out)
            return VariantOutcome(None, f'unstable {str(exc).split(";")[0]}', exc.at_s)
    watched = result.timeseries[:, [TIMESERIES_COLUMNS.index(name) for name in WATCHED]]
    finite = np.isfinite(watched)
    if not finite.all():
        row = int(np.argmax(~finite.all(axis=1)))
        quantity = WATCHED[int(np.argmax(~finite[row]))]
        return VariantOutcome(None, f'non-finite {quantity}', float(result.column('t')[row]))
    metrics = result.metrics()
    metrics.update(wall_s=None, real_time_factor=None)
    return VariantOutcome(metrics)


def _zero_lanes(value: Any, lanes: np.ndarray) -> Any:
    """Return ``value`` with the entries of ``lanes`` set to 0 (in place for arrays)."""
    if isinstance(value, np.ndarray) and value.shape:
        value[lanes] = 0
    return value


def simulate_chunk(scenarios: Sequence[Scenario], progress: Optional[ProgressCallback] = None,
                   precision: str = 'exact') -> List[VariantOutcome]:
    """Simulate variants that share one ``batch_key`` together.

    The loop of ``run_offline``: sample at t = k·period, the controller's command from the
    sampled state, then the plant holds it for one period (with odometry faults: the
    measurement the channel publishes, under the command watchdog). A variant is failed at
    its first non-finite sample. With numba (and ``compiled_fits``), one compiled kernel
    runs the variants one by one (spread over numba's threads when
    ``compiled.spread_over_threads``); without, they are stacked as numpy arrays, a failed
    variant's lanes held at finite values so that it cannot disturb the others, and
    variants with odometry faults run through ``run_single``.

    Args:
        scenarios: the variants, all of one ``batch_key``.
        progress: called with the work just done, in variants (fractional).
        precision: ``exact`` or ``fast`` (``plant_steps``).

    Returns:
        One ``VariantOutcome`` per scenario, in order.

    Raises:
        ParameterError: the scenarios differ in their ``batch_key``, or a bad ``precision``.
    """
    first = scenarios[0]
    distinct = len({batch_key(s) for s in scenarios})
    if distinct > 1:
        raise ParameterError('simulate_chunk: expected variants of one batch_key (timing, '
                             'path, law, switching, torque limits, disturbance kind), got '
                             f'{distinct} distinct')
    faults = first.odometry.active
    step_ns, substeps = plant_steps(first, 'exact' if faults else precision)
    kernel = (kernels.chunk_kernel(parallel=spread_over_threads(), faults=faults)
              if compiled_fits(first) else None)
    if kernel is None and faults:
        outcomes = []
        for scenario in scenarios:
            outcomes.append(run_single(scenario))
            if progress is not None:
                progress(1.0)
        return outcomes
    if kernel is None:
        return _simulate_numpy(scenarios, step_ns, substeps, progress)
    failure, failed_at, results = simulate_compiled(kernel, scenarios, step_ns, substeps,
                                                    progress)
    return [VariantOutcome(results[i]) if failure[i] < 0
            else VariantOutcome(None, f'non-finite {WATCHED[failure[i]]}', float(failed_at[i]))
            for i in range(len(scenarios))]


def _simulate_numpy(scenarios: Sequence[Scenario], step_ns: int, substeps: int,
                    progress: Optional[ProgressCallback]) -> List[VariantOutcome]:
    """``simulate_chunk`` on numpy arrays: the variants stacked along a batch dimension."""
    first = scenarios[0]
    size = len(scenarios)
    coefficients = stack_plant_coefficients(scenarios)
    config = stack_controllers(scenarios)
    disturbance = stack_disturbances(scenarios)
    period_ns = first.control_period_ns
    step_s = step_ns * S_PER_NS
    steps = first.steps
    sample = first.trajectory.sample
    accel = first.trajectory.accel if first.trajectory.has_accel else None
    plant_limit = first.plant.torque_limit_nm
    poses = [s.plant.initial_pose for s in scenarios]
    state = np.zeros((7, size))                 # rows as dynamics.State, updated in place
    state[0], state[1], state[2] = ([p.x for p in poses], [p.y for p in poses],
                                    [p.phi for p in poses])
    advance = plant_hold(coefficients, disturbance, step_s, substeps)
    controller_state = ControllerState()
    metrics = OnlineMetrics(size, first.controller.goal)
    failed = np.zeros(size, dtype=bool)
    failures: List[Optional[str]] = [None] * size
    failed_at = np.full(size, np.nan)

    rows = min(BLOCK_STEPS, steps + 1)
    times = np.empty(rows)
    reference = np.empty((5, rows))
    # WATCHED, then the controller's tracking errors (e1, e2, e3) of the same samples
    buffers = np.empty((len(WATCHED) + 3, rows, size))

    def flush(count: int) -> None:
        """Fold ``count`` buffered samples into the metrics and retire failed variants."""
        block = buffers[:, :count]
        finite = np.isfinite(block[:len(WATCHED)])         # (quantity, row, variant)
        bad_rows = cast(np.ndarray, ~finite.all(axis=0))  # numpy's stub: bool or array
        new = bad_rows.any(axis=0) & ~failed
        if new.any():
            for lane in np.flatnonzero(new):
                row = int(np.argmax(bad_rows[:, lane]))
                quantity = WATCHED[int(np.argmax(~finite[:, row, lane]))]
                failures[lane] = f'non-finite {quantity}'
                failed_at[lane] = times[row]
            failed[new] = True
        metrics.update(times[:count], block[0], block[1], block[2], block[3],
                       reference[0, :count], reference[1, :count], reference[2, :count],
                       block[5], block[6], errors=(block[7], block[8], block[9]),
                       omega=block[4], v_r=reference[3, :count], omega_r=reference[4, :count])
        if failed.any():  # finite values from here on: a failed variant stays inert
            state[:, failed] = 0.0
            for name in ('integral1', 'integral2', 'prev_e_v1', 'prev_e_v2'):
                setattr(controller_state, name,
                        _zero_lanes(getattr(controller_state, name), failed))
        if progress is not None:
            progress(count * size / (steps + 1))

    with np.errstate(all='ignore'):
        row = 0
        for k in range(steps + 1):
            t = (k * period_ns) * S_PER_NS   # as Plant.t: integer ns, then seconds
            x, y, phi, v, omega = state[:5]
            point = sample(t)
            command = control_step(controller_state, config, t, Measurement(x, y, phi, v, omega),
                                   point, None if accel is None else accel(t), xp=NUMPY)
            tau_r, tau_l = command.tau_r, command.tau_l
            times[row] = t
            reference[:, row] = point.x, point.y, point.phi, point.v, point.omega
            buffers[:5, row] = state[:5]                   # x, y, phi, v, omega
            for slot, value in enumerate((tau_r, tau_l, command.e1, command.e2, command.e3),
                                         start=5):
                buffers[slot, row] = value
            row += 1
            if row == rows or k == steps:
                flush(row)
                row = 0
                if failed.any():
                    tau_r = np.where(failed, 0.0, tau_r)
                    tau_l = np.where(failed, 0.0, tau_l)
            if k < steps:
                if plant_limit > 0.0:                      # as Plant.limit
                    tau_r = NUMPY.clip(tau_r, -plant_limit, plant_limit)
                    tau_l = NUMPY.clip(tau_l, -plant_limit, plant_limit)
                advance(state, tau_r, tau_l, t)
        results = metrics.results()
    return [VariantOutcome(None, failures[i], float(failed_at[i])) if failed[i]
            else VariantOutcome(results[i]) for i in range(size)]
