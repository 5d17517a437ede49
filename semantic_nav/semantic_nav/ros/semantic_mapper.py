"""Node ``semantic_mapper``: laser scans, odometry, place posteriors (and optional localizer
poses) in; the layered semantic map on a pose graph out.

Subscribes
  ``scan`` (sensor_msgs/LaserScan), ``odom`` (nav_msgs/Odometry), ``place_posterior``
  (sensor_msgs/JointState, see docs/interfaces.md), ``pose``
  (geometry_msgs/PoseWithCovarianceStamped; used when ``pose_graph.use_absolute_poses``).
Publishes (latched: reliable + transient local, depth 1)
  ``semantic_map/occupancy`` and ``semantic_map/layer/<class>`` (nav_msgs/OccupancyGrid),
  ``semantic_map/labels`` (visualization_msgs/MarkerArray), ``semantic_map/trajectory``
  (nav_msgs/Path, the optimised keyframe poses), ``semantic_map/map_to_odom``
  (geometry_msgs/TransformStamped, when it changes), ``/diagnostics``.
Publishes (reliable, transient local, depth 1) at most every ``robot_pose_period`` of
odometry time
  ``semantic_map/robot_pose`` (geometry_msgs/PoseWithCovarianceStamped, map frame): the newest
  odometry carried into the map frame by the pose graph, with the iSAM2 covariance; remap the
  planner's ``pose`` to it when no external localizer runs.
Services
  ``~/save_map`` (std_srvs/Trigger): save to the ``save_path`` parameter (DIR/NAME);
  ``~/clear`` (std_srvs/Empty): forget the map and the pose graph (the map frame stays).

All mapping logic is in :class:`semantic_nav.mapping.mapper.SemanticMapper`; this node converts
messages once and counts what it had to refuse (NodeHealth). Map messages are built on a timer
(``publish_period``) and only when the map changed.
"""

from __future__ import annotations

import math
import traceback
from pathlib import Path

from geometry_msgs.msg import PoseWithCovarianceStamped, TransformStamped
from nav_msgs.msg import OccupancyGrid, Odometry
from nav_msgs.msg import Path as PathMsg
from rclpy.node import Node
from rclpy.qos import QoSProfile, qos_profile_sensor_data
from sensor_msgs.msg import JointState, LaserScan
from std_srvs.srv import Empty, Trigger
from visualization_msgs.msg import MarkerArray

from semantic_nav.geometry import Pose2D
from semantic_nav.map_files import MapFileError
from semantic_nav.mapping.config import load_mapping_config
from semantic_nav.mapping.gaps import StreamGapMonitor
from semantic_nav.mapping.grid import GridLimitError
from semantic_nav.mapping.mapper import InputRejected, SemanticMapper
from semantic_nav.mapping.pose_graph import PoseGraphError
from semantic_nav.ros.conversions import (
    LATCHED_QOS,
    LAYER_TOPIC_PREFIX,
    OCCUPANCY_TOPIC,
    MessageError,
    path_msg,
    semantic_map_to_msgs,
)
from semantic_nav.ros.mapping_conversions import (
    LABELS_TOPIC,
    MAP_TO_ODOM_TOPIC,
    ROBOT_POSE_TOPIC,
    TRAJECTORY_TOPIC,
    labels_marker_array,
    map_to_odom_msg,
    odometry_from_msg,
    pose_with_covariance_from_msg,
    robot_pose_to_msg,
    scan_from_msg,
)
from semantic_perception.common.labels import load_label_set
from semantic_perception.common.posterior import PosteriorError
from semantic_perception.ros.conversions import posterior_from_msg, stamp_to_ns
from semantic_perception.ros.node_tools import NodeHealth, Param, declare_parameters, run_node

