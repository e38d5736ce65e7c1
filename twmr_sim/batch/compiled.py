# Copyright 2026 twmr developers
# Licensed under the Apache License, Version 2.0 (see LICENSE).
"""A chunk through the compiled kernel: the variants packed as arrays, run in slices of time.

The reference path is sampled once per chunk (all variants share it); the kernel
(``kernels.chunk_kernel``) then advances every variant ``SLICE_STEPS`` control periods per
call, carrying plant, controller and metric state in arrays, so that progress can be
reported between calls. Slicing changes no bit: each variant's floats go on exactly where
they stopped. Variants with odometry faults take the faulty kernel
(``fault_lanes.simulate_faulty_lanes``) with their channel, watchdog and random streams
packed by ``pack_faults``.
"""
from __future__ import annotations

import multiprocessing
import random
import threading
from typing import Any, Callable, Dict, List, NamedTuple, Optional, Sequence, Tuple

import numpy as np

from twmr_control.core.time import NS_PER_S
from twmr_sim.batch.fault_lanes import TIMEOUT_CODES
from twmr_sim.batch.kernels import STRUCTURE_CODES
from twmr_sim.batch.lanes import (
    CONTROLLER_STATE_DTYPE,
    LaneCoefficients,
    LaneDisturbance,
    LaneStructure,
)
from twmr_sim.batch.online_metrics import empty_sums, lane_metrics
from twmr_sim.batch.stacking import stack_controllers, stack_disturbances, stack_plant_coefficients
from twmr_sim.offline.scenario import Scenario
from twmr_sim.plant.integrator import CodedDisturbance
from twmr_sim.plant.odometry import OdometryChannel
from twmr_sim.plant.simulator import Plant
from twmr_sim.plant.watchdog import CommandWatchdog

# Seconds per nanosecond, the literal 1e-9 exactly: multiplied, as ``Plant.t`` does, so that
# the sample times equal a single run's to the bit.
S_PER_NS = 1.0 / NS_PER_S
# Control periods per kernel call: ~20 s simulated at 100 Hz, a tenth of the paper run.
SLICE_STEPS = 2048


def spread_over_threads() -> bool:
    """Return whether a chunk here should run on all of numba's threads.

    Yes in the main thread of a main process; no in a worker process (a sweep's pool or a
    Dask worker: ``multiprocessing.parent_process()`` is set), which already has a core of
    its own, nor in another thread.
    """
    return (multiprocessing.parent_process() is None
            and threading.current_thread() is threading.main_thread())


def controller_rows(scenarios: Sequence[Scenario]) -> np.ndarray:
    """Return the variants' gains and torque maps as the (17, N) rows ``lanes.CONTROLLER_ROWS``.

    Args:
        scenarios: the variants.

    Returns:
        float64 rows: C1, C2, C3, Q, P, K_v (two each), G and H (four each, row-major).
    """
    config = stack_controllers(scenarios)
    gains, torque_map = config.gains, config.torque_map
    assert torque_map is not None  # ControllerConfig derives it
    return np.array([gains.C1, gains.C2, gains.C3, *gains.Q, *gains.P, *gains.K_v,
                     *torque_map.G, *torque_map.H], dtype=float)


class ChunkArrays(NamedTuple):
    """A chunk as ``lanes.simulate_lanes`` takes it (its Args); updated in place by it."""

    last: int
    times: np.ndarray
    reference: np.ndarray
    plant_state: np.ndarray
    controller_states: np.ndarray
    sums: np.ndarray
    failure: np.ndarray
    failed_at: np.ndarray
    gains: np.ndarray
    structure: LaneStructure
    coefficients: LaneCoefficients
    disturbance: LaneDisturbance


def pack_chunk(scenarios: Sequence[Scenario], step_ns: int, substeps: int) -> ChunkArrays:
    """Return variants of one ``batch_key`` at t = 0, packed for the kernel.

    Args:
        scenarios: the variants.
        step_ns: RK4 step [ns].
        substeps: RK4 steps per control period.

    Returns:
        The arrays; the reference path sampled at every control instant of the run.
    """
    first = scenarios[0]
    size, steps, period_ns = len(scenarios), first.steps, first.control_period_ns
    times = np.array([(k * period_ns) * S_PER_NS for k in range(steps + 1)])  # as Plant.t
    reference = np.array([tuple(first.trajectory.sample(t)) for t in times], dtype=float).T
    poses = [s.plant.initial_pose for s in scenarios]
    plant_state = np.zeros((7, size))           # rows as dynamics.State
    plant_state[0], plant_state[1], plant_state[2] = ([p.x for p in poses], [p.y for p in poses],
                                                      [p.phi for p in poses])
    controller_states = np.zeros(size, dtype=CONTROLLER_STATE_DTYPE).view(np.recarray)
    controller_states.prev_t = times[0]          # a fresh state (lanes.CONTROLLER_STATE_DTYPE)
    controller = first.controller
    structure = LaneStructure(
        STRUCTURE_CODES[controller.law], STRUCTURE_CODES[controller.switching],
        float(controller.boundary_layer), float(controller.torque_limit_nm),
        float(first.plant.torque_limit_nm), step_ns * S_PER_NS, int(substeps))
    coded = CodedDisturbance.from_disturbance(stack_disturbances(scenarios))
    return ChunkArrays(
        steps, times, np.ascontiguousarray(reference), plant_state, controller_states,
        empty_sums(size).view(np.recarray), np.full(size, -1, dtype=np.int64),
        np.full(size, np.nan), controller_rows(scenarios), structure,
        LaneCoefficients(*(np.array(entry, dtype=float)
                           for entry in stack_plant_coefficients(scenarios))),
        LaneDisturbance(coded.code, *(np.array(value, dtype=float) for value in coded[1:])))


