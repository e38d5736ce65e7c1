# Copyright 2026 twmr developers
# Licensed under the Apache License, Version 2.0 (see LICENSE).
"""The batch engine: many variants of a scenario simulated together as numpy arrays.

Each variant is an ordinary, validated single-run ``Scenario``. Variants that share the
structure of a run (timing, reference path, control law and switching, torque limits,
disturbance kind: see ``batch_key``) are stacked along a leading batch dimension and
advanced through the very functions a single run uses: ``twmr_control.controller.
control_step`` with ``xp=NUMPY``, the reference sampled once per control step as scalars
and broadcast, and the plant math ``twmr_sim.plant.rk4_hold`` (``plant_hold``): compiled
by numba and looped over the variants when numba is installed (``twmr_sim.batch.kernels``; it
cuts a sweep's CPU time by about 3.5×), else through ``integrate_hold`` with ``xp=NUMPY``.
Every operation acts element by element, so a variant's outcome does not depend on the
batch it runs in, and equals its single ``run_offline`` run to rounding (the numpy and
Python-float versions of cos, sin and tanh may differ in the last bit).

Memory stays bounded: no full time series is kept. ``OnlineMetrics`` folds windows of
``BLOCK_STEPS`` control samples into running sums, extrema and last-violation times that
reproduce ``twmr_sim.metrics.compute_metrics`` (to rounding of the sums, ~1e-14).

A variant that blows up (a non-finite state or torque) is marked failed at the first such
sample; its lanes are then reset to finite values so that it cannot disturb anything, and
floating-point warnings are silenced inside the engine only.

Variants with odometry faults (``scenario.odometry.active``: noise, latency, dropout and
the plant's command watchdog) have per-variant event logic the array loop does not
model; they run one by one through ``run_offline`` itself, with the same outcome rules.
"""
from __future__ import annotations

import math
from typing import Any, Callable, Dict, List, NamedTuple, Optional, Sequence, Tuple

import numpy as np

from twmr_control.core.controller import control_step, ControllerConfig, ControllerState, Gains
from twmr_control.core.tracking import tracking_error
from twmr_sim.batch import kernels
from twmr_control.core.array_math import NUMPY
from twmr_sim.plant.disturbance import Disturbance
from twmr_sim.plant.dynamics import PlantCoefficients
from twmr_control.core.dynamics import TorqueMap
from twmr_control.core.errors import ParameterError
from twmr_sim.offline.metrics import SETTLING_BANDS, STEADY_AFTER_S
from twmr_sim.plant.integrator import CodedDisturbance, integrate_hold
from twmr_sim.offline.runner import run_offline, TIMESERIES_COLUMNS
from twmr_sim.offline.scenario import Scenario

DEFAULT_CHUNK = 1000
# Control samples folded into the online metrics at a time: 128 × 1000 variants × 8 B × 10
# buffers ≈ 10 MB per chunk. Fixed, so that the order of every sum (and hence every bit of
# the result) is independent of the chunk size.
BLOCK_STEPS = 128
# The buffered quantities a failure is looked for in, in this order.
WATCHED = ('x', 'y', 'phi', 'v', 'omega', 'tau_r', 'tau_l')

ProgressCallback = Callable[[float], None]


def positive_int(name: str, value: Any) -> int:
    """An integer >= 1 (numpy integers included), or ParameterError naming ``name``."""
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < 1:
        raise ParameterError(f'{name}: expected an integer >= 1, got {value!r}')
    return int(value)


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
    """What variants run in one batch must share.

    That is everything the core treats as a Python scalar or branches on: timing, path,
    law, switching, boundary layer, torque limits, disturbance kind. Robot, model, gains,
    initial pose, friction and the disturbance's numbers may differ from variant to variant.
    """
    plant, controller = scenario.plant, scenario.controller
    return (scenario.control_period_ns, scenario.steps, plant.step_ns, scenario.trajectory,
            plant.torque_limit_nm, plant.disturbance.kind, controller.law,
            controller.switching, controller.boundary_layer, controller.torque_limit_nm,
            controller.rate_hz)


