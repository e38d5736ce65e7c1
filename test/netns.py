# Copyright 2026 twmr developers
# Licensed under the Apache License, Version 2.0 (see LICENSE).
"""Two network namespaces joined by a veth pair, and ROS processes started inside them.

For network-fault tests (root only). Everything made here is named after the test
process's pid and is removed by ``VethPair.remove`` — call it from a ``finally`` or a
fixture teardown. The pair is a /30 in 10.213.0.0/16 with no route out of it: DDS traffic
stays on the veth (and each namespace's own ``lo``).

    pair = VethPair.create('part')            # namespaces twpart<pid>p / twpart<pid>c
    try:
        child = NamespacedProcess('plant', pair.plant, ['-m', 'twmr_sim.ros.plant_node'],
                                  ros_env(pair.plant, pair.controller, log_dir), folder)
        ...
        pair.cut()                            # plant's veth down: both directions lost
        pair.restore()
    finally:
        child.stop()
        pair.remove()
"""
from __future__ import annotations

from dataclasses import dataclass
import json
import os
from pathlib import Path
import re
import signal
import subprocess
import sys
import time
from typing import Dict, List, Optional, Sequence, Tuple

PROJECT_ROOT = Path(__file__).resolve().parents[1]
IP_TIMEOUT_S = 10.0
RUNNING_TIMEOUT_S = 10.0
STOP_TIMEOUT_S = 20.0
# Shared-memory files of Fast DDS (SHM transport, its port locks, data sharing): a process
# with any of these mapped or open could bypass the veth.
FASTDDS_SHM = re.compile(r'/dev/shm/(fastrtps_|fast_datasharing|fastdds_)')
# Profile files could re-enable SHM whatever FASTDDS_BUILTIN_TRANSPORTS says.
_PROFILE_VARIABLES = ('FASTRTPS_DEFAULT_PROFILES_FILE', 'FASTDDS_DEFAULT_PROFILES_FILE',
                      'RMW_FASTRTPS_USE_QOS_FROM_XML', 'ROS_LOCALHOST_ONLY')


class NetnsError(RuntimeError):
    """An ``ip`` command failed; the message holds the command and its stderr."""


def ip(*args: str, check: bool = True) -> str:
    """Run ``ip ARGS``; returns stdout. Raises NetnsError (with stderr) when it fails."""
    command = ['ip', *args]
    try:
        done = subprocess.run(command, capture_output=True, text=True, timeout=IP_TIMEOUT_S)
    except (OSError, subprocess.TimeoutExpired) as exc:
        raise NetnsError(f'{" ".join(command)}: {exc}') from None
    if check and done.returncode != 0:
        raise NetnsError(f'{" ".join(command)} exited with {done.returncode}: '
                         f'{done.stderr.strip()}')
    return done.stdout


def namespaces() -> List[str]:
    """Names of the network namespaces that exist now."""
    return [line.split()[0] for line in ip('netns', 'list').splitlines() if line.strip()]


def netns_unavailable(tag: str) -> Optional[str]:
    """Why network namespaces cannot be made here (None: they can).

    Probes with a throw-away namespace named after ``tag`` and the pid.
    """
    probe = f'tw{tag}{os.getpid()}x'
    try:
        ip('netns', 'add', probe)
    except NetnsError as exc:
        return str(exc)
    _delete_namespace(probe)
    return None


def _delete_namespace(name: str) -> None:
    try:
        ip('netns', 'del', name, check=False)
    except NetnsError:
        pass  # ``ip`` itself failed: nothing more to do here


@dataclass(frozen=True)
class Side:
    """One end of the pair: namespace, veth inside it, its IPv4 address (/30)."""

    namespace: str
    veth: str
    address: str

    def sockets(self) -> str:
        """``ss -uanp`` inside the namespace: the UDP sockets and who holds them."""
        done = subprocess.run(['ip', 'netns', 'exec', self.namespace, 'ss', '-uanp'],
                              capture_output=True, text=True, timeout=IP_TIMEOUT_S)
        return done.stdout + done.stderr

    def operstate(self) -> str:
        """The veth's operational state (``UP`` once the kernel reports IFF_RUNNING)."""
        links = json.loads(ip('-n', self.namespace, '-j', 'link', 'show', 'dev', self.veth))
        return str(links[0].get('operstate', ''))

    def counters(self) -> Tuple[int, int]:
        """(rx_bytes, tx_bytes) of this side's veth."""
        links = json.loads(ip('-n', self.namespace, '-s', '-j', 'link', 'show', 'dev',
                              self.veth))
        stats = links[0]['stats64']
        return int(stats['rx']['bytes']), int(stats['tx']['bytes'])


