# Copyright 2026 twmr developers
# Licensed under the Apache License, Version 2.0 (see LICENSE).
"""A recorded run (simulated or a real robot's): a bag → the joined time series.

A bag must hold ``ground_truth`` (or, from a real robot, ``odom``), ``reference`` and
``wheel_torques``; the samples are joined by stamp at the controller's steps. Torques come
from the controller's ``~/state`` when it was recorded (it carries the odometry stamp each
torque answers); otherwise each ``wheel_torques`` message goes to the latest odometry stamp
at or before its receive time that has no torque yet.
"""
from __future__ import annotations

import math
from pathlib import Path
from typing import Any, Dict, List, Optional, Tuple

import numpy as np

from twmr_control.core.time import NS_PER_S
from twmr_sim.bag.reader import BagReader
from twmr_sim.errors import BagError
from twmr_sim.offline.metrics import compute_metrics
from twmr_sim.offline.timeseries import TIMESERIES_COLUMNS, timeseries_row

STATE_TOPIC = 'controller_node/state'

Values = Tuple[float, float, float, float, float]  # x, y, φ, v, ω of an Odometry message


def bag_path(path: Path) -> Path:
    """The bag of a run.

    Args:
        path: A run folder, a bag folder or a bag file (``.mcap``, ``.db3``, ``.bag``).

    Returns:
        The run folder's ``bag/`` when it has one, else ``path``.
    """
    path = Path(path)
    return path / 'bag' if (path / 'bag').is_dir() else path


def topic_name(namespace: str, name: str) -> str:
    """``name`` in the robot namespace ``namespace`` ('' for none)."""
    return f'{namespace.rstrip("/")}/{name}' if namespace else name


def odometry_values(msg: Any) -> Tuple[int, Values]:
    """The stamp [ns] and (x [m], y [m], φ [rad], v [m/s], ω [rad/s]) of a nav_msgs/Odometry."""
    # A pure message -> numbers conversion: rosbags' objects have rclpy's field names.
    from twmr_control.ros.conversions import read_odometry
    t_ns, x, y, phi, v, omega = read_odometry(msg)
    return t_ns, (x, y, phi, v, omega)


def state_row(msg: Any) -> Dict[str, float]:
    """A ``~/state`` message as ``{field: value}``, the fields named by its layout label."""
    dims = msg.layout.dim
    fields = dims[0].label.split(',') if len(dims) else []
    return dict(zip(fields, map(float, msg.data)))  # floats, not numpy's float64


def state_stamp_ns(row: Dict[str, float]) -> Optional[int]:
    """The odometry stamp [ns] of a ``~/state`` row; ``None`` for a row without one.

    Exact from ``stamp_sec`` and ``stamp_nanosec``; from ``t`` in older bags, which is off by
    up to ~240 ns at wall-clock times. A row of a damaged message may lack both, or hold
    numbers that are not finite.
    """
    if 'stamp_sec' in row and 'stamp_nanosec' in row:
        if math.isfinite(row['stamp_sec']) and math.isfinite(row['stamp_nanosec']):
            return int(row['stamp_sec']) * NS_PER_S + int(row['stamp_nanosec'])
        return None
    if 't' in row and math.isfinite(row['t']):
        return round(row['t'] * NS_PER_S)
    return None


def torques_by_receive_time(stamps: List[int], torques: List[Tuple[int, Tuple[float, float]]]
                            ) -> Dict[int, Tuple[float, float]]:
    """Pair each torque with the latest odometry stamp at or before its receive time.

    Args:
        stamps: Odometry stamps [ns], ascending.
        torques: (receive time [ns], (τ_right, τ_left) [N·m]) of each torque message.

    Returns:
        The torque of each stamp answered; of two torques for one stamp the first.
    """
    matched: Dict[int, Tuple[float, float]] = {}
    index = -1
    for received_ns, torque in sorted(torques, key=lambda item: item[0]):
        while index + 1 < len(stamps) and stamps[index + 1] <= received_ns:
            index += 1
        if index >= 0 and stamps[index] not in matched:
            matched[stamps[index]] = torque
    return matched


