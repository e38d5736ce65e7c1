# Copyright 2026 twmr developers
# Licensed under the Apache License, Version 2.0 (see LICENSE).
"""Paths by arc length and their time parametrisation, against closed forms.

Lengths and curvatures of the shapes, C² continuity across smoothed joints and spline
knots, the speed profile's limits (speed, acceleration, jerk, lateral acceleration, wheel
speed) never exceeded, rest to rest and the paper's instant start, the reference's
accelerations as derivatives of its velocities, ż_d with them against finite differences,
waypoint files and the bad input of each.
"""
from __future__ import annotations

import math

import numpy as np
import pytest

from twmr_control.core.controller import Gains, kinematic_law, Measurement
from twmr_control.core.errors import ConfigFileError, ParameterError, PathError
from twmr_control.core.parameters import load_parameters, node_parameters
from twmr_control.core.pose import Pose2D
from twmr_control.core.trajectory import (
    check_limits,
    Limits,
    replan,
    TimedTrajectory,
    Trajectory,
    trajectory_from_parameters,
)
from twmr_control.core.trajectory.paths import circle, figure_eight, project, sinusoid
from twmr_control.core.trajectory.points import ReferenceAccel, ReferencePoint
from twmr_control.core.trajectory.segment_path import SegmentPath
from twmr_control.core.trajectory.segments import Segment
from twmr_control.core.trajectory.spline import waypoint_spline
from twmr_control.core.trajectory.timed import NaturalTrajectory
from twmr_control.core.trajectory.waypoints import read_waypoints

PAPER = tuple(Segment.parse(text, 's') for text in
              ['line 2.0', 'arc 2.0 90', 'line 2.0', 'arc 2.0 90', 'line 2.0'])
ORIGIN = Pose2D(0.0, 0.0, 0.0)


def path_flat(**changes):
    flat = node_parameters(load_parameters(), 'path_node')
    flat.update(changes)
    return flat


# --- geometry -------------------------------------------------------------------------------

def test_circle_closed_form():
    path = circle(1.5, 2.0, Pose2D(1.0, -1.0, 0.3))
    assert path.length == pytest.approx(2.0 * 2.0 * math.pi * 1.5, rel=1e-13)
    s = np.linspace(0.0, path.length, 101)
    p = path.at(s)
    np.testing.assert_allclose(p.kappa, 1.0 / 1.5, rtol=1e-12)
    np.testing.assert_allclose(p.dkappa, 0.0, atol=1e-12)
    np.testing.assert_allclose(p.phi, 0.3 + s / 1.5, atol=1e-10)  # unwrapped over two laps
    centre = np.array([1.0 - 1.5 * math.sin(0.3), -1.0 + 1.5 * math.cos(0.3)])
    np.testing.assert_allclose(np.hypot(p.x - centre[0], p.y - centre[1]), 1.5, rtol=1e-12)


def test_figure_eight_is_the_lemniscate_of_gerono():
    path = figure_eight(4.0, 2.0, 1.0, ORIGIN)
    u = path.parameter(np.linspace(0.0, path.length, 57))
    p = path.at(np.linspace(0.0, path.length, 57))
    np.testing.assert_allclose(p.x, 2.0 * np.sin(u), atol=1e-12)
    np.testing.assert_allclose(p.y, np.sin(u) * np.cos(u) * 2.0, atol=1e-12)
    # arc length by brute force: the polygon of a million points
    fine = np.linspace(0.0, 2.0 * math.pi, 1_000_001)
    polygon = np.hypot(np.diff(2.0 * np.sin(fine)), np.diff(np.sin(2.0 * fine))).sum()
    assert path.length == pytest.approx(polygon, rel=1e-9)
    assert float(path.at(0.0).phi) == pytest.approx(math.pi / 4.0)
    quarter = path.at(path.arc_length_of(math.pi / 2.0))   # the tip of the right lobe
    assert float(quarter.kappa) == pytest.approx(-0.5, rel=1e-10)  # turning right, R = 2 m
    assert float(quarter.x) == pytest.approx(2.0, abs=1e-12)


def test_sinusoid_curvature_closed_form():
    path = sinusoid(0.5, 4.0, 8.0, ORIGIN)
    s = np.linspace(0.0, path.length, 33)
    p = path.at(s)
    k = 2.0 * math.pi / 4.0
    slope = 0.5 * k * np.cos(k * p.x)
    np.testing.assert_allclose(p.y, 0.5 * np.sin(k * p.x), atol=1e-12)
    np.testing.assert_allclose(p.kappa, -0.5 * k * k * np.sin(k * p.x) / (1 + slope ** 2) ** 1.5,
                               atol=1e-10)