@dataclass(frozen=True)
class VethPair:
    """Namespaces ``plant`` and ``controller`` joined by one veth pair.

    Attributes:
        plant: the side that is cut (its veth goes down and up).
        controller: the other side.
    """

    plant: Side
    controller: Side

    @staticmethod
    def names(tag: str, pid: int) -> Tuple[str, str]:
        """The two namespace names (also the veth names: ≤ 15 characters)."""
        return f'tw{tag}{pid}p', f'tw{tag}{pid}c'

    @classmethod
    def create(cls, tag: str) -> 'VethPair':
        """Make both namespaces, the veth pair, the addresses; ``lo`` and the veth up.

        ``tag`` (a few letters) and the pid make the names unique per run. On failure,
        whatever was made is removed again and NetnsError raised.
        """
        pid = os.getpid()
        name_p, name_c = cls.names(tag, pid)
        # A /30 of its own per pid: 10.213.A.B/30, hosts .B+1 and .B+2.
        block = (pid % 16384) * 4
        base = f'10.213.{block // 256}.'
        pair = cls(Side(name_p, name_p, base + str(block % 256 + 1)),
                   Side(name_c, name_c, base + str(block % 256 + 2)))
        try:
            for side in (pair.plant, pair.controller):
                ip('netns', 'add', side.namespace)
            ip('link', 'add', pair.plant.veth, 'netns', pair.plant.namespace, 'type', 'veth',
               'peer', 'name', pair.controller.veth, 'netns', pair.controller.namespace)
            for side in (pair.plant, pair.controller):
                ns = side.namespace
                ip('-n', ns, 'link', 'set', 'lo', 'up')
                ip('-n', ns, 'addr', 'add', f'{side.address}/30', 'dev', side.veth)
                ip('-n', ns, 'link', 'set', side.veth, 'up')
            pair.wait_running()
        except NetnsError:
            pair.remove()
            raise
        return pair

    def wait_running(self, timeout_s: float = RUNNING_TIMEOUT_S) -> None:
        """Until both veths are operationally up (IFF_RUNNING), or NetnsError.

        ``link set up`` returns before the kernel's link watcher (rate-limited to about one
        run a second) has moved the operstate to UP. A Fast DDS participant created in that
        window sees no running interface: its host id falls back to 0x017F and it announces
        loopback locators only, so the other namespace can never reach it (its own
        announcements still get through: discovery then fails one way only, for good).
        """
        deadline = time.monotonic() + timeout_s
        while True:
            states = {side.veth: side.operstate() for side in (self.plant, self.controller)}
            if all(state == 'UP' for state in states.values()):
                return
            if time.monotonic() > deadline:
                raise NetnsError(f'veths not operationally up after {timeout_s:g} s: {states}')
            time.sleep(0.02)

    def cut(self) -> None:
        """The plant's veth down: the peer loses carrier too, nothing crosses either way."""
        ip('-n', self.plant.namespace, 'link', 'set', self.plant.veth, 'down')

    def restore(self) -> None:
        """The plant's veth up again (the kernel restores its /30 route)."""
        ip('-n', self.plant.namespace, 'link', 'set', self.plant.veth, 'up')

    def remove(self) -> None:
        """Delete both namespaces (which deletes the veth pair); never raises."""
        for side in (self.plant, self.controller):
            _delete_namespace(side.namespace)

    def leftovers(self) -> List[str]:
        """Namespaces of this pair that still exist (empty after ``remove``)."""
        mine = {self.plant.namespace, self.controller.namespace}
        return [name for name in namespaces() if name in mine]


def remove_stale(tag: str) -> List[str]:
    """Delete pairs of ``tag`` left by test processes that no longer exist (SIGKILLed runs).

    Only names of the exact form ``tw<tag><pid>p|c`` with a dead pid are touched.
    """
    pattern = re.compile(rf'tw{re.escape(tag)}(\d+)[pc]')
    removed = []
    for name in namespaces():
        match = pattern.fullmatch(name)
        if match and not Path(f'/proc/{match.group(1)}').exists():
            _delete_namespace(name)
            removed.append(name)
    return removed


