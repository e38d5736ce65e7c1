# Copyright 2026 twmr developers
# Licensed under the Apache License, Version 2.0 (see LICENSE).
"""The ROS measurements of ``twmr bench`` (rclpy imported when run).

In-process and cross-process lockstep, the bare rclpy hop rate, odometry-to-torque latency
and the recorder.
"""
from __future__ import annotations

import os
from pathlib import Path
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from typing import Any, Dict, List, Sequence

from twmr_control.core.parameters import paper_config_path
from twmr_control.core.time import NS_PER_S
from twmr_sim.analysis.bench_table import Row, summary_row
from twmr_sim.offline.scenario import Scenario


def bare_hop_rate(kind: str, round_trips: int) -> float:
    """The bare rclpy hop rate: a ping-pong between two nodes of one process on one executor.

    Args:
        kind: The executor, ``single`` or ``events``.
        round_trips: Round trips of a small Float64MultiArray (reliable, depth 10).

    Returns:
        Message deliveries per second.
    """
    import rclpy
    from rclpy.clock import Clock, ClockType
    from rclpy.context import Context
    from std_msgs.msg import Float64MultiArray

    context = Context()
    rclpy.init(context=context)
    try:
        ping = rclpy.create_node('bench_ping', context=context)
        pong = rclpy.create_node('bench_pong', context=context)
        to_pong = ping.create_publisher(Float64MultiArray, 'bench_ping', 10)
        to_ping = pong.create_publisher(Float64MultiArray, 'bench_pong', 10)
        count = [0]

        def on_pong(msg: Any) -> None:
            count[0] += 1
            if count[0] < round_trips:
                to_pong.publish(msg)

        pong.create_subscription(Float64MultiArray, 'bench_ping', to_ping.publish, 10)
        ping.create_subscription(Float64MultiArray, 'bench_pong', on_pong, 10)
        # Spin as the graph does: untimed waits (a timed wait builds a timer each time), woken
        # once a second by a steady timer so that a lost message cannot hang the bench.
        ping.create_timer(1.0, lambda: None, clock=Clock(clock_type=ClockType.STEADY_TIME))
        from twmr_control.ros.node import make_executor
        executor = make_executor(kind, context)
        executor.add_node(ping)
        executor.add_node(pong)
        deadline = time.monotonic() + 30.0
        while (to_pong.get_subscription_count() < 1 or to_ping.get_subscription_count() < 1) \
                and time.monotonic() < deadline:
            executor.spin_once(timeout_sec=0.05)
        msg = Float64MultiArray()
        msg.data = [0.0, 0.0]
        started = time.perf_counter()
        to_pong.publish(msg)
        while count[0] < round_trips and time.perf_counter() - started < 120.0:
            executor.spin_once()
        elapsed = time.perf_counter() - started
        executor.shutdown()
        ping.destroy_node()
        pong.destroy_node()
        return 2 * count[0] / elapsed
    finally:
        rclpy.try_shutdown(context=context)


def graph_hops_per_step(graph: Any) -> int:
    """Message deliveries per control period in an ``InProcessGraph``.

    For each topic published once a step, its matched subscriptions.
    """
    plant, path, controller = graph.plant, graph.path, graph.controller
    publishers = [plant._clock_pub, plant._odom_pub, plant._truth_pub, plant._joints_pub,
                  path._reference_pub, controller._torque_pub, controller._state_pub]
    return sum(publisher.get_subscription_count() for publisher in publishers)


