# Copyright 2026 twmr developers
# Licensed under the Apache License, Version 2.0 (see LICENSE).
"""``twmr replay-check``: a recorded run's odometry through a fresh controller.

The fresh controller's torques are compared with the torques the controller recorded.
"""
from __future__ import annotations

import math
from pathlib import Path
from typing import Any, Dict, Iterator, List, NamedTuple, Optional, Sequence, Tuple

from twmr_control.core.controller import (
    control_step,
    controller_config_from_parameters,
    ControllerConfig,
    ControllerState,
    Measurement,
)
from twmr_control.core.pairing import Odometry, OdometryPairing, Pair
from twmr_control.core.parameters import load_parameters, node_parameters
from twmr_control.core.time import NS_PER_S
from twmr_control.core.trajectory.points import ReferenceAccel, ReferencePoint
from twmr_sim.analysis.run_data import (
    bag_path,
    odometry_values,
    state_row,
    state_stamp_ns,
    STATE_TOPIC,
    topic_name,
    Values,
)
from twmr_sim.bag.reader import BagReader
from twmr_sim.errors import BagError

REFERENCE_FIELDS = ('x_r', 'y_r', 'phi_r', 'v_r', 'omega_r')  # in ~/state: R used
# What a ~/state row needs for the replay to follow it.
STEP_FIELDS = REFERENCE_FIELDS + ('step', 's1', 's2', 'e_v1', 'e_v2')

Torque = Tuple[float, float]
# (stamp [ns], replayed torque, recorded torque or None) [N·m]
Replayed = Tuple[int, Torque, Optional[Torque]]
# A ~/state row: stamp [ns], R used, integral zero (S = e_v), number of the state message,
# the reference's accelerations used (None: none)
StateStep = Tuple[int, ReferencePoint, bool, float, Optional[ReferenceAccel]]
# A recorded odom or reference message: is a reference, log time [ns], stamp [ns], values
Recorded = Tuple[bool, int, int, Values]


class ReplayCheck(NamedTuple):
    """The outcome of ``replay_check``.

    Attributes:
        compared: Replayed torques that had a recorded one.
        mismatches: Of those, the ones not equal to the last bit.
        worst_nm: The largest |Δτ| of a wheel [N·m].
        first: (stamp [ns], replayed, recorded) of the first mismatch, or None.
        warning: One line on what of the bag could not be read as recorded (``''``: all).
    """

    compared: int
    mismatches: int
    worst_nm: float
    first: Optional[Tuple[int, Torque, Torque]]
    warning: str = ''


def replay_parameters(run: Path, config: Optional[Path], overrides: Sequence[str]
                      ) -> Dict[str, Any]:
    """The parameters to replay ``run`` with.

    Args:
        run: A run folder, a bag folder or a bag file (``.mcap``, ``.db3``, ``.bag``).
        config: A parameter file; None: the run's ``parameters.yaml`` (beside its bag), else
            the paper's.
        overrides: ``NODE.PARAM=VALUE`` overrides on top.

    Returns:
        The parameter files' content, as ``load_parameters`` gives it.
    """
    if config is None:
        for candidate in (Path(run) / 'parameters.yaml',
                          bag_path(Path(run)).parent / 'parameters.yaml'):
            if candidate.is_file():
                config = candidate
                break
    return load_parameters(config, list(overrides))


def replay(run: Path, files: Dict[str, Any], namespace: str = '',
           reader: Optional[BagReader] = None) -> Iterator[Replayed]:
    """Feed a recorded run's odometry to a fresh controller.

    With the controller's ``~/state`` in the bag the replay follows it: the stamps it
    computed, in its order, each with the odometry of that stamp and the reference it used,
    from each step where the integral was zero (S = e_v) on. Without it (or from an older
    ``~/state`` without the reference) ``odom`` and ``reference`` go through the controller
    node's pairing rules (``OdometryPairing``) in recorded order.

    Args:
        run: A run folder, a bag folder or a bag file (``.mcap``, ``.db3``, ``.bag``).
        files: The parameters (``replay_parameters``); ``controller_node``'s are used.
        namespace: Robot namespace of the topics.
        reader: The run's bag, opened already (``None``: opened here).

    Yields:
        (odometry stamp [ns], replayed (τ_right, τ_left) [N·m], recorded torque or None).

    Raises:
        BagError: The bag cannot be read or lacks ``odom`` or ``reference``.
    """
    flat = node_parameters(files, 'controller_node')
    config = controller_config_from_parameters(flat)
    reader = reader or BagReader(bag_path(run))
    odom, reference = reader.require_topics([topic_name(namespace, 'odom'),
                                             topic_name(namespace, 'reference')])
    state_topic = reader.resolve_topic(topic_name(namespace, STATE_TOPIC))
    recorded: Dict[int, Torque] = {}
    steps: List[StateStep] = []
    if state_topic is not None:
        for _, msg in reader.deserialized([state_topic]):
            row = state_row(msg)
            t_ns = state_stamp_ns(row)
            if t_ns is not None and 'tau_r' in row and 'tau_l' in row:
                recorded[t_ns] = (row['tau_r'], row['tau_l'])
                if all(name in row for name in STEP_FIELDS):
                    steps.append((t_ns, ReferencePoint(*(row[name] for name in REFERENCE_FIELDS)),
                                  row['s1'] == row['e_v1'] and row['s2'] == row['e_v2'],
                                  row['step'], _accel_of(row)))
    if steps:
        measured: Dict[int, Values] = {}
        for _, msg in reader.deserialized([odom]):
            t_ns, values = odometry_values(msg)
            if all(map(math.isfinite, values)):
                measured.setdefault(t_ns, values)
        yield from _follow_state(steps, measured, recorded, config)
        return
    sync = flat.get('reference_sync', 'auto')
    exact = sync == 'exact' or (sync == 'auto' and bool(flat.get('use_sim_time', False)))
    messages = [(message.topic == reference, message.log_time_ns, *odometry_values(msg))
                for message, msg in reader.deserialized([odom, reference])]
    state = ControllerState()
    for odometry, used, _ in _paired(messages, exact,
                                  round(float(flat.get('reference_max_gap_s', 10.0)) * NS_PER_S),
                                  float(flat.get('reference_timeout_s', 0.2))):
        out = control_step(state, config, odometry.t_ns * 1e-9, odometry, used)
        yield odometry.t_ns, (out.tau_r, out.tau_l), recorded.get(odometry.t_ns)


