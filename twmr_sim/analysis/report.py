# Copyright 2026 twmr developers
# Licensed under the Apache License, Version 2.0 (see LICENSE).
"""``twmr report`` and ``twmr replay-check``: a recorded run (simulated or a real robot's)
turned into the paper's figures and metrics, and replayed through a fresh controller.

What a bag must hold: ``ground_truth`` (or, from a real robot, ``odom``), ``reference`` and
``wheel_torques``. Samples are joined by stamp at the controller's steps. Torques come from
the controller's ``~/state`` when it was recorded (it carries the odometry stamp each torque
answers); otherwise each ``wheel_torques`` message is given to the latest odometry stamp at
or before its receive time that has no torque yet.
"""
from __future__ import annotations

import argparse
import json
import math
from pathlib import Path
from typing import Any, Dict, Iterator, List, Optional, Tuple

import numpy as np

from twmr_sim.bag.reader import BagReader
from twmr_sim.errors import BagError
from twmr_sim.offline.metrics import compute_metrics
from twmr_sim.offline.outputs import staged_output, write_metrics, write_timeseries

STATE_TOPIC = 'controller_node/state'
REFERENCE_FIELDS = ('x_r', 'y_r', 'phi_r', 'v_r', 'omega_r')  # in ~/state: R used
PAPER_START_S = 6.0  # Fig. 4 and Fig. 6 show the first seconds


def bag_path(path: Path) -> Path:
    """A run folder's ``bag/``, or the path itself (a bag folder or an ``.mcap`` file)."""
    path = Path(path)
    return path / 'bag' if (path / 'bag').is_dir() else path


def _topic(namespace: str, name: str) -> str:
    return f'{namespace.rstrip("/")}/{name}' if namespace else name


def _odometry(msg: Any) -> Tuple[int, Tuple[float, float, float, float, float]]:
    from twmr_control.ros.conversions import read_odometry  # rclpy message helpers
    t_ns, *values = read_odometry(msg)
    return t_ns, tuple(values)  # type: ignore[return-value]


def _state_fields(msg: Any) -> List[str]:
    dims = msg.layout.dim
    return dims[0].label.split(',') if dims else []


def _state_stamp_ns(row: Dict[str, float]) -> int:
    """The odometry stamp [ns] of a ~/state row: exact from stamp_sec / stamp_nanosec, else
    (older bags) from t, which is off by up to ~240 ns at wall-clock times."""
    if 'stamp_sec' in row:
        return int(row['stamp_sec']) * 1_000_000_000 + int(row['stamp_nanosec'])
    return round(row['t'] * 1e9)