class FaultArrays(NamedTuple):
    """The odometry faults of a chunk as ``fault_lanes.simulate_faulty_lanes`` takes them.

    Attributes as its Args of the same names; ``latency_s`` is each variant's simulated
    latency [s] (``OdometryChannel.latency_ns``).
    """

    period_ns: int
    step_ns: int
    values: np.ndarray
    codes: np.ndarray
    streams: np.ndarray
    watch: np.ndarray
    counts: np.ndarray
    history: np.ndarray
    latency_s: np.ndarray


def fault_streams(seeds: Sequence[int], samples: int) -> np.ndarray:
    """Return what ``OdometryChannel.measure`` draws at each of ``samples`` calls, per seed.

    The channel's stream, ``random.Random(seed)``, draws one uniform and then five normals
    per call, whatever it publishes (``twmr_sim.plant.odometry``); so do these.

    Args:
        seeds: the seeds.
        samples: calls per seed.

    Returns:
        (len(seeds), samples, 6) float64: uniform, then the normals of x, y, φ and the right
        and left wheel speeds.
    """
    streams = np.empty((len(seeds), samples, 6))
    for row, seed in enumerate(seeds):
        stream = random.Random(seed)
        uniform, gauss = stream.random, stream.gauss
        streams[row] = [(uniform(), gauss(0.0, 1.0), gauss(0.0, 1.0), gauss(0.0, 1.0),
                         gauss(0.0, 1.0), gauss(0.0, 1.0)) for _ in range(samples)]
    return streams


def pack_faults(scenarios: Sequence[Scenario], step_ns: int) -> FaultArrays:
    """Return the variants' odometry faults and watchdogs, from their own objects.

    Args:
        scenarios: the variants (of one ``batch_key``).
        step_ns: the plant's step [ns].

    Returns:
        The arrays, no command given yet (zero torque from t = 0, as a fresh watchdog).
    """
    first = scenarios[0]
    seeds = sorted({s.odometry.seed for s in scenarios})
    channels = [OdometryChannel(s.odometry, s.control_period_ns, s.plant.robot)
                for s in scenarios]
    plants = [Plant(s.plant) for s in scenarios]
    watchdogs = [CommandWatchdog(plant, s.watchdog) for plant, s in zip(plants, scenarios)]
    values = np.array([
        [s.odometry.dropout for s in scenarios],
        [s.odometry.position_sigma_m for s in scenarios],
        [s.odometry.heading_sigma_rad for s in scenarios],
        [channel.v_gain for channel in channels], [channel.w_gain for channel in channels],
        [plant.brake_gain for plant in plants],
        [s.watchdog.brake_torque_nm for s in scenarios]], dtype=float)
    codes = np.array([
        [channel.latency_periods for channel in channels],
        [seeds.index(s.odometry.seed) for s in scenarios],
        [-1 if watchdog.timeout_ns is None else watchdog.timeout_ns for watchdog in watchdogs],
        [TIMEOUT_CODES[s.watchdog.timeout_action] for s in scenarios]], dtype=np.int64)
    size = len(scenarios)
    return FaultArrays(
        first.control_period_ns, step_ns, values, codes, fault_streams(seeds, first.steps + 1),
        np.zeros((3, size)), np.zeros((3, size), dtype=np.int64),
        np.zeros((size, int(codes[0].max()) + 1, 5)),
        np.array([channel.latency_ns * 1e-9 for channel in channels]))


def simulate_compiled(kernel: Callable[..., None], scenarios: Sequence[Scenario], step_ns: int,
                      substeps: int, progress: Optional[Callable[[float], None]] = None
                      ) -> Tuple[np.ndarray, np.ndarray, List[Dict[str, Any]]]:
    """Run variants of one ``batch_key`` through ``kernel``, ``SLICE_STEPS`` at a time.

    Args:
        kernel: ``kernels.chunk_kernel(faults=...)`` of the variants' kind.
        scenarios: the variants.
        step_ns: RK4 step [ns].
        substeps: RK4 steps per control period.
        progress: called after each slice with the work done, in variants (fractional).

    Returns:
        Per variant: the failure code (-1: none, else the index in ``lanes.WATCHED`` of the
        first non-finite quantity), the time of that sample [s] (NaN: none), and the
        metrics (meaningless for a failed variant), with ``faults`` (as
        ``runner.fault_counts``) for variants with odometry faults.
    """
    chunk = pack_chunk(scenarios, step_ns, substeps)
    faults = pack_faults(scenarios, step_ns) if scenarios[0].odometry.active else None
    samples = chunk.last + 1
    for start in range(0, samples, SLICE_STEPS):
        stop = min(start + SLICE_STEPS, samples)
        if faults is None:
            kernel(start, stop, *chunk)
        else:
            kernel(start, stop, chunk.last, faults.period_ns, faults.step_ns, *chunk[1:],
                   *faults[2:-1])
        if progress is not None:
            progress((stop - start) * len(scenarios) / samples)
    metrics = lane_metrics(np.asarray(chunk.sums))
    if faults is not None:
        published, dropped, timeout_periods = faults.counts.tolist()
        for i, lane in enumerate(metrics):
            lane['faults'] = {
                'odometry_published': published[i], 'odometry_dropped': dropped[i],
                'odometry_latency_s': float(faults.latency_s[i]),
                'controller_steps': published[i], 'command_timeout_periods': timeout_periods[i]}
    return chunk.failure, chunk.failed_at, metrics