def _accel_of(row: Dict[str, float]) -> Optional[ReferenceAccel]:
    """The reference's accelerations a ``~/state`` row says were used (None: none)."""
    dv, domega = row.get('dv_r', math.nan), row.get('domega_r', math.nan)
    return ReferenceAccel(dv, domega) if math.isfinite(dv) and math.isfinite(domega) else None


def _paired(messages: List[Recorded], exact: bool, max_gap_ns: int,
            reference_timeout_s: float) -> Iterator[Pair]:
    """The odometry the controller node computes, with its reference, from recorded messages.

    Under exact sync (lockstep) each odometry message was answered with the reference of its
    own stamp whatever order the recorder received them in, so every reference goes in first.

    Args:
        messages: The recorded ``odom`` and ``reference`` messages in recorded order.
        exact: ``reference_sync`` is exact.
        max_gap_ns: ``reference_max_gap_s`` [ns].
        reference_timeout_s: ``reference_timeout_s`` [s].

    Yields:
        Each pair to compute, in the order the node computes them.
    """
    def receive_s(log_time_ns: int) -> float:
        return log_time_ns * 1e-9

    if exact:
        references = [message for message in messages if message[0]]
        pairing = OdometryPairing(True, max_gap_ns, reference_timeout_s,
                                  capacity=len(references) + 1)
        for _, log_time_ns, t_ns, values in references:
            pairing.add_reference(t_ns, ReferencePoint(*values), receive_s(log_time_ns))
        messages = [message for message in messages if not message[0]]
    else:
        pairing = OdometryPairing(False, max_gap_ns, reference_timeout_s)
    for is_reference, log_time_ns, t_ns, values in messages:
        now_s = receive_s(log_time_ns)
        pair = pairing.add_reference(t_ns, ReferencePoint(*values), now_s) if is_reference \
            else pairing.add_odometry(Odometry(t_ns, *values), now_s)
        if pair is not None:
            yield pair


def _follow_state(steps: List[StateStep], measured: Dict[int, Values],
                  recorded: Dict[int, Torque], config: ControllerConfig
                  ) -> Iterator[Replayed]:
    """``replay`` along the recorded ``~/state`` rows.

    The integral is known from a step where it was zero (the controller's first, or its
    restart after an odometry timeout) until a state or its odometry is missing from the bag.

    Args:
        steps: The ``~/state`` rows in recorded order.
        measured: The finite odometry by stamp [ns].
        recorded: The recorded torque by stamp [ns].
        config: The controller's configuration.

    Yields:
        As ``replay``.
    """
    state = ControllerState()
    known = False  # whether our integral is the controller's
    previous = -1.0
    for t_ns, used, integral_zero, number, accel in steps:
        if number != previous + 1:  # the recorder missed a state: unknown until a restart
            known = False
        previous = number
        if integral_zero:
            state.reset()
            known = True
        values = measured.get(t_ns)
        if values is None:  # the recorder missed its odometry: the same
            known = False
        if not known or values is None:
            continue
        out = control_step(state, config, t_ns * 1e-9, Measurement(*values), used, accel)
        torque = (out.tau_r, out.tau_l)
        if not all(map(math.isfinite, torque)):  # the node sends zero and restarts
            torque = (0.0, 0.0)
            state.reset()
        yield t_ns, torque, recorded[t_ns]


def replay_check(run: Path, files: Dict[str, Any], namespace: str = '') -> ReplayCheck:
    """Compare each replayed torque (``replay``) with the recorded one, to the last bit.

    Args:
        run: A run folder, a bag folder or a bag file (``.mcap``, ``.db3``, ``.bag``).
        files: The parameters (``replay_parameters``).
        namespace: Robot namespace of the topics.

    Returns:
        The counts and the first mismatch.

    Raises:
        BagError: The bag cannot be read, or no replayed torque had a recorded one.
    """
    compared = mismatches = 0
    worst = 0.0
    first: Optional[Tuple[int, Torque, Torque]] = None
    reader = BagReader(bag_path(Path(run)))
    for t_ns, replayed, recorded in replay(Path(run), files, namespace, reader):
        if recorded is None:
            continue
        compared += 1
        difference = max(abs(replayed[0] - recorded[0]), abs(replayed[1] - recorded[1]))
        worst = max(worst, difference)
        if replayed != recorded:
            mismatches += 1
            if first is None:
                first = (t_ns, replayed, recorded)
    if compared == 0:
        damage = reader.warning
        raise BagError(f'{bag_path(Path(run))}: expected recorded torques to compare with '
                       f'({STATE_TOPIC} with tau_r, tau_l, and a step where the integral is '
                       'known: the first or one after an odometry timeout, S = e_v), got none'
                       + (f' ({damage})' if damage else ''))
    return ReplayCheck(compared, mismatches, worst, first, reader.warning)