@pytest.mark.parametrize('make', [lambda: figure_eight(4.0, 2.0, 1.0, ORIGIN),
                                  lambda: SegmentPath(ORIGIN, PAPER, 0.5),
                                  lambda: waypoint_spline([(0, 0), (1, 0), (2, 1), (3, 1),
                                                           (3.5, 2.5)])])
def test_heading_and_curvature_are_derivatives(make):
    """dφ/ds = κ, dκ/ds = κ' and (dx/ds, dy/ds) = (cos φ, sin φ), by central differences."""
    path = make()
    s = np.linspace(0.05, path.length - 0.05, 400)
    h = 1e-5
    ahead, behind, here = path.at(s + h), path.at(s - h), path.at(s)
    np.testing.assert_allclose((ahead.x - behind.x) / (2 * h), np.cos(here.phi), atol=1e-6)
    np.testing.assert_allclose((ahead.y - behind.y) / (2 * h), np.sin(here.phi), atol=1e-6)
    np.testing.assert_allclose((ahead.phi - behind.phi) / (2 * h), here.kappa, atol=1e-6)
    smooth = np.abs(ahead.dkappa - behind.dkappa) < 1e-3   # away from steps of κ'
    np.testing.assert_allclose(((ahead.kappa - behind.kappa) / (2 * h))[smooth],
                               here.dkappa[smooth], atol=1e-5)


def test_smoothed_joints_are_curvature_continuous():
    path = SegmentPath(Pose2D(0.25, 0.4, 0.0), PAPER, 0.5)
    assert path.length == pytest.approx(6.0 + 2.0 * math.pi, rel=1e-13)
    joints = np.cumsum([seg.length for seg in PAPER])[:-1]
    for joint in joints:
        for edge in (joint - 0.25, joint, joint + 0.25):
            before, after = path.at(edge - 1e-9), path.at(edge + 1e-9)
            for a, b in zip(before, after):
                assert float(a) == pytest.approx(float(b), abs=1e-7)   # x, y, φ, κ, κ'
    # past each transition the heading is the raw path's (its turns are kept)
    raw = SegmentPath(Pose2D(0.25, 0.4, 0.0), PAPER, 0.0)
    np.testing.assert_allclose(path.at(joints + 0.25).phi, raw.at(joints + 0.25).phi,
                               atol=1e-12)
    step = raw.at(joints[0] + 1e-9).kappa - raw.at(joints[0] - 1e-9).kappa
    assert float(step) == pytest.approx(0.5)  # without blends κ steps
    end = raw.at(raw.length)
    assert (float(end.x), float(end.y)) == pytest.approx((0.25, 6.4), abs=1e-12)


def test_a_blend_longer_than_its_segment_is_refused():
    with pytest.raises(ParameterError, match=r'path_node.joint_length_m: expected at most 4 m'):
        trajectory_from_parameters(path_flat(smooth_joints=True, joint_length_m=5.0))


def test_spline_is_c2_at_its_knots_and_passes_through_the_points():
    points = [(0.0, 0.0), (1.0, 0.2), (2.0, 1.0), (2.5, 2.0), (2.0, 3.0)]
    path = waypoint_spline(points, start_heading=0.0)
    knots = [project(path, x, y) for x, y in points]
    for (x, y), s in zip(points, knots):
        p = path.at(s)
        assert math.hypot(float(p.x) - x, float(p.y) - y) < 1e-9
    assert float(path.at(0.0).phi) == pytest.approx(0.0, abs=1e-12)
    assert float(path.at(path.length).kappa) == pytest.approx(0.0, abs=1e-9)  # natural end
    for s in knots[1:-1]:
        before, after = path.at(s - 1e-9), path.at(s + 1e-9)
        for a, b in zip(before[:4], after[:4]):   # x, y, φ, κ continuous; κ' may step
            assert float(a) == pytest.approx(float(b), abs=1e-6)


@pytest.mark.parametrize('points, match', [
    ([(0.0, 0.0)], 'expected at least 2 points, got 1'),
    ([(0.0, 0.0), (math.nan, 1.0)], r'\[1\]: expected finite x and y'),
    ([(0.0, 0.0), (1.0, 0.0), (1.0, 0.0)], r'\[2\]: expected a point apart from the one '
                                           'before, got a repeated point'),
])
def test_bad_waypoints_are_refused(points, match):
    with pytest.raises(PathError, match=match):
        waypoint_spline(points)


# --- waypoint files -------------------------------------------------------------------------