class RunData:
    """A recorded run, joined by stamp: arrays at the controller's steps (SI units)."""

    COLUMNS = ('t', 'x', 'y', 'phi', 'v', 'omega', 'x_r', 'y_r', 'phi_r', 'v_r', 'omega_r',
               'e1', 'e2', 'e3', 's1', 's2', 'tau_r', 'tau_l')

    def __init__(self, path: Path, namespace: str = '') -> None:
        self.source = bag_path(path)
        reader = BagReader(self.source)
        truth = reader.resolve_topic(_topic(namespace, 'ground_truth')) or \
            reader.resolve_topic(_topic(namespace, 'odom'))
        if truth is None:
            raise BagError(f'{self.source}: topic(s) not in the bag: ground_truth or odom '
                           f'(the bag has: {", ".join(sorted(reader.topics)) or "none"})')
        reference, torques = reader.require_topics(
            [_topic(namespace, 'reference'), _topic(namespace, 'wheel_torques')])
        state = reader.resolve_topic(_topic(namespace, STATE_TOPIC))
        self.truth_topic = truth
        poses: Dict[int, Tuple[float, ...]] = {}
        references: Dict[int, Tuple[float, ...]] = {}
        commanded: Dict[int, Tuple[float, ...]] = {}
        surfaces: Dict[int, Tuple[float, float]] = {}
        loose: List[Tuple[int, Tuple[float, float]]] = []
        topics = [truth, reference, torques] + ([state] if state else [])
        for message, msg in reader.deserialized(topics):
            if message.topic == truth:
                t_ns, values = _odometry(msg)
                poses[t_ns] = values
            elif message.topic == reference:
                t_ns, values = _odometry(msg)
                references[t_ns] = values
            elif message.topic == state:
                fields = _state_fields(msg)
                row = dict(zip(fields, msg.data))
                t_ns = _state_stamp_ns(row)
                surfaces[t_ns] = (row.get('s1', math.nan), row.get('s2', math.nan))
                if 'tau_r' in row:
                    commanded[t_ns] = (row['tau_r'], row['tau_l'])
            elif len(msg.data) == 2:
                loose.append((message.log_time_ns, (msg.data[0], msg.data[1])))
        if not commanded:
            commanded = self._by_receive_time(sorted(poses), loose)
        stamps = sorted(set(poses) & set(references) & set(commanded))
        if len(stamps) < 2:
            raise BagError(f'{self.source}: fewer than two steps where {truth}, reference and '
                           'wheel_torques line up by stamp; nothing to report')
        from twmr_control.core.tracking import tracking_error
        rows = []
        for t_ns in stamps:
            x, y, phi, v, omega = poses[t_ns]
            x_r, y_r, phi_r, v_r, omega_r = references[t_ns]
            e1, e2, e3 = tracking_error(x, y, phi, x_r, y_r, phi_r)
            s1, s2 = surfaces.get(t_ns, (math.nan, math.nan))
            rows.append((t_ns * 1e-9, x, y, phi, v, omega, x_r, y_r, phi_r, v_r, omega_r,
                         e1, e2, e3, s1, s2, *commanded[t_ns]))
        self.timeseries = np.array(rows, dtype=float)
        self.has_surfaces = bool(surfaces)

    @staticmethod
    def _by_receive_time(stamps: List[int], torques: List[Tuple[int, Tuple[float, float]]]
                         ) -> Dict[int, Tuple[float, ...]]:
        """Each torque → the latest odometry stamp ≤ its receive time not yet answered."""
        matched: Dict[int, Tuple[float, ...]] = {}
        index = -1
        for received_ns, torque in sorted(torques, key=lambda item: item[0]):
            while index + 1 < len(stamps) and stamps[index + 1] <= received_ns:
                index += 1
            if index >= 0 and stamps[index] not in matched:
                matched[stamps[index]] = torque
        return matched

    def column(self, name: str) -> np.ndarray:
        return self.timeseries[:, self.COLUMNS.index(name)]

    def metrics(self, wall_s: float = float('nan')) -> Dict[str, Any]:
        c = self.column
        return compute_metrics(c('t'), c('x'), c('y'), c('phi'), c('v'), c('x_r'), c('y_r'),
                               c('phi_r'), c('tau_r'), c('tau_l'), wall_s=wall_s)


# ------------------------------------------------------------------ figures


