# Copyright 2026 twmr developers
# Licensed under the Apache License, Version 2.0 (see LICENSE).
"""A real network partition between the plant and the controller (root only).

Namespace P runs the free-running ``plant_node`` and a recorder (ground_truth, joint_states,
wheel_torques as received in P, /clock); namespace C runs ``path_node``, ``controller_node``
and a recorder (odom, reference, wheel_torques, controller_node/state). One veth pair joins
them (``netns.VethPair``); DDS runs over UDPv4 only, so the veth is the only way across
(checked: no Fast DDS shared memory in any child, traffic on the veth counters, nothing
crosses while the link is down).

Start: C first, then P's recorder, each waited for until idle; the plant last, as it steps
from the moment it exists. The five run real-time (``SCHEDULING``), one partition run at a
time on the machine (``machine_lock``), and a run that the machine stalled anyway (an
odometry timeout besides the cut's) is made again (``RUN_ATTEMPTS``). Once the robot tracks
the path, the plant's veth goes down for
``CUT_S`` seconds (of wall and of sim time) and comes back; the run goes on for at least
``AFTER_S`` seconds of sim time. From the bags, for ``timeout_action`` ``brake`` and ``zero``
(one run each, shared by the tests):

* the plant holds the last command for ``command_timeout_s`` of sim time, then applies its
  timeout action: ``brake`` stops both wheels before the link returns, ``zero`` coasts
  (kinetic energy conserved: the plant is frictionless);
* the controller, with no odometry for ``odom_timeout_s`` of wall time, sends exactly one
  [0.0, 0.0] command, counts one odometry timeout in ~/state, and restarts its integral from
  zero when odometry returns;
* the controller's ``~/active`` goes False at that timeout and True when odometry is back,
  and ``path_node`` holds the reference at rest in between, then goes on from the held pose;
* with ``brake``, the tracking error (ground_truth and reference joined by stamp) is back
  under 1 cm within the bound set by the kinematic controller's slow cross-track mode
  (``recovery_bound_s``), the run going on until it is;
* after the restore, the peak torque stays within 1.1 × the run's own start-up peak (no
  spike beyond the normal transient), and the controller's stamps only move forward.

Times: the recorders stamp each message with the wall time it was taken; the plant's sim time
at a wall instant is read off P's /clock (log time → stamp). The plant steps on a steady timer
at ``real_time_factor`` 1.0, so on a loaded machine sim time may lag; each bound is on the
clock it belongs to (the watchdog's on sim time, the controller's on wall time). The bags are
polled while they grow (``BagTail``) for the waits; they are read whole once closed.
"""
from __future__ import annotations

from contextlib import contextmanager
from dataclasses import dataclass, field
import fcntl
from functools import lru_cache
import io
import json
import math
from pathlib import Path
import struct
import subprocess
import tempfile
import time
from typing import Any, Callable, Dict, Iterator, List, Optional, Sequence, Tuple

from mcap.exceptions import EndOfFile
from mcap.records import Channel, Message, Schema
from mcap.stream_reader import StreamReader
from netns import NamespacedProcess, netns_unavailable, remove_stale, ros_env, Side, VethPair
import numpy as np
import pytest

from twmr_control.core.controller import CONTROLLER_SCHEMA
from twmr_control.core.dynamics import inertia_matrix
from twmr_control.core.parameters import load_parameters
from twmr_control.core.tracking import tracking_error
from twmr_control.ros.controller_node import STATE_FIELDS
from twmr_control.ros.conversions import read_odometry, stamp_to_ns
from twmr_sim.analysis.replay import replay
from twmr_sim.bag.mcap_reader import MCAP_MAGIC
from twmr_sim.bag.message_types import deserialize, normalize_type_name
from twmr_sim.bag.reader import BagReader
from twmr_sim.offline.runner import run_offline, TIMESERIES_COLUMNS
from twmr_sim.offline.scenario import Scenario
from twmr_sim.plant.parameters import PLANT_SCHEMA

