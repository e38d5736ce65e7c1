# Copyright 2026 twmr developers
# Licensed under the Apache License, Version 2.0 (see LICENSE).
"""The path node's parameters (``PATH_SCHEMA``) and the trajectory they describe.

``path`` chooses the geometry: ``segments`` (the paper's lines and arcs, with
``smooth_joints``), ``circle``, ``figure_eight``, ``sinusoid`` (sizes in ``shape.*``, placed
by ``start``) or ``waypoints`` (``waypoints_file``, in odom). The speed profile's limits are
``speed_mps`` and the ``max_*`` entries (``profile``). The paper's case, ``segments`` with no
smoothing, no limit and the instant start, is the paper's ``Trajectory`` itself, so its run
is bit-identical to what it always was.
"""
from __future__ import annotations

from dataclasses import replace
from pathlib import Path
from typing import Any, Dict, Mapping, Tuple, Union

from twmr_control.core.errors import ParameterError
from twmr_control.core.parameters import default_config_dir, subtree
from twmr_control.core.pose import Pose2D
from twmr_control.core.robot import ROBOT_PARAMS
from twmr_control.core.schema import FROM_CONFIG, group, Param, Schema
from twmr_control.core.trajectory.paths import (
    circle,
    figure_eight,
    GeometricPath,
    ParametricPath,
    sinusoid,
)
from twmr_control.core.trajectory.profile import check_limits, Limits
from twmr_control.core.trajectory.segment_path import SegmentPath
from twmr_control.core.trajectory.segments import Segment, Trajectory
from twmr_control.core.trajectory.spline import waypoint_spline
from twmr_control.core.trajectory.timed import NaturalTrajectory, TimedTrajectory
from twmr_control.core.trajectory.waypoints import read_waypoints

AnyTrajectory = Union[Trajectory, TimedTrajectory, NaturalTrajectory]
PATHS = ('segments', 'circle', 'figure_eight', 'sinusoid', 'waypoints')
SHAPES = ('circle', 'figure_eight', 'sinusoid')
TIMINGS = ('arc_length', 'natural')
# what changes live (the active trajectory is re-timed from where R is)
LIVE_LIMITS = ('speed_mps', 'max_accel_mps2', 'max_jerk_mps3', 'max_lateral_accel_mps2',
               'max_wheel_speed_radps', 'rest_to_rest')


def _shape(name: str, default: float, text: str) -> Param:
    return Param(name, 'double', default, text, 0.0, 1.0e4, low_open=True, read_only=True)