def run_batch(scenarios: Sequence[Scenario], chunk_size: int = DEFAULT_CHUNK,
              progress: Optional[ProgressCallback] = None) -> List[VariantOutcome]:
    """Simulate every scenario and return their outcomes, in the order given.

    Args:
        scenarios: one validated single-run scenario per variant.
        chunk_size: at most this many variants are simulated together; memory grows
            linearly with it (about 40 kB per variant, buffers and temporaries included).
        progress: called now and then with the amount of work just done, in variants
            (fractional: 500 variants a quarter through report 125 in all).

    Returns:
        One ``VariantOutcome`` per scenario. The outcome of a variant does not depend on
        which other variants it ran with, nor on ``chunk_size``.
    """
    chunk_size = positive_int('chunk_size', chunk_size)
    groups: Dict[Tuple[Any, ...], List[int]] = {}
    outcomes: List[Optional[VariantOutcome]] = [None] * len(scenarios)
    for index, scenario in enumerate(scenarios):
        if scenario.odometry.active:
            outcomes[index] = run_single(scenario)
            if progress is not None:
                progress(1.0)
        else:
            groups.setdefault(batch_key(scenario), []).append(index)
    for indices in groups.values():
        for start in range(0, len(indices), chunk_size):
            part = indices[start:start + chunk_size]
            for index, outcome in zip(part, simulate_chunk([scenarios[i] for i in part],
                                                           progress)):
                outcomes[index] = outcome
    return outcomes  # type: ignore[return-value]


def run_single(scenario: Scenario) -> VariantOutcome:
    """Run one variant through ``run_offline``, with the batch's outcome rules.

    A non-finite state or torque, or the error the scalar math raises on one
    (``math.cos(inf)``), makes it failed; ``wall_s`` and ``real_time_factor`` are None, as
    in a batch.
    """
    with np.errstate(all='ignore'):
        try:
            result = run_offline(scenario)
        except (ArithmeticError, ValueError) as exc:
            return VariantOutcome(None, f'non-finite state ({type(exc).__name__}: {exc})')
    watched = result.timeseries[:, [TIMESERIES_COLUMNS.index(name) for name in WATCHED]]
    finite = np.isfinite(watched)
    if not finite.all():
        row = int(np.argmax(~finite.all(axis=1)))
        quantity = WATCHED[int(np.argmax(~finite[row]))]
        return VariantOutcome(None, f'non-finite {quantity}', float(result.column('t')[row]))
    metrics = result.metrics()
    metrics.update(wall_s=None, real_time_factor=None)
    return VariantOutcome(metrics)


def _stack(values: Sequence[Any]) -> np.ndarray:
    return np.array(values, dtype=float)


def _stack_entries(entries: Sequence[Tuple[Any, ...]]) -> Tuple[np.ndarray, ...]:
    """``[(a1, b1), (a2, b2)]`` → ``(array([a1, a2]), array([b1, b2]))``."""
    return tuple(_stack(column) for column in zip(*entries))


def stack_plant_coefficients(scenarios: Sequence[Scenario]) -> PlantCoefficients:
    """The plants' ``PlantCoefficients`` with one array entry per matrix element."""
    each = [PlantCoefficients.from_robot(s.plant.robot, s.plant.wheel_friction)
            for s in scenarios]
    return PlantCoefficients(_stack_entries([c.A for c in each]),
                             _stack_entries([c.C for c in each]),
                             _stack_entries([c.F for c in each]),
                             _stack([c.b for c in each]), _stack([c.r for c in each]))


def stack_controllers(scenarios: Sequence[Scenario]) -> ControllerConfig:
    """One ``ControllerConfig`` whose gains and torque map hold arrays of the variants'."""
    first = scenarios[0].controller
    maps = [TorqueMap.from_robot(s.controller.model) for s in scenarios]
    gains = [s.controller.gains for s in scenarios]
    stacked_gains = Gains(
        C1=_stack([g.C1 for g in gains]), C2=_stack([g.C2 for g in gains]),
        C3=_stack([g.C3 for g in gains]),
        Q=_stack_entries([g.Q for g in gains]),  # type: ignore[arg-type]
        P=_stack_entries([g.P for g in gains]),  # type: ignore[arg-type]
        K_v=_stack_entries([g.K_v for g in gains]))  # type: ignore[arg-type]
    return ControllerConfig(
        gains=stacked_gains, model=first.model, law=first.law, switching=first.switching,
        boundary_layer=first.boundary_layer, torque_limit_nm=first.torque_limit_nm,
        rate_hz=first.rate_hz,
        torque_map=TorqueMap(_stack_entries([m.G for m in maps]),
                             _stack_entries([m.H for m in maps])))


def stack_disturbances(scenarios: Sequence[Scenario]) -> Disturbance:
    """One ``Disturbance`` of the shared kind whose numbers are arrays of the variants'."""
    each = [s.plant.disturbance for s in scenarios]
    return Disturbance(
        kind=each[0].kind,
        offset=_stack_entries([d.offset for d in each]),  # type: ignore[arg-type]
        amplitude=_stack_entries([d.amplitude for d in each]),  # type: ignore[arg-type]
        frequency_hz=_stack([d.frequency_hz for d in each]),
        phase_rad=_stack([d.phase_rad for d in each]),
        step=_stack_entries([d.step for d in each]),  # type: ignore[arg-type]
        step_time_s=_stack([d.step_time_s for d in each]))


