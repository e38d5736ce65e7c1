# Copyright 2026 twmr developers
# Licensed under the Apache License, Version 2.0 (see LICENSE).
"""The controller driven by something that is not the simulated plant, as on a real robot.

Odometry at jittered intervals and with latency, the reference from a latched publisher,
wall time, the torque topic remapped to a ros2_control effort controller, ``~/reset``.

All in one process on one SingleThreadedExecutor, real DDS between the nodes.
"""
from __future__ import annotations

import math
import random
import time
from typing import Any, Callable, Dict, List, Optional, Tuple

from nav_msgs.msg import Odometry
import pytest
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from ros_helpers import shut_down, spin_for, spin_until, state_of
from std_msgs.msg import Float64MultiArray
from std_srvs.srv import Trigger

from twmr_control.core.parameters import load_parameters
from twmr_control.core.tracking import tracking_error
from twmr_control.ros.controller_node import ControllerNode
from twmr_control.ros.conversions import fill_odometry
from twmr_sim.analysis.replay import replay
from twmr_sim.bag.recorder_node import RecorderNode

QUIET_S = 0.3  # after draining: nothing more may arrive in this time
RELIABLE = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1000,
                      reliability=ReliabilityPolicy.RELIABLE)
LATCHED = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=10,
                     reliability=ReliabilityPolicy.RELIABLE,
                     durability=DurabilityPolicy.TRANSIENT_LOCAL)
# the reference: a circle at v_r = 50 mm/s, ω_r = 0.025 rad/s from (0.25, 0.40), heading 0
V_R, OMEGA_R, START = 0.05, 0.025, (0.25, 0.40, 0.0)


def reference_at(t_ns: int, origin_ns: int) -> Tuple[float, float, float, float, float]:
    """R on the circle at ``t_ns``: what carrying any sample of it forward gives."""
    x0, y0, phi0 = START
    phi = phi0 + OMEGA_R * (t_ns - origin_ns) * 1e-9
    radius = V_R / OMEGA_R
    return (x0 + radius * (math.sin(phi) - math.sin(phi0)),
            y0 - radius * (math.cos(phi) - math.cos(phi0)), phi, V_R, OMEGA_R)


def robot_near(reference: Tuple[float, ...]) -> Tuple[float, float, float, float, float]:
    """A robot pose 1 cm behind and 5 mm right of R, turned 0.02 rad, moving."""
    x_r, y_r, phi_r = reference[:3]
    return (x_r - 0.01 * math.cos(phi_r) + 0.005 * math.sin(phi_r),
            y_r - 0.01 * math.sin(phi_r) - 0.005 * math.cos(phi_r), phi_r - 0.02, 0.048, 0.02)





class Driver(Node):
    """Stands in for a robot driver and a path publisher (not the simulated plant)."""

    def __init__(self, context: Any, torque_topic: str = '/wheel_torques') -> None:
        super().__init__('swap_driver', context=context)
        self.odom_pub = self.create_publisher(Odometry, '/odom', RELIABLE)
        self.reference_pub = self.create_publisher(Odometry, '/reference', LATCHED)
        self.torques: List[Tuple[float, ...]] = []
        self.states: List[Dict[str, float]] = []
        self.torque_topic = torque_topic
        self.create_subscription(Float64MultiArray, torque_topic,
                                 lambda msg: self.torques.append(tuple(msg.data)), RELIABLE)
        self.create_subscription(Float64MultiArray, '/controller_node/state',
                                 lambda msg: self.states.append(state_of(msg)), RELIABLE)
        self._odom, self._reference = Odometry(), Odometry()
        self._odom.header.frame_id = self._reference.header.frame_id = 'odom'

    def publish_reference(self, t_ns: int, reference: Tuple[float, ...]) -> None:
        self.reference_pub.publish(fill_odometry(self._reference, t_ns, *reference))

    def publish_odometry(self, t_ns: int, measured: Tuple[float, ...]) -> None:
        self.odom_pub.publish(fill_odometry(self._odom, t_ns, *measured))

    def connected(self) -> bool:
        return (self.odom_pub.get_subscription_count() >= 1
                and self.reference_pub.get_subscription_count() >= 1
                and self.count_publishers(self.torque_topic) >= 1
                and self.count_publishers('/controller_node/state') >= 1)


class Graph:
    """A driver and a controller on one executor; destroyed in reverse order."""

    def __init__(self, context: Any, controller_kwargs: Optional[Dict[str, Any]] = None,
                 torque_topic: str = '/wheel_torques',
                 before_controller: Optional[Callable[['Driver'], None]] = None) -> None:
        self.executor = SingleThreadedExecutor(context=context)
        self.nodes: List[Node] = []
        self.driver = Driver(context, torque_topic)
        self._add(self.driver)
        if before_controller is not None:
            before_controller(self.driver)
        self.controller = ControllerNode(context=context, **(controller_kwargs or {}))
        self._add(self.controller)
        spin_until(self.executor, self.driver.connected, 'driver and controller to match')

    def _add(self, node: Node) -> None:
        self.nodes.append(node)
        self.executor.add_node(node)

    def step(self, t_ns: int, measured: Tuple[float, ...]) -> Dict[str, float]:
        """Publish one odometry message and wait for its torque and state."""
        torques, states = len(self.driver.torques), len(self.driver.states)
        self.driver.publish_odometry(t_ns, measured)
        spin_until(self.executor, lambda: len(self.driver.torques) > torques
                   and len(self.driver.states) > states, f'the answer to odometry {t_ns}')
        return self.driver.states[-1]

    def close(self) -> None:
        shut_down(self.executor, self.nodes)


