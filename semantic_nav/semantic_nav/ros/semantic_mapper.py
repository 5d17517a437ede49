"""Node ``semantic_mapper`` (a lifecycle node): laser scans, odometry (topic or ``/tf``), place
posteriors (and optional localizer poses) in; the layered semantic map on a pose graph and
map → odom on ``/tf`` out.

Subscribes
  ``scan`` (sensor_msgs/LaserScan, sensor QoS with ``scan_queue_depth``), ``odom``
  (nav_msgs/Odometry),
  ``place_posterior`` (semantic_nav_msgs/PlacePosterior; older sensor_msgs/JointState
  posteriors are read by the replay), ``pose`` (geometry_msgs/PoseWithCovarianceStamped; used
  when ``pose_graph.use_absolute_poses``), ``/tf`` and ``/tf_static`` (tf2_msgs/TFMessage).
  Odometry comes from ``odom`` when ``odom_source`` is ``topic``, from the
  ``odom → base_link`` transform on ``/tf`` when it is ``tf``, and with ``auto`` (default)
  from the topic as soon as a valid message arrives on it, else from ``/tf``. The laser mount
  (``base_link → scan frame``) comes from ``/tf_static`` or ``/tf`` when ``laser_mount_source``
  is ``tf``; with ``auto`` from tf if it is there within ``laser_mount_wait`` of the first scan,
  else from ``laser.mount`` of mapping.yaml (said once in the log); ``config`` uses mapping.yaml.
Publishes (latched: reliable + transient local, depth 1)
  ``semantic_map/occupancy`` and ``semantic_map/layer/<class>`` (nav_msgs/OccupancyGrid),
  ``semantic_map/labels`` (visualization_msgs/MarkerArray), ``semantic_map/trajectory``
  (nav_msgs/Path, the optimised keyframe poses), ``semantic_map/robot_pose``
  (geometry_msgs/PoseWithCovarianceStamped, map frame, at most every ``robot_pose_period`` of
  odometry time: the newest odometry carried into the map frame, with the iSAM2 covariance),
  ``semantic_map/map_to_odom`` (geometry_msgs/TransformStamped; deprecated, use ``/tf``),
  ``semantic_map/rooms`` (semantic_nav_msgs/RoomArray: the room layer, names, labels,
  confidence, outlines, doors and the room id of every cell) and ``semantic_map/rooms/markers``
  (visualization_msgs/MarkerArray: outlines, names with confidence, doors), segmented and
  labelled in a worker thread at most every ``rooms_period`` (``rooms: false`` turns it off),
  ``/diagnostics`` (what was processed and refused per kind, and the refused scan matches
  per gate: :class:`MapperHealth`).
Broadcasts
  ``map → odom`` on ``/tf`` every ``tf_publish_period`` from its own thread (so a re-render
  never delays it), stamped the node's clock + ``transform_tolerance`` (REP-105, as SLAM nodes
  do); disable with ``publish_tf: false`` when another node owns map → odom.
Services
  ``~/save_map`` (std_srvs/Trigger): save to the ``save_path`` parameter (DIR/NAME);
  ``~/clear`` (std_srvs/Empty): forget the map and the pose graph (the map frame stays).

All mapping logic is in :class:`semantic_nav.mapping.mapper.SemanticMapper`; this node converts
messages once and counts what it had to refuse (NodeHealth). Map messages are built on a timer
(``publish_period``) and only when the map changed. Lifecycle: everything is created on
configure; inputs are dropped while inactive; cleanup forgets the map
(``autostart:=false`` for nav2_lifecycle_manager). Configure also maps a short synthetic drive
with a throwaway mapper (``warm_up``, about a second; :mod:`semantic_nav.mapping.warm`), so
that loading the compiled kernels at the first scan, loop closure or re-render never stalls
the running node and its ``/tf`` broadcasts.
"""

from __future__ import annotations

import copy
import dataclasses
import math
import sys
import time
import traceback
from collections import deque
from collections.abc import Callable, Mapping
from pathlib import Path