def test_waypoint_files_yaml_and_csv(tmp_path):
    yaml_file = tmp_path / 'w.yaml'
    yaml_file.write_text('waypoints:\n  - [0.0, 0.0, 90.0]\n  - {x: 1.0, y: 1.0}\n'
                         '  - [2.0, 1.0]\n')
    csv_file = tmp_path / 'w.csv'
    csv_file.write_text('# a path\nx,y,heading_deg\n0,0,90\n1,1\n\n2,1\n')
    for file in (yaml_file, csv_file):
        points = read_waypoints(file)
        assert [p[:2] for p in points] == [(0.0, 0.0), (1.0, 1.0), (2.0, 1.0)]
        assert points[0][2] == pytest.approx(math.pi / 2) and points[1][2] is None
    trajectory = trajectory_from_parameters(path_flat(path='waypoints',
                                                      waypoints_file=str(csv_file)))
    assert float(trajectory.sample(0.0).phi) == pytest.approx(math.pi / 2)


@pytest.mark.parametrize('name, text, line', [
    ('a.csv', 'x,y\n0,0\n1,oops\n', 3),
    ('b.csv', '0,0\n1\n', 2),
    ('c.yaml', '- [0, 0]\n- [1, 1]\n- [2, nope]\n', 3),
    ('d.yaml', '- [0, 0]\n- {x: 1}\n', 2),
    ('e.yaml', '- [0, 0]\n- [1, 1\n', 3),
])
def test_a_waypoint_file_that_does_not_parse_names_the_file_and_line(tmp_path, name, text,
                                                                     line):
    file = tmp_path / name
    file.write_text(text)
    with pytest.raises(ConfigFileError, match=rf'{name}:{line}: '):
        read_waypoints(file)


# --- speed profile --------------------------------------------------------------------------

LIMITS = Limits(max_speed=0.5, max_accel=0.3, max_jerk=0.6, max_lateral_accel=0.2,
                max_wheel_speed=3.0, wheel_radius=0.16, half_track=0.39, rest_to_rest=True)


def sampled(trajectory, dt=0.002):
    t = np.arange(-0.1, trajectory.duration + 0.2, dt)
    points = [trajectory.sample_with_accel(float(ti)) for ti in t]
    reference = np.array([p[0] for p in points])
    accel = np.array([p[1] for p in points])
    return t, reference, accel


@pytest.mark.parametrize('path', [SegmentPath(ORIGIN, PAPER, 0.5),
                                  figure_eight(4.0, 2.0, 1.0, ORIGIN),
                                  waypoint_spline([(0, 0), (1, 0), (1.5, 0.6), (1.0, 1.2),
                                                   (0.0, 1.2)])])
def test_profile_limits_are_never_exceeded(path):
    trajectory = TimedTrajectory(path, LIMITS)
    t, ref, acc = sampled(trajectory)
    v, omega = ref[:, 3], ref[:, 4]
    kappa = np.asarray(path.at([trajectory.arc_length(float(ti)) for ti in t]).kappa)
    slack = 1.0 + 1e-6
    assert v.max() <= LIMITS.max_speed * slack and v.min() >= 0.0
    assert np.abs(acc[:, 0]).max() <= LIMITS.max_accel * slack
    jerk = np.diff(acc[:, 0]) / np.diff(t)
    assert np.abs(jerk).max() <= LIMITS.max_jerk * slack
    assert (v ** 2 * np.abs(kappa)).max() <= LIMITS.max_lateral_accel * slack
    wheels = np.abs(np.stack([v + 0.39 * omega, v - 0.39 * omega])) / 0.16
    assert wheels.max() <= LIMITS.max_wheel_speed * slack
    # rest to rest: at rest before, at the start, at the end and after, at the ends of the path
    assert (v[0], v[-1], omega[-1], acc[0, 0], acc[-1, 0]) == (0.0, 0.0, 0.0, 0.0, 0.0)
    start, end = path.at(0.0), path.at(path.length)
    assert ref[0, :2] == pytest.approx([float(start.x), float(start.y)], abs=1e-12)
    assert ref[-1, :2] == pytest.approx([float(end.x), float(end.y)], abs=1e-9)


def test_accelerations_are_the_derivatives_of_the_velocities():
    trajectory = TimedTrajectory(figure_eight(4.0, 2.0, 1.0, ORIGIN), LIMITS)
    h = 1e-5
    for t in np.linspace(0.5, trajectory.duration - 0.5, 60):
        ahead, behind = trajectory.sample(t + h), trajectory.sample(t - h)
        accel = trajectory.accel(t)
        assert accel.dv == pytest.approx((ahead.v - behind.v) / (2 * h), abs=1e-5)
        assert accel.domega == pytest.approx((ahead.omega - behind.omega) / (2 * h), abs=1e-5)
        here = trajectory.sample(t)   # R moves as a unicycle: ẋ_r = v_r cos φ_r, …
        assert (ahead.x - behind.x) / (2 * h) == pytest.approx(here.v * math.cos(here.phi),
                                                               abs=1e-6)
        assert (ahead.phi - behind.phi) / (2 * h) == pytest.approx(here.omega, abs=1e-6)