def _zero_lanes(value: Any, lanes: np.ndarray) -> Any:
    """``value`` with the entries of ``lanes`` set to 0 (in place for arrays)."""
    if isinstance(value, np.ndarray) and value.shape:
        value[lanes] = 0
        return value
    return value


PlantHold = Callable[[np.ndarray, Any, Any, float], None]


def plant_hold(coefficients: PlantCoefficients, disturbance: Disturbance, step: float,
               substeps: int) -> PlantHold:
    """The batch's plant: ``advance(state, tau_r, tau_l, t0)`` runs ``integrate_hold`` for
    every variant, in place on the (7, N) ``state``.

    Compiled (``twmr_sim.batch.kernels``: ``integrator.rk4_hold`` per variant, equal to a single run's
    float path to the last bit) when numba is installed, else ``integrate_hold`` on numpy
    arrays (equal to rounding: numpy's cos and sin may differ from libm's in the last bit).

    Args:
        coefficients: the variants' ``PlantCoefficients``, (N,) arrays as entries.
        disturbance: the variants' ``Disturbance`` of one kind, (N,) arrays as numbers.
        step: RK4 step [s]; substeps: RK4 steps per hold.
    """
    kernel = kernels.batch_hold()
    if kernel is None:
        def advance_numpy(state: np.ndarray, tau_r: Any, tau_l: Any, t0: float) -> None:
            state[:] = integrate_hold(tuple(state), tau_r, tau_l, t0, step, substeps,
                                      coefficients, disturbance, xp=NUMPY)
        return advance_numpy

    lanes = PlantCoefficients(*(np.array(entry, dtype=float) for entry in coefficients))
    coded = CodedDisturbance.from_disturbance(disturbance)
    lane_disturbance = CodedDisturbance(
        coded.code, *(np.array(value, dtype=float) for value in coded[1:]))

    def advance_compiled(state: np.ndarray, tau_r: Any, tau_l: Any, t0: float) -> None:
        kernel(state, np.ascontiguousarray(tau_r, dtype=float),
               np.ascontiguousarray(tau_l, dtype=float), lanes, lane_disturbance, t0, step,
               substeps)

    return advance_compiled


def simulate_chunk(scenarios: Sequence[Scenario],
                   progress: Optional[ProgressCallback] = None) -> List[VariantOutcome]:
    """Simulate variants that share one ``batch_key`` together (see ``run_batch``).

    The loop is ``twmr_sim.offline.runner.run_offline``'s, on arrays: sample at t = k·period, the
    controller's command from the sampled state, then the plant holds it for one period.
    """
    first = scenarios[0]
    key = batch_key(first)
    if any(batch_key(s) != key for s in scenarios[1:]):
        raise ParameterError('simulate_chunk: the variants differ in timing, path, law, '
                             'switching, torque limits or disturbance kind (see batch_key)')
    size = len(scenarios)
    coefficients = stack_plant_coefficients(scenarios)
    config = stack_controllers(scenarios)
    disturbance = stack_disturbances(scenarios)
    period_ns = first.control_period_ns
    step_ns = first.plant.step_ns
    substeps = period_ns // step_ns
    step_s = step_ns * 1e-9
    steps = first.steps
    sample = first.trajectory.sample
    plant_limit = first.plant.torque_limit_nm
    poses = [s.plant.initial_pose for s in scenarios]
    state = np.zeros((7, size))                 # rows as dynamics.State, updated in place
    state[0], state[1], state[2] = ([p.x for p in poses], [p.y for p in poses],
                                    [p.phi for p in poses])
    advance = plant_hold(coefficients, disturbance, step_s, substeps)
    controller_state = ControllerState()
    metrics = OnlineMetrics(size)
    failed = np.zeros(size, dtype=bool)
    failures: List[Optional[str]] = [None] * size
    failed_at = np.full(size, np.nan)

    rows = min(BLOCK_STEPS, steps + 1)
    times = np.empty(rows)
    reference = np.empty((3, rows))
    # WATCHED, then the controller's tracking errors (e1, e2, e3) of the same samples
    buffers = np.empty((len(WATCHED) + 3, rows, size))

    def flush(count: int) -> None:
        """Fold ``count`` buffered samples into the metrics and retire failed variants."""
        block = buffers[:, :count]
        finite = np.isfinite(block[:len(WATCHED)])         # (quantity, row, variant)
        bad_rows = ~finite.all(axis=0)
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
                       block[5], block[6], errors=(block[7], block[8], block[9]))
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
            t = (k * period_ns) * 1e-9   # as Plant.t: integer nanoseconds, then seconds
            x, y, phi, v, omega = state[:5]
            point = sample(t)
            command = control_step(controller_state, config, t, x, y, phi, v, omega, *point,
                                   xp=NUMPY)
            tau_r, tau_l = command.tau_r, command.tau_l
            times[row] = t
            reference[:, row] = point.x, point.y, point.phi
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


