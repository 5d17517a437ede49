"""SE(2) pose arithmetic."""

from __future__ import annotations

import math

import numpy as np
import pytest

from semantic_nav.geometry import (
    Pose2D,
    interpolate_pose,
    quaternion_from_yaw,
    wrap_angle,
    yaw_from_quaternion,
)


def test_compose_and_between_are_inverse():
    a = Pose2D(1.0, 2.0, math.pi / 2)
    delta = Pose2D(1.0, 0.0, math.pi / 2)
    b = a.compose(delta)
    assert b.x == pytest.approx(1.0) and b.y == pytest.approx(3.0)
    assert b.theta == pytest.approx(-math.pi)  # wrapped to [-pi, pi)
    d = a.between(b)
    assert (d.x, d.y) == pytest.approx((1.0, 0.0))
    assert wrap_angle(d.theta - math.pi / 2) == pytest.approx(0.0)
    ident = a.compose(a.inverse())
    assert (ident.x, ident.y, ident.theta) == pytest.approx((0, 0, 0), abs=1e-12)


def test_transform_points_matches_matrix():
    pose = Pose2D(0.5, -1.0, 0.3)
    pts = np.array([[1.0, 0.0], [0.0, 2.0], [-1.0, -1.0]])
    homog = np.c_[pts, np.ones(3)] @ pose.matrix().T
    np.testing.assert_allclose(pose.transform_points(pts), homog[:, :2])


def test_wrap_and_interpolate_take_the_short_arc():
    assert wrap_angle(3 * math.pi) == pytest.approx(-math.pi)
    np.testing.assert_allclose(wrap_angle(np.array([0.0, 2 * math.pi + 0.1])), [0.0, 0.1])
    mid = interpolate_pose(Pose2D(0, 0, math.pi - 0.1), Pose2D(2, 0, -math.pi + 0.1), 0.5)
    assert mid.x == pytest.approx(1.0)
    assert abs(abs(mid.theta) - math.pi) < 1e-9


@pytest.mark.parametrize('yaw', [0.0, 0.5, -2.0, math.pi - 1e-6])
def test_quaternion_round_trip(yaw):
    assert yaw_from_quaternion(*quaternion_from_yaw(yaw)) == pytest.approx(yaw)
