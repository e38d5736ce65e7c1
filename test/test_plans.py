# Copyright 2026 twmr developers
# Licensed under the Apache License, Version 2.0 (see LICENSE).
"""Live plans (nav_msgs/Path on ``plan``) through real nodes, and the goal check.

A separate rclpy node publishes the plans; plant, path and controller run lockstep on sim
time (the ``twmr run`` graph). The robot follows a first plan and a second one mid-run with
the error after the start ≤ 5 mm and no torque above the start transient's; bad plans are
refused with a warning naming the problem while the reference stays finite and continuous;
infeasible limits are refused at start and live; ``controller_node/goal_reached`` turns
True at the end, when ``--until-goal`` would stop.
"""
from __future__ import annotations

import math
from typing import Any, List, Sequence, Tuple

from geometry_msgs.msg import PoseStamped
from nav_msgs.msg import Odometry, Path
import numpy as np
import pytest
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from ros_helpers import shut_down, spin_until
from std_msgs.msg import Bool

from twmr_control.core.errors import ParameterError
from twmr_control.ros.conversions import read_odometry
from twmr_control.ros.path_node import PathNode
from twmr_sim.offline.runner import run_offline
from twmr_sim.offline.scenario import Scenario
from twmr_sim.ros.graph import InProcessGraph

LATCHED = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=10,
                     reliability=ReliabilityPolicy.RELIABLE,
                     durability=DurabilityPolicy.TRANSIENT_LOCAL)
STRAIGHT = ['path_node.segments=["line 20.0"]', 'path_node.start.x=0.0',
            'path_node.start.y=0.0', 'path_node.speed_mps=0.3', 'path_node.max_accel_mps2=0.3',
            'path_node.max_jerk_mps3=0.6', 'path_node.rest_to_rest=true',
            'plant_node.initial_pose.x=0.0', 'plant_node.initial_pose.y=0.0',
            'plant_node.initial_pose.phi_deg=0.0', 'controller_node.switching=sat']
# the paper's start (Table 2): the robot 3 cm behind, 5 cm right of R, turned 30°
OFFSET = ['plant_node.initial_pose.x=-0.03', 'plant_node.initial_pose.y=-0.05',
          'plant_node.initial_pose.phi_deg=30.0']


def plan_message(points: Sequence[Tuple[float, float]], frame: str = 'odom') -> Path:
    msg = Path()
    msg.header.frame_id = frame
    for x, y in points:
        pose = PoseStamped()
        pose.header.frame_id = frame
        pose.pose.position.x, pose.pose.position.y = float(x), float(y)
        pose.pose.orientation.w = 1.0
        msg.poses.append(pose)
    return msg


def bend(x0: float, y0: float, heading: float, side: float) -> List[Tuple[float, float]]:
    """A plan as a planner from the robot gives: on along ``heading``, then a bend."""
    c, s = math.cos(heading), math.sin(heading)
    local = [(-0.2, 0.0), (0.0, 0.0), (1.0, 0.0), (2.5, 0.3 * side), (4.0, 0.8 * side),
             (6.0, 1.0 * side)]
    return [(x0 + c * u - s * w, y0 + s * u + c * w) for u, w in local]


class Planner(Node):
    """Stands in for Nav2's planner: publishes nav_msgs/Path on /plan."""

    def __init__(self, context: Any) -> None:
        super().__init__('test_planner', context=context)
        self.plan_pub = self.create_publisher(Path, '/plan', LATCHED)


def test_two_plans_are_followed_through_the_ros_graph(ros_context):
    scenario = Scenario.load(overrides=STRAIGHT + OFFSET, duration_s=30.0)
    graph = InProcessGraph(scenario, ros_context)
    planner = Planner(ros_context)
    executor = graph.executor
    for node in (planner, *graph.nodes):
        executor.add_node(node)
    try:
        spin_until(executor, lambda: planner.plan_pub.get_subscription_count() >= 1,
                   'the path node to subscribe to /plan')
        sent = []
        while not graph.plant.done:
            executor.spin_once(timeout_sec=1.0)
            t = graph.monitor.t
            for when in (10.0, 18.0):
                if t >= when and when not in sent:
                    now_ns = graph.path.get_clock().now().nanoseconds
                    reference = graph.path.current_reference(now_ns)
                    side = 1.0 if when == 10.0 else -1.0
                    planner.plan_pub.publish(plan_message(bend(
                        reference.x, reference.y, reference.phi, side)))
                    sent.append(when)
                    spin_until(executor, lambda n=len(sent): graph.path.plans >= n,
                               'the path node to take the plan')
        assert graph.path.plans == 2 and not graph.path.refused
        rows = np.array(graph.monitor.rows)
    finally:
        shut_down(executor, [planner])
        graph.close()
    t = rows[:, 0]
    error = np.hypot(rows[:, 11], rows[:, 12])
    assert np.all(np.isfinite(rows))
    after = t > 8.0   # the start transient from the paper's offset is over
    assert error[after].max() <= 0.005, f'{error[after].max() * 1e3:.2f} mm'
    assert rows[-1, 7] > 0.3   # the robot went where the plans led
    torque = np.max(np.abs(rows[:, 16:18]), axis=1)
    start = torque[t <= 2.0].max()
    around = torque[(t >= 17.5) & (t <= 20.0)].max()
    assert around <= start, f'{around:.2f} N·m after the second plan, {start:.2f} at start'