TAG = 'part'
PAPER = ['--params-file', 'config/paper.yaml']
# The nodes' own defaults: the test shows what a user gets.
COMMAND_TIMEOUT_S = PLANT_SCHEMA['command_timeout_s'].default   # plant watchdog [s of sim time]
BRAKE_TORQUE_NM = PLANT_SCHEMA['brake_torque_nm'].default
ODOM_TIMEOUT_S = CONTROLLER_SCHEMA['odom_timeout_s'].default  # controller [s of wall time]
CUT_S = 3.0                  # link down at least this long, in wall and in sim time [s]
# Run on this long after the restore [s of sim time]. With zero the robot has coasted metres
# off at ~0.7 m/s, and the paper's unlimited-torque law answers with kN·m: the tests need
# only the controller's first steps from that, not what follows.
AFTER_S = {'brake': 6.0, 'zero': 1.5}
FLUSH_PERIOD_S = 0.2         # recorders: a message is on disk this soon after it is taken
POLL_S = 0.5
IDLE_CPU = 0.2               # share of a core below which a started process counts as idle
IDLE_TIMEOUT_S = 60.0
# Discovery across the veth takes 1 to 4 s (Fast DDS announces every 3 s after its first
# burst); no controller output DISCOVERY_TIMEOUT_S after the plant started is a failure of
# its own (see VethPair.wait_running for the one cause found).
DISCOVERY_TIMEOUT_S = 20.0
# The processes under test run real-time (round robin among themselves), as a robot's
# control processes would: on a shared 2-core machine even at nice −10 they were stalled for
# 0.1 to 0.3 s at a time, and a stalled controller leaves the watchdog holding a command
# meant for one 10 ms period (±15 N·m of sign() chatter, ~90 N·m at start-up) that long.
# The kernel's real-time throttling (95 % of each second) still leaves the rest a share.
SCHEDULING = (('chrt', '--rr', '10'), ('nice', '-n', '-10'))  # the first this machine allows
# Start-up: processes, discovery, the start-up transient, a loaded box: usually 10 to 40 s.
TRACKING_TIMEOUT_S = 180.0
PHASE_TIMEOUT_S = 60.0       # the cut, in sim time, on a loaded box
START_UP_S = 3.0             # the start-up transient: the first seconds of control
# "Tracking": the controller's own |(e1, e2)| below this for TRACKING_HOLD_S of stamps,
# after START_UP_S of control. For brake, under the 1 cm it is to come back to after the
# cut; for zero only the start-up transient need be over (nothing there depends on the
# last millimetres, and a late start leaves a cross-track error that takes ~20 s per e-fold).
TRACKING_M = {'brake': 0.01, 'zero': 0.05}
TRACKING_HOLD_S = 1.0
# A period and a half [s]: the timeout splits a period (its mean torque is reported), and
# the cut instant on sim time is read off /clock as taken by the recorder.
STEP_MARGIN_S = 0.015
# The sim time at a wall instant comes from /clock as P's recorder took it, so it lags by
# the recorder's latency (tens of ms on a loaded machine): margin for "stamped after" [s].
CLOCK_LAG_S = 0.25
# Cruising at v_r = 0.05 m/s the wheels turn at v_r / r ≈ 0.31 rad/s.
MOVING_RAD_S = 0.15
STANDSTILL_RAD_S = 1e-3
# The brake gives at most BRAKE_TORQUE_NM per wheel, so from |η| it takes at least
# μ_max |η| / τ_brake to stop (μ_max the largest eigenvalue of M̄), then its ~8 ms slow mode
# (Plant.brake_gain) to get under STANDSTILL_RAD_S. Bound: twice that, plus 0.1 s.
BRAKE_SETTLE_S = 0.1
# Coasting on τ = 0: V̄ is skew (Eq. 12), so ½ ηᵀ M̄ η is constant but for RK4's error.
ENERGY_TOLERANCE = 0.01
# The controller checks its odometry age every 50 ms on the steady clock; the rest is load.
ZERO_COMMAND_LATE_S = 0.5
# Recovery. Linearised about the path, the kinematic controller (Eq. 18) closes e1 at
# C1 = 10 1/s, while e2 and e3 obey ė2 = v_r e3, ė3 = −C2 v_r e2 − C3 e3: poles
# s² + C3 s + C2 v_r² = 0, i.e. −0.85 1/s and −0.047 1/s for the paper's gains at
# v_r = 0.05 m/s. A cross-track offset left by the cut therefore decays with a time
# constant of ~21 s (``slow_time_constant_s``). After FAST_S the fast modes are gone; from the
# cross-track error e2 then, the error is under TRACKED_M within
# SLOW_MARGIN · τ_slow · ln(e2 / TRACKED_M) + SLOW_GRACE_S, and the run goes on until it is
# (RECOVERY_WALL_TIMEOUT_S of wall time at most).
TRACKED_M = 0.01
FAST_S = 4.0
SLOW_MARGIN = 1.3
SLOW_GRACE_S = 2.0
RECOVERY_WALL_TIMEOUT_S = 240.0
PEAK_FACTOR = 1.1
# A run whose loop the machine stalled (``disturbance``) is made again, up to RUN_ATTEMPTS
# runs in all; the last one stands, and the figures say what happened to the others.
RUN_ATTEMPTS = 3
LOCK_FILE = Path(tempfile.gettempdir()) / 'twmr-network-partition.lock'
LOCK_TIMEOUT_S = 1800.0
RESTART_ROWS = 60            # controller steps after the restore checked for the restart
ACTIONS = ('brake', 'zero')
STATE_INDEX = {name: index for index, name in enumerate(STATE_FIELDS)}
P_TOPICS = ('/ground_truth', '/joint_states', '/wheel_torques', '/clock')
C_TOPICS = ('/odom', '/reference', '/wheel_torques', '/controller_node/state',
            '/controller_node/active')


# --- processes -------------------------------------------------------------------------------

@lru_cache(maxsize=1)
def scheduling() -> Tuple[str, ...]:
    """The first of SCHEDULING that works here (a container may forbid real-time)."""
    for prefix in SCHEDULING:
        try:
            if subprocess.run([*prefix, 'true'], capture_output=True, timeout=10).returncode == 0:
                return prefix
        except (OSError, subprocess.TimeoutExpired):
            continue
    return ()


class Graph:
    """The five processes of the scenario, their two bags, and the tails of those bags."""

    def __init__(self, pair: VethPair, folder: Path, timeout_action: str) -> None:
        self.pair = pair
        self.folder = folder
        self.p_bag = folder / 'bag_p'
        self.c_bag = folder / 'bag_c'
        self.p_tail = BagTail(self.p_bag, ['/clock'])
        self.c_tail = BagTail(self.c_bag, ['/reference', '/controller_node/state'])
        self.timeout_action = timeout_action
        self.processes: List[NamespacedProcess] = []

    def _start(self, name: str, side: Side, args: Sequence[str]) -> NamespacedProcess:
        peer = self.pair.controller if side is self.pair.plant else self.pair.plant
        env = ros_env(side, peer, self.folder / 'log' / name)
        process = NamespacedProcess(name, side, args, env, self.folder, scheduling())
        self.processes.append(process)
        return process

    def _recorder(self, name: str, side: Side, bag: Path,
                  topics: Sequence[str]) -> NamespacedProcess:
        return self._start(name, side, [
            '-m', 'twmr_sim.bag.recorder_node', '--ros-args', '-p', f'output:={bag}',
            '-p', f'topics:=[{", ".join(topics)}]', '-p', f'flush_period:={FLUSH_PERIOD_S}'])

    def start_controller_side(self) -> List[NamespacedProcess]:
        """C: its recorder, path_node and controller_node (idle until odometry comes)."""
        side = self.pair.controller
        # With the paper file a plain -p loses against the node's own section (see
        # test_nodes_by_hand), so every override is node-qualified.
        return [self._recorder('recorder_c', side, self.c_bag, C_TOPICS),
                self._start('path_node', side,
                            ['-m', 'twmr_control.ros.path_node', '--ros-args', *PAPER]),
                self._start('controller_node', side, [
                    '-m', 'twmr_control.ros.controller_node', '--ros-args', *PAPER])]

    def start_plant_recorder(self) -> List[NamespacedProcess]:
        return [self._recorder('recorder_p', self.pair.plant, self.p_bag, P_TOPICS)]

    def start_plant(self) -> List[NamespacedProcess]:
        """P: the plant, free-running: it steps from the moment it exists."""
        return [self._start('plant_node', self.pair.plant, [
            '-m', 'twmr_sim.ros.plant_node', '--ros-args', *PAPER,
            '-p', 'plant_node:lockstep:=false', '-p', 'plant_node:real_time_factor:=1.0',
            '-p', f'plant_node:timeout_action:={self.timeout_action}'])]

    def pids(self) -> Dict[str, int]:
        return {process.name: process.process.pid for process in self.processes}

    def assert_running(self) -> None:
        for process in self.processes:
            assert process.running(), (
                f'{process.name} exited early ({process.process.returncode}):\n'
                f'{process.stderr[-3000:]}')

    def stop(self) -> Dict[str, Optional[int]]:
        """SIGINT to every process (recorders last), then wait for each (kill if need be)."""
        order = sorted(self.processes, key=lambda p: p.name.startswith('recorder'))
        for process in order:
            process.interrupt()
        return {process.name: process.stop() for process in order}

    def wait_for(self, what: str, check: Callable[[], Optional[str]], timeout_s: float) -> None:
        """Poll the bags and ``check`` every POLL_S until ``check`` is done, up to ``timeout_s``.

        ``check`` returns None when done, else what it sees; on timeout this fails naming
        ``what`` and the last thing seen.
        """
        deadline = time.monotonic() + timeout_s
        while True:
            self.p_tail.poll()
            self.c_tail.poll()
            status = check()
            if status is None:
                return
            self.assert_running()
            assert time.monotonic() < deadline, \
                f'{what}: not reached after {timeout_s:g} s ({status})'
            time.sleep(POLL_S)

    def wait_until_idle(self, processes: Sequence[NamespacedProcess]) -> None:
        """Wait until each of ``processes`` has started and uses less than IDLE_CPU of a core.

        Started: past its start-up (imports, node set-up, discovery). The start-up of five
        Python processes on two cores otherwise delays the first control periods by tenths of
        a second.
        """
        previous = {p.name: p.cpu_seconds() for p in processes}
        since = [time.monotonic()]

        def idle() -> Optional[str]:
            now = time.monotonic()
            if now - since[0] < POLL_S / 2:
                return 'measuring'
            busy = {}
            for process in processes:
                used = process.cpu_seconds()
                busy[process.name] = (used - previous[process.name]) / (now - since[0])
                previous[process.name] = used
            since[0] = now
            if all(share < IDLE_CPU for share in busy.values()):
                return None
            return ', '.join(f'{name} {share:.0%} CPU' for name, share in busy.items())

        self.wait_for(f'{", ".join(p.name for p in processes)} idle', idle, IDLE_TIMEOUT_S)