def draw_figures(data: RunData, folder: Path) -> List[Tuple[str, str]]:
    """Write the PNG figures; return ``[(file name, caption)]``."""
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt

    c = data.column
    t = c('t')
    start = t <= t[0] + PAPER_START_S
    figures: List[Tuple[str, str]] = []

    def save(fig: Any, name: str, caption: str) -> None:
        fig.tight_layout()
        fig.savefig(folder / name, dpi=110)
        plt.close(fig)
        figures.append((name, caption))

    for name, mask, caption in (
            ('fig4_trajectory_start.png', start,
             f'Fig. 4: movement at the beginning (first {PAPER_START_S:g} s)'),
            ('fig5_trajectory.png', slice(None), 'Fig. 5: movement over the full run')):
        fig, ax = plt.subplots(figsize=(6.4, 5.6))
        ax.plot(c('x_r')[mask], c('y_r')[mask], color='tab:blue', label='reference R')
        ax.plot(c('x')[mask], c('y')[mask], color='tab:red', label='robot M', lw=1.2)
        ax.plot(c('x')[0], c('y')[0], 'o', color='tab:red', ms=4)
        ax.set_xlabel('x [m]')
        ax.set_ylabel('y [m]')
        ax.set_aspect('equal', adjustable='datalim')
        ax.grid(alpha=0.3)
        ax.legend()
        ax.set_title(caption.split(': ', 1)[1])
        save(fig, name, caption)

    for name, mask, caption in (
            ('fig6_errors_start.png', start,
             f'Fig. 6: tracking errors over the first {PAPER_START_S:g} s'),
            ('fig7_errors.png', slice(None), 'Fig. 7: tracking errors over the full run')):
        fig, (top, bottom) = plt.subplots(2, 1, sharex=True, figsize=(7.2, 5.2))
        top.plot(t[mask], 1e3 * c('e1')[mask], label='e1 (along track)')
        top.plot(t[mask], 1e3 * c('e2')[mask], label='e2 (cross track)')
        top.set_ylabel('position error [mm]')
        top.legend()
        bottom.plot(t[mask], np.degrees(c('e3')[mask]), color='tab:green', label='e3')
        bottom.set_ylabel('heading error [deg]')
        bottom.set_xlabel('t [s]')
        bottom.legend()
        for ax in (top, bottom):
            ax.grid(alpha=0.3)
        top.set_title(caption.split(': ', 1)[1])
        save(fig, name, caption)

    fig, ax = plt.subplots(figsize=(7.2, 3.6))
    ax.plot(t, 1e3 * c('v'), color='tab:red', lw=0.8, label='v')
    ax.plot(t, 1e3 * c('v_r'), color='tab:blue', lw=1.0, label='v_r')
    steady = t > 10.0
    if steady.any():
        low, high = np.percentile(1e3 * c('v')[steady], [0.5, 99.5])
        pad = max(2.0, 0.2 * (high - low))
        ax.set_ylim(min(low, 1e3 * c('v_r')[steady].min()) - pad, high + pad)
    ax.set_xlabel('t [s]')
    ax.set_ylabel('linear velocity [mm/s]')
    ax.grid(alpha=0.3)
    ax.legend()
    ax.set_title('linear velocity of M (y range: after 10 s; start-up peak clipped)')
    save(fig, 'fig8_velocity.png', 'Fig. 8: linear velocity over the full run')

    fig, (full, zoom) = plt.subplots(2, 1, figsize=(7.2, 5.2))
    for ax, mask in ((full, slice(None)), (zoom, start)):
        ax.plot(t[mask], c('tau_r')[mask], lw=0.7, label='τ right')
        ax.plot(t[mask], c('tau_l')[mask], lw=0.7, label='τ left')
        ax.set_ylabel('wheel torque [N·m]')
        ax.grid(alpha=0.3)
        ax.legend()
    full.set_title('commanded wheel torques: full run (top), first seconds (bottom)')
    zoom.set_xlabel('t [s]')
    save(fig, 'wheel_torques.png', 'Wheel torques')

    if data.has_surfaces:
        fig, ax = plt.subplots(figsize=(7.2, 3.6))
        ax.plot(t, c('s1'), lw=0.7, label='S1 (linear) [m/s]')
        ax.plot(t, c('s2'), lw=0.7, label='S2 (angular) [rad/s]')
        ax.set_xlabel('t [s]')
        ax.set_ylabel('sliding surface S')
        ax.grid(alpha=0.3)
        ax.legend()
        ax.set_title('integral sliding surfaces (Eq. 21)')
        save(fig, 'sliding_surfaces.png', 'Sliding surfaces S (Eq. 21)')
    return figures


def _cell(value: Any) -> str:
    if value is None:
        return 'n/a'
    if isinstance(value, list):
        return ' / '.join(_cell(v) for v in value)
    if isinstance(value, dict):
        return ', '.join(f'{k}: {_cell(v)}' for k, v in value.items())
    if isinstance(value, float):
        return f'{value:.4g}'
    return str(value)


def report_markdown(source: Path, metrics: Dict[str, Any],
                    figures: List[Tuple[str, str]]) -> str:
    lines = [f'# Run report: `{source}`', '', '| metric | value |', '| --- | --- |']
    lines += [f'| {name} | {_cell(value)} |' for name, value in metrics.items()]
    lines += ['', 'Errors on the true state; steady-state figures after 10 s; torques as '
              '[right, left].', '']
    for name, caption in figures:
        lines += [f'## {caption}', '', f'![{caption}]({name})', '']
    return '\n'.join(lines)


def handle_report(args: argparse.Namespace) -> int:
    data = RunData(args.run, args.namespace)
    run_metrics = Path(args.run) / 'metrics.json'
    wall = float('nan')
    if run_metrics.is_file():  # a run folder: keep its wall time
        wall = json.loads(run_metrics.read_text()).get('wall_s') or float('nan')
    metrics = data.metrics(wall)
    root = Path(args.run) if Path(args.run).is_dir() else Path(args.run).parent
    out = args.out or root / 'report'
    with staged_output(out) as staging:
        figures = draw_figures(data, staging)
        write_metrics(staging / 'metrics.json', metrics)
        write_timeseries(staging / 'timeseries.csv', RunData.COLUMNS, data.timeseries)
        (staging / 'report.md').write_text(report_markdown(data.source, metrics, figures))
    print(f'report of {data.source} ({len(data.timeseries)} steps, from {data.truth_topic}) '
          f'in {out}/report.md')
    return 0


# ------------------------------------------------------------------ replay


