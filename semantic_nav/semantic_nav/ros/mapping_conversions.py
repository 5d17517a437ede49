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


# -- room layer ------------------------------------------------------------------------------

ROOMS_TOPIC = 'semantic_map/rooms'
ROOM_MARKERS_TOPIC = 'semantic_map/rooms/markers'


def room_array_msg(layer, stamp_ns: int):
    """A :class:`~semantic_nav.rooms.layer.RoomLayer` -> ``semantic_nav_msgs/RoomArray``
    (every field: rooms with outlines, doors, the room id of every cell)."""
    from geometry_msgs.msg import Point32
    from semantic_nav_msgs.msg import Room, RoomArray

    from semantic_nav.rooms.layer import room_outline

    g = layer.geometry
    msg = RoomArray()
    msg.header.stamp = ns_to_stamp(stamp_ns)
    msg.header.frame_id = g.frame_id
    msg.classes = list(layer.class_names)
    for r in layer.rooms:
        room = Room()
        room.id, room.name, room.label = int(r.id), r.name, r.label or ''
        room.confidence = float(r.confidence)
        room.distribution = array.array('f', np.asarray(r.distribution, np.float32).tobytes())
        room.source, room.visits, room.kind = r.source, int(r.visits), r.kind
        room.area = float(r.area_m2)
        room.centroid = Point(x=float(r.centroid[0]), y=float(r.centroid[1]), z=0.0)
        room.anchor = Point(x=float(r.anchor[0]), y=float(r.anchor[1]), z=0.0)
        room.outline.points = [Point32(x=float(x), y=float(y), z=0.0)
                               for x, y in room_outline(layer, r.id)]
        room.doors = array.array('I', [int(d) for d in r.doors])
        msg.rooms.append(room)
    msg.door_ids = array.array('I', [int(d.id) for d in layer.doors])
    msg.door_rooms = array.array('I', [int(i) for d in layer.doors for i in d.rooms])
    msg.door_endpoints = [Point(x=float(x), y=float(y), z=0.0)
                          for d in layer.doors for x, y in d.endpoints]
    msg.door_widths = array.array('f', [float(d.width_m) for d in layer.doors])
    msg.info.resolution = float(g.resolution)
    msg.info.width, msg.info.height = int(g.width), int(g.height)
    msg.info.origin.position.x, msg.info.origin.position.y = float(g.origin_x), float(g.origin_y)
    msg.info.origin.orientation.w = 1.0
    msg.info.map_load_time = msg.header.stamp
    msg.cells = array.array('I', np.ascontiguousarray(layer.room_ids, np.uint32).tobytes())
    return msg


def room_layer_from_msg(msg):
    """``semantic_nav_msgs/RoomArray`` -> RoomLayer (the door cells are not sent: the doors come
    back with empty ``cells``); MessageError naming the problem."""
    from semantic_nav.rooms.layer import LabelledRoom, RoomDoor, RoomLayer
    from semantic_nav.semantic_map import GridGeometry

    info = msg.info
    try:
        g = GridGeometry(float(info.resolution), float(info.origin.position.x),
                         float(info.origin.position.y), int(info.width), int(info.height),
                         msg.header.frame_id or 'map')
    except ValueError as exc:
        raise MessageError(f'room grid: {exc}') from exc
    cells = np.asarray(msg.cells, dtype=np.int64)
    if cells.size != g.width * g.height:
        raise MessageError(f'room grid: {cells.size} cells for {g.width}x{g.height}')
    if cells.size and cells.max() > np.iinfo(np.int32).max:
        raise MessageError('room grid: a room id beyond int32')
    ids = cells.reshape(g.shape).astype(np.int32)
    classes = tuple(msg.classes)
    k = len(classes)
    rooms = []
    for r in msg.rooms:
        if r.label and r.label not in classes:
            raise MessageError(f'room {r.name!r}: label {r.label!r} is not one of the classes')
        dist = np.asarray(r.distribution, np.float64)
        if dist.size not in (0, k):
            raise MessageError(f'room {r.name!r}: {dist.size} probabilities for {k} classes')
        inside = np.argwhere(ids == r.id)
        if not len(inside):
            raise MessageError(f'room {r.name!r} (id {r.id}) has no cell in the grid')
        rows, cols = g.world_to_cell(r.anchor.x, r.anchor.y)
        anchor_cell = (int(rows), int(cols))
        if not g.contains(*anchor_cell) or ids[anchor_cell] != r.id:
            anchor_cell = (int(inside[0, 0]), int(inside[0, 1]))
        rooms.append(LabelledRoom(
            id=int(r.id), name=r.name, label=r.label or None, confidence=float(r.confidence),
            distribution=dist if dist.size else np.zeros(k), source=r.source,
            visits=int(r.visits), kind=r.kind, cells=int(len(inside)), area_m2=float(r.area),
            centroid=(float(r.centroid.x), float(r.centroid.y)),
            anchor=(float(r.anchor.x), float(r.anchor.y)), anchor_cell=anchor_cell,
            doors=tuple(int(d) for d in r.doors)))
    n = len(msg.door_ids)
    if len(msg.door_rooms) != 2 * n or len(msg.door_endpoints) != 2 * n \
            or len(msg.door_widths) != n:
        raise MessageError(f'doors: {n} ids but {len(msg.door_rooms)} room ids, '
                           f'{len(msg.door_endpoints)} end points, {len(msg.door_widths)} widths')
    doors = []
    for i in range(n):
        a, b = msg.door_endpoints[2 * i], msg.door_endpoints[2 * i + 1]
        doors.append(RoomDoor(int(msg.door_ids[i]), (int(msg.door_rooms[2 * i]),
                                                      int(msg.door_rooms[2 * i + 1])),
                              np.zeros((0, 2), np.int64), ((a.x, a.y), (b.x, b.y)),
                              float(msg.door_widths[i])))
    return RoomLayer(g, classes, ids, tuple(rooms), tuple(doors))