# --- bags ------------------------------------------------------------------------------------

class BagTail:
    """The messages of some topics of a bag still being written, read incrementally.

    The recorder writes whole MCAP chunks (every FLUSH_PERIOD_S); each ``poll`` parses only
    the complete top-level records added since the last one, so polling costs what was
    written since, not the whole file (a full recovery read of a 40 s bag takes ~1 s of
    CPU, which on a 2-core box would stall the very nodes under test).
    """

    _RECORD_HEADER = struct.Struct('<BQ')
    _FOOTER = 0x02

    def __init__(self, bag: Path, topics: Sequence[str]) -> None:
        self.bag = bag
        self.topics = set(topics)
        self.messages: Dict[str, List[Tuple[int, Any]]] = {t: [] for t in topics}
        self._offset = len(MCAP_MAGIC)
        self._channels: Dict[int, Tuple[str, str]] = {}   # id → (topic, type)
        self._schemas: Dict[int, str] = {}                # id → type

    def poll(self) -> None:
        """Read what was added: (log time [ns], message) appended per topic."""
        files = sorted(self.bag.glob('*.mcap'))
        if not files:
            return
        with files[0].open('rb') as stream:  # no splitting: one file
            stream.seek(self._offset)
            data = stream.read()
        end = 0
        while end + self._RECORD_HEADER.size <= len(data):
            opcode, length = self._RECORD_HEADER.unpack_from(data, end)
            if opcode == self._FOOTER or end + self._RECORD_HEADER.size + length > len(data):
                break
            end += self._RECORD_HEADER.size + length
        if end == 0:
            return
        for record in self._records(data[:end]):
            if isinstance(record, Channel):
                schema = self._schemas.get(record.schema_id, '')
                self._channels[record.id] = (record.topic, schema)
            elif isinstance(record, Schema):
                self._schemas[record.id] = normalize_type_name(record.name)
            elif isinstance(record, Message):
                topic, type_name = self._channels.get(record.channel_id, ('', ''))
                if topic in self.topics:
                    self.messages[topic].append(
                        (record.log_time, deserialize(bytes(record.data), type_name)))
        self._offset += end

    @staticmethod
    def _records(data: bytes) -> Iterator[Any]:
        """The records in ``data`` (whole top-level records), chunks opened."""
        reader = StreamReader(io.BytesIO(data), skip_magic=True, record_size_limit=None)
        try:
            yield from reader.records
        except EndOfFile:  # the stream reader's way of saying "no footer yet"
            return

    def states(self) -> np.ndarray:
        """controller_node/state rows so far (STATE_FIELDS columns)."""
        rows = [list(m.data) for _, m in self.messages['/controller_node/state']]
        return np.array(rows).reshape(-1, len(STATE_FIELDS))

    def clock_span_s(self, after_wall_ns: int) -> Optional[Tuple[float, float]]:
        """(first, last) /clock stamp [s] among messages logged after a wall time [ns]."""
        stamps = [stamp_to_ns(m.clock) * 1e-9 for t, m in self.messages['/clock']
                  if t >= after_wall_ns]
        return (stamps[0], stamps[-1]) if stamps else None


Poses = Dict[int, Tuple[float, float, float]]


def poses_by_stamp(entries: List[Tuple[int, Any]]) -> Poses:
    poses = {}
    for _, msg in entries:
        t_ns, x, y, phi, _, _ = read_odometry(msg)
        poses[t_ns] = (x, y, phi)
    return poses


