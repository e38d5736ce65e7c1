# Copyright 2026 twmr developers
# Licensed under the Apache License, Version 2.0 (see LICENSE).
"""``path_node``: publishes the reference trajectory, and follows live plans.

Topics:
    path (nav_msgs/Path, transient local)   the whole path, for RViz / Foxglove; again on
        every new plan
    reference (nav_msgs/Odometry, transient local, depth 10)
        R = (x_r, y_r, φ_r) in ``frame_id`` and (v_r, ω_r) in the twist, stamped
    reference_accel (geometry_msgs/AccelStamped, transient local, depth 10)
        (v̇_r, ω̇_r) in linear.x and angular.z, with the reference's stamp; only while the
        trajectory has accelerations (not the paper's constant-speed segments)
    ~/goal (geometry_msgs/PoseStamped, transient local)   the trajectory's end pose,
        stamped with the time R gets there (again on a new plan and after a hold)
    plan (``plan_topic``, nav_msgs/Path, in)   a new path: R goes on along it from its
        projection on it, at its current speed (``timed.replan``)
    controller_node/active (std_msgs/Bool, in, transient local)   the controller's status

A plan with fewer than two poses, a non-finite value, another frame than ``frame_id``,
repeated points, farther than ``plan_max_offset_m`` from R, or with a corner the limits
cannot make is refused with a warning (one a second at most) naming the problem, and the
trajectory in force stays. The profile's limits (``speed_mps``, ``max_*``, ``rest_to_rest``)
change live: the trajectory is re-timed from where R is; limits that cannot be met are
refused with the reason.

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

import math
import time
from typing import Any, Dict, List, Optional, Tuple

from geometry_msgs.msg import AccelStamped, PoseStamped
from nav_msgs.msg import Odometry, Path
from rclpy.clock import JumpThreshold
from rclpy.duration import Duration
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from std_msgs.msg import Bool

from twmr_control.core.errors import ParameterError, PathError
from twmr_control.core.time import NS_PER_S, period_ns
from twmr_control.core.trajectory import (
    AnyTrajectory,
    geometry_of,
    Limits,
    PATH_SCHEMA,
    replan,
    trajectory_from_parameters,
)
from twmr_control.core.trajectory.parameters import limits_from_values, LIVE_LIMITS
from twmr_control.core.trajectory.points import AT_REST, ReferencePoint
from twmr_control.core.trajectory.spline import waypoint_spline
from twmr_control.core.trajectory_clock import at_rest, TrajectoryClock
from twmr_control.ros.conversions import (
    fill_accel,
    fill_odometry,
    ns_to_stamp,
    yaw_to_quaternion,
)
from twmr_control.ros.node import (
    ACCEPT,
    current_values,
    declare_schema,
    LATCHED_QOS,
    refuse,
    run_node,
    TwmrNode,
)

WARN_PERIOD_S = 1.0
PATH_QOS = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                      durability=DurabilityPolicy.TRANSIENT_LOCAL)


def plan_points(msg: Path, frame: str) -> List[Tuple[float, float]]:
    """The (x, y) [m] of a plan's poses, or PathError naming what is wrong with it.

    Raises:
        PathError: A frame other than ``frame``, or a non-finite value; too few or repeated
            points are ``spline.check_points``'s.
    """
    if msg.header.frame_id != frame:
        raise PathError(f'plan: expected frame {frame!r}, got {msg.header.frame_id!r}')
    points = []
    for i, pose in enumerate(msg.poses):
        if pose.header.frame_id not in ('', frame):
            raise PathError(f'plan.poses[{i}]: expected frame {frame!r}, got '
                            f'{pose.header.frame_id!r}')
        p, q = pose.pose.position, pose.pose.orientation
        values = (p.x, p.y, p.z, q.x, q.y, q.z, q.w)
        if not all(map(math.isfinite, values)):
            raise PathError(f'plan.poses[{i}]: expected finite values, got {values}')
        points.append((p.x, p.y))
    return points


class PathNode(TwmrNode):
    """Publishes ``trajectory.sample`` (module docstring)."""

    def __init__(self, **kwargs: Any) -> None:
        super().__init__('path_node', **kwargs)
        flat = declare_schema(self, PATH_SCHEMA)
        self.trajectory: AnyTrajectory = trajectory_from_parameters(flat, self.get_name())
        self.limits: Limits = limits_from_values(flat, self.get_name())
        self._max_offset = flat['plan_max_offset_m']
        period = period_ns(flat['control_rate_hz'], f'{self.get_name()}.control_rate_hz')
        self._frame = str(flat['frame_id'])
        self._spacing = flat['path_spacing_m']
        self._last_warning: Dict[str, float] = {}
        self._reference_pub = self.publisher(Odometry, 'reference', LATCHED_QOS)
        self._accel_pub = self.publisher(AccelStamped, 'reference_accel', LATCHED_QOS)
        self._path_pub = self.publisher(Path, 'path', PATH_QOS)
        self._goal_pub = self.publisher(PoseStamped, '~/goal', PATH_QOS)
        self.published_paths = 0
        self._publish_path()
        sim_time = bool(self.get_parameter('use_sim_time').value)
        self.clock = TrajectoryClock(0 if sim_time else self.get_clock().now().nanoseconds)
        if flat['hold_on_controller_timeout']:
            self.subscription(Bool, 'controller_node/active', self._on_controller_active,
                              LATCHED_QOS)
        self.subscription(Path, flat['plan_topic'], self._on_plan, LATCHED_QOS)
        self.add_on_set_parameters_callback(self._on_set_parameters)
        self._msg = Odometry()
        self._msg.header.frame_id = self._frame
        self._msg.child_frame_id = 'reference'
        self._accel_msg = AccelStamped()
        self._accel_msg.header.frame_id = 'reference'
        self._last_ns: Optional[int] = None
        self._period_ns = period
        self.published = 0  # references
        self.published_accel = 0
        self.published_goals = 0
        self.plans = 0  # plans taken
        self.refused: List[str] = []  # why each refused plan was
        self._publish_goal()
        self.publish_reference(self.get_clock().now().nanoseconds)
        if sim_time:
            self._jump_handle = self.get_clock().create_jump_callback(
                JumpThreshold(min_forward=Duration(nanoseconds=1),
                              min_backward=Duration(nanoseconds=-1), on_clock_change=True),
                post_callback=self._on_clock_jump)
        else:
            self.create_timer(period * 1e-9, lambda: self.publish_reference(
                self.get_clock().now().nanoseconds))

    def _warn(self, key: str, text: str) -> None:
        now = time.monotonic()
        if now - self._last_warning.get(key, -math.inf) >= WARN_PERIOD_S:
            self._last_warning[key] = now
            self.get_logger().warning(text)

    def _path_message(self) -> Path:
        path = Path()
        path.header.frame_id = self._frame
        for x, y, phi in self.trajectory.poses(self._spacing):
            pose = PoseStamped()
            pose.header.frame_id = self._frame
            pose.pose.position.x = x
            pose.pose.position.y = y
            yaw_to_quaternion(pose.pose.orientation, phi)
            path.poses.append(pose)
        return path

    def _publish_path(self) -> None:
        self._path_pub.publish(self._path_message())
        self.published_paths += 1

    def _publish_goal(self) -> None:
        """The end pose, stamped with the node time R gets there (``~/goal``)."""
        end = self.trajectory.sample(self.trajectory.duration + 1.0)
        goal = PoseStamped()
        goal.header.frame_id = self._frame
        ns_to_stamp(goal.header.stamp, max(0, self.clock.node_time_ns(
            round(self.trajectory.duration * NS_PER_S))))
        goal.pose.position.x, goal.pose.position.y = end.x, end.y
        yaw_to_quaternion(goal.pose.orientation, end.phi)
        self._goal_pub.publish(goal)
        self.published_goals += 1

    def current_reference(self, now_ns: int) -> ReferencePoint:
        """R in force at node time ``now_ns`` [ns] (at rest while held)."""
        reference = self.trajectory.sample(self.clock.time_ns(now_ns) * 1e-9)
        return at_rest(reference) if self.clock.held else reference

    def _take(self, trajectory: AnyTrajectory, now_ns: int) -> None:
        """Make ``trajectory`` the one in force from ``now_ns`` [ns] (its t = 0)."""
        self.trajectory = trajectory
        self.clock.restart(now_ns)
        self._publish_path()
        self._publish_goal()

    def _on_plan(self, msg: Path) -> None:
        now_ns = self.get_clock().now().nanoseconds
        try:
            path = waypoint_spline(plan_points(msg, self._frame), name='plan.poses')
            trajectory = replan(self.current_reference(now_ns), path, self.limits,
                                self._max_offset)
        except PathError as exc:
            self.refused.append(str(exc))
            self._warn(str(exc), f'plan refused ({exc}); the trajectory in force stays')
            return
        self._take(trajectory, now_ns)
        self.plans += 1
        self.get_logger().info(f'new plan: {len(msg.poses)} poses, {trajectory.length:.3f} m '
                               f'ahead, {trajectory.duration:.2f} s')

    def _on_set_parameters(self, parameters: List[Any]) -> Any:
        """Live limits: checked together, then the trajectory is re-timed from where R is."""
        if not any(p.name in LIVE_LIMITS or p.name == 'plan_max_offset_m' for p in parameters):
            return ACCEPT
        name = self.get_name()
        try:
            values = PATH_SCHEMA.check(current_values(self, PATH_SCHEMA.names, parameters),
                                       name)
            limits = limits_from_values(values, name)
        except ParameterError as exc:
            return refuse(str(exc))
        self._max_offset = values['plan_max_offset_m']
        if limits == self.limits:
            return ACCEPT
        now_ns = self.get_clock().now().nanoseconds
        try:
            trajectory = replan(self.current_reference(now_ns), geometry_of(self.trajectory),
                                limits, math.inf)
        except PathError as exc:
            return refuse(f'{name}: the trajectory cannot be re-timed with these limits: {exc}')
        self.limits = limits
        self._take(trajectory, now_ns)
        return ACCEPT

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
            self._publish_goal()
            self.get_logger().info(f'the controller is back: trajectory resumed after '
                                   f'{held_ns * 1e-9:.3f} s on hold')

    def publish_reference(self, now_ns: int) -> None:
        """Publish R at clock time ``now_ns`` [ns] (at rest while the trajectory is held).

        Its accelerations go first, so that a controller waiting for both gets them as one.
        """
        self._last_ns = now_ns
        trajectory = self.trajectory
        if trajectory.has_accel:
            accel = AT_REST if self.clock.held else \
                trajectory.accel(self.clock.time_ns(now_ns) * 1e-9)
            self._accel_pub.publish(fill_accel(self._accel_msg, now_ns, *accel))
            self.published_accel += 1
        fill_odometry(self._msg, now_ns, *self.current_reference(now_ns))
        self._reference_pub.publish(self._msg)
        self.published += 1


def main(args: Optional[List[str]] = None) -> int:
    """The ``path_node`` executable (``twmr_control.ros.node.run_node``)."""
    return run_node(PathNode, args)


if __name__ == '__main__':
    raise SystemExit(main())