from diagnostic_msgs.msg import KeyValue
from geometry_msgs.msg import PoseWithCovarianceStamped, TransformStamped
from nav_msgs.msg import OccupancyGrid, Odometry
from nav_msgs.msg import Path as PathMsg
from rclpy.qos import QoSProfile, qos_profile_sensor_data
from semantic_nav_msgs.msg import PlacePosterior, RoomArray
from sensor_msgs.msg import LaserScan
from std_srvs.srv import Empty, Trigger
from visualization_msgs.msg import MarkerArray

from semantic_nav.geometry import Pose2D
from semantic_nav.map_files import MapFileError
from semantic_nav.mapping.config import load_mapping_config
from semantic_nav.mapping.gaps import StreamGapMonitor
from semantic_nav.mapping.grid import GridLimitError
from semantic_nav.mapping.mapper import InputRejected, SemanticMapper
from semantic_nav.mapping.outputs import save_mapping
from semantic_nav.mapping.pose_graph import PoseGraphError
from semantic_nav.mapping.scan import LaserScan2D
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
    ROOM_MARKERS_TOPIC,
    ROOMS_TOPIC,
    TRAJECTORY_TOPIC,
    labels_marker_array,
    map_to_odom_msg,
    odometry_from_msg,
    pose_with_covariance_from_msg,
    robot_pose_to_msg,
    room_array_msg,
    room_markers,
    scan_from_msg,
)
from semantic_nav.ros.tf_io import PeriodicTransform, TfListener
from semantic_nav.tf_odometry import TfOdometry
from semantic_nav.transforms import TransformBuffer, TransformError
from semantic_perception.common.labels import load_label_set
from semantic_perception.common.posterior import PosteriorError
from semantic_perception.ros.conversions import posterior_from_msg, stamp_to_ns
from semantic_perception.ros.node_tools import (
    ManagedNode,
    NodeHealth,
    Param,
    declare_parameters,
    run_node,
    warm_up_failed,
)

ODOM_SOURCES = ('auto', 'topic', 'tf')
MOUNT_SOURCES = ('auto', 'tf', 'config')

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
          '.semantic.yaml/.npz, .labels.png, .graph.g2o, .trajectory.tum; from the second save '
          'on symlinks into DIR/NAME.map/); may be set at run time, inside save_directory, NAME '
          'of A-Z a-z 0-9 _ . -'),
    Param('save_directory', '', 'directory (and its subdirectories) ~/save_map may write in; '
          '"" = the directory of save_path as given at start-up; "/" = anywhere. A save_path '
          'outside it, with a ".." component (unless it is the start-up value) or a bad NAME is '
          'refused', read_only=True),
    Param('scan_queue_depth', 20, 'scans the scan subscription holds while the node is busy '
          '(history depth of its sensor-data QoS, best effort); a stall of up to this many laser '
          'periods (a loop closure, a re-render) loses no scan, and older ones are dropped and '
          'counted as scan_missed', min=1, max=1000, read_only=True),
    Param('robot_pose_period', 0.1, 'seconds of odometry time between semantic_map/robot_pose '
          'messages (0: one per odometry message)', min=0.0, max=60.0, read_only=True),
    Param('label_markers_max', 50000, 'most cubes in semantic_map/labels (every n-th cell '
          'beyond)', min=1, max=10_000_000),
    Param('odom_source', 'auto', 'odometry from the odom topic, from odom -> base_link on /tf, '
          'or auto: the topic once a message arrives on it, else /tf', choices=ODOM_SOURCES,
          read_only=True),
    Param('laser_mount_source', 'auto', 'laser pose in the base frame from tf (base_link -> '
          'scan frame), from laser.mount of mapping.yaml (config), or auto: tf if it arrives '
          'within laser_mount_wait of the first scan, else the config', choices=MOUNT_SOURCES,
          read_only=True),
    Param('laser_mount_wait', 2.0, 'seconds (wall clock) to wait for the laser mount on tf '
          'before using the config (auto)', min=0.0, max=60.0, read_only=True),
    Param('publish_tf', True, 'broadcast map -> odom on /tf (false when another node owns it)',
          read_only=True),
    Param('tf_publish_period', 0.05, 'seconds between map -> odom broadcasts', min=0.005,
          max=10.0, read_only=True),
    Param('transform_tolerance', 0.2, 'seconds map -> odom is stamped into the future (how long '
          'consumers may use it for newer odometry)', min=0.0, max=10.0, read_only=True),
    Param('tf_cache_time', 10.0, 'seconds of /tf history kept per frame', min=0.5, max=600.0,
          read_only=True),
    Param('rooms', True, 'segment the map into rooms and label them (semantic_map/rooms), in a '
          'worker thread', read_only=True),
    Param('rooms_period', 5.0, 'seconds (wall clock) between room segmentations of a changed '
          'map, at least', min=0.1, max=3600.0, read_only=True),
    Param('rooms_config_file', '', 'rooms.yaml to use ("" = the shipped config/rooms.yaml)',
          read_only=True),
    Param('gil_switch_interval', 0.001, 'seconds a thread running Python code keeps the '
          "interpreter lock while another thread of this process waits for it "
          "(sys.setswitchinterval; Python's default 0.005): lowered to this while the node is "
          'configured (never raised; restored on cleanup) so that the map -> odom broadcasts '
          'stay on time while the mapper works', min=0.0001, max=0.1, read_only=True),
    Param('warm_up', True, 'on configure, map a short synthetic drive with a throwaway mapper '
          '(about a second) so that the first scan, loop closure, re-render and room '
          'segmentation do not stall the process and its /tf broadcasts while their compiled '
          'code loads', read_only=True),
)