@dataclass
class Recording:
    """Both bags as arrays; wall times [s] relative to ``wall0_ns``, sim times [s]."""

    wall0_ns: int
    clock_wall: np.ndarray        # P /clock: log time
    clock_sim: np.ndarray         #   and stamp
    joints_sim: np.ndarray        # P joint_states: stamp
    wheel_speed: np.ndarray       #   η [rad/s], (n, 2)
    wheel_effort: np.ndarray      #   applied torque [N·m], (n, 2)
    truth: Poses                  # P ground_truth by stamp [ns]
    p_torque_wall: np.ndarray     # P wheel_torques (as received in P): log time
    p_torque: np.ndarray          #   [τ_r, τ_l] [N·m], (n, 2)
    reference: Poses              # C reference by stamp [ns]
    reference_wall: np.ndarray    # C reference: log time
    reference_rows: np.ndarray    #   and (x, y, φ, v, ω), (n, 5)
    active_wall: np.ndarray       # C controller_node/active: log time
    active: np.ndarray            #   and the value
    odom_wall: np.ndarray         # C odom: log time
    odom_sim: np.ndarray          #   and stamp
    c_torque_wall: np.ndarray     # C wheel_torques: log time
    c_torque: np.ndarray          #   [τ_r, τ_l] [N·m], (n, 2)
    state_wall: np.ndarray        # C controller_node/state: log time
    state: np.ndarray             #   rows of STATE_FIELDS

    @classmethod
    def load(cls, p_bag: Path, c_bag: Path, wall0_ns: int) -> 'Recording':
        topics: Dict[str, List[Tuple[int, Any]]] = {}
        for bag, names in ((p_bag, P_TOPICS), (c_bag, C_TOPICS)):
            side = 'p' if bag == p_bag else 'c'
            for name in names:
                topics[side + name] = []
            for message, msg in BagReader(bag).deserialized(names):
                topics[side + message.topic].append((message.log_time_ns, msg))

        def wall(key: str) -> np.ndarray:
            return np.array([(t - wall0_ns) * 1e-9 for t, _ in topics[key]])

        def pairs(key: str, values: Callable[[Any], Sequence[float]]) -> np.ndarray:
            return np.array([list(values(m)) for _, m in topics[key]]).reshape(-1, 2)

        return cls(
            wall0_ns=wall0_ns,
            clock_wall=wall('p/clock'),
            clock_sim=np.array([stamp_to_ns(m.clock) * 1e-9 for _, m in topics['p/clock']]),
            joints_sim=np.array([stamp_to_ns(m.header.stamp) * 1e-9
                                 for _, m in topics['p/joint_states']]),
            wheel_speed=pairs('p/joint_states', lambda m: m.velocity),
            wheel_effort=pairs('p/joint_states', lambda m: m.effort),
            truth=poses_by_stamp(topics['p/ground_truth']),
            p_torque_wall=wall('p/wheel_torques'),
            p_torque=pairs('p/wheel_torques', lambda m: m.data),
            reference=poses_by_stamp(topics['c/reference']),
            reference_wall=wall('c/reference'),
            reference_rows=np.array([read_odometry(m)[1:] for _, m in topics['c/reference']]
                                    ).reshape(-1, 5),
            active_wall=wall('c/controller_node/active'),
            active=np.array([m.data for _, m in topics['c/controller_node/active']], dtype=bool),
            odom_wall=wall('c/odom'),
            odom_sim=np.array([stamp_to_ns(m.header.stamp) * 1e-9 for _, m in topics['c/odom']]),
            c_torque_wall=wall('c/wheel_torques'),
            c_torque=pairs('c/wheel_torques', lambda m: m.data),
            state_wall=wall('c/controller_node/state'),
            state=np.array([list(m.data) for _, m in topics['c/controller_node/state']]
                           ).reshape(-1, len(STATE_FIELDS)),
        )

    def sim_at(self, wall_s: float) -> float:
        """The plant's sim time [s] at a wall instant (relative to wall0_ns), from /clock."""
        return float(np.interp(wall_s, self.clock_wall, self.clock_sim))

    def tracking_errors(self) -> Tuple[np.ndarray, np.ndarray]:
        """Stamps [s] with both truth and reference, and |(e1, e2)| [m] there (Eq. 13)."""
        stamps = sorted(set(self.truth) & set(self.reference))
        errors = [math.hypot(*tracking_error(*self.truth[s], *self.reference[s])[:2])
                  for s in stamps]
        return np.array(stamps) * 1e-9, np.array(errors)


# --- the scenario ----------------------------------------------------------------------------

@dataclass
class Partition:
    """One run: its recording, the cut and restore instants, measured figures."""

    timeout_action: str
    folder: Path
    rec: Recording
    facts: Dict[str, Any]
    cut_wall: float
    restore_wall: float
    cut_sim: float
    restore_sim: float
    figures: Dict[str, Any] = field(default_factory=dict)

    def note(self, **figures: Any) -> None:
        """Keep measured figures (also written to figures.json in the run's folder)."""
        self.figures.update(figures)
        (self.folder / 'figures.json').write_text(
            json.dumps(self.figures, indent=1, default=float))


def slow_time_constant_s() -> float:
    """τ of the slow cross-track mode of Eq. 18 linearised on a straight path [s]."""
    scenario = Scenario.load()
    gains, v_r = scenario.controller.gains, scenario.trajectory.speed
    stiffness = gains.C2 * v_r ** 2
    # s² + C3 s + C2 v_r² = 0; the root nearer zero (both real for the paper's gains)
    slow_pole = (gains.C3 - math.sqrt(max(gains.C3 ** 2 - 4.0 * stiffness, 0.0))) / 2.0
    return 1.0 / slow_pole


def recovery_bound_s(cross_track_m: float) -> float:
    """Time after the restore [s] by which the error is under TRACKED_M (module constants).

    ``cross_track_m`` is the largest |e2| [m] seen in the second after FAST_S.
    """
    e_folds = math.log(max(cross_track_m / TRACKED_M, 1.0))
    return FAST_S + SLOW_MARGIN * slow_time_constant_s() * e_folds + SLOW_GRACE_S