PATH_SCHEMA = Schema('path_node', (
    Param('control_rate_hz', 'double', FROM_CONFIG, 'reference publishing rate [Hz]', 1.0,
          10000.0, read_only=True),
    *group('robot', (replace(param, description='(the path uses r and b for the wheel speed '
                             'limit) ' + param.description, read_only=True)
                     for param in ROBOT_PARAMS)),
    Param('path', 'string', 'segments', 'the geometry of the path', choices=PATHS,
          read_only=True),
    Param('start.x', 'double', FROM_CONFIG, 'start of R: x [m] (shapes: their origin)',
          read_only=True),
    Param('start.y', 'double', FROM_CONFIG, 'start of R: y [m]', read_only=True),
    Param('start.phi_deg', 'double', FROM_CONFIG, 'start heading of R [deg] (shapes: their '
          'x axis)', read_only=True),
    Param('speed_mps', 'double', FROM_CONFIG, 'reference speed v_r, the largest with a profile '
          '[m/s]', 0.0, 100.0, low_open=True),
    Param('segments', 'string_array', FROM_CONFIG, 'path segments: "line LENGTH_M" or "arc '
          'RADIUS_M ANGLE_DEG" (left > 0)', read_only=True),
    Param('smooth_joints', 'bool', False, 'segments: curvature-continuous joints (kappa '
          'blended over joint_length_m), so omega_r never steps', read_only=True),
    Param('joint_length_m', 'double', 0.5, 'segments: length of a smoothed joint [m]', 0.0,
          1.0e4, low_open=True, read_only=True),
    _shape('shape.radius_m', 1.0, 'circle: radius [m]'),
    _shape('shape.width_m', 4.0, 'figure_eight: width along its x axis [m]'),
    _shape('shape.height_m', 2.0, 'figure_eight: height [m]'),
    _shape('shape.laps', 1.0, 'circle, figure_eight: times round'),
    _shape('shape.amplitude_m', 0.5, 'sinusoid: amplitude [m]'),
    _shape('shape.wavelength_m', 4.0, 'sinusoid: wavelength [m]'),
    _shape('shape.length_m', 8.0, 'sinusoid: length along its x axis [m]'),
    Param('waypoints_file', 'string', '', 'waypoints: a YAML or CSV file of x, y '
          '[, heading_deg] in frame_id (relative: to the working folder, else config/)',
          read_only=True),
    Param('timing', 'string', 'arc_length', 'the time law: the speed profile along the arc '
          'length, or (shapes) along the shape\'s own parameter, peak speed speed_mps',
          choices=TIMINGS, read_only=True),
    Param('max_accel_mps2', 'double', 0.0, 'largest |dv_r/dt| [m/s^2], 0 = constant speed',
          0.0, 1.0e3),
    Param('max_jerk_mps3', 'double', 0.0, 'largest jerk [m/s^3], 0 = none (needs '
          'max_accel_mps2)', 0.0, 1.0e4),
    Param('max_lateral_accel_mps2', 'double', 0.0, 'largest v_r^2 |kappa| [m/s^2], 0 = none',
          0.0, 1.0e3),
    Param('max_wheel_speed_radps', 'double', 0.0, 'largest wheel speed |v +- b omega|/r '
          '[rad/s], 0 = none', 0.0, 1.0e4),
    Param('rest_to_rest', 'bool', False, 'start and end at rest (needs max_accel_mps2); '
          'false: the paper\'s instant start and stop'),
    Param('frame_id', 'string', 'odom', 'frame of the reference, the path and plans',
          read_only=True),
    Param('path_spacing_m', 'double', 0.05, 'spacing of the poses in nav_msgs/Path [m]', 1e-4,
          100.0, read_only=True),
    Param('plan_topic', 'string', 'plan', 'nav_msgs/Path topic of live plans', read_only=True),
    Param('plan_max_offset_m', 'double', 0.5, 'a plan farther than this from the reference '
          'is refused (R would jump) [m]', 0.0, 1.0e4, low_open=True),
    Param('hold_on_controller_timeout', 'bool', True, 'hold the trajectory while the '
          'controller reports no odometry (controller_node/active)', read_only=True),
))


def limits_from_values(values: Mapping[str, Any], prefix: str = 'path_node') -> Limits:
    """The checked ``Limits`` of checked path-node values (``profile.check_limits``).

    Raises:
        ParameterError: Limits that cannot be met together, with the reason.
    """
    return check_limits(Limits(
        max_speed=values['speed_mps'], max_accel=values['max_accel_mps2'],
        max_jerk=values['max_jerk_mps3'], max_lateral_accel=values['max_lateral_accel_mps2'],
        max_wheel_speed=values['max_wheel_speed_radps'], wheel_radius=values['robot.r'],
        half_track=values['robot.b'], rest_to_rest=values['rest_to_rest']), prefix)


def _waypoints_path(values: Mapping[str, Any], prefix: str) -> GeometricPath:
    name = values['waypoints_file']
    if not name:
        raise ParameterError(f'{prefix}.waypoints_file: expected a file with path: waypoints, '
                             'got none')
    file = Path(name)
    if not file.is_absolute() and not file.exists() and (default_config_dir() / file).exists():
        file = default_config_dir() / file
    points = read_waypoints(file)
    return waypoint_spline([(x, y) for x, y, _ in points], points[0][2] if points else None,
                           points[-1][2] if points else None, str(file))


