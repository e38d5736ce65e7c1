# Copyright 2026 twmr developers
# Licensed under the Apache License, Version 2.0 (see LICENSE).
"""The reference path (paper Fig. 3) and the heading-error wrap (NOTES §2).

Length and duration of the paper's path, continuity at the joints, the end pose worked out
by hand, right turns, the rest after the end, and ``wrap_angle`` at and around ±π.
"""
from __future__ import annotations

import math

import numpy as np
import pytest

from twmr_control.core.array_math import NUMPY, wrap_angle
from twmr_control.core.parameters import load_parameters, node_parameters
from twmr_control.core.pose import Pose2D
from twmr_control.core.tracking import tracking_error
from twmr_control.core.trajectory import Segment, Trajectory, trajectory_from_parameters

PAPER_SEGMENTS = ['line 2.0', 'arc 2.0 90', 'line 2.0', 'arc 2.0 90', 'line 2.0']


@pytest.fixture(scope='module')
def paper_path() -> Trajectory:
    """The path exactly as config/paper.yaml describes it."""
    return trajectory_from_parameters(node_parameters(load_parameters(), 'path_node'))


def joint_times(path: Trajectory) -> np.ndarray:
    return np.cumsum([segment.length for segment in path.segments])[:-1] / path.speed


def pose(point) -> np.ndarray:
    return np.array([point.x, point.y, point.phi])


def test_paper_path_is_figure_3(paper_path):
    assert paper_path.segments == tuple(
        Segment.parse(text, 'segment') for text in PAPER_SEGMENTS)
    assert paper_path.start == Pose2D(0.25, 0.40, 0.0)
    assert paper_path.speed == 0.05


def test_paper_path_length_and_duration(paper_path):
    np.testing.assert_allclose(paper_path.length, 6.0 + 2.0 * math.pi, rtol=1e-12)
    np.testing.assert_allclose(paper_path.duration, (6.0 + 2.0 * math.pi) / 0.05, rtol=1e-12)
    assert round(paper_path.duration, 2) == 245.66


def test_paper_path_end_pose_by_hand(paper_path):
    """The paper path's end pose, worked out by hand segment by segment.

    (0.25, 0.4, 0) → line 2 → (2.25, 0.4, 0) → left arc R 2 about (2.25, 2.4) →
    (4.25, 2.4, π/2) → line 2 → (4.25, 4.4, π/2) → left arc R 2 about (2.25, 4.4) →
    (2.25, 6.4, π) → line 2 → (0.25, 6.4, π).
    """
    joints = joint_times(paper_path)
    expected = [(2.25, 0.4, 0.0), (4.25, 2.4, math.pi / 2), (4.25, 4.4, math.pi / 2),
                (2.25, 6.4, math.pi)]
    for t, joint in zip(joints, expected):
        np.testing.assert_allclose(pose(paper_path.sample(t)), joint, rtol=0, atol=1e-12)
    end = paper_path.sample(paper_path.duration)
    np.testing.assert_allclose(pose(end), [0.25, 6.4, math.pi], rtol=0, atol=1e-12)


def test_paper_path_midpoints_of_the_arcs(paper_path):
    """Half-way round the first arc: 45° about its centre (2.25, 2.4)."""
    t = (2.0 + math.pi / 2) / paper_path.speed
    point = paper_path.sample(t)
    np.testing.assert_allclose(
        pose(point), [2.25 + 2.0 * math.sin(math.pi / 4), 2.4 - 2.0 * math.cos(math.pi / 4),
                      math.pi / 4], atol=1e-12)
    np.testing.assert_allclose([point.v, point.omega], [0.05, 0.05 / 2.0], rtol=1e-12)
    assert paper_path.sample(1.0).omega == 0.0


@pytest.mark.parametrize('epsilon', [1e-3, 1e-6])
def test_paper_path_continuous_at_joints(paper_path, epsilon):
    """Pose and heading differ by O(ε) across each joint: at most the ground covered in 2ε."""
    joints = joint_times(paper_path)
    assert len(joints) == 4
    for t in joints:
        before, after = pose(paper_path.sample(t - epsilon)), pose(paper_path.sample(t + epsilon))
        distance = math.hypot(*(after[:2] - before[:2]))
        assert distance <= 2.0 * epsilon * paper_path.speed * (1.0 + 1e-6) + 1e-12
        assert abs(after[2] - before[2]) <= 2.0 * epsilon * paper_path.speed / 2.0 + 1e-12
        # the joint itself lies between the two samples
        at = pose(paper_path.sample(t))
        np.testing.assert_allclose(at, 0.5 * (before + after),
                                   atol=2.0 * epsilon * paper_path.speed)


def test_segment_joints_step_the_angular_speed(paper_path):
    first_joint = joint_times(paper_path)[0]
    assert paper_path.sample(first_joint - 1e-6).omega == 0.0
    np.testing.assert_allclose(paper_path.sample(first_joint + 1e-6).omega, 0.025, rtol=1e-12)


@pytest.mark.parametrize('angle_deg, radius', [(-90.0, 2.0), (-30.0, 0.5), (-180.0, 1.0)])
def test_negative_arc_turns_right(angle_deg, radius):
    path = Trajectory.from_strings(Pose2D(0.0, 0.0, 0.0), 0.1, [f'arc {radius} {angle_deg}'])
    angle = math.radians(angle_deg)
    np.testing.assert_allclose(path.length, radius * abs(angle), rtol=1e-12)
    middle = path.sample(path.duration / 2)
    assert middle.omega < 0.0
    np.testing.assert_allclose(middle.omega, -0.1 / radius, rtol=1e-12)
    assert middle.y < 0.0  # right of the start heading
    end = path.sample(path.duration)
    np.testing.assert_allclose(
        pose(end), [radius * math.sin(abs(angle)), -radius * (1.0 - math.cos(angle)), angle],
        atol=1e-12)


