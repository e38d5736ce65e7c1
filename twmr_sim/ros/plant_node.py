# Copyright 2026 twmr developers
# Licensed under the Apache License, Version 2.0 (see LICENSE).
"""``plant_node``: the simulated robot.

Integrates the plant of ``engine`` (``factory.make_plant``) and publishes what a robot driver
would, plus the truth and the simulation clock.

Topics (relative names):
    wheel_torques (std_msgs/Float64MultiArray, in)  [τ_right, τ_left] [N·m] (input torque)
    cmd_vel (geometry_msgs/TwistStamped, in)  (v, ω) in linear.x, angular.z (input velocity:
                                           the wheel velocity servos' command)
    odom (nav_msgs/Odometry, out)          pose of M in odom, twist in base_link; stamp = time
                                           of the measurement (``OdometryChannel``: noise,
                                           latency and dropout when configured); on the
                                           MuJoCo plant dead reckoning from the wheels
    ground_truth (nav_msgs/Odometry, out)  the true state, every control period
    joint_states (sensor_msgs/JointState, out)  right/left_wheel_joint: angle, speed, torque
    /clock (rosgraph_msgs/Clock, out)      sim time

Lockstep and free-running modes, the watchdog: README, 'The ROS 2 graph'.
"""
from __future__ import annotations

import math
import time
from typing import Any, Callable, List, Optional, Tuple

from geometry_msgs.msg import TwistStamped
from nav_msgs.msg import Odometry
from rclpy.clock import Clock, ClockType
from rosgraph_msgs.msg import Clock as ClockMsg
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray

from twmr_control.core.errors import ParameterError
from twmr_control.core.time import NS_PER_S, period_ns
from twmr_control.ros.conversions import fill_odometry, ns_to_stamp, read_twist
from twmr_control.ros.node import CONTROL_QOS, declare_schema, run_node, STREAM_QOS, TwmrNode
from twmr_sim.plant.dynamics import State
from twmr_sim.plant.factory import make_plant
from twmr_sim.plant.odometry import odometry_faults_from_parameters, OdometryChannel
from twmr_sim.plant.parameters import PLANT_SCHEMA
from twmr_sim.plant.simulator import plant_config_from_parameters
from twmr_sim.plant.watchdog import (
    check_command_timeout,
    CommandWatchdog,
    watchdog_config_from_parameters,
)

WAIT_REPORT_S = 1.0
StepListener = Callable[[int, State, Tuple[float, float]], None]