class Listener(Node):
    def __init__(self, context: Any) -> None:
        super().__init__('plan_listener', context=context)
        self.references: List[Tuple[float, ...]] = []
        self.create_subscription(Odometry, '/reference',
                                 lambda msg: self.references.append(read_odometry(msg)),
                                 LATCHED)
        self.plan_pub = self.create_publisher(Path, '/plan', LATCHED)


@pytest.fixture
def wall_graph(ros_context):
    executor = SingleThreadedExecutor(context=ros_context)
    listener = Listener(ros_context)
    overrides = [Parameter('use_sim_time', value=False), Parameter('speed_mps', value=0.2),
                 Parameter('max_accel_mps2', value=0.3), Parameter('max_jerk_mps3', value=0.6),
                 Parameter('max_lateral_accel_mps2', value=0.2)]
    path = PathNode(context=ros_context, parameter_overrides=overrides)
    for node in (listener, path):
        executor.add_node(node)
    spin_until(executor, lambda: listener.plan_pub.get_subscription_count() >= 1
               and len(listener.references) >= 1, 'path_node and the listener to match')
    yield executor, listener, path
    shut_down(executor, [listener, path])


def test_bad_plans_are_refused_and_the_reference_stays(wall_graph, capfd):
    executor, listener, path = wall_graph
    spin_until(executor, lambda: len(listener.references) >= 50, 'the reference to move')
    r = listener.references[-1]
    x, y = r[1], r[2]
    bad = [
        (plan_message([(x, y)]), 'expected at least 2 points, got 1'),
        (plan_message([(x, y), (math.nan, y)]), 'expected finite values'),
        (plan_message([(x, y), (x + 1.0, y)], frame='map'), "expected frame 'odom', got 'map'"),
        (plan_message([(x, y), (x + 1.0, y), (x + 1.0, y)]), 'repeated point'),
        (plan_message([(x, y + 2.0), (x + 1.0, y + 2.0)]), 'the reference would jump'),
        (plan_message([(x - 0.1, y), (x, y), (x + 0.02, y), (x + 0.03, y + 0.02),
                       (x, y + 0.04)]), 'a corner the limits cannot make'),
    ]
    pose = path.plans
    for msg, problem in bad:
        before = len(path.refused)
        listener.plan_pub.publish(msg)
        spin_until(executor, lambda: len(path.refused) > before, f'the refusal: {problem}')
        assert problem in path.refused[-1]
    assert path.plans == pose
    count = len(listener.references)
    spin_until(executor, lambda: len(listener.references) >= count + 20, 'more references')
    references = np.array(listener.references)
    assert np.all(np.isfinite(references))
    steps = np.hypot(np.diff(references[:, 1]), np.diff(references[:, 2]))
    assert steps.max() <= 0.2 * 0.1, 'the reference jumped'   # v_max × a generous period
    err = capfd.readouterr().err
    for _, problem in bad:
        assert 'plan refused' in err and problem in err, problem


def test_infeasible_limits_are_refused_at_start_and_live(ros_context, wall_graph):
    with pytest.raises(ParameterError, match='path_node.max_jerk_mps3: expected 0 without'):
        PathNode(context=ros_context, parameter_overrides=[
            Parameter('use_sim_time', value=False), Parameter('max_jerk_mps3', value=1.0)])
    _, _, path = wall_graph
    result = path.set_parameters([Parameter('max_accel_mps2', value=0.0)])[0]
    assert not result.successful and 'max_jerk_mps3: expected 0 without' in result.reason
    result = path.set_parameters([Parameter('speed_mps', value=-1.0)])[0]
    assert not result.successful
    ok = path.set_parameters([Parameter('speed_mps', value=0.25)])[0]
    assert ok.successful and path.limits.max_speed == 0.25


def test_goal_check_offline_and_through_ros(ros_context):
    overrides = STRAIGHT[:] + ['path_node.segments=["line 1.0"]']
    offline = run_offline(Scenario.load(overrides=overrides, duration_s=12.0),
                          until_goal=True)
    goal_s = offline.metrics()['time_to_goal_s']
    duration = Scenario.load(overrides=overrides).trajectory.duration
    assert goal_s is not None and duration <= goal_s < 12.0
    assert offline.column('t')[-1] == goal_s   # --until-goal ends there
    full = run_offline(Scenario.load(overrides=overrides, duration_s=12.0))
    assert full.metrics()['time_to_goal_s'] == goal_s  # one rule, cut or not

    graph = InProcessGraph(Scenario.load(overrides=overrides, duration_s=12.0), ros_context)
    reached: List[bool] = []
    watcher = Node('goal_watcher', context=ros_context)
    watcher.create_subscription(Bool, '/controller_node/goal_reached',
                                lambda msg: reached.append(msg.data), LATCHED)
    graph.executor.add_node(watcher)
    try:
        wall = graph.run(until_goal=True)
        result = graph.result(wall)
        spin_until(graph.executor, lambda: reached and reached[-1], 'goal_reached True')
    finally:
        graph.executor.remove_node(watcher)
        watcher.destroy_node()
        graph.close()
    assert reached[0] is False
    assert result.metrics()['time_to_goal_s'] == goal_s
    assert result.column('t')[-1] == goal_s