def run_partition(pair: VethPair, folder: Path, timeout_action: str) -> Partition:
    """Start the graph, wait for tracking, cut, restore, run on, stop; load the bags.

    After the restore it runs AFTER_S[action] of sim time, and with ``brake`` on until the
    controller's own error has been under TRACKED_M for TRACKING_HOLD_S, or until
    ``recovery_bound_s`` (plus a second) has passed.
    """
    graph = Graph(pair, folder, timeout_action)
    facts: Dict[str, Any] = {}
    wall0_ns = time.time_ns()
    try:
        controller_side = graph.start_controller_side()
        # The latched reference in C's bag: recorder_c and path_node are up and matched.
        graph.wait_for('reference in C\'s bag', lambda: None if graph.c_tail.messages[
            '/reference'] else 'no reference recorded yet', IDLE_TIMEOUT_S)
        graph.wait_until_idle(controller_side)
        graph.wait_until_idle(graph.start_plant_recorder())
        graph.start_plant()
        try:
            graph.wait_for('the first controller output', lambda: None if len(
                graph.c_tail.states()) else 'none yet', DISCOVERY_TIMEOUT_S)
        except AssertionError as exc:
            (folder / 'sockets.txt').write_text(
                f'{graph.pids()}\n{pair.plant.sockets()}\n{pair.controller.sockets()}')
            raise DiscoveryFailure(f'{exc}; veth rx/tx bytes P {pair.plant.counters()}, '
                                   f'C {pair.controller.counters()}; sockets in '
                                   f'{folder / "sockets.txt"}') from None

        def tracking() -> Optional[str]:
            states = graph.c_tail.states()
            if len(states) == 0:
                return 'no controller output yet'
            t = states[:, STATE_INDEX['t']]
            error = np.hypot(states[:, STATE_INDEX['e1']], states[:, STATE_INDEX['e2']])
            recent = error[t >= t[-1] - TRACKING_HOLD_S].max()
            if t[-1] - t[0] >= START_UP_S and recent < TRACKING_M[timeout_action]:
                return None
            return (f'controller output from t = {t[0]:.2f} to {t[-1]:.2f} s, error up to '
                    f'{recent * 1e3:.1f} mm in the last {TRACKING_HOLD_S:g} s')

        graph.wait_for('tracking', tracking, TRACKING_TIMEOUT_S)
        facts['tracking_after_wall_s'] = (time.time_ns() - wall0_ns) * 1e-9
        facts['shared_memory'] = {p.name: p.shared_memory_files() for p in graph.processes}
        facts['veth_before_cut'] = {'plant': pair.plant.counters(),
                                    'controller': pair.controller.counters()}

        pair.cut()
        cut_ns = time.time_ns()  # the link is down from here on

        def cut_long_enough() -> Optional[str]:
            span = graph.p_tail.clock_span_s(cut_ns)
            waited = (time.time_ns() - cut_ns) * 1e-9
            simulated = 0.0 if span is None else span[1] - span[0]
            if waited >= CUT_S and simulated >= CUT_S:
                return None
            return f'{waited:.2f} s of wall time, {simulated:.2f} s of sim time in P'

        graph.wait_for('the cut', cut_long_enough, PHASE_TIMEOUT_S)
        restore_ns = time.time_ns()
        pair.restore()
        restore_sim: List[float] = []

        def ran_on() -> Optional[str]:
            if not restore_sim:
                span = graph.p_tail.clock_span_s(restore_ns)
                if span is None:
                    return 'no /clock in P after the restore yet'
                restore_sim.append(span[0])
            start = restore_sim[0]
            states = graph.c_tail.states()
            t = states[:, STATE_INDEX['t']] if len(states) else np.zeros(0)
            last = t[-1] if len(t) else -math.inf
            seen = f'controller output up to t = {last:.2f} s, link back at t = {start:.2f} s'
            if last < start + AFTER_S[timeout_action]:
                return seen
            if timeout_action != 'brake':
                return None
            first_slow = (t >= start + FAST_S) & (t <= start + FAST_S + 1.0)
            bound = recovery_bound_s(np.abs(states[first_slow, STATE_INDEX['e2']]).max())
            error = np.hypot(states[:, STATE_INDEX['e1']], states[:, STATE_INDEX['e2']])
            recent = error[t >= last - TRACKING_HOLD_S].max()
            if recent < TRACKED_M or last >= start + bound + 1.0:
                return None
            return f'{seen}, error {recent * 1e3:.1f} mm (bound {bound:.1f} s after it)'

        graph.wait_for('the run after the restore', ran_on, RECOVERY_WALL_TIMEOUT_S)
    finally:
        codes = graph.stop()
    assert codes == {p.name: 0 for p in graph.processes}, \
        {p.name: (codes[p.name], p.stderr[-2000:]) for p in graph.processes if codes[p.name]}
    for process in graph.processes:
        assert 'Traceback' not in process.stderr, f'{process.name}:\n{process.stderr}'
    facts['stderr'] = {p.name: p.stderr for p in graph.processes}
    rec = Recording.load(graph.p_bag, graph.c_bag, wall0_ns)
    cut_wall, restore_wall = (cut_ns - wall0_ns) * 1e-9, (restore_ns - wall0_ns) * 1e-9
    run = Partition(timeout_action, folder, rec, facts, cut_wall, restore_wall,
                    rec.sim_at(cut_wall), rec.sim_at(restore_wall))
    run.note(timeout_action=timeout_action,
             tracking_after_wall_s=facts['tracking_after_wall_s'],
             first_state_sim_s=float(rec.state[0, STATE_INDEX['t']]),
             cut_sim_s=run.cut_sim, cut_in_wall_s=restore_wall - cut_wall,
             cut_in_sim_s=run.restore_sim - run.cut_sim,
             run_after_restore_sim_s=float(rec.state[-1, STATE_INDEX['t']]) - run.restore_sim)
    return run


class DiscoveryFailure(AssertionError):
    """The controller never got odometry: P and C did not discover each other."""


@pytest.fixture(scope='module')
def partition_runs(tmp_path_factory) -> Iterator[Callable[[str], Partition]]:
    """``partition_runs(action)``: the run with that timeout action, shared by the tests.

    Each run is made on first use in namespaces of its own (removed right after it, also on
    failure). Skips only when network namespaces cannot be made here.
    """
    reason = netns_unavailable(TAG)
    if reason is not None:
        pytest.skip(f'network namespaces cannot be created here: {reason}')
    remove_stale(TAG)
    done: Dict[str, Any] = {}

    def attempt(action: str) -> Partition:
        pair = VethPair.create(TAG)
        try:
            return run_partition(pair, tmp_path_factory.mktemp(f'partition-{action}'), action)
        finally:
            pair.remove()
            assert not pair.leftovers(), f'namespaces left behind: {pair.leftovers()}'

    def partition(action: str) -> Partition:
        if action not in done:
            disturbed: List[str] = []
            try:
                while True:
                    run = attempt(action)
                    why = disturbance(run)
                    if why is None or len(disturbed) + 1 >= RUN_ATTEMPTS:
                        run.note(disturbed_runs=disturbed, disturbance=why)
                        done[action] = run
                        break
                    disturbed.append(why)
            except Exception as exc:  # one failed run fails each of its tests
                done[action] = exc
        result = done[action]
        if isinstance(result, Exception):
            raise result
        return result

    with machine_lock(LOCK_TIMEOUT_S):
        yield partition
    for action, run in done.items():
        if isinstance(run, Partition):
            print(f'\n{action}: {json.dumps(run.figures, default=float)}')


def disturbance(run: Partition) -> Optional[str]:
    """Why a run does not show the partition alone (None: it does).

    An odometry timeout other than the cut's means the machine stalled the loop for more than
    odom_timeout_s (with the watchdog holding a command meant for one period all that while).
    """
    timeouts = run.rec.state[:, STATE_INDEX['odom_timeouts']]
    before = timeouts[run.rec.state_wall < run.cut_wall]
    extra = (timeouts[-1] - 1.0) if len(timeouts) else 0.0
    if extra > 0:
        where = 'before the cut' if len(before) and before[-1] > 0 else 'after the restore'
        return f'{extra:g} odometry timeout(s) besides the cut, {where} (machine load)'
    return None