class PlantNode(TwmrNode):
    """Thin ROS wrapper around ``Plant``, ``CommandWatchdog`` and ``OdometryChannel``."""

    def __init__(self, **kwargs: Any) -> None:
        super().__init__('plant_node', **kwargs)
        flat = declare_schema(self, PLANT_SCHEMA)
        name = self.get_name()
        self.plant = make_plant(plant_config_from_parameters(flat, name), name)
        self._period_ns = period_ns(flat['control_rate_hz'], f'{name}.control_rate_hz')
        if self._period_ns % self.plant.config.step_ns:
            raise ParameterError(f'{name}.control_rate_hz: expected a control period of a whole '
                                 f'number of plant steps (rate_hz), got '
                                 f'{flat["control_rate_hz"]:g}')
        watchdog = watchdog_config_from_parameters(flat, name)
        check_command_timeout(watchdog, self._period_ns, name)
        self.watchdog = CommandWatchdog(self.plant, watchdog)
        self.channel = OdometryChannel(odometry_faults_from_parameters(flat, name),
                                       self._period_ns, self.plant.config.robot)
        self._lockstep = flat['lockstep']
        rtf = flat['real_time_factor']
        self._end_ns = round(NS_PER_S * flat['duration_s'])

        reliable = STREAM_QOS
        self._clock_pub = self.publisher(ClockMsg, '/clock', reliable)
        self._odom_pub = self.publisher(Odometry, 'odom', reliable)
        self._truth_pub = self.publisher(Odometry, 'ground_truth', reliable)
        self._joints_pub = self.publisher(JointState, 'joint_states', reliable)
        # lockstep: every reply matters (and none can be stale: the plant waits for it);
        # free-running: the motor driver applies the newest command, never one held back
        # behind a lost one (twmr_control.ros.node.CONTROL_QOS)
        # input velocity: the same rules for cmd_vel (v, ω), the watchdog holding it
        self._velocity_input = self.plant.config.input == 'velocity'
        command_qos = reliable if self._lockstep else CONTROL_QOS
        if self._velocity_input:
            self._torque_sub = self.subscription(TwistStamped, 'cmd_vel', self._on_twist,
                                                 command_qos)
        else:
            self._torque_sub = self.subscription(Float64MultiArray, 'wheel_torques',
                                                 self._on_torque, command_qos)
        self._clock_msg = ClockMsg()
        self._odom_msg = Odometry()
        self._truth_msg = Odometry()
        for msg in (self._odom_msg, self._truth_msg):
            msg.header.frame_id = str(flat['frame_id'])
            msg.child_frame_id = str(flat['child_frame_id'])
        self._joints_msg = JointState()
        self._joints_msg.name = ['right_wheel_joint', 'left_wheel_joint']

        self.refused_commands = 0
        self.steps = 0
        self.published = 0       # states on /clock, ground_truth and joint_states
        self.published_odom = 0  # odometry messages (fewer with dropout or latency)
        self.done = False        # duration_s reached and its last step reported
        self._waiting_since: Optional[float] = None
        self._started = False
        self._last_warning = -math.inf
        # In-process observers (``twmr run``): f(t_ns, true state, torque in force from t_ns)
        # once per control period, when that torque is decided.
        self.step_listeners: List[StepListener] = []
        steady = Clock(clock_type=ClockType.STEADY_TIME)
        self.create_timer(WAIT_REPORT_S, self._report_waiting, clock=steady)
        if self._lockstep:
            self._start_timer = self.create_timer(0.02, self._start_when_connected, clock=steady)
        else:
            self.create_timer(self._period_ns * 1e-9 / rtf, self._free_running_step, clock=steady)
            self._publish_state()

    @property
    def finished(self) -> bool:
        """True once ``duration_s`` (if set) is reached: the plant then stays where it is."""
        return 0 < self._end_ns <= self.plant.t_ns

    # ------------------------------------------------------------ publishing
    def _publish_state(self) -> bool:
        """Publish the state at the plant's time; True when odometry went out with it."""
        t_ns = self.plant.t_ns
        x, y, phi, v, omega, theta_r, theta_l = self.plant.state
        ns_to_stamp(self._clock_msg.clock, t_ns)
        self._clock_pub.publish(self._clock_msg)
        self._truth_pub.publish(fill_odometry(self._truth_msg, t_ns, x, y, phi, v, omega))
        joints = self._joints_msg
        ns_to_stamp(joints.header.stamp, t_ns)
        joints.position = [theta_r, theta_l]
        joints.velocity = list(self.plant.wheel_speeds)
        joints.effort = list(self.plant.applied_torque)
        self._joints_pub.publish(joints)
        self.published += 1
        measurement = self.channel.measure(t_ns, self.plant.odometry)
        if measurement is None:
            return False
        stamp_ns, (x, y, phi, v, omega) = measurement[0], measurement[1][:5]
        self._odom_pub.publish(fill_odometry(self._odom_msg, stamp_ns, x, y, phi, v, omega))
        self.published_odom += 1
        self._waiting_since = time.monotonic()
        return True

    def _step(self, command: Optional[Tuple[float, float]]) -> bool:
        """Advance one control period; True when odometry went out (so a reply is due).

        Take ``command`` (None: none arrived), report the torque in force from now, advance
        one control period under the watchdog and publish.
        """
        if command is not None:
            self.watchdog.command(*command)
        torque = self.watchdog.torque()
        for listener in self.step_listeners:
            listener(self.plant.t_ns, self.plant.state, torque)
        if self.finished:
            self.done = True
            return False
        self.watchdog.advance(self._period_ns)
        self.steps += 1
        return self._publish_state()

    def _run_until_reply_due(self, published: bool) -> None:
        """Lockstep: with no odometry out, no reply can come, so keep stepping."""
        while not published and not self.done:
            published = self._step(None)

    def _start_when_connected(self) -> None:
        if self._started:
            return
        if (self._odom_pub.get_subscription_count() < 1
                or self.count_publishers(self._torque_sub.topic_name) < 1):
            return
        self._started = True
        self._start_timer.cancel()
        self._run_until_reply_due(self._publish_state())

    def _report_waiting(self) -> None:
        if not self._lockstep or self.done:
            return
        self._start_when_connected()
        if not self._started:
            self.get_logger().info(
                f'lockstep: waiting for a subscriber on {self._odom_pub.topic_name} '
                f'({self._odom_pub.get_subscription_count()} now) and a publisher on '
                f'{self._torque_sub.topic_name} '
                f'({self.count_publishers(self._torque_sub.topic_name)} now)')
        elif self._waiting_since is not None and \
                time.monotonic() - self._waiting_since >= WAIT_REPORT_S:
            self.get_logger().info(f'lockstep: waiting for the {self._torque_sub.topic_name} '
                                   f'reply to t = {self.plant.t:.3f} s; not advancing')

    # ------------------------------------------------------------ commands
    def _valid_command(self, msg: Float64MultiArray) -> Optional[Tuple[float, float]]:
        data = msg.data
        if len(data) != 2 or not (math.isfinite(data[0]) and math.isfinite(data[1])):
            self.refused_commands += 1
            now = time.monotonic()
            if now - self._last_warning >= 1.0:
                self._last_warning = now
                self.get_logger().warning(
                    f'refused wheel_torques {list(data)!r}: expected 2 finite values '
                    f'[tau_right, tau_left] in N·m ({self.refused_commands} refused so far)')
            return None
        return float(data[0]), float(data[1])

    def _on_twist(self, msg: TwistStamped) -> None:
        _, v, omega = read_twist(msg)
        if not (math.isfinite(v) and math.isfinite(omega)):
            self.refused_commands += 1
            now = time.monotonic()
            if now - self._last_warning >= 1.0:
                self._last_warning = now
                self.get_logger().warning(
                    f'refused cmd_vel ({v!r}, {omega!r}): expected finite v [m/s] and omega '
                    f'[rad/s] ({self.refused_commands} refused so far)')
            return
        self._take_command((float(v), float(omega)))

    def _on_torque(self, msg: Float64MultiArray) -> None:
        command = self._valid_command(msg)
        if command is None:
            return
        self._take_command(command)

    def _take_command(self, command: Tuple[float, float]) -> None:
        if not self._lockstep:
            self.watchdog.command(*command)
            return
        if self._waiting_since is None or self.done:
            return  # not a reply to a published state
        self._waiting_since = None
        self._run_until_reply_due(self._step(command))

    def _free_running_step(self) -> None:
        if not self.done:
            self._step(None)


def main(args: Optional[List[str]] = None) -> int:
    """The ``plant_node`` executable (``twmr_control.ros.node.run_node``)."""
    return run_node(PlantNode, args)


if __name__ == '__main__':
    raise SystemExit(main())
