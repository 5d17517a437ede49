"""Message <-> core conversions of the semantic mapper: laser scans, odometry, localizer poses
and the label visualisation.

Each message is converted once, here; the core sees only
:class:`~semantic_nav.mapping.scan.LaserScan2D`, :class:`~semantic_nav.geometry.Pose2D`,
stamps in nanoseconds and numpy arrays.
"""

from __future__ import annotations

import array
import math

import numpy as np
from geometry_msgs.msg import Point, PoseWithCovarianceStamped, TransformStamped
from nav_msgs.msg import Odometry
from sensor_msgs.msg import LaserScan
from std_msgs.msg import ColorRGBA
from visualization_msgs.msg import Marker, MarkerArray

from semantic_nav.geometry import Pose2D, planar_covariance, quaternion_from_yaw
from semantic_nav.mapping.mapper import RobotPose
from semantic_nav.mapping.scan import LaserScan2D, ScanError, scan_from_fields
from semantic_nav.ros.conversions import MessageError, pose2d_from_msg, pose2d_to_msg
from semantic_nav.semantic_map import UNKNOWN, SemanticMap
from semantic_perception.ros.conversions import ns_to_stamp, stamp_to_ns

LABELS_TOPIC = 'semantic_map/labels'
TRAJECTORY_TOPIC = 'semantic_map/trajectory'
ROBOT_POSE_TOPIC = 'semantic_map/robot_pose'
MAP_TO_ODOM_TOPIC = 'semantic_map/map_to_odom'


def scan_from_msg(msg: LaserScan) -> LaserScan2D:
    """``sensor_msgs/LaserScan`` -> LaserScan2D; MessageError naming the problem."""
    try:
        return scan_from_fields(stamp_to_ns(msg.header.stamp), msg.header.frame_id,
                                msg.angle_min, msg.angle_max, msg.angle_increment,
                                msg.range_min, msg.range_max, msg.ranges, msg.intensities)
    except ScanError as exc:
        raise MessageError(str(exc)) from exc


def scan_to_msg(scan: LaserScan2D) -> LaserScan:
    """LaserScan2D -> ``sensor_msgs/LaserScan`` (the inverse of :func:`scan_from_msg`; for
    simulators, tests and tools that publish scans)."""
    msg = LaserScan()
    msg.header.stamp = ns_to_stamp(scan.stamp_ns)
    msg.header.frame_id = scan.frame_id
    msg.angle_min = float(scan.angle_min)
    msg.angle_increment = float(scan.angle_increment)
    msg.angle_max = float(scan.angle_min + scan.angle_increment * (scan.size - 1))
    msg.range_min, msg.range_max = float(scan.range_min), float(scan.range_max)
    msg.ranges = array.array('f', np.ascontiguousarray(scan.ranges, np.float32).tobytes())
    return msg


def odometry_to_msg(stamp_ns: int, pose: Pose2D, frame_id: str = 'odom',
                    child_frame_id: str = 'base_link') -> Odometry:
    """A planar odometry pose -> ``nav_msgs/Odometry`` (no twist, no covariance)."""
    msg = Odometry()
    msg.header.stamp = ns_to_stamp(stamp_ns)
    msg.header.frame_id = frame_id
    msg.child_frame_id = child_frame_id
    msg.pose.pose = pose2d_to_msg(pose)
    return msg


def odometry_from_msg(msg: Odometry) -> tuple[int, Pose2D]:
    """(stamp_ns, pose of the child frame in the odometry frame)."""
    return stamp_to_ns(msg.header.stamp), pose2d_from_msg(msg.pose.pose)


def pose_with_covariance_from_msg(msg: PoseWithCovarianceStamped
                                  ) -> tuple[int, Pose2D, np.ndarray | None]:
    """(stamp_ns, pose, (3, 3) covariance over x, y, yaw or None if it is all zeros)."""
    return (stamp_to_ns(msg.header.stamp), pose2d_from_msg(msg.pose.pose),
            planar_covariance(msg.pose.covariance))