def geometry_from_values(values: Mapping[str, Any], prefix: str = 'path_node') -> GeometricPath:
    """The geometric path of checked path-node values (module docstring)."""
    start = Pose2D.from_mapping(subtree(values, 'start'), f'{prefix}.start')
    shape: Dict[str, Any] = subtree(values, 'shape')
    kind = values['path']
    if kind == 'circle':
        return circle(shape['radius_m'], shape['laps'], start)
    if kind == 'figure_eight':
        return figure_eight(shape['width_m'], shape['height_m'], shape['laps'], start)
    if kind == 'sinusoid':
        return sinusoid(shape['amplitude_m'], shape['wavelength_m'], shape['length_m'], start)
    if kind == 'waypoints':
        return _waypoints_path(values, prefix)
    segments = _segments(values, prefix)
    return SegmentPath(start, segments, values['joint_length_m'] if values['smooth_joints']
                       else 0.0, f'{prefix}.joint_length_m')


def _segments(values: Mapping[str, Any], prefix: str) -> Tuple[Segment, ...]:
    if not values['segments']:
        raise ParameterError(f'{prefix}.segments: expected a list of "line LENGTH_M" / '
                             '"arc RADIUS_M ANGLE_DEG" strings, got []')
    return tuple(Segment.parse(text, f'{prefix}.segments[{i}]')
                 for i, text in enumerate(values['segments']))


def is_paper_case(values: Mapping[str, Any]) -> bool:
    """Whether the values describe the paper's own trajectory (module docstring)."""
    return (values['path'] == 'segments' and not values['smooth_joints']
            and values['timing'] == 'arc_length'
            and values['max_accel_mps2'] == 0.0 and values['max_lateral_accel_mps2'] == 0.0
            and values['max_wheel_speed_radps'] == 0.0 and not values['rest_to_rest'])


def trajectory_from_parameters(flat: Mapping[str, Any],
                               prefix: str = 'path_node') -> AnyTrajectory:
    """The reference trajectory from the path node's parameters.

    Args:
        flat: Dotted names to values; checked against ``PATH_SCHEMA``.
        prefix: What parameter names are reported under (the node's name).

    Raises:
        ParameterError: An unknown, missing or bad parameter, or limits that cannot be met
            together, named ``PREFIX.NAME``.
        ConfigFileError: A waypoint file that cannot be read or parsed (``FILE:LINE``).
        PathError: Waypoints too few or repeated, or a corner the limits cannot make.
    """
    values = PATH_SCHEMA.check(flat, prefix)
    limits = limits_from_values(values, prefix)
    if values['timing'] == 'natural':
        if values['path'] not in SHAPES:
            raise ParameterError(f'{prefix}.timing: expected arc_length for path: '
                                 f'{values["path"]} (natural needs one of {", ".join(SHAPES)}), '
                                 'got natural')
        if limits.max_lateral_accel or limits.max_wheel_speed:
            raise ParameterError(f'{prefix}.timing: expected arc_length with a lateral or '
                                 'wheel speed limit (the natural time law does not slow for '
                                 'curves), got natural')
        shape = geometry_from_values(values, prefix)
        assert isinstance(shape, ParametricPath)
        return NaturalTrajectory(shape, limits)
    if is_paper_case(values):
        start = Pose2D.from_mapping(subtree(values, 'start'), f'{prefix}.start')
        return Trajectory(start, values['speed_mps'], _segments(values, prefix))
    return TimedTrajectory(geometry_from_values(values, prefix), limits)


def geometry_of(trajectory: AnyTrajectory) -> GeometricPath:
    """The geometric path a trajectory runs on (the paper's segments as a ``SegmentPath``)."""
    if isinstance(trajectory, (TimedTrajectory, NaturalTrajectory)):
        return trajectory.path
    return SegmentPath(trajectory.start, trajectory.segments)