@pytest.fixture
def graph_factory(ros_context):
    made: List[Graph] = []

    def make(**kwargs: Any) -> Graph:
        made.append(Graph(ros_context, **kwargs))
        return made[-1]
    yield make
    for graph in made:
        graph.close()


def test_jittered_late_odometry_on_wall_time_is_answered_once_each(graph_factory):
    """Wall time, ``reference_sync: auto``: every odometry message gets exactly one torque.

    On wall time ``auto`` is extrapolate: each torque is computed against the reference
    carried forward (or back) to its stamp.
    """
    origin_ns = time.time_ns()

    def latch_first_reference(driver: Driver) -> None:
        # published before the controller exists: it must arrive through transient local
        driver.publish_reference(origin_ns, reference_at(origin_ns, origin_ns))

    # a long odometry timeout: its zero command would be one torque more than answers
    graph = graph_factory(before_controller=latch_first_reference, controller_kwargs=dict(
        parameter_overrides=[Parameter('odom_timeout_s', value=30.0)]))
    controller, driver, executor = graph.controller, graph.driver, graph.executor
    assert controller.get_parameter('use_sim_time').value is False
    assert controller.get_parameter('reference_sync').value == 'auto'

    # the first answer uses only the latched reference, stamped alike
    first_ns = origin_ns
    graph.step(first_ns, robot_near(reference_at(first_ns, origin_ns)))

    rng = random.Random(7)
    sent = [first_ns]
    # start the stream from now: a backlog published at once would overflow the depth-10
    # odometry queue, and KEEP_LAST rightly drops the oldest
    stamp_ns = max(first_ns, time.time_ns() - 10_000_000)
    next_reference = time.monotonic()
    clock_offset_ns = time.time_ns() - time.monotonic_ns()
    for _ in range(150):
        stamp_ns += rng.randint(12_000_000, 28_000_000)       # 20 ± 8 ms between stamps
        due_ns = stamp_ns + rng.randint(5_000_000, 40_000_000)  # 5..40 ms of latency
        while time.monotonic_ns() + clock_offset_ns < due_ns:
            if time.monotonic() >= next_reference:  # a path publisher at 100 Hz, on now
                now_ns = time.time_ns()
                driver.publish_reference(now_ns, reference_at(now_ns, origin_ns))
                next_reference += 0.01
            executor.spin_once(timeout_sec=0.002)
        assert time.time_ns() > stamp_ns  # the message is older than now
        driver.publish_odometry(stamp_ns, robot_near(reference_at(stamp_ns, origin_ns)))
        sent.append(stamp_ns)

    spin_until(executor, lambda: len(driver.torques) >= len(sent)
               and len(driver.states) >= len(sent),
               lambda: f'an answer to every odometry message ({len(sent)} sent, '
                       f'{len(driver.torques)} torques, {len(driver.states)} states)')
    spin_for(executor, QUIET_S)
    assert len(driver.torques) == len(sent)
    assert len(driver.states) == len(sent)
    assert all(len(torque) == 2 and all(map(math.isfinite, torque)) for torque in driver.torques)
    assert [state['t'] for state in driver.states] == [stamp * 1e-9 for stamp in sent]
    for stamp, state in zip(sent, driver.states):
        measured = robot_near(reference_at(stamp, origin_ns))
        expected = tracking_error(*measured[:3], *reference_at(stamp, origin_ns)[:3])
        assert [state['e1'], state['e2'], state['e3']] == pytest.approx(expected, abs=1e-9), \
            f'reference not extrapolated to the stamp {stamp}'
    last = driver.states[-1]
    assert (last['dropped_nonfinite'], last['dropped_stale'], last['odom_timeouts']) == (0, 0, 0)


def test_remapped_torques_go_to_the_effort_controller(graph_factory):
    """``--ros-args -r wheel_torques:=/effort_controller/commands`` (ros2_control)."""
    graph = graph_factory(
        controller_kwargs=dict(cli_args=['--ros-args', '-r',
                                         'wheel_torques:=/effort_controller/commands']),
        torque_topic='/effort_controller/commands')
    controller, driver = graph.controller, graph.driver
    assert controller.resolve_topic_name('wheel_torques') == '/effort_controller/commands'
    on_default: List[Any] = []
    driver.create_subscription(Float64MultiArray, '/wheel_torques', on_default.append, RELIABLE)
    assert [info.node_name for info in
            driver.get_publishers_info_by_topic('/effort_controller/commands')] \
        == ['controller_node']
    assert driver.count_publishers('/wheel_torques') == 0

    origin_ns = time.time_ns()
    driver.publish_reference(origin_ns, reference_at(origin_ns, origin_ns))
    for k in range(5):
        stamp = origin_ns + k * 10_000_000
        graph.step(stamp, robot_near(reference_at(stamp, origin_ns)))
    spin_for(graph.executor, QUIET_S)
    assert len(driver.torques) == 5 and all(map(math.isfinite, driver.torques[-1]))
    assert on_default == []