def ros_env(own: Side, peer: Side, log_dir: Path) -> Dict[str, str]:
    """Environment of a ROS process in ``own``'s namespace: UDPv4 only, peer as static peer.

    A copy of os.environ (so the session's ROS_DOMAIN_ID), with discovery over the subnet,
    the peer's address as the static peer, no Fast DDS shared memory, its own ROS_LOG_DIR.
    """
    env = os.environ.copy()
    for name in _PROFILE_VARIABLES:
        env.pop(name, None)
    env.update({
        'ROS_AUTOMATIC_DISCOVERY_RANGE': 'SUBNET',
        'ROS_STATIC_PEERS': peer.address,
        'FASTDDS_BUILTIN_TRANSPORTS': 'UDPv4',
        'RMW_IMPLEMENTATION': 'rmw_fastrtps_cpp',
        'ROS_LOG_DIR': str(log_dir),
        'PYTHONUNBUFFERED': '1',
        'PYTHONPATH': os.pathsep.join(
            [str(PROJECT_ROOT)] + [p for p in env.get('PYTHONPATH', '').split(os.pathsep) if p]),
    })
    return env


class NamespacedProcess:
    """``ip netns exec NS python ARGS``; stdout and stderr go to files in ``folder``.

    ``ip netns exec`` execs the command, so ``process.pid`` is the Python process itself.
    """

    def __init__(self, name: str, side: Side, args: Sequence[str], env: Dict[str, str],
                 folder: Path, scheduling: Sequence[str] = ()) -> None:
        folder.mkdir(parents=True, exist_ok=True)
        self.name = name
        self.side = side
        self._out = open(folder / f'{name}.stdout', 'w+')
        self._err = open(folder / f'{name}.stderr', 'w+')
        # ``scheduling``: a command that execs the rest (``chrt --rr 10``, ``nice -n 5``), so
        # the pid stays the Python process's.
        self.process = subprocess.Popen(
            ['ip', 'netns', 'exec', side.namespace, *scheduling, sys.executable, *args],
            cwd=PROJECT_ROOT, env=env, stdout=self._out, stderr=self._err, text=True)
        self._interrupted = False

    @property
    def stderr(self) -> str:
        if not self._err.closed:
            self._err.flush()
        return Path(self._err.name).read_text(errors='replace')

    def running(self) -> bool:
        return self.process.poll() is None

    def cpu_seconds(self) -> float:
        """User + system CPU time the process has used so far [s] (0 once it is gone)."""
        try:
            fields = Path(f'/proc/{self.process.pid}/stat').read_text().rsplit(')', 1)[1]
        except OSError:
            return 0.0
        utime, stime = fields.split()[11:13]  # fields 14 and 15 of proc(5)
        return (int(utime) + int(stime)) / os.sysconf('SC_CLK_TCK')

    def shared_memory_files(self) -> List[str]:
        """Fast DDS shared-memory files the process has mapped or open now."""
        pid = self.process.pid
        found = set()
        try:
            found.update(m.group(0) for m in FASTDDS_SHM.finditer(
                Path(f'/proc/{pid}/maps').read_text()))
            for fd in Path(f'/proc/{pid}/fd').iterdir():
                try:
                    target = os.readlink(fd)
                except OSError:
                    continue
                match = FASTDDS_SHM.search(target)
                if match:
                    found.add(match.group(0))
        except OSError:
            pass  # gone: nothing mapped
        return sorted(found)

    def interrupt(self) -> None:
        """SIGINT now, if it still runs (``stop`` waits)."""
        if self.process.poll() is None and not self._interrupted:
            self._interrupted = True
            self.process.send_signal(signal.SIGINT)

    def stop(self) -> Optional[int]:
        """SIGINT, bounded wait, then SIGKILL; returns the exit code (never leaves it)."""
        process = self.process
        try:
            if process.poll() is None:
                self.interrupt()  # once: a second SIGINT would cut the node's own shutdown
                try:
                    process.wait(timeout=STOP_TIMEOUT_S)
                except subprocess.TimeoutExpired:
                    process.kill()
                    process.wait(timeout=STOP_TIMEOUT_S)
            return process.returncode
        finally:
            self._out.close()
            self._err.close()