def bench_in_process(kind: str, duration_s: float, repeats: int, round_trips: int) -> List[Row]:
    """The in-process lockstep graph: steps/s, real-time factor, hop rate, hop limit reached.

    The bare hop rate is measured in the same kind of executor; the fraction of the hop limit
    reached is hop rate / hops per step.

    Args:
        kind: The executor, ``single`` or ``events``.
        duration_s: Simulated time of each run [s].
        repeats: Runs (and hop-rate measurements).
        round_trips: Round trips of each hop-rate measurement.
    """
    import rclpy
    from rclpy.context import Context

    from twmr_sim.ros.graph import InProcessGraph

    scenario = Scenario.load(duration_s=duration_s)
    rates, hops, cpu = [], [], []
    for _ in range(repeats):
        context = Context()
        rclpy.init(context=context)
        try:
            graph = InProcessGraph(scenario, context, kind)
            wall = graph.run()
            rates.append(scenario.steps / wall)
            cpu.append(graph.cpu_s / scenario.steps * 1e6)
            hops.append(graph_hops_per_step(graph))
            graph.close()
        finally:
            rclpy.try_shutdown(context=context)
    hop_rates = [bare_hop_rate(kind, round_trips) for _ in range(repeats)]
    hop_rate = statistics.median(hop_rates)
    per_step = statistics.median(hops)
    limit = hop_rate / per_step
    label = 'SingleThreadedExecutor' if kind == 'single' else 'EventsExecutor'
    return [
        summary_row(f'in-process lockstep ({label}): steps/s', 'steps/s', rates,
                    cpu_us_per_step=statistics.median(cpu)),
        summary_row(f'in-process lockstep ({label}): real-time factor', 'x',
                    [r * scenario.control_period_ns * 1e-9 for r in rates]),
        summary_row(f'bare rclpy ping-pong ({label}): message deliveries/s', 'hops/s', hop_rates),
        summary_row(f'in-process lockstep ({label}): fraction of the hop limit '
                    f'({per_step} hops/step → {limit:.0f} steps/s)', 'ratio',
                    [r / limit for r in rates], hops_per_step=per_step),
    ]



def _ros_env() -> Dict[str, str]:
    """The environment of a spawned node: localhost discovery, this source tree first."""
    env = dict(os.environ)
    env.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
    env.setdefault('ROS_LOG_DIR', tempfile.mkdtemp(prefix='twmr-bench-log-'))
    root = str(Path(__file__).resolve().parents[2])
    env['PYTHONPATH'] = root + os.pathsep + env.get('PYTHONPATH', '')
    return env


def _spawn(module: str, *arguments: str) -> subprocess.Popen:
    """Start ``python -m module`` with the paper's parameters and ``arguments``."""
    config = str(paper_config_path())
    return subprocess.Popen([sys.executable, '-m', module, '--ros-args', '--params-file',
                             config, *arguments], env=_ros_env(), stdout=subprocess.DEVNULL,
                            stderr=subprocess.DEVNULL)


def _stop(processes: Sequence[subprocess.Popen]) -> None:
    """SIGINT each process, then kill what has not ended 10 s later."""
    import signal
    for process in processes:
        if process.poll() is None:
            process.send_signal(signal.SIGINT)
    for process in processes:
        try:
            process.wait(timeout=10)
        except subprocess.TimeoutExpired:
            process.kill()
            process.wait()