def _replay_parameters(args: argparse.Namespace) -> Any:
    from twmr_sim.cli.run import scenario_overrides
    from twmr_control.core.parameters import load_parameters
    config = args.config
    if config is None:
        for candidate in (Path(args.run) / 'parameters.yaml',
                          bag_path(Path(args.run)).parent / 'parameters.yaml'):
            if candidate.is_file():
                config = candidate
                break
    return load_parameters(config, scenario_overrides(args))


def replay(run: Path, files: Dict[str, Any], namespace: str = '') -> Iterator[
        Tuple[int, Tuple[float, float], Optional[Tuple[float, float]]]]:
    """Feed the recorded odometry to a fresh controller; yield ``(stamp ns, replayed torque,
    recorded torque or None)``.

    With the controller's ``~/state`` in the bag, the replay follows it: the stamps it
    computed, in its order, each with the odometry of that stamp from ``odom`` and the
    reference the controller used (``x_r`` … ``omega_r``: the one of the same stamp, or the
    latest carried to it). The integral is known only from a step where it was zero
    (S = e_v: the controller's first step, or its restart after an odometry timeout), so the
    replay starts there, and after a step whose odometry the recorder missed it waits for
    the next one. So a run whose controller lost, dropped or waited on odometry (a
    free-running plant, a real robot, an outage), or a recorder that joined late, replays bit
    for bit. Without ``~/state`` (or from an older one without the reference), the node's
    rules are applied to ``odom`` and ``reference`` as recorded: non-finite or non-newer
    odometry dropped, reference by stamp or carried forward."""
    from twmr_control.core.controller import (
        ControllerState,
        control_step,
        controller_config_from_parameters,
    )
    from twmr_control.core.reference import ReferenceBuffer
    from twmr_control.core.trajectory import ReferencePoint
    from twmr_control.core.parameters import node_parameters

    flat = node_parameters(files, 'controller_node')
    config = controller_config_from_parameters(flat)
    sync = flat.get('reference_sync', 'auto')
    exact = sync == 'exact' or (sync == 'auto' and bool(flat.get('use_sim_time', False)))
    max_gap_ns = round(float(flat.get('reference_max_gap_s', 10.0)) * 1e9)
    reader = BagReader(bag_path(run))
    odom, reference = reader.require_topics([_topic(namespace, 'odom'),
                                             _topic(namespace, 'reference')])
    state_topic = reader.resolve_topic(_topic(namespace, STATE_TOPIC))
    recorded: Dict[int, Tuple[float, float]] = {}
    # stamp, R used, integral zero (S = e_v), number of the state message
    steps: List[Tuple[int, ReferencePoint, bool, float]] = []
    if state_topic is not None:
        for _, msg in reader.deserialized([state_topic]):
            row = dict(zip(_state_fields(msg), msg.data))
            if 'tau_r' in row:
                t_ns = _state_stamp_ns(row)
                recorded[t_ns] = (row['tau_r'], row['tau_l'])
                if 'x_r' in row and 'step' in row:
                    steps.append((t_ns, ReferencePoint(*(row[name] for name in REFERENCE_FIELDS)),
                                  row['s1'] == row['e_v1'] and row['s2'] == row['e_v2'],
                                  row['step']))
    if steps:
        measured: Dict[int, Tuple[float, ...]] = {}
        for _, msg in reader.deserialized([odom]):
            t_ns, values = _odometry(msg)
            if all(map(math.isfinite, values)):
                measured.setdefault(t_ns, values)
        yield from _follow_state(steps, measured, recorded, config)
        return
    state = ControllerState()
    buffer = ReferenceBuffer()
    pending: Optional[Tuple[int, Tuple[float, ...]]] = None
    last: Optional[int] = None

    def step(t_ns: int, values: Tuple[float, ...]) -> Tuple[int, Tuple[float, float],
                                                             Optional[Tuple[float, float]]]:
        ref = buffer.at(t_ns, max_gap_ns)
        out = control_step(state, config, t_ns * 1e-9, *values, *ref)  # type: ignore[misc]
        return t_ns, (out.tau_r, out.tau_l), recorded.get(t_ns)

    messages = [(message.topic == reference, *_odometry(msg))
                for message, msg in reader.deserialized([odom, reference])]
    if exact:
        # Exact sync (lockstep): each odometry message was answered with the reference of
        # its own stamp, whatever order the recorder happened to receive them in.
        by_stamp = {t_ns: ReferencePoint(*values) for is_reference, t_ns, values in messages
                    if is_reference and all(map(math.isfinite, values))}
        for is_reference, t_ns, values in messages:
            if is_reference or not all(map(math.isfinite, values)) \
                    or (last is not None and t_ns <= last) or t_ns not in by_stamp:
                continue
            last = t_ns
            out = control_step(state, config, t_ns * 1e-9, *values, *by_stamp[t_ns])
            yield t_ns, (out.tau_r, out.tau_l), recorded.get(t_ns)
        return
    # Extrapolate sync (wall time): the latest reference received before each odometry.
    for is_reference, t_ns, values in messages:
        if is_reference:
            if all(map(math.isfinite, values)):
                buffer.add(t_ns, ReferencePoint(*values))
            if pending is not None and buffer.at(pending[0], max_gap_ns) is not None:
                yield step(*pending)
                pending = None
            continue
        if not all(map(math.isfinite, values)) or (last is not None and t_ns <= last):
            continue
        last = t_ns
        if buffer.at(t_ns, max_gap_ns) is None:
            pending = (t_ns, values)
            continue
        yield step(t_ns, values)


