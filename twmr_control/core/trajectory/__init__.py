# Copyright 2026 twmr developers
# Licensed under the Apache License, Version 2.0 (see LICENSE).
"""The reference trajectory: paths, their time parametrisation, the path node's parameters.

- ``points``: ``ReferencePoint`` (R and its velocities) and ``ReferenceAccel``;
- ``segments``: the paper's lines and arcs at constant speed (``Trajectory``);
- ``paths``, ``segment_path``, ``spline``: paths by arc length (shapes, smoothed segments,
  a C² spline through waypoints);
- ``profile``: the speed profile (limits, rest-to-rest or instant start);
- ``timed``: ``TimedTrajectory``, a path along a profile, and ``replan``;
- ``waypoints``: YAML / CSV waypoint files;
- ``parameters``: ``PATH_SCHEMA`` and ``trajectory_from_parameters``.

Pure Python + numpy, no ROS.
"""
from __future__ import annotations

from twmr_control.core.trajectory.parameters import (
    AnyTrajectory,
    geometry_of,
    PATH_SCHEMA,
    trajectory_from_parameters,
)
from twmr_control.core.trajectory.points import ReferenceAccel, ReferencePoint
from twmr_control.core.trajectory.profile import check_limits, Limits
from twmr_control.core.trajectory.segments import Segment, Trajectory
from twmr_control.core.trajectory.timed import replan, TimedTrajectory

__all__ = ['AnyTrajectory', 'check_limits', 'geometry_of', 'Limits', 'PATH_SCHEMA',
           'ReferenceAccel', 'ReferencePoint', 'replan', 'Segment', 'TimedTrajectory',
           'Trajectory', 'trajectory_from_parameters']