@contextmanager
def machine_lock(timeout_s: float) -> Iterator[None]:
    """Hold LOCK_FILE: one partition run at a time on this machine.

    Each is five 100 Hz processes; two at once on two cores stall each other's loops.
    """
    with open(LOCK_FILE, 'w') as handle:
        deadline = time.monotonic() + timeout_s
        while True:
            try:
                fcntl.flock(handle, fcntl.LOCK_EX | fcntl.LOCK_NB)
                break
            except OSError:
                assert time.monotonic() < deadline, \
                    f'another partition test held {LOCK_FILE} for {timeout_s:g} s'
                time.sleep(1.0)
        try:
            yield
        finally:
            fcntl.flock(handle, fcntl.LOCK_UN)


@pytest.fixture(scope='module')
def paper_start_up_peak_nm() -> float:
    """Max |τ| of the paper run's start-up (offline, same step functions) [N·m]."""
    result = run_offline(Scenario.load(duration_s=3.0))
    columns = [TIMESERIES_COLUMNS.index('tau_r'), TIMESERIES_COLUMNS.index('tau_l')]
    return float(np.abs(result.timeseries[:, columns]).max())


def first_index(condition: np.ndarray) -> Optional[int]:
    hits = np.flatnonzero(condition)
    return int(hits[0]) if len(hits) else None


# --- the tests -------------------------------------------------------------------------------

@pytest.mark.parametrize('action', ACTIONS)
def test_dds_crosses_only_the_veth(partition_runs, action):
    """UDPv4 only: the veth carries the traffic, and nothing crosses while it is down.

    No child maps Fast DDS shared memory.

    "Nothing crosses" is read off the content, not off arrival times (a recorder may take a
    message late on a loaded machine): C took no odometry stamped after the link went down
    before it came back, and every command P took before the restore is one C had sent
    before the cut (so not the zero-torque command sent during it).
    """
    run = partition_runs(action)
    rec = run.rec
    assert run.facts['shared_memory'] == {name: [] for name in run.facts['shared_memory']}, \
        f'Fast DDS shared memory in use (FASTDDS_BUILTIN_TRANSPORTS not honoured?): ' \
        f'{run.facts["shared_memory"]}'
    for side, (rx, tx) in run.facts['veth_before_cut'].items():
        assert rx > 100_000 and tx > 100_000, f'{side} veth: rx {rx} B, tx {tx} B'
    before_restore = rec.odom_wall < run.restore_wall
    leaked = before_restore & (rec.odom_sim > run.cut_sim + CLOCK_LAG_S)
    assert not leaked.any(), (f'{leaked.sum()} odometry messages stamped after the cut '
                              f'(t = {run.cut_sim:.3f} s) reached C before the restore')
    zero = np.flatnonzero(np.all(rec.c_torque == 0.0, axis=1)
                          & (rec.c_torque_wall > run.cut_wall))
    assert len(zero), 'no zero-torque command from the controller after the cut'
    sent_before_cut = {tuple(command) for command in rec.c_torque[:zero[0]]}
    taken = [tuple(command) for command in rec.p_torque[rec.p_torque_wall < run.restore_wall]]
    crossed = [command for command in taken if command not in sent_before_cut]
    assert not crossed, (f'P took {len(crossed)} commands before the restore that C sent '
                         f'during the cut, the first {crossed[0]}' if crossed else '')
    run.note(veth_before_cut=run.facts['veth_before_cut'])


@pytest.mark.parametrize('action', ACTIONS)
def test_plant_holds_the_last_command_then_applies_the_timeout_action(partition_runs, action):
    run = partition_runs(action)
    rec = run.rec
    last = int(np.flatnonzero(rec.p_torque_wall < run.restore_wall)[-1])
    held_command = rec.p_torque[last]
    # joint_states' effort at t_k is the torque applied over (t_k−1, t_k]: the last command
    # shows from one period after it arrived (the watchdog stamps it t_k−1) for as long as
    # it is held. The last run of samples with exactly that effort:
    period = Scenario.load().control_period_ns * 1e-9
    window = (rec.joints_sim >= run.cut_sim - 1.0) & (rec.joints_sim <= run.restore_sim)
    same = np.flatnonzero(window & np.all(rec.wheel_effort == held_command, axis=1))
    assert len(same), f'the last command {held_command} was never applied'
    first = len(same) - 1
    while first > 0 and same[first - 1] == same[first] - 1:
        first -= 1
    commanded_sim = rec.joints_sim[same[first]] - period
    held_until_sim = rec.joints_sim[same[-1]]
    timeout_sim = commanded_sim + COMMAND_TIMEOUT_S
    cut = (rec.joints_sim >= run.cut_sim) & (rec.joints_sim <= run.restore_sim)
    speed = np.abs(rec.wheel_speed)
    # cruising before the cut (the mean: sign() chatter swings η by ±0.15 rad/s a period)
    cruise = np.abs(rec.wheel_speed[(rec.joints_sim > commanded_sim - 0.5)
                                    & (rec.joints_sim <= commanded_sim)].mean(axis=0))
    assert cruise.min() > MOVING_RAD_S, f'not moving before the cut: mean η = {cruise}'
    # held: exactly the last command, for command_timeout_s, not a period less or more
    assert abs(held_until_sim - timeout_sim) <= STEP_MARGIN_S, (
        f'the last command (t = {commanded_sim:.2f} s) was held until '
        f't = {held_until_sim:.2f} s, not for command_timeout_s = {COMMAND_TIMEOUT_S} s')
    after = cut & (rec.joints_sim > timeout_sim + STEP_MARGIN_S)
    at_timeout = first_index(after)
    assert at_timeout is not None, 'the command never timed out during the cut'
    timeout_speed = speed[at_timeout].max()
    run.note(held_command_nm=held_command.tolist(), speed_before_cut_rad_s=cruise.tolist(),
             speed_at_timeout_rad_s=timeout_speed)

    if action == 'brake':
        effort = np.abs(rec.wheel_effort[after]).max()
        assert effort <= BRAKE_TORQUE_NM + 1e-9, f'brake torque {effort:.2f} N·m'
        still = first_index(cut & (speed.max(axis=1) < STANDSTILL_RAD_S))
        assert still is not None, (
            f'the wheels did not stop before the link returned: max |η| stayed ≥ '
            f'{speed[cut].max(axis=1).min():.4f} rad/s')
        stopped_sim = rec.joints_sim[still]
        assert speed[cut & (rec.joints_sim >= stopped_sim)].max() < STANDSTILL_RAD_S, \
            'the wheels moved again before the link returned'
        mu_max = np.linalg.eigvalsh(inertia_matrix(Scenario.load().plant.robot)).max()
        bound = 2.0 * mu_max * timeout_speed / BRAKE_TORQUE_NM + BRAKE_SETTLE_S
        run.note(standstill_after_cut_s=stopped_sim - run.cut_sim,
                 standstill_after_timeout_s=stopped_sim - timeout_sim,
                 standstill_bound_s=bound)
        assert timeout_sim - STEP_MARGIN_S <= stopped_sim <= timeout_sim + bound, (
            f'standstill at t = {stopped_sim:.3f} s; the command timed out at '
            f't = {timeout_sim:.3f} s (bound {bound:.3f} s)')
    else:
        assert np.all(rec.wheel_effort[after] == 0.0), 'the zero action applied a torque'
        inertia = inertia_matrix(Scenario.load().plant.robot)
        eta = rec.wheel_speed[after]
        energy = 0.5 * np.einsum('ni,ij,nj->n', eta, inertia, eta)
        run.note(coast_energy_j=[float(energy.min()), float(energy.max())],
                 coast_speed_at_restore_rad_s=speed[after][-1].tolist())
        assert energy.min() > 0.0 and speed[after][-1].max() > MOVING_RAD_S, \
            'not coasting: the wheels stopped'
        assert energy.max() - energy.min() <= ENERGY_TOLERANCE * energy.max(), \
            f'kinetic energy not conserved while coasting: {energy.min()}..{energy.max()} J'


