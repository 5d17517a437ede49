"""Message <-> core conversions of semantic_nav: poses, grids, paths and the semantic map.

Semantic map topics (published latched: reliable + transient local, depth 1, like map_server):
  * ``semantic_map/occupancy``        nav_msgs/OccupancyGrid, -1 unknown / 0..100
  * ``semantic_map/layer/<class>``    nav_msgs/OccupancyGrid, p(cell is <class>) × 100,
                                      -1 where the layer holds no evidence
"""

from __future__ import annotations

import array
import math

import numpy as np
from geometry_msgs.msg import Pose, PoseStamped, Quaternion
from nav_msgs.msg import OccupancyGrid, Path
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy

from semantic_nav.geometry import (
    Pose2D,
    pose2d_from_position_quaternion,
    quaternion_from_yaw,
    yaw_from_quaternion,
)
from semantic_nav.semantic_map import (
    GridGeometry,
    MapLabels,
    SemanticMap,
    logit,
    occupancy_from_state,
)
from semantic_perception.ros.conversions import ns_to_stamp, stamp_to_ns

#: QoS of map-like topics: late subscribers still get the last map.
LATCHED_QOS = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                         durability=DurabilityPolicy.TRANSIENT_LOCAL)

LAYER_TOPIC_PREFIX = 'semantic_map/layer/'
OCCUPANCY_TOPIC = 'semantic_map/occupancy'
# Layer probabilities are sent as integer percent; decoding clips to keep logits finite.
_P_CLIP = 0.005


class MessageError(ValueError):
    """A received message cannot be converted (malformed or inconsistent)."""


# -- poses -----------------------------------------------------------------------------------

def pose2d_from_msg(pose: Pose) -> Pose2D:
    """``geometry_msgs/Pose`` -> Pose2D (yaw from the quaternion; z, roll, pitch dropped)."""
    q = pose.orientation
    try:
        return pose2d_from_position_quaternion(pose.position.x, pose.position.y, q.x, q.y, q.z,
                                               q.w)
    except ValueError as exc:
        raise MessageError(str(exc)) from exc


def pose2d_to_msg(pose: Pose2D) -> Pose:
    msg = Pose()
    msg.position.x, msg.position.y = float(pose.x), float(pose.y)
    x, y, z, w = quaternion_from_yaw(pose.theta)
    msg.orientation = Quaternion(x=x, y=y, z=z, w=w)
    return msg


def pose_stamped(pose: Pose2D, stamp_ns: int, frame_id: str) -> PoseStamped:
    msg = PoseStamped()
    msg.header.stamp = ns_to_stamp(stamp_ns)
    msg.header.frame_id = frame_id
    msg.pose = pose2d_to_msg(pose)
    return msg


def path_msg(poses: list[Pose2D], stamp_ns: int, frame_id: str) -> Path:
    """``nav_msgs/Path`` of planar poses (all stamped ``stamp_ns``)."""
    msg = Path()
    msg.header.stamp = ns_to_stamp(stamp_ns)
    msg.header.frame_id = frame_id
    msg.poses = [pose_stamped(p, stamp_ns, frame_id) for p in poses]
    return msg


# -- grids -----------------------------------------------------------------------------------

def grid_to_msg(values: np.ndarray, geometry: GridGeometry, stamp_ns: int) -> OccupancyGrid:
    """``nav_msgs/OccupancyGrid`` of an (H, W) int8 array (row 0 at the origin)."""
    values = np.asarray(values)
    if values.shape != geometry.shape:
        raise ValueError(f'grid values {values.shape} != geometry {geometry.shape}')
    msg = OccupancyGrid()
    msg.header.stamp = ns_to_stamp(stamp_ns)
    msg.header.frame_id = geometry.frame_id
    msg.info.map_load_time = msg.header.stamp
    msg.info.resolution = float(geometry.resolution)
    msg.info.width = geometry.width
    msg.info.height = geometry.height
    msg.info.origin.position.x = float(geometry.origin_x)
    msg.info.origin.position.y = float(geometry.origin_y)
    msg.info.origin.orientation.w = 1.0
    # an array.array('b') is taken by the generated setter as is; a Python list of ints is
    # checked element by element (25x slower on a 2-million-cell map)
    msg.data = array.array('b', np.ascontiguousarray(values, dtype=np.int8).tobytes())
    return msg


