# Copyright 2026 twmr developers
# Licensed under the Apache License, Version 2.0 (see LICENSE).
"""``twmr bench``: every speed figure of the project, measured side by side in one run.

Each row is the median over repeats with its min and max; the ROS rows come with the bare
rclpy hop rate measured in the same run (``bench_ros``). ``BENCHES`` lists the rows.
"""
from __future__ import annotations

import os
import platform
import statistics
import sys
import time
from typing import Any, Callable, Dict, List, Optional, Sequence

from twmr_sim.analysis.bench_ros import (
    bench_cross_process,
    bench_in_process,
    bench_latency,
    bench_recorder,
)
from twmr_sim.analysis.bench_table import Row, summary_row
from twmr_sim.offline.scenario import Scenario


def bench_offline(duration_s: Optional[float], repeats: int, plant: str = 'model'
                  ) -> List[Row]:
    """The offline paper run: wall time [s] and real-time factor.

    Args:
        duration_s: Simulated time [s]; None: the path's duration.
        repeats: Runs measured.
        plant: ``plant_node.engine``: ``model`` or ``mujoco`` (rows named "offline MuJoCo").
    """
    from twmr_sim.offline.runner import run_offline
    scenario = Scenario.load(overrides=[f'plant_node.engine={plant}'], duration_s=duration_s)
    walls = [run_offline(scenario).wall_s for _ in range(repeats)]
    label = 'offline run' if plant == 'model' else 'offline MuJoCo run'
    return [summary_row(f'{label}: wall time', 's', walls, simulated_s=scenario.duration_s),
            summary_row(f'{label}: real-time factor', 'x',
                        [scenario.duration_s / w for w in walls])]


def bench_control_law(calls: int, repeats: int) -> List[Row]:
    """The control law alone: µs per ``control_step``.

    Args:
        calls: Calls per repeat.
        repeats: Repeats measured.
    """
    from twmr_control.core.controller import control_step, ControllerState, Measurement
    scenario = Scenario.load()
    config, sample = scenario.controller, scenario.trajectory.sample
    pose = scenario.plant.initial_pose
    values = []
    measured = Measurement(pose.x, pose.y, pose.phi, 0.05, 0.0)
    for _ in range(repeats):
        state = ControllerState()
        started = time.perf_counter()
        for k in range(calls):
            t = 0.01 * k
            control_step(state, config, t, measured, sample(t))
        values.append((time.perf_counter() - started) / calls * 1e6)
    return [summary_row('control law: control_step (KC + ISMC + computed torque)', 'µs/call',
                        values)]


def bench_batch(variants: int, duration_s: Optional[float], repeats: int) -> List[Row]:
    """The batch engine: ``twmr sweep config/sweeps/robustness.yaml`` on the default workers.

    Both precisions, ``exact`` then ``fast``, after a small sweep that compiles the kernel
    (or loads it from numba's cache), so that no figure holds the first run's compile.

    Args:
        variants: Variants of the sweep.
        duration_s: Simulated time of each [s]; None: the path's duration.
        repeats: Sweeps measured per precision.
    """
    from twmr_sim.sweep.throughput import bench_sweep
    bench_sweep(2, 0.1)
    rows: List[Row] = []
    for precision in ('exact', 'fast'):
        runs = [bench_sweep(variants, duration_s, precision=precision) for _ in range(repeats)]
        first = runs[0]
        label = (f"{first['variants']} variants × {first['duration_s']:g} s, "
                 f"{first['workers']} workers, plant kernel {first['plant_kernel']}, "
                 f"{precision}")
        rows += [summary_row(f'batch sweep ({label}): variants/s', 'variants/s',
                             [r['variants_per_s'] for r in runs]),
                 summary_row(f'batch sweep ({label}): wall time', 's',
                             [r['wall_s'] for r in runs],
                             cpu_s=statistics.median(r['cpu_s'] for r in runs))]
    return rows


# name → f(quick) → rows; ``--quick`` shortens every measurement (a smoke test)
BENCHES: Dict[str, Callable[[bool], List[Row]]] = {
    'offline': lambda quick: bench_offline(20.0 if quick else None, 2 if quick else 5),
    'offline_mujoco': lambda quick: bench_offline(5.0 if quick else None, 1 if quick else 3,
                                                  'mujoco'),
    'control_law': lambda quick: bench_control_law(2000 if quick else 20000, 3 if quick else 5),
    'in_process_single': lambda quick: bench_in_process(
        'single', 2.0 if quick else 30.0, 1 if quick else 3, 300 if quick else 3000),
    'in_process_events': lambda quick: bench_in_process(
        'events', 2.0 if quick else 30.0, 1 if quick else 3, 300 if quick else 3000),
    'cross_process': lambda quick: bench_cross_process(2.0 if quick else 10.0,
                                                       1 if quick else 3),
    'latency': lambda quick: bench_latency(100 if quick else 1000),
    'recorder': lambda quick: bench_recorder(2000 if quick else 50000, 1 if quick else 3),
    'batch': lambda quick: bench_batch(20 if quick else 1000, 12.0 if quick else None,
                                       1 if quick else 3),
}


def run_benches(quick: bool, only: Optional[Sequence[str]] = None) -> Dict[str, Any]:
    """Run the benches, printing each name to stderr as it starts.

    Args:
        quick: Short runs (``--quick``).
        only: Names of ``BENCHES`` to run; None: all.

    Returns:
        ``{'machine', 'quick', 'time', 'rows'}``, each row with its bench's name.
    """
    rows: List[Row] = []
    for name, bench in BENCHES.items():
        if only and name not in only:
            continue
        print(f'… {name}', file=sys.stderr, flush=True)
        for row in bench(quick):
            rows.append({'bench': name, **row})
    return {'machine': {'cpus': os.cpu_count(), 'python': platform.python_version(),
                        'platform': platform.platform(), 'processor': platform.processor()},
            'quick': quick, 'time': time.strftime('%Y-%m-%dT%H:%M:%S%z'), 'rows': rows}