@pytest.mark.parametrize('action', ACTIONS)
def test_controller_sends_one_zero_command_after_its_odometry_timeout(partition_runs, action):
    run = partition_runs(action)
    rec = run.rec
    in_cut = (rec.c_torque_wall > run.cut_wall) & (rec.c_torque_wall < run.restore_wall)
    zero = in_cut & np.all(rec.c_torque == 0.0, axis=1)
    assert zero.sum() == 1, f'{zero.sum()} zero-torque commands during the cut (expected 1)'
    zero_wall = rec.c_torque_wall[zero][0]
    later = in_cut & (rec.c_torque_wall > zero_wall)
    assert not later.any(), f'{later.sum()} commands after the zero command during the cut'
    silence = zero_wall - rec.odom_wall[rec.odom_wall < zero_wall].max()
    run.note(zero_command_after_last_odometry_s=silence)
    assert ODOM_TIMEOUT_S <= silence <= ODOM_TIMEOUT_S + ZERO_COMMAND_LATE_S, \
        f'zero command {silence:.3f} s after the last odometry (timeout {ODOM_TIMEOUT_S} s)'

    timeouts = rec.state[:, STATE_INDEX['odom_timeouts']]
    before = timeouts[rec.state_wall < run.cut_wall]
    after = timeouts[rec.state_wall > run.restore_wall]
    assert len(before) and len(after), 'no controller state before the cut or after it'
    run.note(odom_timeouts_before_after=[before[-1], after[0]])
    assert after[0] >= 1 and after[0] == before[-1] + 1, \
        f'odom_timeouts {before[-1]:g} before the cut, {after[0]:g} after it (expected +1)'


@pytest.mark.parametrize('action', ACTIONS)
def test_controller_restarts_its_integral_from_zero_when_odometry_returns(partition_runs,
                                                                          action):
    """The integral of S (Eq. 21) restarts at the first odometry after the restore.

    S = e_v + K_v ∫ e_v with the integral a left sum over the stamps, read off the
    controller's own ~/state.
    """
    run = partition_runs(action)
    rec = run.rec
    kv = np.array(Scenario.load().controller.gains.K_v)
    e_v = rec.state[:, [STATE_INDEX['e_v1'], STATE_INDEX['e_v2']]]
    s = rec.state[:, [STATE_INDEX['s1'], STATE_INDEX['s2']]]
    t = rec.state[:, STATE_INDEX['t']]
    integral_term = s - e_v
    before = rec.state_wall < run.cut_wall
    assert np.abs(integral_term[before][-1]).max() > 1e-6, 'no integral to restart'
    after = np.flatnonzero(rec.state_wall > run.restore_wall)
    assert len(after), 'no controller state after the restore'
    first = after[0]
    np.testing.assert_array_equal(integral_term[first], 0.0,
                                  err_msg='the integral did not restart from zero')
    # then I_k = I_k−1 + e_v,k−1 (t_k − t_k−1) over the next RESTART_ROWS steps, for each
    # pair of rows one control period apart (rows are missing where the controller skipped
    # an odometry message, lost or replaced while it waited, or the recorder missed one)
    window = after[:RESTART_ROWS]
    assert np.all(np.diff(t[after]) > 0), 'the controller stepped back in time'
    period = Scenario.load().control_period_ns * 1e-9
    pairs = [(i, j) for i, j in zip(window[:-1], window[1:])
             if abs(t[j] - t[i] - period) < 1e-6]
    assert len(pairs) >= len(window) // 3, (
        f'only {len(pairs)} of the first {len(window)} state rows after the restore are one '
        f'control period apart')
    for i, j in pairs:
        np.testing.assert_allclose(
            integral_term[j] - integral_term[i], kv * e_v[i] * (t[j] - t[i]),
            rtol=1e-6, atol=1e-12, err_msg=f'integral step at t = {t[j]:.2f} s')
    torque = np.abs(rec.c_torque).max(axis=1)
    run.note(integral_before_cut=integral_term[before][-1].tolist(),
             restore_peak_nm=float(torque[rec.c_torque_wall > run.restore_wall].max()))


@pytest.mark.parametrize('action', ACTIONS)
def test_reference_waits_while_the_controller_has_no_odometry(partition_runs, action):
    """~/active is False at the odometry timeout, True after the restore; the reference waits.

    In between, every reference C published is the same pose at rest, and the first moving one
    after it is within a few periods of travel from that pose (it went on from there, not from
    where a running trajectory would be, v_r × the outage further on).
    """
    run = partition_runs(action)
    rec = run.rec
    changes = [(float(w), bool(a)) for w, a in zip(rec.active_wall, rec.active)]
    assert [a for _, a in changes] == [True, False, True], f'~/active: {changes}'
    inactive_wall, active_again_wall = changes[1][0], changes[2][0]
    assert run.cut_wall < inactive_wall < run.restore_wall < active_again_wall
    rows, wall = rec.reference_rows, rec.reference_wall
    held = rows[(wall > inactive_wall + CLOCK_LAG_S) & (wall < active_again_wall)]
    assert len(held), 'no reference published while the trajectory was held'
    assert np.all(held == held[0]) and np.all(held[:, 3:] == 0.0), \
        'the reference moved while the controller had no odometry'
    after = np.flatnonzero((wall > active_again_wall) & (rows[:, 3] > 0.0))
    assert len(after), 'the reference never moved again'
    jump = float(np.hypot(*(rows[after[0], :2] - held[0, :2])))
    speed = Scenario.load().trajectory.speed
    period = Scenario.load().control_period_ns * 1e-9
    run.note(reference_held_s=active_again_wall - inactive_wall, reference_resume_jump_m=jump)
    assert jump <= speed * 10 * period, \
        f'the reference resumed {jump * 1e3:.1f} mm from where it was held'