def test_left_and_right_arcs_mirror():
    left = Trajectory.from_strings(Pose2D(0.0, 0.0, 0.0), 0.2, ['line 1', 'arc 1.5 60'])
    right = Trajectory.from_strings(Pose2D(0.0, 0.0, 0.0), 0.2, ['line 1', 'arc 1.5 -60'])
    for t in np.linspace(0.0, left.duration, 17):
        a, b = left.sample(t), right.sample(t)
        np.testing.assert_allclose([a.x, a.y, a.phi, a.v, a.omega],
                                   [b.x, -b.y, -b.phi, b.v, -b.omega], atol=1e-12)


@pytest.mark.parametrize('after', [1e-6, 1.0, 100.0, 1e4])
def test_rest_after_the_end(paper_path, after):
    end = paper_path.sample(paper_path.duration)
    later = paper_path.sample(paper_path.duration + after)
    assert later.v == 0.0
    assert later.omega == 0.0
    np.testing.assert_allclose(pose(later), pose(end), rtol=0, atol=1e-12)


def test_rest_before_the_start(paper_path):
    before = paper_path.sample(-1.0)
    assert (before.v, before.omega) == (0.0, 0.0)
    np.testing.assert_allclose(pose(before), [0.25, 0.4, 0.0], atol=0)
    start = paper_path.sample(0.0)
    assert (start.x, start.y, start.phi, start.v) == (0.25, 0.4, 0.0, 0.05)


def test_poses_for_the_path_message(paper_path):
    poses = np.array(paper_path.poses(spacing=0.05))
    np.testing.assert_allclose(poses[0], [0.25, 0.4, 0.0], atol=0)
    np.testing.assert_allclose(poses[-1], [0.25, 6.4, math.pi], atol=1e-12)
    steps = np.hypot(*np.diff(poses[:, :2], axis=0).T)
    assert steps.max() <= 0.05 + 1e-12


# --- wrap of e3 -------------------------------------------------------------------------------

@pytest.mark.parametrize('angle, expected', [
    (math.pi, math.pi),
    (-math.pi, math.pi),
    (3.0 * math.pi, math.pi),
    (-3.0 * math.pi, math.pi),
    (0.0, 0.0),
    (1e-9, 1e-9),
    (-1e-9, -1e-9),
    (0.1, 0.1),
    (-0.1, -0.1),
    (3.0, 3.0),
    (-3.0, -3.0),
    (2.0 * math.pi, 0.0),
    (2.0 * math.pi - 0.1, -0.1),
    (-2.0 * math.pi + 0.1, 0.1),
])
def test_wrap_angle_values(angle, expected):
    np.testing.assert_allclose(wrap_angle(angle), expected, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(wrap_angle(np.array([angle]), NUMPY), [expected],
                               rtol=1e-12, atol=1e-12)


@pytest.mark.parametrize('angle', [math.pi, -math.pi, 3.0 * math.pi, -3.0 * math.pi])
def test_wrap_angle_odd_multiples_of_pi_are_pi_exactly(angle):
    assert wrap_angle(angle) == math.pi
    assert wrap_angle(np.array([angle]), NUMPY)[0] == math.pi


def test_wrap_angle_random_range_and_period():
    angles = np.random.default_rng(11).uniform(-50.0, 50.0, 10_000)
    wrapped = wrap_angle(angles, NUMPY)
    assert np.all(wrapped > -math.pi)
    assert np.all(wrapped <= math.pi)
    turns = (angles - wrapped) / (2.0 * math.pi)
    np.testing.assert_allclose(turns, np.round(turns), atol=1e-9)
    np.testing.assert_allclose([wrap_angle(float(a)) for a in angles[:200]], wrapped[:200],
                               rtol=0, atol=0)


def test_wrap_angle_range_at_float_boundaries():
    """The range (−π, π] holds in floating point too (NOTES §2: e3 wrapped to (−π, π]).

    Checked for angles one ulp either side of ±π and for odd multiples of π a heading may
    accumulate to.
    """
    angles = [np.nextafter(math.pi, 4.0), np.nextafter(math.pi, 0.0),
              np.nextafter(-math.pi, -4.0), np.nextafter(-math.pi, 0.0)]
    angles += [k * math.pi for k in range(-41, 42, 2)]
    for angle in angles:
        wrapped = wrap_angle(float(angle))
        assert -math.pi < wrapped <= math.pi, f'wrap_angle({angle!r}) = {wrapped!r}'
        array = wrap_angle(np.array([angle]), NUMPY)[0]
        assert -math.pi < array <= math.pi, f'wrap_angle([{angle!r}]) = {array!r}'


@pytest.mark.parametrize('phi', [0.05, -2.0, 3.1, 10.0])
def test_tracking_error_heading_wraps(phi):
    e1, e2, e3 = tracking_error(1.0, 2.0, phi, 1.0, 2.0, phi + 2.0 * math.pi - 0.1)
    np.testing.assert_allclose(e3, -0.1, rtol=1e-9)
    np.testing.assert_allclose([e1, e2], [0.0, 0.0], atol=0)


def test_tracking_error_is_the_reference_in_the_robot_frame():
    e1, e2, e3 = tracking_error(1.0, 1.0, math.pi / 2, 1.0, 3.0, math.pi / 2 + 0.2)
    np.testing.assert_allclose([e1, e2, e3], [2.0, 0.0, 0.2], atol=1e-12)
    e1, e2, _ = tracking_error(1.0, 1.0, math.pi / 2, 0.0, 1.0, 0.0)
    np.testing.assert_allclose([e1, e2], [0.0, 1.0], atol=1e-12)  # to the left: e2 > 0