def _running_sum(values: np.ndarray, axis: int = 0) -> np.ndarray:
    """Sum over the rows (``axis``), strictly in order (``add.accumulate``).

    numpy's ``sum`` may pair terms differently for different batch sizes; this never does.
    """
    return np.take(np.add.accumulate(values, axis=axis), -1, axis=axis)


def _or_none(value: float) -> Optional[float]:
    return float(value) if math.isfinite(value) else None


class OnlineMetrics:
    """``compute_metrics`` for a batch of runs, fed a window of samples at a time.

    Keeps O(batch) numbers: counts, running sums of squares, maxima, a pairwise-combined
    mean and variance of v (Chan et al., shifted by the first steady v), total variation
    with the last torques, and per settling band the time after the last violation.
    Samples must come in time order; the steady window is t > ``STEADY_AFTER_S``, as in
    ``compute_metrics``.
    """

    def __init__(self, size: int) -> None:
        """Start empty for ``size`` runs."""
        self.size = size
        zeros = np.zeros(size)
        self.samples = 0
        self.t_first: Optional[float] = None
        self.t_last = math.nan
        self.v_peak = zeros.copy()
        self.torque_peak = np.zeros((2, size))
        self.torque_square_sum = np.zeros((2, size))
        self.settled_at = {name: np.full(size, np.nan) for name in SETTLING_BANDS}
        self.pending = {name: np.zeros(size, dtype=bool) for name in SETTLING_BANDS}
        self.steady_samples = 0
        self.steady_t_first = math.nan
        self.steady_t_last = math.nan
        self.distance_square_sum = zeros.copy()
        self.distance_max = np.full(size, -np.inf)
        self.heading_square_sum = zeros.copy()
        self.v_sum = zeros.copy()
        # Running mean and sum of squared deviations of v − v_shift, v_shift the first steady
        # v: v is ~5e6 times its std with a boundary layer, and unshifted block means would
        # carry rounding errors of that order relative to the std.
        self.v_shift: Optional[np.ndarray] = None
        self.v_mean = zeros.copy()
        self.v_m2 = zeros.copy()
        self.torque_variation = np.zeros((2, size))
        self.last_torque: Optional[np.ndarray] = None

    def update(self, t: Any, x: Any, y: Any, phi: Any, v: Any, x_r: Any, y_r: Any,
               phi_r: Any, tau_r: Any, tau_l: Any,
               errors: Optional[Tuple[Any, Any, Any]] = None) -> None:
        """Fold in a window of samples, in time order.

        Args:
            t: sample times [s], shape (rows,), shared by the batch.
            x, y, phi, v: the true state of M (odom frame) [m, m, rad, m/s], shape
                (rows, batch).
            x_r, y_r, phi_r: the reference pose, shape (rows,) or (rows, batch).
            tau_r, tau_l: commanded wheel torques [N·m], shape (rows, batch).
            errors: (e1, e2, e3) [m, m, rad] of these poses when already known (the batch
                has them from ``control_step``: its trigonometry was a third of this
                method's time), shape (rows, batch); else ``tracking_error`` of the poses.
        """
        t = np.asarray(t, dtype=float)
        if t.size == 0:
            return

        def column(values: Any) -> np.ndarray:
            return np.asarray(values, dtype=float).reshape(t.size, -1)

        v, tau_r, tau_l = column(v), column(tau_r), column(tau_l)
        if errors is None:
            e1, e2, e3 = tracking_error(column(x), column(y), column(phi), column(x_r),
                                        column(y_r), column(phi_r), NUMPY)
        else:
            e1, e2, e3 = (column(error) for error in errors)
        torques = np.stack([tau_r, tau_l])                 # (wheel, row, variant)
        if self.t_first is None:
            self.t_first = float(t[0])
            for settled in self.settled_at.values():
                settled[:] = t[0]
        self.t_last = float(t[-1])
        self.samples += t.size
        self.v_peak = np.maximum(self.v_peak, np.max(np.abs(v), axis=0))
        self.torque_peak = np.maximum(self.torque_peak, np.max(np.abs(torques), axis=1))
        self.torque_square_sum += _running_sum(torques ** 2, axis=1)

        last_row = t.size - 1
        for name, (position_band, heading_band) in SETTLING_BANDS.items():
            outside = ~((np.abs(e1) < position_band) & (np.abs(e2) < position_band)
                        & (np.abs(e3) < heading_band))
            violated = outside.any(axis=0)
            last = last_row - np.argmax(outside[::-1], axis=0)
            after_last = t[np.minimum(last + 1, last_row)]
            pending = self.pending[name]
            # the settling time is the sample after the last violation, which may be the
            # first sample of the next window
            self.settled_at[name] = np.where(violated, after_last,
                                             np.where(pending, t[0], self.settled_at[name]))
            self.pending[name] = violated & (last == last_row)

        steady = t > STEADY_AFTER_S
        if not steady.any():
            return
        start = int(np.argmax(steady))   # t increases, so the steady rows are a suffix
        count = t.size - start
        distance = np.hypot(e1[start:], e2[start:])
        self.distance_square_sum += _running_sum(distance ** 2)
        self.distance_max = np.maximum(self.distance_max, np.max(distance, axis=0))
        self.heading_square_sum += _running_sum(e3[start:] ** 2)
        v_steady = v[start:]
        self.v_sum += _running_sum(v_steady)
        if self.v_shift is None:
            self.v_shift = v_steady[0].copy()
        deviation = v_steady - self.v_shift
        block_mean = _running_sum(deviation) / count
        block_m2 = _running_sum((deviation - block_mean) ** 2)
        total = self.steady_samples + count
        delta = block_mean - self.v_mean
        self.v_mean = self.v_mean + delta * (count / total)
        self.v_m2 = self.v_m2 + block_m2 + delta ** 2 * (self.steady_samples * count / total)
        steady_torques = torques[:, start:]
        if self.last_torque is not None:
            self.torque_variation += np.abs(steady_torques[:, 0] - self.last_torque)
        if count > 1:
            self.torque_variation += _running_sum(np.abs(np.diff(steady_torques, axis=1)),
                                                  axis=1)
        self.last_torque = steady_torques[:, -1].copy()
        if self.steady_samples == 0:
            self.steady_t_first = float(t[start])
        self.steady_t_last = float(t[-1])
        self.steady_samples = total

    def results(self) -> List[Dict[str, Any]]:
        """The metrics of each run, with the keys and conventions of ``compute_metrics``."""
        n = self.samples
        steady = self.steady_samples
        span = self.steady_t_last - self.steady_t_first if steady > 1 else 0.0
        duration = self.t_last - self.t_first if self.t_first is not None else 0.0
        with np.errstate(all='ignore'):
            torque_rms = np.sqrt(self.torque_square_sum / n)
            if steady:
                error_rms = 1e3 * np.sqrt(self.distance_square_sum / steady)
                error_max = 1e3 * self.distance_max
                heading_rms = np.degrees(np.sqrt(self.heading_square_sum / steady))
                v_mean = 1e3 * (self.v_sum / steady)
                v_std = 1e3 * np.sqrt(self.v_m2 / steady)
            tv = (self.torque_variation / span if span > 0
                  else np.full((2, self.size), np.nan))
            v_peak = 1e3 * self.v_peak
        results = []
        for i in range(self.size):
            settling = {name: (None if self.pending[name][i]
                               else float(self.settled_at[name][i]))
                        for name in SETTLING_BANDS}
            results.append({
                'settling_time_s': settling,
                'error_rms_mm': _or_none(error_rms[i]) if steady else None,
                'error_max_mm': _or_none(error_max[i]) if steady else None,
                'heading_error_rms_deg': _or_none(heading_rms[i]) if steady else None,
                'v_mean_mm_s': _or_none(v_mean[i]) if steady else None,
                'v_std_mm_s': _or_none(v_std[i]) if steady else None,
                'v_peak_mm_s': _or_none(v_peak[i]) if n else None,
                'torque_peak_nm': [float(self.torque_peak[0, i]),
                                   float(self.torque_peak[1, i])],
                'torque_rms_nm': [float(torque_rms[0, i]), float(torque_rms[1, i])],
                'torque_tv_nm_s': [_or_none(tv[0, i]), _or_none(tv[1, i])],
                'duration_s': float(duration),
                'wall_s': None,
                'real_time_factor': None,
            })
        return results
