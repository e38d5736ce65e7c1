# Copyright 2026 twmr developers
# Licensed under the Apache License, Version 2.0 (see LICENSE).
"""``output: twist`` with real nodes and DDS: cmd_vel at the odometry stamp, faults, the graph."""
from __future__ import annotations

import math
import time
from typing import Any, List, Tuple

from geometry_msgs.msg import TwistStamped
from nav_msgs.msg import Odometry
import numpy as np
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter
from ros_helpers import (
    LATCHED,
    PERIOD_NS,
    QUIET_S,
    REFERENCE,
    RELIABLE,
    shut_down,
    spin_for,
    spin_until,
)

from twmr_control.core.controller import Measurement
from twmr_control.core.velocity_command import twist_step, VelocityLimiter
from twmr_control.ros.controller_node import ControllerNode
from twmr_control.ros.conversions import fill_odometry, read_twist
from twmr_sim.offline.runner import run_offline, TIMESERIES_COLUMNS
from twmr_sim.offline.scenario import Scenario
from twmr_sim.ros.graph import run_graph


def measured_at(k: int) -> Tuple[float, float, float, float, float]:
    return (0.24 + 0.0005 * k, 0.395, -0.02, 0.045, 0.01)


class TwistDriver(Node):
    def __init__(self, context: Any) -> None:
        super().__init__('twist_driver', context=context)
        self.odom_pub = self.create_publisher(Odometry, 'odom', RELIABLE)
        self.reference_pub = self.create_publisher(Odometry, 'reference', LATCHED)
        self.twists: List[TwistStamped] = []
        self.create_subscription(TwistStamped, 'cmd_vel', self.twists.append, RELIABLE)

    def connected(self) -> bool:
        return (self.odom_pub.get_subscription_count() >= 1
                and self.reference_pub.get_subscription_count() >= 1
                and self.count_publishers('/cmd_vel') >= 1)

    def odometry(self, t_ns: int, measured: Tuple[float, ...]) -> None:
        msg = fill_odometry(Odometry(), t_ns, *measured)
        msg.header.frame_id, msg.child_frame_id = 'odom', 'base_link'
        self.odom_pub.publish(msg)


def test_twist_output_sends_limited_eq18_at_the_odometry_stamp(ros_context):
    executor = SingleThreadedExecutor(context=ros_context)
    driver = TwistDriver(ros_context)
    controller = ControllerNode(context=ros_context, parameter_overrides=[
        Parameter('output', value='twist'), Parameter('odom_timeout_s', value=60.0)])
    nodes = [driver, controller]
    for node in nodes:
        executor.add_node(node)
    try:
        assert controller.count_publishers('/wheel_torques') == 0
        spin_until(executor, driver.connected, 'driver and controller to match')
        t0 = time.time_ns()
        reference = fill_odometry(Odometry(), t0 + PERIOD_NS, *REFERENCE)
        reference.header.frame_id = 'odom'
        driver.reference_pub.publish(reference)
        config = Scenario.load(scenario='velocity_interface', duration_s=1.0).controller
        limiter = VelocityLimiter(config.velocity_limits, 0.01)
        for k in range(1, 6):
            t_ns = t0 + k * PERIOD_NS
            driver.odometry(t_ns, measured_at(k))
            spin_until(executor, lambda: len(driver.twists) >= k, f'cmd_vel {k}')
            stamp_ns, v, omega = read_twist(driver.twists[-1])
            carried = REFERENCE._replace(x=REFERENCE.x + REFERENCE.v * (k - 1) * 0.01)
            expected = twist_step(limiter, config, t_ns * 1e-9, Measurement(*measured_at(k)),
                                  carried)
            assert stamp_ns == t_ns
            assert driver.twists[-1].header.frame_id == 'base_link'
            assert (v, omega) == (expected.v_d, expected.omega_d)
            assert abs(v) <= config.velocity_limits.max_speed
        # Eq. 18 asks C1 e1 = 0.1 m/s of a robot at 45 mm/s: max_accel holds a step to 2 cm/s
        # (to the float resolution of wall-clock seconds, ~2.4e-7 s at 1.8e9 s, in dt)
        speeds = [read_twist(msg)[1] for msg in driver.twists]
        assert np.all(np.abs(np.diff(speeds)) <= 2.0 * (0.01 + 1e-6))
        # non-finite odometry: no command, counted
        before = controller.dropped_nonfinite
        driver.odometry(t0 + 6 * PERIOD_NS, (math.nan, 0.395, -0.02, 0.045, 0.01))
        spin_until(executor, lambda: controller.dropped_nonfinite > before, 'the drop')
        spin_for(executor, QUIET_S)
        assert len(driver.twists) == 5 and controller.published_twists == 5
    finally:
        shut_down(executor, nodes)


def test_graph_on_the_velocity_plant_equals_offline():
    """Lockstep over cmd_vel reproduces the offline run of the same scenario."""
    scenario = Scenario.load(scenario='velocity_interface', duration_s=3.0)
    ros, offline = run_graph(scenario, 'single'), run_offline(scenario)
    assert ros.timeseries.shape == offline.timeseries.shape
    for index, name in enumerate(TIMESERIES_COLUMNS):
        np.testing.assert_allclose(ros.timeseries[:, index], offline.timeseries[:, index],
                                   rtol=0.0, atol=1e-9, err_msg=f'column {name}')


def test_a_recorded_velocity_interface_run_records_cmd_vel_and_reports(tmp_path):
    """A recorded velocity-interface run holds cmd_vel, and its report matches the run.

    ``twmr run`` through ROS with the bag on records cmd_vel (not wheel_torques), and
    ``twmr report`` turns the bag into the same settling as the run itself.
    """
    import json

    from twmr_sim.bag.reader import BagReader
    from twmr_sim.cli.main import main

    out = tmp_path / 'run'
    assert main(['run', '--scenario', 'velocity_interface', '--duration', '6',
                 '--out', str(out)]) == 0
    bag = BagReader(out / 'bag')
    assert bag.topics['/cmd_vel'].message_count == 601
    assert '/wheel_torques' not in bag.topics
    assert main(['report', str(out)]) == 0
    run_metrics = json.loads((out / 'metrics.json').read_text())
    report_metrics = json.loads((out / 'report' / 'metrics.json').read_text())
    assert report_metrics['settling_time_s'] == run_metrics['settling_time_s']
    assert run_metrics['settling_time_s']['1cm_1deg'] < 4.5