def room_markers(layer, colours: np.ndarray, stamp_ns: int, namespace: str = 'rooms'
                 ) -> MarkerArray:
    """RViz markers of the room layer after a ``DELETEALL``: per room its outline
    (``LINE_STRIP`` in its label's colour, grey when unlabelled) and its name with confidence
    (``TEXT_VIEW_FACING`` at its anchor); all doors as one red ``LINE_LIST``."""
    from semantic_nav.rooms.layer import room_outline

    g = layer.geometry
    out = MarkerArray()
    clear = Marker()
    clear.header.frame_id = g.frame_id
    clear.action = Marker.DELETEALL
    out.markers.append(clear)
    stamp = ns_to_stamp(stamp_ns)

    def marker(kind: int, mid: int, ns: str) -> Marker:
        m = Marker()
        m.header.frame_id, m.header.stamp = g.frame_id, stamp
        m.ns, m.id, m.type, m.action = ns, mid, kind, Marker.ADD
        m.pose.orientation.w = 1.0
        return m

    for r in layer.rooms:
        k = layer.class_names.index(r.label) if r.label else -1
        rgb = np.asarray(colours[k], np.float64) / 255.0 if k >= 0 else np.full(3, 0.6)
        line = marker(Marker.LINE_STRIP, int(r.id), f'{namespace}/outline')
        line.scale.x = 2.0 * float(g.resolution)
        line.color = ColorRGBA(r=float(rgb[0]), g=float(rgb[1]), b=float(rgb[2]), a=1.0)
        outline = room_outline(layer, r.id)
        line.points = [Point(x=float(x), y=float(y), z=0.0)
                       for x, y in np.vstack([outline, outline[:1]])]
        out.markers.append(line)
        text = marker(Marker.TEXT_VIEW_FACING, int(r.id), f'{namespace}/name')
        text.pose.position = Point(x=float(r.anchor[0]), y=float(r.anchor[1]), z=0.5)
        text.scale.z = 0.4
        text.color = ColorRGBA(r=0.0, g=0.0, b=0.0, a=1.0)
        text.text = r.name if r.label is None else f'{r.name} {100 * r.confidence:.0f} %'
        out.markers.append(text)
    if layer.doors:
        doors = marker(Marker.LINE_LIST, 0, f'{namespace}/doors')
        doors.scale.x = 3.0 * float(g.resolution)
        doors.color = ColorRGBA(r=0.84, g=0.15, b=0.16, a=1.0)
        doors.points = [Point(x=float(x), y=float(y), z=0.05)
                        for d in layer.doors for x, y in d.endpoints]
        out.markers.append(doors)
    return out