@pytest.mark.parametrize('action', ACTIONS)
def test_replay_reproduces_every_torque_across_the_outage(partition_runs, action):
    """C's bag through ``twmr replay-check``'s replay gives the torques the controller computed.

    From the recorded odometry, bit for bit, across the outage, the integral's restart and the
    steps on a held or carried reference; at least every step from the restart on (the
    recorder may have joined the odometry stream after the controller's first steps).
    """
    run = partition_runs(action)
    replayed = list(replay(run.folder / 'bag_c', load_parameters()))
    differ = [(t_ns, ours, theirs) for t_ns, ours, theirs in replayed if ours != theirs]
    assert not differ, f'{len(differ)} of {len(replayed)} torques differ, the first {differ[0]}'
    t = run.rec.state[:, STATE_INDEX['t']]
    restarted = {round(stamp * 1e9) for stamp in t[run.rec.state_wall > run.restore_wall]}
    missing = sorted(restarted - {t_ns for t_ns, _, _ in replayed})
    run.note(replayed_steps=len(replayed), computed_steps=len(t))
    assert not missing, (f'{len(missing)} steps after the restore not replayed, the first at '
                         f't = {missing[0] * 1e-9:.2f} s')


def test_tracking_error_recovers_after_the_restore(partition_runs):
    """With ``brake``: back under 1 cm within the bound of the kinematic loop's slow mode."""
    run = partition_runs('brake')
    rec = run.rec
    stamps, errors = rec.tracking_errors()
    since = stamps >= run.restore_sim
    assert since.any() and stamps[since][-1] >= run.restore_sim + AFTER_S['brake'] - 0.5, \
        'ground_truth and reference stop short of the end of the run'
    worst = float(errors[since].max())
    t = rec.state[:, STATE_INDEX['t']]
    first_slow = (t >= run.restore_sim + FAST_S) & (t <= run.restore_sim + FAST_S + 1.0)
    cross_track = float(np.abs(rec.state[first_slow, STATE_INDEX['e2']]).max())
    bound = recovery_bound_s(cross_track)
    bad = np.flatnonzero(since & (errors >= TRACKED_M))
    recovered = stamps[bad[-1] + 1] if len(bad) and bad[-1] + 1 < len(stamps) else (
        math.inf if len(bad) else run.restore_sim)
    run.note(error_after_restore_max_m=worst, cross_track_after_fast_m=cross_track,
             recovery_s=recovered - run.restore_sim, recovery_bound_s=bound,
             slow_time_constant_s=slow_time_constant_s())
    assert recovered - run.restore_sim <= bound, (
        f'tracking error under {TRACKED_M * 1e3:g} mm for good only '
        f'{recovered - run.restore_sim:.2f} s after the restore (bound {bound:.1f} s for '
        f'{cross_track * 1e3:.1f} mm cross-track error at {FAST_S:g} s); now '
        f'{errors[-1] * 1e3:.1f} mm')


def test_torque_after_the_restore_stays_within_the_start_up_transient(partition_runs,
                                                                     paper_start_up_peak_nm):
    """The peak |τ| after the restore is within PEAK_FACTOR of the run's own start-up peak.

    The start-up peak is the paper's ~92 N·m when the controller's first step is at t = 0.

    What makes it so, each found by this test: the controller reads odometry and a
    free-running plant reads commands best effort (``twmr_control.ros.node.CONTROL_QOS``).
    Reliable readers first delivered a second of stale odometry of the braked robot in one burst
    and held the first commands back behind the lost zero command until Fast DDS's next
    heartbeat (0.29 s): the controller integrated on a loop that was not closed and asked
    for 1.4 to 3.5 × the start-up torque. The watchdog holds a command 0.1 s, not 0.5 s (a
    held sign()-switching command had moved the robot up to 0.15 m). And the trajectory
    waits while the loop is broken (``TrajectoryClock``): run on, it was v_r × 3 s = 0.15 m
    ahead at the restore, which the paper's law answers with about the start-up peak,
    growing with the length of the outage.
    """
    run = partition_runs('brake')
    rec = run.rec
    torque = np.abs(rec.c_torque).max(axis=1)
    t = rec.state[:, STATE_INDEX['t']]
    # the recorder caught the controller's very first step iff that step's integral is 0;
    # if it joined later, the paper's start-up (same step functions, offline) stands in
    first_step = np.array_equal(rec.state[0, [STATE_INDEX['s1'], STATE_INDEX['s2']]],
                                rec.state[0, [STATE_INDEX['e_v1'], STATE_INDEX['e_v2']]])
    start_up = (rec.c_torque_wall < run.cut_wall) & (
        rec.c_torque_wall <= rec.state_wall[0] + START_UP_S)
    start_up_peak = float(torque[start_up].max()) if first_step else paper_start_up_peak_nm
    tracking = (rec.c_torque_wall < run.cut_wall) & ~start_up
    restore_peak = float(torque[rec.c_torque_wall > run.restore_wall].max())
    first = np.flatnonzero(rec.state_wall > run.restore_wall)[0]
    error_at_restore = rec.state[first, [STATE_INDEX['e1'], STATE_INDEX['e2'],
                                         STATE_INDEX['e3']]]
    run.note(start_up_at_sim_s=float(t[0]), start_up_peak_nm=start_up_peak,
             start_up_source='this run' if first_step else 'paper run (offline)',
             tracking_peak_nm=float(torque[tracking].max()), restore_peak_nm=restore_peak,
             restore_over_start_up=restore_peak / start_up_peak,
             paper_start_up_peak_nm=paper_start_up_peak_nm,
             error_at_restore_e1_e2_e3=error_at_restore.tolist())
    assert restore_peak <= PEAK_FACTOR * start_up_peak, (
        f'peak torque after the restore {restore_peak:.1f} N·m > {PEAK_FACTOR:g} × the '
        f'start-up peak {start_up_peak:.1f} N·m (paper {paper_start_up_peak_nm:.1f}); error '
        f'at the restore (e1, e2, e3) = {error_at_restore.round(4).tolist()}')