def test_natural_time_law_of_the_figure_eight():
    """U = Ω t in the cruise: the speed peaks at the crossing at max_speed."""
    limits = Limits(max_speed=0.5)
    trajectory = NaturalTrajectory(figure_eight(4.0, 2.0, 2.0, ORIGIN), limits)
    omega = 0.5 / math.hypot(2.0, 2.0)
    assert trajectory.duration == pytest.approx(4.0 * math.pi / omega, rel=1e-12)
    for t in np.linspace(0.0, trajectory.duration, 23):
        u = omega * t
        point = trajectory.sample(t)
        if t < trajectory.duration:
            assert (point.x, point.y) == pytest.approx((2.0 * math.sin(u), math.sin(2 * u)),
                                                       abs=1e-12)
            speed = math.hypot(2.0 * math.cos(u), 2.0 * math.cos(2 * u)) * omega
            assert point.v == pytest.approx(speed, rel=1e-12)


def test_instant_start_is_kept_without_an_acceleration_limit():
    trajectory = TimedTrajectory(SegmentPath(ORIGIN, PAPER, 0.5), Limits(max_speed=0.05))
    assert trajectory.sample(-0.01).v == 0.0
    assert trajectory.sample(0.0).v == 0.05 and trajectory.accel(0.0).dv == 0.0
    assert trajectory.duration == pytest.approx((6.0 + 2.0 * math.pi) / 0.05)
    # with an acceleration limit but not rest to rest: instant start at the speed limit
    limited = TimedTrajectory(SegmentPath(ORIGIN, PAPER, 0.5), Limits(0.05, max_accel=0.05))
    assert limited.sample(0.0).v == pytest.approx(0.05)


def test_the_paper_case_is_the_papers_trajectory():
    """Defaults (segments, no smoothing, no limit, instant start): the paper's own class."""
    trajectory = trajectory_from_parameters(path_flat())
    assert type(trajectory) is Trajectory and not trajectory.has_accel
    smoothed = trajectory_from_parameters(path_flat(smooth_joints=True))
    assert isinstance(smoothed, TimedTrajectory) and smoothed.has_accel


@pytest.mark.parametrize('changes, match', [
    (dict(max_jerk_mps3=1.0), r'path_node.max_jerk_mps3: expected 0 without an acceleration'),
    (dict(rest_to_rest=True), r'path_node.rest_to_rest: expected false without an accel'),
    (dict(speed_mps=0.0), r'path_node.speed_mps: expected a value > 0, got 0'),
    (dict(max_accel_mps2=-1.0), r'path_node.max_accel_mps2: expected a value >= 0, got -1'),
    (dict(timing='natural'), r'path_node.timing: expected arc_length for path: segments'),
])
def test_infeasible_limits_are_refused_with_the_reason(changes, match):
    with pytest.raises(ParameterError, match=match):
        trajectory_from_parameters(path_flat(**changes))


def test_check_limits_is_the_one_cross_field_check():
    with pytest.raises(ParameterError, match='max_jerk_mps3'):
        check_limits(Limits(0.5, max_jerk=1.0))
    assert check_limits(LIMITS) is LIMITS


# --- replanning -----------------------------------------------------------------------------

def test_replan_starts_at_the_projection_with_the_current_speed():
    old = TimedTrajectory(SegmentPath(ORIGIN, (Segment(4.0, 0.0),), 0.0),
                          Limits(0.4, max_accel=0.5, max_jerk=1.0, rest_to_rest=True))
    reference = old.sample(3.0)
    assert 0.0 < reference.v <= 0.4
    new_path = waypoint_spline([(reference.x - 0.5, 0.0), (reference.x, 0.0),
                                (reference.x + 1.0, 0.2), (reference.x + 2.0, 0.5)])
    new = replan(reference, new_path, old.limits, max_offset=0.5)
    first = new.sample(0.0)
    assert (first.x, first.y) == pytest.approx((reference.x, reference.y), abs=1e-9)
    assert first.v == pytest.approx(reference.v, rel=1e-9)
    assert new.accel(0.0).dv == pytest.approx(0.0, abs=1e-12)


