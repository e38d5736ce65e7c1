# Copyright 2026 twmr developers
# Licensed under the Apache License, Version 2.0 (see LICENSE).
"""Conversions between ROS messages and the core's plain numbers (stamps, poses, odometry)."""
from __future__ import annotations

import math
from typing import Any, Tuple

from twmr_control.core.time import NS_PER_S


def ns_to_stamp(stamp: Any, t_ns: int) -> None:
    """Write integer nanoseconds into a builtin_interfaces/Time in place."""
    stamp.sec, stamp.nanosec = divmod(t_ns, NS_PER_S)


def stamp_to_ns(stamp: Any) -> int:
    """A builtin_interfaces/Time as integer nanoseconds."""
    return stamp.sec * NS_PER_S + stamp.nanosec


def yaw_to_quaternion(orientation: Any, yaw: float) -> None:
    """Heading φ [rad] about z into a geometry_msgs/Quaternion in place."""
    half = 0.5 * yaw
    orientation.x = 0.0
    orientation.y = 0.0
    orientation.z = math.sin(half)
    orientation.w = math.cos(half)


def quaternion_to_yaw(orientation: Any) -> float:
    """Heading φ [rad] of a geometry_msgs/Quaternion (planar robot: rotation about z)."""
    q = orientation
    return math.atan2(2.0 * (q.w * q.z + q.x * q.y), 1.0 - 2.0 * (q.y * q.y + q.z * q.z))


def fill_odometry(msg: Any, t_ns: int, x: float, y: float, phi: float, v: float,
                  omega: float) -> Any:
    """nav_msgs/Odometry: pose of M in ``header.frame_id``, twist (v, ω) in the body frame."""
    ns_to_stamp(msg.header.stamp, t_ns)
    pose = msg.pose.pose
    pose.position.x = x
    pose.position.y = y
    yaw_to_quaternion(pose.orientation, phi)
    msg.twist.twist.linear.x = v
    msg.twist.twist.angular.z = omega
    return msg


def read_odometry(msg: Any) -> Tuple[int, float, float, float, float, float]:
    """(t [ns], x, y, φ, v, ω) from nav_msgs/Odometry."""
    pose = msg.pose.pose
    return (stamp_to_ns(msg.header.stamp), pose.position.x, pose.position.y,
            quaternion_to_yaw(pose.orientation), msg.twist.twist.linear.x,
            msg.twist.twist.angular.z)


def fill_twist(msg: Any, t_ns: int, v: float, omega: float) -> Any:
    """geometry_msgs/TwistStamped: v [m/s] in linear.x, ω [rad/s] in angular.z (body frame)."""
    ns_to_stamp(msg.header.stamp, t_ns)
    msg.twist.linear.x = v
    msg.twist.angular.z = omega
    return msg


def read_twist(msg: Any) -> Tuple[int, float, float]:
    """(t [ns], v [m/s], ω [rad/s]) from geometry_msgs/TwistStamped."""
    return stamp_to_ns(msg.header.stamp), msg.twist.linear.x, msg.twist.angular.z


def fill_accel(msg: Any, t_ns: int, dv: float, domega: float) -> Any:
    """geometry_msgs/AccelStamped: v̇ [m/s²] in linear.x, ω̇ [rad/s²] in angular.z."""
    ns_to_stamp(msg.header.stamp, t_ns)
    msg.accel.linear.x = dv
    msg.accel.angular.z = domega
    return msg


def read_accel(msg: Any) -> Tuple[int, float, float]:
    """(t [ns], v̇ [m/s²], ω̇ [rad/s²]) from geometry_msgs/AccelStamped."""
    return stamp_to_ns(msg.header.stamp), msg.accel.linear.x, msg.accel.angular.z
