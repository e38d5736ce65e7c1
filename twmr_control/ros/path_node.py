# Copyright 2026 twmr developers
# Licensed under the Apache License, Version 2.0 (see LICENSE).
"""``path_node``: publishes the reference trajectory.

Topics:
    path (nav_msgs/Path, transient local)   the whole path once, for RViz / Foxglove
    reference (nav_msgs/Odometry, transient local, depth 10)
        R = (x_r, y_r, φ_r) in ``frame_id`` and (v_r, ω_r) in the twist, stamped
    controller_node/active (std_msgs/Bool, in, transient local)   the controller's status

With ``hold_on_controller_timeout`` (default): when the controller reports False (it has
had no odometry for its odometry timeout) the trajectory's time stops and R waits where it
is, at rest; on True the trajectory goes on from there (``TrajectoryClock``), so after an
outage the robot is not asked to catch up v_r times its length.

``reference`` is published at the control period on the node's clock, and once at start.
Under sim time the trajectory's t = 0 is sim time 0, and the node publishes from its own
/clock subscription whenever the clock reaches the next period, stamped with the clock
time: so for every odometry stamp t_k of a lockstep plant a reference stamped t_k exists.
It listens through a jump callback on its own sim-time clock, which runs inside the
/clock callback (a sim-time timer would publish one executor wake-up later, a second /clock
subscription would cost one more message per step). On wall time a timer publishes, and
t = 0 is the moment the node started.
"""
from __future__ import annotations

from typing import Any, List, Optional

from geometry_msgs.msg import PoseStamped
from nav_msgs.msg import Odometry, Path
from rclpy.clock import JumpThreshold
from rclpy.duration import Duration
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from std_msgs.msg import Bool

from twmr_control.core.time import period_ns
from twmr_control.core.trajectory import PATH_SCHEMA, Trajectory, trajectory_from_parameters
from twmr_control.core.trajectory_clock import at_rest, TrajectoryClock
from twmr_control.ros.conversions import fill_odometry, yaw_to_quaternion
from twmr_control.ros.node import declare_schema, LATCHED_QOS, run_node, TwmrNode

class PathNode(TwmrNode):
    """Publishes ``Trajectory.sample`` (module docstring)."""

    def __init__(self, **kwargs: Any) -> None:
        super().__init__('path_node', **kwargs)
        flat = declare_schema(self, PATH_SCHEMA)
        self.trajectory: Trajectory = trajectory_from_parameters(flat, self.get_name())
        period = period_ns(flat['control_rate_hz'], f'{self.get_name()}.control_rate_hz')
        self._frame = str(flat['frame_id'])
        self._reference_pub = self.publisher(Odometry, 'reference', LATCHED_QOS)
        path_pub = self.publisher(Path, 'path', QoSProfile(
            depth=1, reliability=ReliabilityPolicy.RELIABLE,
            durability=DurabilityPolicy.TRANSIENT_LOCAL))
        path_pub.publish(self._path_message(flat['path_spacing_m']))
        sim_time = bool(self.get_parameter('use_sim_time').value)
        self.clock = TrajectoryClock(0 if sim_time else self.get_clock().now().nanoseconds)
        if flat['hold_on_controller_timeout']:
            self.subscription(Bool, 'controller_node/active', self._on_controller_active,
                              LATCHED_QOS)
        self._msg = Odometry()
        self._msg.header.frame_id = self._frame
        self._msg.child_frame_id = 'reference'
        self._last_ns: Optional[int] = None
        self._period_ns = period
        self.published = 0  # references
        self.publish_reference(self.get_clock().now().nanoseconds)
        if sim_time:
            self._jump_handle = self.get_clock().create_jump_callback(
                JumpThreshold(min_forward=Duration(nanoseconds=1),
                              min_backward=Duration(nanoseconds=-1), on_clock_change=True),
                post_callback=self._on_clock_jump)
        else:
            self.create_timer(period * 1e-9, lambda: self.publish_reference(
                self.get_clock().now().nanoseconds))

    def _path_message(self, spacing: float) -> Path:
        path = Path()
        path.header.frame_id = self._frame
        for x, y, phi in self.trajectory.poses(spacing):
            pose = PoseStamped()
            pose.header.frame_id = self._frame
            pose.pose.position.x = x
            pose.pose.position.y = y
            yaw_to_quaternion(pose.pose.orientation, phi)
            path.poses.append(pose)
        return path

    def _on_clock_jump(self, jump: Any) -> None:
        now_ns = self.get_clock().now().nanoseconds
        if self._last_ns is not None and now_ns < self._last_ns:
            # a clock jump back (a bag looping) restarts the trajectory, still held if it was
            held = self.clock.held
            self.clock.reset()
            if held:
                self.clock.hold(now_ns)
            self.publish_reference(now_ns)
        elif self._last_ns is None or now_ns >= self._last_ns + self._period_ns:
            self.publish_reference(now_ns)

    def _on_controller_active(self, msg: Bool) -> None:
        now_ns = self.get_clock().now().nanoseconds
        if not msg.data and not self.clock.held:
            self.clock.hold(now_ns)
            self.get_logger().warning(
                f'the controller has no odometry: trajectory held at '
                f'{self.clock.time_ns(now_ns) * 1e-9:.3f} s, the reference waits at rest')
        elif msg.data and self.clock.held:
            held_ns = self.clock.resume(now_ns)
            self.get_logger().info(f'the controller is back: trajectory resumed after '
                                   f'{held_ns * 1e-9:.3f} s on hold')

    def publish_reference(self, now_ns: int) -> None:
        """Publish R at clock time ``now_ns`` [ns] (at rest while the trajectory is held)."""
        self._last_ns = now_ns
        reference = self.trajectory.sample(self.clock.time_ns(now_ns) * 1e-9)
        if self.clock.held:
            reference = at_rest(reference)
        fill_odometry(self._msg, now_ns, *reference)
        self._reference_pub.publish(self._msg)
        self.published += 1


def main(args: Optional[List[str]] = None) -> int:
    return run_node(PathNode, args)


if __name__ == '__main__':
    raise SystemExit(main())