PARAMS = (
    Param('config_file', '', 'mapping.yaml to use ("" = the shipped config/mapping.yaml)',
          read_only=True),
    Param('labels_file', '', 'places.yaml with the label sets ("" = the shipped one)',
          read_only=True),
    Param('domain', '', 'label-set domain of places.yaml ("" = its default_domain); '
          'posteriors must carry exactly these classes', read_only=True),
    Param('posterior_tolerance', -1.0, 'seconds between a posterior and the scan it is paired '
          'with, at most (< 0: association.posterior_tolerance of mapping.yaml)',
          min=-1.0, max=10.0, read_only=True),
    Param('publish_period', 2.0, 'seconds between map publications (only when changed)',
          min=0.05, max=600.0, read_only=True),
    Param('save_path', 'semantic_map', 'DIR/NAME that ~/save_map writes (NAME.yaml, .pgm, '
          '.semantic.yaml/.npz, .labels.png, .graph.g2o, .trajectory.tum)'),
    Param('robot_pose_period', 0.1, 'seconds of odometry time between semantic_map/robot_pose '
          'messages (0: one per odometry message)', min=0.0, max=60.0, read_only=True),
    Param('label_markers_max', 50000, 'most cubes in semantic_map/labels (every n-th cell '
          'beyond)', min=1, max=10_000_000),
)