def grid_from_msg(msg: OccupancyGrid) -> tuple[GridGeometry, np.ndarray, int]:
    """(geometry, (H, W) int8 values, stamp_ns) of an OccupancyGrid; MessageError if bad."""
    info = msg.info
    if not (math.isfinite(info.resolution) and info.resolution > 0):
        raise MessageError(f'grid resolution must be > 0, got {info.resolution}')
    if len(msg.data) != info.width * info.height:
        raise MessageError(f'grid data has {len(msg.data)} cells, expected '
                           f'{info.width}×{info.height}')
    q = info.origin.orientation
    if abs(yaw_from_quaternion(q.x, q.y, q.z, q.w if (q.x, q.y, q.z, q.w) != (0, 0, 0, 0)
                               else 1.0)) > 1e-6:
        raise MessageError('rotated grid origins are not supported')
    try:
        geometry = GridGeometry(info.resolution, info.origin.position.x,
                                info.origin.position.y, info.width, info.height,
                                msg.header.frame_id or 'map')
    except ValueError as exc:
        raise MessageError(str(exc)) from exc
    values = np.asarray(msg.data, dtype=np.int8).reshape(info.height, info.width)
    return geometry, values, stamp_to_ns(msg.header.stamp)


# -- the semantic map ------------------------------------------------------------------------

def layer_percent(smap: SemanticMap) -> np.ndarray:
    """(K, H, W) int8: layer probabilities × 100, -1 where a layer holds no evidence."""
    return smap.layer_percent()


def semantic_map_to_msgs(smap: SemanticMap) -> tuple[OccupancyGrid, dict[str, OccupancyGrid]]:
    """(occupancy grid, {class name: layer grid}) for the semantic map topics.

    The occupancy grid carries the trinary state (-1 / 0 / 100), as map_server publishes it,
    so Nav2's static layer reads it unchanged.
    """
    occupancy = grid_to_msg(smap.occupancy_state(), smap.geometry, smap.stamp_ns)
    layers = {name: grid_to_msg(layer, smap.geometry, smap.stamp_ns)
              for name, layer in zip(smap.labels.names, layer_percent(smap))}
    return occupancy, layers


def semantic_map_from_msgs(occupancy: OccupancyGrid, layers: dict[str, OccupancyGrid],
                           labels: MapLabels, label_threshold: float = 0.5) -> SemanticMap:
    """Rebuild a :class:`SemanticMap` from the topics (layer values quantised to 1 %).

    Every class of ``labels`` needs its layer, on the same grid as the occupancy.
    """
    geometry, occ_values, stamp_ns = grid_from_msg(occupancy)
    missing = [n for n in labels.names if n not in layers]
    if missing:
        raise MessageError(f'no layer received yet for: {", ".join(missing)}')
    occupancy_logodds, known = occupancy_from_state(occ_values)
    evidence = np.zeros((len(labels), *geometry.shape), np.float32)
    for k, name in enumerate(labels.names):
        layer_geometry, values, _ = grid_from_msg(layers[name])
        if not layer_geometry.same_grid(geometry):
            raise MessageError(f'layer {name!r} is not on the occupancy grid '
                               '(maps are published together; wait for the next update)')
        prior = labels.prior[k]
        if prior <= 0:
            continue
        observed = values >= 0
        p = np.clip(values / 100.0, _P_CLIP, 1 - _P_CLIP)
        evidence[k][observed] = (logit(p) - logit(prior))[observed]
    return SemanticMap(geometry, labels, occupancy_logodds, known, evidence,
                       label_threshold=label_threshold, stamp_ns=stamp_ns)