def test_replan_refuses_a_jump_and_a_corner_the_limits_cannot_make():
    reference = ReferencePoint(0.0, 0.0, 0.0, 0.4, 0.0)
    limits = Limits(0.4, max_accel=0.5, max_jerk=1.0, max_lateral_accel=0.2,
                    rest_to_rest=True)
    far = waypoint_spline([(0.0, 1.0), (2.0, 1.0)])
    with pytest.raises(PathError, match='within 0.5 m of the reference, got 1 m away'):
        replan(reference, far, limits, 0.5)
    corner = waypoint_spline([(0.0, 0.0), (0.05, 0.0), (0.06, 0.05), (0.0, 0.1)])
    with pytest.raises(PathError, match='a corner the limits cannot make'):
        replan(reference, corner, limits, 0.5)


# --- ż_d with the reference's accelerations (Eq. 18') ---------------------------------------

def test_desired_velocity_rate_with_accelerations_against_finite_differences():
    """Robot on an arc, R on the figure-eight: ż_d of Eq. 18' is the derivative of z_d."""
    gains = Gains(C1=10.0, C2=16.0, C3=0.9, Q=(15.0, 20.0), P=(1.5, 1.7), K_v=(1.5, 1.5))
    trajectory = TimedTrajectory(figure_eight(4.0, 2.0, 1.0, ORIGIN), LIMITS)
    v, omega = 0.3, 0.2

    def robot(t):
        phi = 0.7 + omega * t
        return Measurement(0.02 + v / omega * (math.sin(phi) - math.sin(0.7)),
                           -0.01 - v / omega * (math.cos(phi) - math.cos(0.7)), phi, v, omega)

    h = 1e-6
    for t in (1.0, 2.5, 4.0, 7.0):
        *_, dv_d, domega_d = kinematic_law(gains, robot(t), trajectory.sample(t),
                                           trajectory.accel(t))
        ahead = kinematic_law(gains, robot(t + h), trajectory.sample(t + h))
        behind = kinematic_law(gains, robot(t - h), trajectory.sample(t - h))
        assert dv_d == pytest.approx((ahead[3] - behind[3]) / (2 * h), rel=1e-5, abs=1e-7)
        assert domega_d == pytest.approx((ahead[4] - behind[4]) / (2 * h), rel=1e-5, abs=1e-7)
        without = kinematic_law(gains, robot(t), trajectory.sample(t), None)
        assert without[5:] != pytest.approx((dv_d, domega_d), abs=1e-6)   # they matter
    zero = kinematic_law(gains, robot(1.0), trajectory.sample(1.0), ReferenceAccel(0.0, 0.0))
    assert zero == kinematic_law(gains, robot(1.0), trajectory.sample(1.0), None)


# --- the accelerations paired with the reference ---------------------------------------------

def test_pairing_takes_the_accelerations_of_the_reference_used():
    from twmr_control.core.pairing import Odometry, OdometryPairing
    reference = ReferencePoint(0.0, 0.0, 0.0, 0.1, 0.0)
    pairing = OdometryPairing(True, 10 ** 10, 0.2)
    pairing.add_reference(1000, reference, 0.0)
    assert pairing.add_odometry(Odometry(1000, 0.0, 0.0, 0.0, 0.0, 0.0), 0.0).accel is None
    pairing.add_accel(2000, ReferenceAccel(0.5, 0.1), 0.0)      # the stream starts
    pairing.add_reference(2000, reference, 0.0)
    pair = pairing.add_odometry(Odometry(2000, 0.0, 0.0, 0.0, 0.0, 0.0), 0.0)
    assert pair.accel == (0.5, 0.1)
    pairing.add_reference(3000, reference, 0.0)                 # its accelerations are late:
    assert pairing.add_odometry(Odometry(3000, 0.0, 0.0, 0.0, 0.0, 0.0), 0.0) is None  # waits
    assert pairing.add_accel(3000, ReferenceAccel(0.2, 0.0), 0.0).accel == (0.2, 0.0)
    assert pairing.add_accel(4000, ReferenceAccel(math.nan, 0.0), 0.0) is None  # dropped
    carried = OdometryPairing(False, 10 ** 10, 0.2)
    carried.add_reference(1000, reference, 0.0)
    carried.add_accel(1000, ReferenceAccel(0.3, 0.0), 0.0)
    pair = carried.add_odometry(Odometry(5000, 0.0, 0.0, 0.0, 0.0, 0.0), 0.0)
    assert pair.accel == (0.3, 0.0)                             # held along the carry
    assert pair.reference.x == pytest.approx(0.1 * 4000e-9)