class SemanticMapperNode(Node):
    """Thin adapter around :class:`SemanticMapper` (see the module docstring)."""

    def __init__(self, **kwargs):
        super().__init__('semantic_mapper', **kwargs)
        self.params = declare_parameters(self, PARAMS)
        self.health = NodeHealth(self)
        config = load_mapping_config(self.params['config_file'] or None)
        if self.params['posterior_tolerance'] >= 0:
            config = config.with_section('association',
                                         posterior_tolerance=self.params['posterior_tolerance'])
        labels = load_label_set(self.params['labels_file'] or None,
                                domain=self.params['domain'] or None)
        self.mapper = SemanticMapper(config, labels, on_reject=self.health.reject,
                                     log=self.get_logger().info)
        self.get_logger().info(f'mapping {len(labels)} classes of domain {labels.domain!r} '
                               f'({", ".join(labels.names)}), config {config.source}')
        self._published_version = -1
        self._occupancy_pub = self.create_publisher(OccupancyGrid, OCCUPANCY_TOPIC, LATCHED_QOS)
        self._layer_pubs = {name: self.create_publisher(OccupancyGrid,
                                                        LAYER_TOPIC_PREFIX + name, LATCHED_QOS)
                            for name in labels.names}
        self._labels_pub = self.create_publisher(MarkerArray, LABELS_TOPIC, LATCHED_QOS)
        self._path_pub = self.create_publisher(PathMsg, TRAJECTORY_TOPIC, LATCHED_QOS)
        self._robot_pose_pub = self.create_publisher(PoseWithCovarianceStamped,
                                                     ROBOT_POSE_TOPIC, LATCHED_QOS)
        self._map_to_odom_pub = self.create_publisher(TransformStamped, MAP_TO_ODOM_TOPIC,
                                                      LATCHED_QOS)
        self._scan_gaps = StreamGapMonitor()   # scans the sensor QoS dropped, from the stamps
        self._robot_pose_stamp = None       # odometry stamp of the last robot_pose sent
        self._map_to_odom_sent = None       # the correction last sent on map_to_odom
        self.create_subscription(LaserScan, 'scan', self._on_scan, qos_profile_sensor_data)
        self.create_subscription(Odometry, 'odom', self._on_odom, QoSProfile(depth=100))
        self.create_subscription(JointState, 'place_posterior', self._on_posterior,
                                 QoSProfile(depth=50))
        self.create_subscription(PoseWithCovarianceStamped, 'pose', self._on_pose,
                                 QoSProfile(depth=10))
        self.create_service(Trigger, '~/save_map', self._on_save)
        self.create_service(Empty, '~/clear', self._on_clear)
        self.create_timer(self.params['publish_period'], self.publish_map)

    # -- inputs ------------------------------------------------------------------------------
    def _guarded(self, kind: str, fn, *args) -> None:
        try:
            fn(*args)
        except InputRejected as exc:
            self.health.reject(exc.kind, exc.problem)
        except (MessageError, PosteriorError) as exc:
            self.health.reject(f'{kind}_malformed', str(exc))
        except (PoseGraphError, GridLimitError) as exc:
            # the map is kept as it was before this input; the node goes on
            self.health.reject(f'{kind}_failed', str(exc))
        except Exception as exc:  # a bug must not take the robot's map down with it
            self.get_logger().error(f'{kind}: unexpected {type(exc).__name__}: {exc}\n'
                                    f'{traceback.format_exc()}')
            self.health.reject(f'{kind}_error', f'{type(exc).__name__}: {exc}')
        else:
            self.health.ok(kind)

    def _on_scan(self, msg: LaserScan) -> None:
        stamp_ns = stamp_to_ns(msg.header.stamp)
        stated = msg.scan_time * 1e9 if math.isfinite(msg.scan_time) and msg.scan_time > 0 \
            else None
        missing = self._scan_gaps.add(stamp_ns, stated)
        if missing:
            period = self._scan_gaps.period_ns(stated)
            self.health.reject('scan_missed', f'{missing} scan(s) never arrived before the one '
                               f'stamped {stamp_ns / 1e9:.3f} s (laser period '
                               f'{period / 1e6:.1f} ms): the node was busy, the transport '
                               'dropped them or the stream is throttled', n=missing)
        self._guarded('scan', lambda: self.mapper.add_scan(scan_from_msg(msg)))

    def _on_odom(self, msg: Odometry) -> None:
        self._guarded('odom', lambda: self.mapper.add_odometry(*odometry_from_msg(msg)))
        self.publish_robot_pose()

    def _on_posterior(self, msg: JointState) -> None:
        self._guarded('posterior', lambda: self.mapper.add_posterior(posterior_from_msg(msg)))

    def _on_pose(self, msg: PoseWithCovarianceStamped) -> None:
        self._guarded('pose', lambda: self.mapper.add_absolute_pose(
            *pose_with_covariance_from_msg(msg)))

    # -- outputs -----------------------------------------------------------------------------
    def publish_map(self, force: bool = False) -> bool:
        """Publish the map topics if the map changed since the last time (nothing before the
        first scan unless ``force``); True if it published."""
        if not force and (self.mapper.map_version == self._published_version
                          or self.mapper.num_keyframes == 0):
            return False
        self._published_version = self.mapper.map_version
        smap = self.mapper.snapshot()
        occupancy, layers = semantic_map_to_msgs(smap)
        self._occupancy_pub.publish(occupancy)
        for name, grid in layers.items():
            self._layer_pubs[name].publish(grid)
        self._labels_pub.publish(labels_marker_array(
            smap, max_points=self.params['label_markers_max']))
        poses = self.mapper.keyframe_poses()
        self._path_pub.publish(path_msg([Pose2D(*p) for p in poses], smap.stamp_ns,
                                        smap.geometry.frame_id))
        return True

    def publish_robot_pose(self, force: bool = False) -> bool:
        """Publish ``semantic_map/robot_pose`` when ``robot_pose_period`` of odometry time has
        passed since the last one (or ``force``), and ``map_to_odom`` when the correction
        changed; True if a pose went out."""
        t = self.mapper.map_from_odom()
        stamp = self.mapper.latest_odometry_stamp
        if t is None or stamp is None:
            return False
        frames = self.mapper.config.frames
        if self._map_to_odom_sent != (t.x, t.y, t.theta):
            self._map_to_odom_sent = (t.x, t.y, t.theta)
            self._map_to_odom_pub.publish(map_to_odom_msg(stamp, t, frames.map, frames.odom))
        last = self._robot_pose_stamp
        if not force and last is not None and \
                stamp - last < self.params['robot_pose_period'] * 1e9:
            return False    # throttled before the covariance is propagated
        robot = self.mapper.robot_pose()
        self._robot_pose_stamp = robot.stamp_ns
        self._robot_pose_pub.publish(robot_pose_to_msg(robot, frames.map))
        return True

    def _on_save(self, request: Trigger.Request, response: Trigger.Response):
        path = self.get_parameter('save_path').value
        try:
            saved = self.mapper.save(Path(path))
        except (OSError, MapFileError, ValueError) as exc:
            response.success = False
            response.message = f'could not save to {path}: {exc}'
            self.get_logger().error(response.message)
            return response
        response.success = True
        response.message = f'saved {saved.header} and {saved.occupancy_yaml}'
        self.get_logger().info(response.message)
        return response

    def _on_clear(self, request: Empty.Request, response: Empty.Response):
        self.mapper.clear()
        self._scan_gaps.reset()
        self._robot_pose_stamp = None
        self._map_to_odom_sent = None
        self.publish_map(force=True)   # subscribers see the empty map at once
        self.get_logger().info('map and pose graph cleared')
        return response


def main(args: list[str] | None = None) -> None:
    run_node(SemanticMapperNode, args)


if __name__ == '__main__':
    main()

