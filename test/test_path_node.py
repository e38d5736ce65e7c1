# Copyright 2026 twmr developers
# Licensed under the Apache License, Version 2.0 (see LICENSE).
"""``path_node`` on its own, with real DDS.

The reference it publishes on wall time is ``Trajectory.sample`` of its trajectory time, and
that time is held while the controller reports no odometry (``controller_node/active``
False) and goes on from there on True.

``TrajectoryClock``, the pure part, is checked first.
"""
from __future__ import annotations

import math
from typing import Any, List, Tuple

from nav_msgs.msg import Odometry
import pytest
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from ros_helpers import shut_down, spin_until
from std_msgs.msg import Bool

from twmr_control.core.trajectory_clock import TrajectoryClock
from twmr_control.ros.conversions import read_odometry
from twmr_control.ros.path_node import PathNode

LATCHED = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=10,
                     reliability=ReliabilityPolicy.RELIABLE,
                     durability=DurabilityPolicy.TRANSIENT_LOCAL)
PERIOD_S = 0.01


def test_trajectory_clock_holds_and_resumes_where_it_was():
    clock = TrajectoryClock(origin_ns=1_000)
    assert clock.time_ns(1_500) == 500 and not clock.held
    clock.hold(2_000)
    clock.hold(2_500)  # already held: the first hold stands
    assert clock.held and clock.time_ns(9_000) == 1_000
    assert clock.resume(5_000) == 3_000 and not clock.held
    assert clock.time_ns(5_000) == 1_000 and clock.time_ns(6_000) == 2_000
    assert clock.resume(7_000) == 0  # not held: nothing to resume
    clock.reset()
    assert clock.time_ns(6_000) == 5_000


class Listener(Node):
    """Collects the references and plays the controller's ``~/active``."""

    def __init__(self, context: Any) -> None:
        super().__init__('path_listener', context=context)
        self.references: List[Tuple[int, float, float, float, float, float]] = []
        self.create_subscription(Odometry, '/reference',
                                 lambda msg: self.references.append(read_odometry(msg)),
                                 LATCHED)
        self.active_pub = self.create_publisher(Bool, '/controller_node/active', LATCHED)


@pytest.fixture
def graph(ros_context):
    executor = SingleThreadedExecutor(context=ros_context)
    listener = Listener(ros_context)
    path = PathNode(context=ros_context,
                    parameter_overrides=[Parameter('use_sim_time', value=False)])
    for node in (listener, path):
        executor.add_node(node)
    spin_until(executor, lambda: listener.active_pub.get_subscription_count() >= 1
               and len(listener.references) >= 1, 'path_node and the listener to match')
    yield executor, listener, path
    shut_down(executor, [listener, path])


def wait_for_more(executor: Any, listener: Listener, count: int) -> List[Tuple[float, ...]]:
    start = len(listener.references)
    spin_until(executor, lambda: len(listener.references) >= start + count,
               f'{count} more references')
    return listener.references[start:]


def test_reference_waits_at_rest_while_the_controller_has_no_odometry(graph):
    executor, listener, path = graph
    trajectory = path.trajectory
    moving = wait_for_more(executor, listener, 10)
    assert all(r[4] == trajectory.speed for r in moving)  # v_r in the twist

    listener.active_pub.publish(Bool(data=False))  # the controller's odometry timeout
    spin_until(executor, lambda: path.clock.held, 'path_node to hold the trajectory')
    held = wait_for_more(executor, listener, 20)
    assert len({r[1:] for r in held}) == 1, 'the held reference moved'
    assert held[-1][4:] == (0.0, 0.0)  # at rest: nothing carries it forward
    held_at = path.clock.time_ns(path.clock.held_at_ns) * 1e-9
    assert held[-1][1:4] == pytest.approx(trajectory.sample(held_at)[:3], abs=1e-12)

    listener.active_pub.publish(Bool(data=True))  # odometry is back
    spin_until(executor, lambda: not path.clock.held, 'path_node to resume')
    resumed = wait_for_more(executor, listener, 10)
    first = resumed[0]
    assert first[4] == trajectory.speed
    # on from the held pose, not from where the trajectory would be had it run on
    step = math.hypot(first[1] - held[-1][1], first[2] - held[-1][2])
    assert step <= trajectory.speed * 5 * PERIOD_S, f'jumped {step * 1e3:.2f} mm on resuming'
    stamps = [r[0] for r in moving + held + resumed]
    assert stamps == sorted(stamps)  # stamped on the node's clock throughout