def bench_cross_process(window_s: float, repeats: int) -> List[Row]:
    """Three processes in lockstep: steps/s from the sim clock seen by a /clock listener.

    Args:
        window_s: Wall time measured after a 1 s warm-up [s].
        repeats: Starts of the three processes.
    """
    import rclpy
    from rclpy.context import Context
    from rclpy.qos import QoSProfile, ReliabilityPolicy
    from rosgraph_msgs.msg import Clock

    rates = []
    for _ in range(repeats):
        processes = [_spawn('twmr_sim.ros.plant_node'), _spawn('twmr_control.ros.path_node'),
                     _spawn('twmr_control.ros.controller_node')]
        context = Context()
        rclpy.init(context=context)
        try:
            node = rclpy.create_node('bench_clock_listener', context=context)
            latest = [0]  # the sim clock [ns]

            def on_clock(msg: Any) -> None:
                latest[0] = msg.clock.sec * NS_PER_S + msg.clock.nanosec

            node.create_subscription(
                Clock, '/clock', on_clock,
                QoSProfile(depth=10, reliability=ReliabilityPolicy.BEST_EFFORT))
            from twmr_control.ros.node import make_executor
            executor = make_executor('events', context)  # the lightest observer
            executor.add_node(node)
            deadline = time.monotonic() + 60.0
            while latest[0] < NS_PER_S and time.monotonic() < deadline:  # warm up 1 s
                executor.spin_once(timeout_sec=0.1)
            start_ns, started = latest[0], time.perf_counter()
            while time.perf_counter() - started < window_s:
                executor.spin_once(timeout_sec=0.1)
            if latest[0] > start_ns:
                rates.append((latest[0] - start_ns) / 1e7 / (time.perf_counter() - started))
            executor.shutdown()
            node.destroy_node()
        finally:
            rclpy.try_shutdown(context=context)
            _stop(processes)
    if not rates:
        return [{'name': 'cross-process lockstep: steps/s', 'unit': 'steps/s',
                 'error': 'the three processes did not start stepping within 60 s'}]
    return [summary_row('cross-process lockstep (3 processes): steps/s', 'steps/s', rates),
            summary_row('cross-process lockstep (3 processes): real-time factor', 'x',
                        [r * 0.01 for r in rates])]


def bench_latency(samples: int) -> List[Row]:
    """Odometry → torque round trip across processes.

    This process plays a robot driver (odom and the reference at 100 Hz on wall time) to a
    ``controller_node`` in its own process; a reply is recognised by the stamp in
    ``~/state``, published right after the torque.

    Args:
        samples: Round trips measured, after 20 that include discovery.

    Returns:
        One row: median, p99, min and max [ms].
    """
    from nav_msgs.msg import Odometry
    import rclpy
    from rclpy.clock import Clock, ClockType
    from rclpy.context import Context
    from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
    from std_msgs.msg import Float64MultiArray

    from twmr_control.ros.conversions import fill_odometry

    process = _spawn('twmr_control.ros.controller_node', '-p', 'use_sim_time:=false')
    context = Context()
    rclpy.init(context=context)
    try:
        node = rclpy.create_node('bench_driver', context=context)
        reliable = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE)
        latched = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE,
                             durability=DurabilityPolicy.TRANSIENT_LOCAL)
        odom_pub = node.create_publisher(Odometry, 'odom', reliable)
        reference_pub = node.create_publisher(Odometry, 'reference', latched)
        sent: Dict[int, float] = {}
        latencies: List[float] = []

        def on_state(msg: Any) -> None:  # ~/state follows each torque and carries the stamp
            stamp = round(msg.data[0] * NS_PER_S)
            if stamp in sent:
                latencies.append(time.perf_counter() - sent.pop(stamp))

        node.create_subscription(Float64MultiArray, 'controller_node/state', on_state,
                                 reliable)
        from twmr_control.ros.node import make_executor
        executor = make_executor('events', context)  # a driver on the default executor
        executor.add_node(node)
        deadline = time.monotonic() + 60.0
        while (odom_pub.get_subscription_count() < 1 or reference_pub.get_subscription_count()
               < 1 or node.count_publishers('controller_node/state') < 1) \
                and time.monotonic() < deadline:
            executor.spin_once(timeout_sec=0.05)
        scenario = Scenario.load()
        sample = scenario.trajectory.sample
        pose = scenario.plant.initial_pose
        odom, reference = Odometry(), Odometry()
        step = [0]

        def publish() -> None:  # a 100 Hz driver, on a steady timer
            k = step[0]
            step[0] += 1
            t_ns = NS_PER_S + k * 10_000_000  # small stamps: exact as float seconds
            fill_odometry(reference, t_ns, *sample(k * 0.01))
            reference_pub.publish(reference)
            fill_odometry(odom, t_ns, pose.x, pose.y, pose.phi, 0.0, 0.0)
            sent[t_ns] = time.perf_counter()
            odom_pub.publish(odom)

        node.create_timer(0.01, publish, clock=Clock(clock_type=ClockType.STEADY_TIME))
        deadline = time.monotonic() + 0.05 * (samples + 20) + 30.0
        while len(latencies) < samples + 20 and time.monotonic() < deadline:
            executor.spin_once(timeout_sec=0.5)
        executor.shutdown()
        node.destroy_node()
    finally:
        rclpy.try_shutdown(context=context)
        _stop([process])
    latencies = sorted(latencies[20:])  # the first ones include discovery
    if not latencies:
        return [{'name': 'odometry → torque latency', 'unit': 'ms',
                 'error': 'controller_node did not answer'}]
    p = lambda q: 1e3 * latencies[min(len(latencies) - 1, int(q * len(latencies)))]  # noqa
    return [{'name': 'odometry → torque latency across processes', 'unit': 'ms',
             'median': p(0.5), 'p99': p(0.99), 'min': 1e3 * latencies[0],
             'max': 1e3 * latencies[-1], 'repeats': len(latencies)}]