class MapperHealth(NodeHealth):
    """The node's :class:`NodeHealth` plus the mapper's refused scan matches on
    ``/diagnostics``, one key per gate: ``match_refused/sequential/<gate>`` and
    ``match_refused/loop/<gate>`` (:attr:`MapperStats.match_refused
    <semantic_nav.mapping.mapper.MapperStats.match_refused>`), the number of matches the
    mapper tried and refused since it started (a degenerate scan shows up as
    ``match_refused/sequential/degenerate``). Refused matches are the mapper working as
    intended on poor geometry, not dropped input: they neither raise the status level nor count
    in ``rejected/total``."""

    def __init__(self, node, refused: Callable[[], Mapping[str, int]]):
        super().__init__(node)
        self._refused = refused

    def status(self):
        status = super().status()
        status.values += [KeyValue(key=f'match_refused/{gate}', value=str(n))
                          for gate, n in sorted(self._refused().items())]
        return status


#: Scans held while the laser mount is unknown (at most; older ones are dropped and counted).
_MOUNT_QUEUE = 400


class SemanticMapperNode(ManagedNode):
    """Thin adapter around :class:`SemanticMapper` (see the module docstring)."""

    def __init__(self, **kwargs):
        self.mapper: SemanticMapper | None = None
        self.map_to_odom_tf: PeriodicTransform | None = None
        self.room_worker = None
        self.warmed_up = None       # the configure warm-up's WarmUp (None: off or failed)
        super().__init__('semantic_mapper', **kwargs)

    def configure(self) -> None:
        self.params = declare_parameters(self, PARAMS) if not hasattr(self, 'params') \
            else self.params
        self.health = MapperHealth(
            self, lambda: self.mapper.stats.match_refused if self.mapper is not None else {})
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
        self.frames = config.frames
        self._remove_stale_saves()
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
        # tf: odometry and the laser mount
        self.tf_buffer = TransformBuffer(cache_time_s=self.params['tf_cache_time'])
        self.tf_listener = TfListener(self, self.tf_buffer, self.health, self._on_tf,
                                      self._on_time_jump)
        self._odom_topic_seen = False
        self.tf_odometry = TfOdometry(self.frames.odom, self.frames.base, self.tf_buffer)
        self._mount_from: str | None = 'config' \
            if self.params['laser_mount_source'] == 'config' else None
        self._mount_waiting_since: float | None = None
        self._held_scans: deque[LaserScan2D] = deque()
        # sensor-data QoS (best effort, volatile: any laser driver's publisher matches) but a
        # deeper history than its 5: the mapper integrates every scan, so a burst of busy time
        # should delay scans rather than drop them
        scan_qos = copy.copy(qos_profile_sensor_data)
        scan_qos.depth = self.params['scan_queue_depth']
        self.create_subscription(LaserScan, 'scan', self._on_scan, scan_qos)
        if self.params['odom_source'] != 'tf':
            self.create_subscription(Odometry, 'odom', self._on_odom, QoSProfile(depth=100))
        self.create_subscription(PlacePosterior, 'place_posterior', self._on_posterior,
                                 QoSProfile(depth=50))
        self.create_subscription(PoseWithCovarianceStamped, 'pose', self._on_pose,
                                 QoSProfile(depth=10))
        self.create_service(Trigger, '~/save_map', self._on_save)
        self.create_service(Empty, '~/clear', self._on_clear)
        self.create_timer(self.params['publish_period'], self.publish_map)
        self._configure_rooms(labels)
        self.warmed_up = None
        if self.params['warm_up']:
            self._warm_up(config, labels)
        self._shorten_switch_interval()
        if self.params['publish_tf']:
            self.map_to_odom_tf = PeriodicTransform(
                self, self.frames.map, self.frames.odom, self.params['tf_publish_period'],
                self.params['transform_tolerance'], self.health)

    def _configure_rooms(self, labels) -> None:
        from semantic_nav.rooms import load_room_config
        from semantic_nav.rooms.labels import load_label_config
        from semantic_nav.rooms.worker import RoomWorker

        self._colours = labels.colours
        self._rooms_submitted_at = -math.inf
        self._rooms_version = -1
        if not self.params['rooms']:
            return
        config = load_room_config(self.params['rooms_config_file'] or None)
        label_config = load_label_config(self.params['rooms_config_file'] or None)
        self._rooms_pub = self.create_publisher(RoomArray, ROOMS_TOPIC, LATCHED_QOS)
        self._room_markers_pub = self.create_publisher(MarkerArray, ROOM_MARKERS_TOPIC,
                                                       LATCHED_QOS)
        self.room_worker = RoomWorker(config, label_config, on_error=self._on_room_error)
        self.create_timer(min(self.params['publish_period'], 1.0), self.publish_rooms)

    def _shorten_switch_interval(self) -> None:
        """Lower the interpreter's switch interval to ``gil_switch_interval`` while the node
        is configured (the value before is restored on cleanup and destroy, if nothing else
        changed it meanwhile). Why: the map -> odom broadcaster thread waits for the
        interpreter lock whenever another thread runs Python code, up to the switch interval
        each time (Python's default 5 ms, a tenth of the default broadcast period)."""
        before = sys.getswitchinterval()
        wanted = min(before, self.params['gil_switch_interval'])
        sys.setswitchinterval(wanted)
        # read back: the interpreter stores it in microseconds
        self._switch_interval = (before, sys.getswitchinterval())

    def _restore_switch_interval(self) -> None:
        saved, self._switch_interval = getattr(self, '_switch_interval', None), None
        if saved is not None and sys.getswitchinterval() == saved[1]:
            sys.setswitchinterval(saved[0])

    def _warm_up(self, config, labels) -> None:
        """:func:`semantic_nav.mapping.warm.warm_mapper` with this node's configuration, and
        the map messages built once from its map (not published). A failure is logged and
        the node goes on (its first scans may then stall the process once)."""
        from semantic_nav.mapping.warm import warm_mapper

        rooms = None
        if self.room_worker is not None:
            rooms = (self.room_worker.segmentation_config, self.room_worker.label_config)
        try:
            warm = warm_mapper(config, labels, rooms)
            semantic_map_to_msgs(warm.map)
            labels_marker_array(warm.map, max_points=self.params['label_markers_max'])
            if warm.rooms is not None:
                room_array_msg(warm.rooms.layer, warm.map.stamp_ns)
                room_markers(warm.rooms.layer, self._colours, warm.map.stamp_ns)
        except Exception as exc:
            warm_up_failed(self, exc, 'the first scans may stall the process while compiled '
                           'code loads')
            return
        self.warmed_up = dataclasses.replace(warm, map=None, rooms=None)   # not kept
        self.get_logger().info(
            f'warmed up in {warm.seconds:.1f} s: {warm.scans} synthetic scans, '
            f'{warm.loop_closures} loop closures' + (', rooms' if warm.rooms else ''))

    def _on_room_error(self, exc: Exception) -> None:   # from the worker thread
        self.health.reject('rooms_failed', f'{type(exc).__name__}: {exc}')

    def _stop_rooms(self) -> None:
        if self.room_worker is not None:
            self.room_worker.stop()
        self.room_worker = None

    def _remove_stale_saves(self) -> None:
        """What a save killed before (kill -9, power loss) left beside ``save_path``:
        removed at start-up as well as at the next save."""
        from semantic_nav.map_files import remove_stale_map_files

        path = Path(self.params['save_path'])
        if not path.parent.is_dir():
            return
        try:
            remove_stale_map_files(path)
        except (OSError, ValueError) as exc:
            self.get_logger().warning(f'could not remove stale save files of {path}: {exc}')

    def activate(self) -> None:
        if self.map_to_odom_tf is not None:
            self.map_to_odom_tf.start()

    def deactivate(self) -> None:
        if self.map_to_odom_tf is not None:
            self.map_to_odom_tf.stop()

    def cleanup(self) -> None:
        # the broadcaster's publisher was made on configure: ManagedNode destroys it
        self._stop_rooms()
        if self.map_to_odom_tf is not None:
            self.map_to_odom_tf.stop()
        self.map_to_odom_tf = None
        self.tf_listener.destroy()
        self.mapper = None
        self._restore_switch_interval()

    def destroy_node(self) -> None:
        self._stop_rooms()
        if self.map_to_odom_tf is not None:
            self.map_to_odom_tf.stop()
        self._restore_switch_interval()
        super().destroy_node()

    # -- inputs ------------------------------------------------------------------------------
    def _guarded(self, kind: str, fn, *args) -> None:
        restarts = self.mapper.stats.input_restarts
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
        if self.mapper.stats.input_restarts != restarts:
            # the input restarted (docs/mapping.md, "Time"): the robot_pose throttle, keyed
            # to odometry stamps, starts again on the new time line
            self._robot_pose_stamp = None

    def _on_scan(self, msg: LaserScan) -> None:
        if not self.active:
            return
        stamp_ns = stamp_to_ns(msg.header.stamp)
        stated = msg.scan_time * 1e9 if math.isfinite(msg.scan_time) and msg.scan_time > 0 \
            else None
        missing = self._scan_gaps.add(stamp_ns, stated)
        if missing:
            period = self._scan_gaps.period_ns(stated)
            self.health.reject('scan_missed', f'{missing} scan(s) never arrived before the one '
                               f'stamped {stamp_ns / 1e9:.3f} s (laser period '
                               f'{period / 1e6:.1f} ms): the node was busy for longer than '
                               'its scan_queue_depth lasts, the transport dropped them or the '
                               'stream is throttled', n=missing)
        try:
            scan = scan_from_msg(msg)
        except MessageError as exc:
            self.health.reject('scan_malformed', str(exc))
            return
        self._held_scans.append(scan)
        self._release_scans()

    def _release_scans(self) -> None:
        """Pass held scans to the mapper once the laser mount is settled (see the module
        docstring); while it is not, keep at most ``_MOUNT_QUEUE`` of them."""
        if self._mount_from is None:
            self._resolve_mount(self._held_scans[0].frame_id if self._held_scans else '')
        if self._mount_from is None:
            while len(self._held_scans) > _MOUNT_QUEUE:
                self._held_scans.popleft()
                self.health.reject('scan_no_mount', 'no laser mount on /tf yet: scan dropped')
            return
        while self._held_scans:
            scan = self._held_scans.popleft()
            self._guarded('scan', lambda s=scan: self.mapper.add_scan(s))
        self._update_map_to_odom()

    def _resolve_mount(self, laser_frame: str) -> None:
        if not laser_frame:
            return
        base = self.frames.base
        try:
            mount = self.tf_buffer.lookup_transform(base, laser_frame)
        except TransformError as exc:
            now = time.monotonic()
            self._mount_waiting_since = self._mount_waiting_since or now
            if self.params['laser_mount_source'] == 'tf' or \
                    now - self._mount_waiting_since < self.params['laser_mount_wait']:
                return
            configured = self.mapper.config.laser.mount
            self.get_logger().warning(
                f'no transform {base} -> {laser_frame} on /tf_static or /tf after '
                f'{self.params["laser_mount_wait"]:g} s ({exc}); using laser.mount '
                f'{list(configured)} of {self.mapper.config.source}')
            self._mount_from = 'config'
            return
        pose = mount.to_pose2d()
        self.mapper.set_laser_mount(pose, mount.upside_down)
        self._mount_from = 'tf'
        self.get_logger().info(
            f'laser mount from tf ({base} -> {laser_frame}): x {pose.x:.3f} m, y {pose.y:.3f} '
            f'm, yaw {pose.theta:.3f} rad' + (', upside down' if mount.upside_down else ''))

    def _on_odom(self, msg: Odometry) -> None:
        if not self.active:
            return
        accepted = self.health.counts['odom']
        self._guarded('odom', lambda: self.mapper.add_odometry(*odometry_from_msg(msg)))
        # auto: the topic takes over from /tf with its first *valid* message (a malformed
        # one must not switch the source off the odometry that works)
        self._odom_topic_seen = self._odom_topic_seen or \
            self.health.counts['odom'] > accepted
        self.publish_robot_pose()
        self._release_scans()

    def _on_tf(self, stored: list[tuple[str, str, int]]) -> None:
        """New /tf data: odometry from odom -> base_link (see ``odom_source``), held scans
        whose laser mount just arrived."""
        if not self.active:
            return
        source = self.params['odom_source']
        if source == 'tf' or (source == 'auto' and not self._odom_topic_seen):
            self._odometry_from_tf(sorted({stamp for _, _, stamp in stored}))
        if self._held_scans and self._mount_from is None:
            self._release_scans()

    def _odometry_from_tf(self, stamps: list[int]) -> None:
        """Feed odom -> base_link at each new stamp of this /tf message that the whole chain
        covers (every sample of a robot's odometry, also when messages arrive in bursts)."""
        fed = False
        for stamp, pose in self.tf_odometry.samples(stamps):
            self._guarded('odom', lambda s=stamp, p=pose: self.mapper.add_odometry(s, p))
            fed = True
        if fed:
            self.publish_robot_pose()
            self._release_scans()

    def _on_posterior(self, msg: PlacePosterior) -> None:
        if not self.active:
            return
        self._guarded('posterior', lambda: self.mapper.add_posterior(posterior_from_msg(msg)))

    def _on_pose(self, msg: PoseWithCovarianceStamped) -> None:
        if not self.active:
            return
        self._guarded('pose', lambda: self.mapper.add_absolute_pose(
            *pose_with_covariance_from_msg(msg)))
        self._update_map_to_odom()

    def _update_map_to_odom(self) -> None:
        """Hand the current correction to the /tf broadcaster thread."""
        if self.map_to_odom_tf is None:
            return
        t = self.mapper.map_from_odom()
        stamp = self.mapper.latest_odometry_stamp
        if t is not None and stamp is not None:
            self.map_to_odom_tf.set(t, stamp)

    # -- outputs -----------------------------------------------------------------------------
    def publish_map(self, force: bool = False) -> bool:
        """Publish the map topics if the map changed since the last time (nothing before the
        first scan unless ``force``); True if it published."""
        if self.mapper is None:
            return False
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
        self._submit_rooms(smap)
        return True

    def _submit_rooms(self, smap) -> None:
        """Hand a changed map to the room worker, at most every ``rooms_period``."""
        if self.room_worker is None or self.mapper.map_version == self._rooms_version:
            return
        now = time.monotonic()
        if now - self._rooms_submitted_at < self.params['rooms_period']:
            return
        from semantic_nav.rooms.observations import mapper_observations

        self._rooms_submitted_at = now
        self._rooms_version = self.mapper.map_version
        self.room_worker.submit(smap, mapper_observations(self.mapper), self.mapper.map_version)

    def publish_rooms(self) -> bool:
        """Publish the room worker's newest result (once); True if it published."""
        if self.room_worker is None:
            return False
        if self.mapper is not None and self.mapper.map_version != self._rooms_version \
                and self.mapper.num_keyframes:
            self._submit_rooms(self.mapper.snapshot())   # a change publish_map throttled
        result = self.room_worker.take()
        if result is None:
            return False
        stamp = result.map.stamp_ns          # the map the rooms were segmented from
        self._rooms_pub.publish(room_array_msg(result.layer, stamp))
        self._room_markers_pub.publish(room_markers(result.layer, self._colours, stamp))
        self.health.ok('rooms')
        return True

    def publish_robot_pose(self, force: bool = False) -> bool:
        """Publish ``semantic_map/robot_pose`` when ``robot_pose_period`` of odometry time has
        passed since the last one (or ``force``), and ``map_to_odom`` when the correction
        changed; True if a pose went out."""
        t = self.mapper.map_from_odom()
        stamp = self.mapper.latest_odometry_stamp
        if t is None or stamp is None:
            return False
        if self.map_to_odom_tf is not None:
            self.map_to_odom_tf.set(t, stamp)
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
        from semantic_nav.map_files import SavePathError, check_save_path

        path = self.get_parameter('save_path').value
        if self.mapper is None:
            response.success = False
            response.message = 'not configured: no map to save'
            return response
        try:   # save_path may be set by any peer: only inside save_directory
            check_save_path(path, self.params['save_directory'], self.params['save_path'])
        except SavePathError as exc:
            response.success = False
            response.message = f'refused to save to {path!r}: {exc}'
            self.get_logger().warning(response.message)
            return response
        try:
            # a generation even on the first save: a kill never leaves part of a set
            saved = save_mapping(self.mapper, Path(path), flat_first=False)
        except (OSError, MapFileError, ValueError) as exc:
            response.success = False
            response.message = f'could not save to {path}: {exc}'
            self.get_logger().error(response.message)
            return response
        except Exception as exc:  # a bug must not take the node down with the save
            response.success = False
            response.message = f'could not save to {path}: {type(exc).__name__}: {exc}'
            self.get_logger().error(f'{response.message}\n{traceback.format_exc()}')
            return response
        rooms = self.room_worker.latest if self.room_worker is not None else None
        if rooms is not None:
            from semantic_nav.rooms.files import save_room_layer

            try:
                save_room_layer(rooms.map, rooms.layer, Path(path), flat_first=False)
            except (OSError, ValueError) as exc:
                self.get_logger().error(f'saved the map, but not its rooms: {exc}')
        response.success = True
        response.message = f'saved {saved.header} and {saved.occupancy_yaml}'
        self.get_logger().info(response.message)
        return response

    def _on_time_jump(self) -> None:
        """ROS time went back (a bag played again): odometry from /tf starts afresh and the
        old map -> odom, stamped in the abandoned future, is no longer broadcast until the
        mapper has a pose on the new time line."""
        self.tf_odometry.reset()
        if self.map_to_odom_tf is not None:
            self.map_to_odom_tf.clear()

    def _on_clear(self, request: Empty.Request, response: Empty.Response):
        self.mapper.clear()
        if self.room_worker is not None:
            self.room_worker.reset()
            self._rooms_version = -1
        self._scan_gaps.reset()
        self.tf_odometry.reset()
        self._robot_pose_stamp = None
        self._map_to_odom_sent = None
        self.publish_map(force=True)   # subscribers see the empty map at once
        self.get_logger().info('map and pose graph cleared')
        return response


def main(args: list[str] | None = None) -> None:
    import sys

    from semantic_perception.common.config import ConfigError

    started = []

    def node() -> SemanticMapperNode:
        made = SemanticMapperNode()
        started.append(made)
        return made

    try:
        run_node(node, args)
    except (ConfigError, GridLimitError, MapFileError, ValueError, FileNotFoundError) as exc:
        if started:
            raise       # not a start-up problem: keep the traceback
        # a bad mapping.yaml, places.yaml or parameter: one line naming the file and the key
        print(f'semantic_mapper: error: {exc}', file=sys.stderr)
        sys.exit(2)


if __name__ == '__main__':
    main()

