"""semantic_nav message conversions: grids, poses and the semantic map topics."""

from __future__ import annotations

import math

import numpy as np
import pytest
from test_semantic_map import small_map

from semantic_nav.geometry import Pose2D


def test_pose_round_trip_and_bad_quaternion():
    from geometry_msgs.msg import Pose

    from semantic_nav.ros.conversions import MessageError, pose2d_from_msg, pose2d_to_msg
    pose = Pose2D(1.5, -2.0, 2.5)
    back = pose2d_from_msg(pose2d_to_msg(pose))
    assert (back.x, back.y, back.theta) == pytest.approx((1.5, -2.0, 2.5))
    with pytest.raises(MessageError, match='zero quaternion'):
        zero = Pose()
        zero.orientation.w = 0.0
        pose2d_from_msg(zero)
    bad = pose2d_to_msg(pose)
    bad.position.x = math.nan
    with pytest.raises(MessageError, match='NaN'):
        pose2d_from_msg(bad)


def test_grid_round_trip_and_validation():
    from semantic_nav.ros.conversions import MessageError, grid_from_msg, grid_to_msg
    smap = small_map()
    msg = grid_to_msg(smap.occupancy_state(), smap.geometry, 7)
    geometry, values, stamp = grid_from_msg(msg)
    assert geometry == smap.geometry and stamp == 7
    np.testing.assert_array_equal(values, smap.occupancy_state())
    msg.data = msg.data[:-1]
    with pytest.raises(MessageError, match='cells'):
        grid_from_msg(msg)


def test_semantic_map_survives_the_topics():
    from semantic_nav.ros.conversions import (
        MessageError,
        semantic_map_from_msgs,
        semantic_map_to_msgs,
    )
    smap = small_map()
    occupancy, layers = semantic_map_to_msgs(smap)
    assert set(layers) == {'office', 'corridor', 'kitchen'}
    assert list(occupancy.data[:4]) == [0, 0, 0, 0]  # trinary, as map_server publishes
    back = semantic_map_from_msgs(occupancy, layers, smap.labels)
    np.testing.assert_array_equal(back.occupancy_state(), smap.occupancy_state())
    np.testing.assert_array_equal(back.label_map(), smap.label_map())
    np.testing.assert_allclose(back.layer_probability(), smap.layer_probability(), atol=0.006)
    del layers['kitchen']
    with pytest.raises(MessageError, match='no layer received yet for: kitchen'):
        semantic_map_from_msgs(occupancy, layers, smap.labels)


def test_scan_and_odometry_messages_round_trip():
    from semantic_nav.mapping.scan import LaserScan2D
    from semantic_nav.ros.mapping_conversions import (
        odometry_from_msg,
        odometry_to_msg,
        scan_from_msg,
        scan_to_msg,
    )

    ranges = np.array([1.0, math.nan, math.inf, 0.01, 7.5], np.float32)
    scan = LaserScan2D(1_700_000_000_123_456_789, 'laser', -0.5, -0.25, 0.05, 8.0, ranges)
    msg = scan_to_msg(scan)
    assert msg.angle_max == pytest.approx(-0.5 - 4 * 0.25)   # clockwise scan
    back = scan_from_msg(msg)
    assert (back.stamp_ns, back.frame_id, back.angle_min, back.angle_increment) == (
        scan.stamp_ns, 'laser', -0.5, -0.25)
    np.testing.assert_array_equal(back.ranges, ranges)       # NaN and inf kept
    odom = odometry_to_msg(42, Pose2D(1.0, -2.0, 3.0))
    assert (odom.header.frame_id, odom.child_frame_id) == ('odom', 'base_link')
    stamp, pose = odometry_from_msg(odom)
    assert stamp == 42 and pose.as_array() == pytest.approx([1.0, -2.0, 3.0])