class RunData:
    """A recorded run joined by stamp (module docstring).

    Args:
        path: A run folder, a bag folder or a bag file (``.mcap``, ``.db3``, ``.bag``).
        namespace: Robot namespace of the topics.

    Attributes:
        source: The bag read.
        truth_topic: The topic of the state: ``ground_truth``, else ``odom``.
        timeseries: One row of ``TIMESERIES_COLUMNS`` per step (SI units); S is NaN without
            ``~/state``.
        has_surfaces: Whether the bag held ``~/state`` (S).
        skipped_records: The damaged records of the bag that were skipped.
        warning: One line on what of the bag could not be read as recorded (``''``: all).

    Raises:
        BagError: The bag cannot be read, lacks a topic, or has fewer than two steps where
            state, reference and torque line up.
    """

    def __init__(self, path: Path, namespace: str = '') -> None:
        self.source = bag_path(path)
        reader = BagReader(self.source)
        truth = reader.resolve_topic(topic_name(namespace, 'ground_truth')) or \
            reader.resolve_topic(topic_name(namespace, 'odom'))
        if truth is None:
            raise BagError(f'{self.source}: expected topic ground_truth or odom, got only: '
                           f'{", ".join(sorted(reader.topics)) or "none"}')
        state = reader.resolve_topic(topic_name(namespace, STATE_TOPIC))
        torques = reader.resolve_topic(topic_name(namespace, 'wheel_torques'))
        # A velocity-interface robot gets cmd_vel instead of wheel_torques; its ~/state rows
        # say so with NaN torques. Any other bag needs wheel_torques.
        twist = state is not None and torques is None and \
            reader.resolve_topic(topic_name(namespace, 'cmd_vel')) is not None
        wanted = ['reference'] + ([] if twist else ['wheel_torques'])
        reference, *_ = reader.require_topics([topic_name(namespace, name) for name in wanted])
        self.truth_topic = truth
        poses: Dict[int, Values] = {}
        references: Dict[int, Values] = {}
        commanded: Dict[int, Tuple[float, float]] = {}
        surfaces: Dict[int, Tuple[float, float]] = {}
        loose: List[Tuple[int, Tuple[float, float]]] = []
        topics = [truth, reference] + [topic for topic in (torques, state) if topic]
        for message, msg in reader.deserialized(topics):
            if message.topic == truth:
                t_ns, values = odometry_values(msg)
                poses[t_ns] = values
            elif message.topic == reference:
                t_ns, values = odometry_values(msg)
                references[t_ns] = values
            elif message.topic == state:
                row = state_row(msg)
                stamp = state_stamp_ns(row)
                if stamp is None:  # a damaged ~/state: nothing to join it with
                    continue
                surfaces[stamp] = (row.get('s1', math.nan), row.get('s2', math.nan))
                if 'tau_r' in row and 'tau_l' in row:
                    commanded[stamp] = (row['tau_r'], row['tau_l'])
            elif len(msg.data) == 2:
                loose.append((message.log_time_ns, (float(msg.data[0]), float(msg.data[1]))))
        if not commanded:
            commanded = torques_by_receive_time(sorted(poses), loose)
        stamps = sorted(set(poses) & set(references) & set(commanded))
        if len(stamps) < 2:
            damage = reader.warning
            raise BagError(f'{self.source}: expected at least two steps where {truth}, '
                           f'reference and wheel_torques line up by stamp, got {len(stamps)}'
                           + (f' ({damage})' if damage else ''))
        nan = (math.nan, math.nan)
        self.timeseries = np.array(
            [timeseries_row(t_ns * 1e-9, poses[t_ns], references[t_ns],
                            surfaces.get(t_ns, nan), commanded[t_ns]) for t_ns in stamps],
            dtype=float)
        self.has_surfaces = bool(surfaces)
        self.skipped_records = reader.skipped_records
        self.warning = reader.warning

    def column(self, name: str) -> np.ndarray:
        """The column ``name`` of ``TIMESERIES_COLUMNS`` (SI units)."""
        return self.timeseries[:, TIMESERIES_COLUMNS.index(name)]

    def metrics(self, wall_s: float = float('nan')) -> Dict[str, Any]:
        """``compute_metrics`` of the run, with the run's wall time ``wall_s`` [s]."""
        c = self.column
        return compute_metrics(c('t'), c('x'), c('y'), c('phi'), c('v'), c('x_r'), c('y_r'),
                               c('phi_r'), c('tau_r'), c('tau_l'), wall_s=wall_s,
                               omega=c('omega'), v_r=c('v_r'), omega_r=c('omega_r'))