def bench_recorder(messages: int, repeats: int) -> List[Row]:
    """The recorder's sustained rate with zero loss, in one process.

    Small messages (Float64MultiArray of 2) are published in bursts of 200 and recorded by a
    ``RecorderNode`` on the same executor.

    Args:
        messages: Messages per repeat.
        repeats: Repeats; one counts only when no message was lost.

    Returns:
        One row of messages/s, with the messages lost in each repeat.
    """
    import rclpy
    from rclpy.context import Context
    from rclpy.qos import QoSProfile, ReliabilityPolicy
    from std_msgs.msg import Float64MultiArray

    from twmr_sim.bag.recorder_node import RecorderNode

    rates, lost = [], []
    for _ in range(repeats):
        context = Context()
        rclpy.init(context=context)
        folder = Path(tempfile.mkdtemp(prefix='twmr-bench-bag-'))
        try:
            node = rclpy.create_node('bench_talker', context=context)
            publisher = node.create_publisher(Float64MultiArray, 'bench_recorder', QoSProfile(
                depth=1000, reliability=ReliabilityPolicy.RELIABLE))
            recorder = RecorderNode(['bench_recorder'], output=folder / 'bag', context=context,
                                    qos_event_warnings=False)
            from twmr_control.ros.node import make_executor
            executor = make_executor('single', context)
            executor.add_node(node)
            executor.add_node(recorder)
            recorder.wait_until_ready(executor, timeout_sec=30.0)
            while publisher.get_subscription_count() < 1:
                executor.spin_once(timeout_sec=0.05)
            topic = recorder.resolve_topic_name('bench_recorder')
            msg = Float64MultiArray()
            msg.data = [1.0, 2.0]
            started = time.perf_counter()
            for burst in range(0, messages, 200):
                for _ in range(min(200, messages - burst)):
                    publisher.publish(msg)
                target = burst + min(200, messages - burst)
                deadline = time.monotonic() + 10.0
                while recorder.received_counts().get(topic, 0) < target \
                        and time.monotonic() < deadline:
                    executor.spin_once(timeout_sec=0.01)
            elapsed = time.perf_counter() - started
            received = recorder.received_counts().get(topic, 0)
            lost.append(messages - received)
            if received == messages:
                rates.append(messages / elapsed)
            executor.shutdown()
            recorder.destroy_node()
            node.destroy_node()
        finally:
            rclpy.try_shutdown(context=context)
            shutil.rmtree(folder, ignore_errors=True)
    if not rates:
        return [{'name': 'recorder: small messages/s, zero loss (one process)', 'unit': 'msg/s',
                 'error': f'messages were lost in every repeat ({lost})'}]
    return [summary_row('recorder: small messages/s, zero loss (one process)', 'msg/s', rates,
                        lost=lost)]