# x, y, yaw of a planar covariance -> rows/columns 0, 1, 5 of geometry_msgs' 6x6
# (x, y, z, roll, pitch, yaw); z, roll and pitch stay 0, as AMCL and slam_toolbox publish them
# (a large value there makes RViz draw a tall covariance ellipsoid).
_PLANAR_INDEX = (0, 1, 5)


def robot_pose_to_msg(robot: RobotPose, map_frame: str) -> PoseWithCovarianceStamped:
    """The mapper's map-frame robot pose as ``PoseWithCovarianceStamped`` (the message AMCL
    publishes on ``amcl_pose``); a covariance iSAM2 could not give becomes all zeros, the
    message convention for "unknown"."""
    msg = PoseWithCovarianceStamped()
    msg.header.stamp = ns_to_stamp(robot.stamp_ns)
    msg.header.frame_id = map_frame
    msg.pose.pose = pose2d_to_msg(robot.pose)
    cov = np.zeros((6, 6))
    if np.all(np.isfinite(robot.covariance)):
        cov[np.ix_(_PLANAR_INDEX, _PLANAR_INDEX)] = robot.covariance
    msg.pose.covariance = cov.reshape(-1).tolist()
    return msg


def map_to_odom_msg(stamp_ns: int, map_from_odom: Pose2D, map_frame: str,
                    odom_frame: str) -> TransformStamped:
    """The correction map ← odom as ``TransformStamped`` (header map, child odom): what a
    SLAM node would broadcast on ``/tf``; tf2_msgs is not available here, so it is a topic."""
    msg = TransformStamped()
    msg.header.stamp = ns_to_stamp(stamp_ns)
    msg.header.frame_id = map_frame
    msg.child_frame_id = odom_frame
    t = map_from_odom
    msg.transform.translation.x, msg.transform.translation.y = float(t.x), float(t.y)
    qx, qy, qz, qw = quaternion_from_yaw(t.theta)
    q = msg.transform.rotation
    q.x, q.y, q.z, q.w = qx, qy, qz, qw
    return msg


def labels_marker_array(smap: SemanticMap, namespace: str = 'semantic_labels',
                        alpha: float = 0.6, max_points: int = 200_000) -> MarkerArray:
    """One ``CUBE_LIST`` marker per class at the centres of its labelled cells (class colours),
    after a ``DELETEALL`` so classes that lost their cells disappear. At most ``max_points``
    cubes in all (every n-th cell beyond that), to keep RViz responsive."""
    out = MarkerArray()
    clear = Marker()
    clear.header.frame_id = smap.geometry.frame_id
    clear.action = Marker.DELETEALL
    out.markers.append(clear)
    labels = smap.label_map()
    total = int(np.count_nonzero(labels != UNKNOWN))
    stride = max(1, math.ceil(total / max_points)) if total else 1
    g = smap.geometry
    for k in range(len(smap.labels)):
        rows, cols = np.nonzero(labels == k)
        if rows.size == 0:
            continue
        rows, cols = rows[::stride], cols[::stride]
        x, y = g.cell_to_world(rows, cols)
        marker = Marker()
        marker.header.frame_id = g.frame_id
        marker.header.stamp = ns_to_stamp(smap.stamp_ns)
        marker.ns = namespace
        marker.id = k
        marker.type = Marker.CUBE_LIST
        marker.action = Marker.ADD
        marker.pose.orientation.w = 1.0
        marker.scale.x = marker.scale.y = float(g.resolution) * (stride ** 0.5)
        marker.scale.z = 0.02
        r, gr, b = (float(v) / 255.0 for v in smap.labels.colours[k])
        marker.color = ColorRGBA(r=r, g=gr, b=b, a=float(alpha))
        marker.points = [Point(x=float(px), y=float(py), z=0.0) for px, py in zip(x, y)]
        marker.text = smap.labels.display_names[k]
        out.markers.append(marker)
    return out