def test_a_recorded_wall_time_run_replays_bit_for_bit(graph_factory, ros_context, tmp_path):
    """The replay of a recorded wall-time run reproduces every torque.

    It follows ~/state's exact stamps and the reference each step used, through wall-clock
    stamps (~1.8e9 s: a float t in ~/state is off by up to ~240 ns there) and odometry in the
    bag that the controller never computed (a late message with an old stamp and other
    values).
    """
    origin_ns = time.time_ns()
    graph = graph_factory(controller_kwargs=dict(
        parameter_overrides=[Parameter('odom_timeout_s', value=30.0)]))
    controller, driver = graph.controller, graph.driver
    recorder = RecorderNode(topics=['/odom', '/reference', '/controller_node/state'],
                            output=tmp_path / 'bag', context=ros_context)
    graph.nodes.append(recorder)
    graph.executor.add_node(recorder)
    assert recorder.wait_until_ready(graph.executor, timeout_sec=30.0)
    rng = random.Random(3)
    stamps: List[int] = []
    stamp_ns = origin_ns
    for k in range(40):
        stamp_ns += rng.randint(9_000_000, 11_000_000)
        driver.publish_reference(stamp_ns, reference_at(stamp_ns, origin_ns))
        graph.step(stamp_ns, robot_near(reference_at(stamp_ns, origin_ns)))
        stamps.append(stamp_ns)
        if k == 20:  # late, and not what the controller computed at that stamp
            driver.publish_odometry(stamps[10], robot_near(reference_at(stamp_ns, origin_ns)))
            spin_until(graph.executor, lambda: controller.dropped_stale == 1, 'the late one')
    spin_until(graph.executor, lambda: recorder.received_counts().get(
        '/controller_node/state', 0) >= len(stamps), 'the recorder to catch up')
    recorder.close()
    assert recorder.received_counts()['/odom'] == len(stamps) + 1
    replayed = list(replay(tmp_path / 'bag', load_parameters()))
    assert [t_ns for t_ns, _, _ in replayed] == stamps
    assert [ours for _, ours, _ in replayed] == [theirs for _, _, theirs in replayed]
    assert [theirs for _, _, theirs in replayed] == driver.torques


def test_reset_service_clears_the_integral(graph_factory):
    graph = graph_factory()
    driver, executor = graph.driver, graph.executor
    origin_ns = time.time_ns()
    driver.publish_reference(origin_ns, reference_at(origin_ns, origin_ns))
    state: Dict[str, float] = {}
    stamp = origin_ns
    for k in range(10):
        stamp = origin_ns + k * 10_000_000
        state = graph.step(stamp, robot_near(reference_at(stamp, origin_ns)))
    # the integral has grown: S = e_v + K_v ∫e_v differs from e_v
    assert abs(state['s1'] - state['e_v1']) > 1e-6 and abs(state['s2'] - state['e_v2']) > 1e-6

    client = driver.create_client(Trigger, '/controller_node/reset')
    spin_until(executor, client.service_is_ready, 'the ~/reset service')
    future = client.call_async(Trigger.Request())
    spin_until(executor, future.done, 'the ~/reset response')
    response = future.result()
    assert response.success is True and response.message

    stamp += 10_000_000
    after = graph.step(stamp, robot_near(reference_at(stamp, origin_ns)))
    assert after['s1'] == after['e_v1'] and after['s2'] == after['e_v2']  # integral is 0
    stamp += 10_000_000
    again = graph.step(stamp, robot_near(reference_at(stamp, origin_ns)))
    assert again['s1'] != again['e_v1']  # and integrates again from there


def test_odometry_before_the_first_reference_is_answered_when_it_arrives(graph_factory):
    """Extrapolate sync: the first reference, older than the waiting odometry, is enough."""
    graph = graph_factory(controller_kwargs=dict(parameter_overrides=[
        Parameter('reference_timeout_s', value=60.0), Parameter('odom_timeout_s', value=60.0)]))
    driver, executor = graph.driver, graph.executor
    origin_ns = time.time_ns()
    stamp = origin_ns + 20_000_000
    driver.publish_odometry(stamp, robot_near(reference_at(stamp, origin_ns)))
    spin_for(executor, QUIET_S)
    assert driver.torques == []  # no reference yet: nothing to compute against
    driver.publish_reference(origin_ns, reference_at(origin_ns, origin_ns))
    spin_until(executor, lambda: len(driver.states) == 1,
               'the answer once a reference is there', timeout_s=10.0)
    assert driver.states[0]['t'] == stamp * 1e-9