def _follow_state(steps: List[Tuple[int, Any, bool, float]],
                  measured: Dict[int, Tuple[float, ...]],
                  recorded: Dict[int, Tuple[float, float]], config: Any) -> Iterator[
        Tuple[int, Tuple[float, float], Optional[Tuple[float, float]]]]:
    """``replay`` along the recorded ``~/state`` rows (its docstring): ``steps`` are
    (stamp, reference used, integral zero, message number), ``measured`` the odometry by
    stamp."""
    from twmr_control.core.controller import ControllerState, control_step
    state = ControllerState()
    known = False  # whether our integral is the controller's
    previous = -1.0
    for t_ns, used, integral_zero, number in steps:
        if number != previous + 1:  # the recorder missed a state: unknown until a restart
            known = False
        previous = number
        if integral_zero:
            state.reset()
            known = True
        values = measured.get(t_ns)
        if values is None:  # the recorder missed its odometry: the same
            known = False
        if not known:
            continue
        out = control_step(state, config, t_ns * 1e-9, *values, *used)
        torque = (out.tau_r, out.tau_l)
        if not all(map(math.isfinite, torque)):  # the node sends zero and restarts
            torque = (0.0, 0.0)
            state.reset()
        yield t_ns, torque, recorded[t_ns]


def handle_replay_check(args: argparse.Namespace) -> int:
    files = _replay_parameters(args)
    compared = mismatches = 0
    worst = 0.0
    first: Optional[str] = None
    for t_ns, replayed, recorded in replay(Path(args.run), files, args.namespace):
        if recorded is None:
            continue
        compared += 1
        difference = max(abs(replayed[0] - recorded[0]), abs(replayed[1] - recorded[1]))
        worst = max(worst, difference)
        if replayed != recorded:
            mismatches += 1
            if first is None:
                first = (f't = {t_ns * 1e-9:.3f} s: replayed {replayed}, recorded {recorded}')
    if compared == 0:
        raise BagError(f'{bag_path(Path(args.run))}: no recorded torque to compare with '
                       f'(needs {STATE_TOPIC} with tau_r, tau_l, and a step where the '
                       'integral is known: the first or one after an odometry timeout, S = e_v)')
    if mismatches:
        print(f'replay-check: {mismatches} of {compared} torques differ (max |Δτ| = '
              f'{worst:.3g} N·m); first at {first}')
        return 1
    print(f'replay-check: all {compared} torques reproduced exactly')
    return 0


def register(subparsers: Any) -> None:
    report = subparsers.add_parser(
        'report', help="a bag's metrics and the paper's figures (Fig. 4-8)",
        description='From a run folder or a bag holding ground_truth (or odom), reference and '
                    'wheel_torques: metrics.json, PNG figures and report.md.')
    report.add_argument('run', type=Path, metavar='BAG_OR_RUN_DIR')
    report.add_argument('--out', type=Path, default=None, metavar='DIR',
                        help='output folder (default: <run>/report)')
    report.add_argument('--namespace', default='', help='robot namespace of the topics')
    report.set_defaults(handler=handle_report)

    check = subparsers.add_parser(
        'replay-check', help="replay a bag's odom and reference through a fresh controller",
        description='Regression by replay: the recorded odometry and reference go through a '
                    'fresh controller; its torques must equal the recorded ones exactly.')
    check.add_argument('run', type=Path, metavar='BAG_OR_RUN_DIR')
    check.add_argument('--config', type=Path, default=None,
                       help="parameter file (default: the run's parameters.yaml, else the "
                            'paper)')
    check.add_argument('--set', dest='overrides', action='append', default=[],
                       metavar='NODE.PARAM=VALUE')
    check.add_argument('--namespace', default='', help='robot namespace of the topics')
    check.set_defaults(handler=handle_replay_check, switching=None)


