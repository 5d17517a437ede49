"""Node ``semantic_planner``: scheduled semantic costs, plans to poses and to place labels.

A lifecycle node (:class:`~semantic_perception.ros.node_tools.ManagedNode`): with
``autostart`` (default) it configures and activates itself; with ``autostart: false``
``nav2_lifecycle_manager`` drives it. Everything below is created on configure and destroyed
on cleanup; while it is not active, goals (topics and actions) are refused, poses are dropped
and the schedule is not evaluated; map messages are kept and used on activation.

Subscribes

* the semantic map: ``semantic_map/occupancy`` and ``semantic_map/layer/<class>``
  (``nav_msgs/OccupancyGrid``, latched) for every class of the configured label set, or loads
  ``map_file`` once on configure (with its room layer, ``NAME.rooms.yaml``, when it has one);
* the room layer ``semantic_map/rooms`` (``semantic_nav_msgs/RoomArray``, latched), used while
  its grid is the map's: goals by room name (``office_3``) and "the nearest kitchen" go to
  rooms, and ``by_room`` profiles cost whole rooms (docs/planner.md);
* ``goal_pose`` (``geometry_msgs/PoseStamped``, as RViz's "2D Goal Pose" sends) and
  ``semantic_goal`` (``std_msgs/String``: a place label — the nearest such place — or a region
  name such as ``office_2``);
* the robot pose, as Nav2's servers get it: ``map`` → ``robot_frame`` (``base_link``) looked
  up on ``/tf`` and ``/tf_static`` (``tf2_msgs/TFMessage``; map → odom from the mapper or a
  localizer, odom → base_link from the robot) whenever they change (``use_tf``, default true).
  Without tf, from topics: ``pose`` (``geometry_msgs/PoseWithCovarianceStamped``, e.g. from
  AMCL, or the mapper's ``semantic_map/robot_pose``) and ``odom`` (``nav_msgs/Odometry``), both
  in the map frame; ``odom`` is used only when its ``header.frame_id`` is the map frame or
  ``odom_frame_is_map`` is set (simulation with ground-truth odometry); odometry in another
  frame is refused with a warning until a localizer pose arrives, then ignored (counted as
  ``odom_ignored``: the usual localizer setup). ``use_odom: false`` does not subscribe it. A
  pose from tf wins over the topics while tf gives one; otherwise the newest accepted message
  wins (:meth:`SemanticPlannerNode.set_robot_pose`).

Publishes (latched: reliable, transient local, depth 1)

* ``plan`` (``nav_msgs/Path``, map frame) for the latest goal;
* ``semantic_keepout/mask`` and ``semantic_speed/mask`` (``nav_msgs/OccupancyGrid`` 0..100,
  never -1): the active profile as Nav2 keepout and speed filter masks, republished only when
  their values or geometry change; ``semantic_costmap``: the keepout mask again (deprecated
  alias, one release);
* ``semantic_keepout/filter_info`` and ``semantic_speed/filter_info``
  (``nav2_msgs/CostmapFilterInfo``, on activation) pointing Nav2's filters at the masks;
* ``semantic_planner/profile`` (``std_msgs/String``) the active profile's name;
* ``semantic_planner/regions`` (``visualization_msgs/MarkerArray``) region names at their
  anchors, for RViz.

Actions (:mod:`semantic_nav.ros.planner_actions`): ``compute_path_to_pose``
(``nav2_msgs/action/ComputePathToPose``: this node as Nav2's planner server) and
``navigate_to_place`` (``semantic_nav_msgs/action/NavigateToPlace``: a place forwarded to
Nav2's ``navigate_to_pose``).

Time comes from the node's clock (ROS time; simulated with ``use_sim_time`` on recorded
data): every ``schedule_period`` seconds the schedule is evaluated and, when the profile
changes, the masks are republished (if they changed) and the active goal re-planned from the
current pose. A goal that cannot be planned (outside the map, in an obstacle, unreachable,
unknown label, no pose or map yet) is logged with the reason, counted on ``/diagnostics`` and
publishes no path.

Configure also plans on a small synthetic floor with a throwaway planner (``warm_up``;
:mod:`semantic_nav.planning.warm`): the masks, regions and plans to a pose, a label, a room
and out of a lethal start cell under every profile, on a map converted as the node's maps are,
so that loading the compiled kernels at the first map, mask or plan never stalls the process
(in ``semantic_nav_stack`` the other nodes and the mapper's ``/tf`` broadcasts) or delays the
first answer. A failed warm-up is a warning; the node starts anyway.
"""

from __future__ import annotations

import sys
import time
from dataclasses import dataclass

import numpy as np
from geometry_msgs.msg import Pose, PoseStamped, PoseWithCovarianceStamped
from nav2_msgs.msg import CostmapFilterInfo
from nav_msgs.msg import OccupancyGrid, Odometry, Path
from rcl_interfaces.msg import SetParametersResult
from rclpy.clock import Clock, ClockType
from rclpy.parameter import Parameter
from semantic_nav_msgs.msg import RoomArray
from std_msgs.msg import String
from visualization_msgs.msg import Marker, MarkerArray

from semantic_nav.geometry import Pose2D
from semantic_nav.map_files import MapFileError, load_semantic_map
from semantic_nav.planning.astar import PlanningError
from semantic_nav.planning.config import load_cost_config
from semantic_nav.planning.costmap import FILTER_TYPE_KEEPOUT, FILTER_TYPE_SPEED_PERCENT
from semantic_nav.planning.goals import Goal, NamedGoal, PointGoal, parse_goal
from semantic_nav.planning.planner import Plan, SemanticPlanner
from semantic_nav.ros.conversions import (
    LATCHED_QOS,
    LAYER_TOPIC_PREFIX,
    OCCUPANCY_TOPIC,
    MessageError,
    grid_to_msg,
    path_msg,
    pose2d_from_msg,
    semantic_map_from_msgs,
    semantic_map_to_msgs,
)
from semantic_nav.ros.mapping_conversions import ROOMS_TOPIC, room_layer_from_msg
from semantic_nav.ros.tf_io import TfListener
from semantic_nav.semantic_map import MapLabels, SemanticMap
from semantic_nav.transforms import TransformBuffer, TransformError
from semantic_perception.common.config import ConfigError
from semantic_perception.common.labels import load_label_set
from semantic_perception.ros.conversions import stamp_to_ns
from semantic_perception.ros.node_tools import (
    ManagedNode,
    NodeHealth,
    Param,
    declare_parameters,
    run_node,
    warm_up_failed,
)

NODE_NAME = 'semantic_planner'
PARAMS = [
    Param('map_file', '', 'semantic map to load on configure (NAME.semantic.yaml, a map_server '
          'YAML or DIR/NAME); empty: subscribe the semantic_map topics', read_only=True),
    Param('costs_file', '', 'costs.yaml with the profiles and schedule; empty: the shipped one',
          read_only=True),
    Param('places_file', '', 'places.yaml with the label set of the map topics; empty: the '
          'shipped one', read_only=True),
    Param('domain', '', 'label-set domain of the map topics; empty: the domain of costs.yaml',
          read_only=True),
    Param('label_threshold', 0.5, 'probability a class needs for a cell to carry its label '
          '(topics only; a map file has its own)', min=0.01, max=0.99),
    Param('force_profile', '', 'use this cost profile instead of the schedule; empty: follow '
          'the schedule'),
    Param('schedule_period', 1.0, 'how often the schedule is evaluated [s, wall clock]',
          min=0.05, max=3600.0),
    Param('smooth', True, 'straighten paths (never through dearer cells, never costlier)'),
    Param('escape_start', True, 'plan out of a lethal but unoccupied start cell (robot too '
          'close to a wall) instead of refusing'),
    Param('replan', True, 're-plan the active goal when the map or the profile changes'),
    Param('use_odom', True, 'subscribe odom as a pose source too (it is used only in the map '
          'frame or with odom_frame_is_map)', read_only=True),
    Param('odom_frame_is_map', False, 'accept odom poses whatever their frame (only when odom '
          'is the map frame, e.g. ground truth in simulation)'),
    Param('min_region_cells', 4, 'label components with fewer cells are not regions',
          min=1, max=1_000_000),
    Param('max_map_cells', 16_000_000, 'largest map (cells) the planner takes from the '
          'topics; larger ones are refused before allocating (planning needs about 130 '
          'bytes a cell)', min=1, max=2_000_000_000, read_only=True),
    Param('min_speed_percent', 30, 'speed mask: the lowest speed limit [% of the maximum], for '
          'the dearest and lethal places (a factor f gives 100/f %)', min=1, max=100),
    Param('use_tf', True, 'the robot pose from map -> robot_frame on /tf (before the pose and '
          'odom topics)', read_only=True),
    Param('robot_frame', 'base_link', 'the robot frame looked up on /tf', read_only=True),
    Param('transform_tolerance', 1.0, 'the tf robot pose is used while the newest data of '
          'its chain is at most this old [s of ROS time]; older: a stale pose (TF_ERROR, or '
          'the pose topics)', min=0.0, max=3600.0),
    Param('schedule_planner_ids', ['GridBased'], 'compute_path_to_pose planner_ids that follow '
          "the schedule like '' (Nav2's behaviour trees send GridBased)"),
    Param('navigator_action', 'navigate_to_pose', 'Nav2 NavigateToPose action that '
          'navigate_to_place forwards its goals to', read_only=True),
    Param('navigator_timeout', 5.0, 'how long navigate_to_place waits for the navigator '
          'action server and for its answer to a goal or a cancel [s, wall clock]',
          min=0.0, max=3600.0),
    Param('warm_up', True, 'on configure, plan on a small synthetic map with a throwaway '
          'planner (masks, regions, plans to a pose, a label, a room and from a lethal start '
          'under every profile) so that the first map, mask and plan do not stall the process '
          'while their compiled code loads', read_only=True),
]
_MAP_SYNC_WARN_S = 5.0
KEEPOUT_MASK_TOPIC = 'semantic_keepout/mask'
SPEED_MASK_TOPIC = 'semantic_speed/mask'
KEEPOUT_INFO_TOPIC = 'semantic_keepout/filter_info'
SPEED_INFO_TOPIC = 'semantic_speed/filter_info'
LEGACY_COSTMAP_TOPIC = 'semantic_costmap'
"""Deprecated alias of :data:`KEEPOUT_MASK_TOPIC` (the same messages), for one release."""
#: PlanningError kinds that mean "not ready yet" rather than "this goal is bad".
NOT_READY = frozenset({'no_map', 'no_robot_pose', 'no_profile'})


@dataclass
class _ActiveGoal:
    goal: Goal
    text: str


class SemanticPlannerNode(ManagedNode):
    """See the module docstring. ``**kwargs`` go to ``Node`` (tests pass ``context`` and
    ``parameter_overrides``)."""

    def __init__(self, **kwargs):
        self.planner: SemanticPlanner | None = None
        self.profile: str | None = None
        self.robot: Pose2D | None = None
        self.config = None
        self._actions: list = []
        self.warmed_up = None       # the configure warm-up's PlannerWarmUp (None: off or failed)
        super().__init__('semantic_planner', **kwargs)   # autostart configures here
        self._declare()  # declared on configure; without autostart, now

    def _declare(self) -> None:
        """Declare the parameters once (configure may run several times)."""
        if self.has_parameter(PARAMS[0].name):
            return
        declare_parameters(self, PARAMS)
        self.add_on_set_parameters_callback(self._on_set_parameters)

    # -- lifecycle ----------------------------------------------------------------------------
    def configure(self) -> None:
        """Load the costs (and map file), create the publishers, subscriptions, timers and
        action servers. Raises (the transition fails) on a bad costs.yaml, map file or
        ``force_profile``."""
        from semantic_nav.ros.planner_actions import ComputePathServer, PlaceNavigator

        self._declare()
        self.params = {p.name: self.get_parameter(p.name).value for p in PARAMS}
        self.config = load_cost_config(self.params['costs_file'] or None)
        self._check_profile_name(self.params['force_profile'])
        self.health = NodeHealth(self)
        self.planner = None
        self.profile = None
        self.robot = None
        self.robot_source: str | None = None
        self.active_goal: _ActiveGoal | None = None
        self.last_plan: Plan | None = None
        self._layers: dict[str, OccupancyGrid] = {}
        self._occupancy: OccupancyGrid | None = None
        self._map_dirty = False
        self._room_layer = None
        self._unsynced_since: float | None = None
        self._localized = False              # a map-frame pose came from a localizer
        self._published_masks: dict[str, tuple] = {}
        self._masks_dirty = False

        self.plan_pub = self.create_publisher(Path, 'plan', LATCHED_QOS)
        self.mask_pubs = {
            KEEPOUT_MASK_TOPIC: self.create_publisher(OccupancyGrid, KEEPOUT_MASK_TOPIC,
                                                      LATCHED_QOS),
            SPEED_MASK_TOPIC: self.create_publisher(OccupancyGrid, SPEED_MASK_TOPIC,
                                                    LATCHED_QOS)}
        self.costmap_pub = self.create_publisher(OccupancyGrid, LEGACY_COSTMAP_TOPIC,
                                                 LATCHED_QOS)
        self.info_pubs = {
            KEEPOUT_INFO_TOPIC: self.create_publisher(CostmapFilterInfo, KEEPOUT_INFO_TOPIC,
                                                      LATCHED_QOS),
            SPEED_INFO_TOPIC: self.create_publisher(CostmapFilterInfo, SPEED_INFO_TOPIC,
                                                    LATCHED_QOS)}
        self.profile_pub = self.create_publisher(String, 'semantic_planner/profile', LATCHED_QOS)
        self.regions_pub = self.create_publisher(MarkerArray, 'semantic_planner/regions',
                                                 LATCHED_QOS)
        self.create_subscription(PoseStamped, 'goal_pose', self._on_goal_pose, 10)
        self.create_subscription(String, 'semantic_goal', self._on_semantic_goal, 10)
        self.create_subscription(PoseWithCovarianceStamped, 'pose', self._on_pose, 10)
        if self.params['use_odom']:
            self.create_subscription(Odometry, 'odom', self._on_odom, 10)
        self.tf_buffer = TransformBuffer() if self.params['use_tf'] else None
        self.tf_listener = TfListener(self, self.tf_buffer, self.health, self._on_tf) \
            if self.tf_buffer is not None else None
        self._tf_stamp = -1                  # newest stamp of the tf robot pose's chain

        wall = Clock(clock_type=ClockType.STEADY_TIME)
        sched = self.config.schedule
        self.get_logger().info(
            f'profiles {", ".join(self.config.profiles)}; schedule in {sched.time_zone}: '
            + ''.join(f'{rule.describe()}, ' for rule in sched.rules)
            + f'otherwise {sched.default}' + (f'; forced: {self.params["force_profile"]}'
                                              if self.params['force_profile'] else ''))
        if self.params['map_file']:
            try:
                from semantic_nav.rooms.files import load_room_layer

                smap = load_semantic_map(self.params['map_file'])
                self._room_layer = load_room_layer(self.params['map_file'], smap.geometry,
                                                   smap.labels.names)
                self._set_map(smap)
            except (MapFileError, PlanningError) as exc:
                self.get_logger().error(f'cannot use map_file: {exc}')
                raise
        else:
            labels = load_label_set(self.params['places_file'] or None,
                                    domain=self.params['domain'] or self.config.domain)
            self.map_labels = MapLabels.from_label_set(labels)
            self.create_subscription(OccupancyGrid, OCCUPANCY_TOPIC, self._on_occupancy,
                                     LATCHED_QOS)
            for name in labels.names:
                self.create_subscription(OccupancyGrid, LAYER_TOPIC_PREFIX + name,
                                         lambda msg, n=name: self._on_layer(n, msg),
                                         LATCHED_QOS)
            self.create_subscription(RoomArray, ROOMS_TOPIC, self._on_rooms, LATCHED_QOS)
            self.create_timer(0.2, self._rebuild_map, clock=wall)
        self.create_timer(self.params['schedule_period'], self._check_schedule, clock=wall)
        self.warmed_up = None
        if self.params['warm_up']:
            self._warm_up()
        # last: nothing after them can fail, and ManagedNode does not track action servers
        self._actions = [ComputePathServer(self),
                         PlaceNavigator(self, self.params['navigator_action'])]

    def _warm_up(self) -> None:
        """:func:`semantic_nav.planning.warm.warm_planner` with this node's costs and planner
        arguments, on a floor with the node's classes, converted as its maps arrive (the map
        topics' message round trip; with ``map_file``, whose map the node has already
        converted and laid out on configure, as it is). A failure is logged and the node goes
        on (its first map and plans may then stall the process once)."""
        from semantic_nav.planning.warm import warm_planner

        if self.planner is not None:          # map_file: the node's map and classes
            labels, to_node_map = self.planner.map.labels, None
        else:
            labels, to_node_map = self.map_labels, self._as_received
        try:
            warm = warm_planner(
                self.config, smooth=self.params['smooth'],
                escape_start=self.params['escape_start'],
                min_region_cells=self.params['min_region_cells'],
                min_speed_percent=self.get_parameter('min_speed_percent').value,
                to_node_map=to_node_map, labels=labels)
        except Exception as exc:
            warm_up_failed(self, exc, 'the first map and plans may stall the process while '
                           'compiled code loads')
            return
        self.warmed_up = warm
        self.get_logger().info(f'warmed up in {warm.seconds:.1f} s: {warm.plans} plans')

    def _as_received(self, smap: SemanticMap) -> SemanticMap:
        """``smap`` as this node gets it from the map topics (messages and back)."""
        occupancy, layers = semantic_map_to_msgs(smap)
        return semantic_map_from_msgs(occupancy, layers, self.map_labels,
                                      self.get_parameter('label_threshold').value)

    def activate(self) -> None:
        """Publish the filter infos, evaluate the schedule, publish what the map gives."""
        for topic, pub in self.info_pubs.items():
            msg = CostmapFilterInfo(
                type=FILTER_TYPE_KEEPOUT if topic == KEEPOUT_INFO_TOPIC
                else FILTER_TYPE_SPEED_PERCENT,
                filter_mask_topic=self.resolve_topic_name(
                    KEEPOUT_MASK_TOPIC if topic == KEEPOUT_INFO_TOPIC else SPEED_MASK_TOPIC),
                base=0.0, multiplier=1.0)
            msg.header.stamp = self.get_clock().now().to_msg()   # frame '' as Nav2's server
            pub.publish(msg)
        rebuilt = self._rebuild_map()         # map messages that came while inactive
        if self.planner is not None:
            self._check_schedule()            # the profile may have changed meanwhile
            self._publish_masks()             # no-op when unchanged
            if not rebuilt:
                self._publish_regions()

    def deactivate(self) -> None:
        for action in self._actions:
            action.deactivate()

    def cleanup(self) -> None:
        self._destroy_actions()
        if self.tf_listener is not None:
            self.tf_listener.destroy()
        self.planner = None
        self.profile = None
        self.robot = None

    def _destroy_actions(self) -> None:
        for action in self._actions:
            action.destroy()
        self._actions = []

    def destroy_node(self):
        self._destroy_actions()
        super().destroy_node()

    # -- time and profile ---------------------------------------------------------------------
    def now_ns(self) -> int:
        return self.get_clock().now().nanoseconds

    def current_profile(self) -> str | None:
        """The forced profile, else the schedule's now; None while the clock reads 0
        (simulated time before the first /clock message): no profile is guessed."""
        forced = self.get_parameter('force_profile').value
        if forced:
            return forced
        now = self.now_ns()
        return None if now <= 0 else self.config.schedule.profile_at(now)

    def _check_schedule(self) -> None:
        if not self.active:
            return
        profile = self.current_profile()
        if profile is None:
            return
        if profile != self.profile:
            previous, self.profile = self.profile, profile
            self.get_logger().info(f'cost profile {profile}' if previous is None
                                   else f'cost profile {previous} -> {profile}')
            self.profile_pub.publish(String(data=profile))
            self._publish_masks()
            if self.params['replan'] and self.active_goal is not None and previous is not None:
                self._plan(self.active_goal, 'profile change')
        elif self._masks_dirty:
            self._publish_masks()

    def _check_profile_name(self, name: str) -> None:
        if name and self.config is not None and name not in self.config.profiles:
            raise ValueError(f'force_profile {name!r} is not a profile of '
                             f'{self.config.source} ({", ".join(self.config.profiles)})')

    def _on_set_parameters(self, params: list[Parameter]) -> SetParametersResult:
        for p in params:
            if p.name == 'force_profile':
                try:
                    self._check_profile_name(p.value)
                except ValueError as exc:
                    return SetParametersResult(successful=False, reason=str(exc))
            elif p.name == 'min_speed_percent':
                self._masks_dirty = True     # applied within schedule_period
        return SetParametersResult(successful=True)

    # -- the map ------------------------------------------------------------------------------
    def _on_occupancy(self, msg: OccupancyGrid) -> None:
        self._occupancy = msg                # kept while inactive too: the topics are latched
        self._map_dirty = True

    def _on_layer(self, name: str, msg: OccupancyGrid) -> None:
        self._layers[name] = msg
        self._map_dirty = True

    def _on_rooms(self, msg: RoomArray) -> None:
        try:
            layer = room_layer_from_msg(msg)
        except (MessageError, ValueError) as exc:
            self.health.reject('rooms', str(exc))
            return
        self._room_layer = layer
        self.health.ok('rooms')
        if self.active and self.planner is not None \
                and layer.geometry.same_grid(self.planner.map.geometry):
            self._set_map(self.planner.map)   # the same map, now with its rooms

    def _rebuild_map(self) -> bool:
        """Rebuild the map once the occupancy and every layer carry the same stamp (the mapper
        publishes them together); only while active. True when a new map was set."""
        if not self.active or not self._map_dirty or self._occupancy is None:
            return False
        stamp = stamp_to_ns(self._occupancy.header.stamp)
        lagging = [n for n in self.map_labels.names
                   if n not in self._layers or stamp_to_ns(self._layers[n].header.stamp) != stamp]
        if lagging:
            now = time.monotonic()
            self._unsynced_since = self._unsynced_since or now
            if now - self._unsynced_since > _MAP_SYNC_WARN_S:
                self.health.reject('map', f'waiting for layers matching the occupancy stamp '
                                          f'{stamp}: {", ".join(lagging)}')
                self._unsynced_since = now
            return False
        self._map_dirty = False
        self._unsynced_since = None
        info = self._occupancy.info
        cells, limit = int(info.width) * int(info.height), self.params['max_map_cells']
        if cells > limit:
            # refused before anything is allocated: planning needs ~130 bytes a cell
            self.health.reject('map_too_large', f'map of {info.width}x{info.height} cells '
                               f'({cells / 1e6:.1f} M) is larger than max_map_cells '
                               f'({limit / 1e6:g} M, about {limit * 130 / 1e9:.1f} GB to plan '
                               'on): not used')
            return False
        try:
            smap = semantic_map_from_msgs(self._occupancy, self._layers, self.map_labels,
                                          self.get_parameter('label_threshold').value)
            self._set_map(smap)
        except (MessageError, ValueError) as exc:
            self.health.reject('map', str(exc))
            return False
        return True

    def _set_map(self, smap: SemanticMap) -> None:
        rooms = self._room_layer
        if rooms is not None and not rooms.geometry.same_grid(smap.geometry):
            rooms = None                     # from another map (it grew): until the next one
        self.planner = SemanticPlanner(smap, self.config, smooth=self.params['smooth'],
                                       escape_start=self.params['escape_start'],
                                       min_region_cells=self.params['min_region_cells'],
                                       rooms=rooms)
        self.health.ok('map')
        if not self.active:
            return                           # published on activation
        if self.profile is None:
            self._check_schedule()
        else:
            self._publish_masks()
        self._publish_regions()
        if self.params['replan'] and self.active_goal is not None:
            self._plan(self.active_goal, 'map update')

    def _publish_masks(self) -> None:
        """Publish the keepout and speed masks of the active profile, each only when its
        values or geometry differ from what was last published."""
        self._masks_dirty = False
        if self.planner is None or self.profile is None:
            return
        geometry = self.planner.map.geometry
        stamp = max(self.now_ns(), 0)
        masks = {KEEPOUT_MASK_TOPIC: self.planner.costmap(self.profile),
                 SPEED_MASK_TOPIC: self.planner.speed_mask(
                     self.profile, self.get_parameter('min_speed_percent').value)}
        for topic, values in masks.items():
            last = self._published_masks.get(topic)
            if last is not None and last[0] == geometry and np.array_equal(last[1], values):
                continue
            msg = grid_to_msg(values, geometry, stamp)
            self.mask_pubs[topic].publish(msg)
            if topic == KEEPOUT_MASK_TOPIC:
                self.costmap_pub.publish(msg)
            self._published_masks[topic] = (geometry, values)
            self.health.ok('mask_published')

    def _publish_regions(self) -> None:
        if self.planner is None:
            return
        frame = self.planner.map.geometry.frame_id
        markers = MarkerArray()
        clear = Marker(action=Marker.DELETEALL)
        clear.header.frame_id = frame
        markers.markers.append(clear)
        for region in self.planner.regions:
            m = Marker(type=Marker.TEXT_VIEW_FACING, action=Marker.ADD, id=region.id,
                       ns='semantic_regions', text=region.name)
            m.header.frame_id = frame
            m.pose.position.x, m.pose.position.y = region.anchor
            m.pose.position.z = 0.5
            m.pose.orientation.w = 1.0
            m.scale.z = 0.3
            m.color.r = m.color.g = m.color.b = m.color.a = 1.0
            markers.markers.append(m)
        self.regions_pub.publish(markers)

    # -- the robot ----------------------------------------------------------------------------
    def map_frame(self) -> str:
        """The map's frame (``map`` until a map arrived)."""
        return self.planner.map.geometry.frame_id if self.planner is not None else 'map'

    def in_map_frame(self, frame_id: str) -> bool:
        """True for the map frame and the empty frame (taken as the map frame)."""
        return frame_id in ('', self.map_frame())

    def set_robot_pose(self, pose: Pose2D, source: str) -> None:
        """The robot pose [m, m, rad in the map frame] from input ``source`` (``pose``,
        ``odom``, ...): the one place every pose source goes through; the newest wins."""
        self.robot = pose
        self.robot_source = source
        self.health.ok(source)
        self._localized = self._localized or source != 'odom'

    def _on_tf(self, _stored) -> None:
        """New /tf data: the robot pose from map -> robot_frame, when the chain is there."""
        if not self.active:
            return
        frames = (self.map_frame(), self.params['robot_frame'])
        try:
            stamp = self.tf_buffer.latest_common_time(*frames)
            t = self.tf_buffer.lookup_transform(*frames, stamp)
        except TransformError:
            return    # not (yet) connected: the topics are the pose sources
        self._tf_stamp = stamp
        pose = t.to_pose2d()
        if self.robot_source != 'tf' or pose != self.robot:
            self.set_robot_pose(pose, 'tf')

    def _tf_age_s(self) -> float:
        """ROS-time age [s] of the tf robot pose's newest data (0 for a static chain)."""
        if self._tf_stamp <= 0:
            return 0.0
        return max(0.0, (self.now_ns() - self._tf_stamp) / 1e9)

    def _tf_gives_pose(self) -> bool:
        return self.robot_source == 'tf' and \
            self._tf_age_s() <= self.get_parameter('transform_tolerance').value

    def robot_pose(self) -> Pose2D:
        """The robot pose to plan from; PlanningError ``no_robot_pose`` when there is none
        or the tf one is older than ``transform_tolerance`` (Nav2 answers TF_ERROR then)."""
        if self.robot is None:
            raise PlanningError('no robot pose yet (map -> base_link on /tf, or pose / odom '
                                'in the map frame)', 'no_robot_pose')
        if self.robot_source == 'tf' and not self._tf_gives_pose():
            raise PlanningError(f'the robot pose from tf is {self._tf_age_s():.2f} s old '
                                f'(transform_tolerance '
                                f'{self.get_parameter("transform_tolerance").value:g} s): is '
                                'odometry or the localizer still running?', 'no_robot_pose')
        return self.robot

    def _on_pose(self, msg: PoseWithCovarianceStamped) -> None:
        if not self.active:
            self.health.ok('pose_inactive')
            return
        if self._tf_gives_pose():
            self.health.ok('pose_ignored_tf')
            return
        if not self.in_map_frame(msg.header.frame_id):
            self.health.reject('pose', f'pose is in frame {msg.header.frame_id!r}, not the map '
                                       f'frame {self.map_frame()!r} (no tf here)')
            return
        self._take_pose(msg.pose.pose, 'pose')

    def _on_odom(self, msg: Odometry) -> None:
        if not self.active:
            self.health.ok('odom_inactive')
            return
        if self._tf_gives_pose():
            self.health.ok('odom_ignored')
            return
        if not self.in_map_frame(msg.header.frame_id) and \
                not self.get_parameter('odom_frame_is_map').value:
            if self._localized:
                # the usual setup: poses come from a localizer, odometry is in odom
                self.health.ok('odom_ignored')
                return
            self.health.reject('odom', f'odom is in frame {msg.header.frame_id!r}, not the map '
                                       f'frame {self.map_frame()!r}; set odom_frame_is_map '
                                       'if they coincide')
            return
        self._take_pose(msg.pose.pose, 'odom')

    def _take_pose(self, pose: Pose, source: str) -> None:
        try:
            self.set_robot_pose(pose2d_from_msg(pose), source)
        except MessageError as exc:
            self.health.reject(source, str(exc))

    # -- goals --------------------------------------------------------------------------------
    def _refuse_inactive(self, what: str) -> bool:
        if self.active:
            return False
        self.health.reject('inactive', f'{what} refused: the node is not active (lifecycle)')
        return True

    def _on_goal_pose(self, msg: PoseStamped) -> None:
        if self._refuse_inactive('goal_pose'):
            return
        if not self.in_map_frame(msg.header.frame_id):
            self.health.reject('goal', f'goal is in frame {msg.header.frame_id!r}, not the map '
                                       f'frame {self.map_frame()!r} (no tf here)')
            return
        try:
            pose = pose2d_from_msg(msg.pose)
        except MessageError as exc:
            self.health.reject('goal', f'bad goal_pose: {exc}')
            return
        goal = PointGoal(pose.x, pose.y, pose.theta)
        self._plan(_ActiveGoal(goal, f'({pose.x:.2f}, {pose.y:.2f})'), 'goal_pose')

    def _on_semantic_goal(self, msg: String) -> None:
        if self._refuse_inactive('semantic_goal'):
            return
        try:
            goal = parse_goal(msg.data)
        except ValueError as exc:
            self.health.reject('goal', str(exc))
            return
        text = goal.name if isinstance(goal, NamedGoal) else msg.data
        self._plan(_ActiveGoal(goal, text), 'semantic_goal')

    def plan_request(self, goal: Goal, *, start: Pose2D | None = None,
                     profile: str | None = None) -> Plan:
        """Plan to ``goal`` from ``start`` (default: the robot pose) under ``profile``
        (default: the active one). Raises :class:`PlanningError` with ``kind`` ``no_map``,
        ``no_robot_pose`` or ``no_profile`` (:data:`NOT_READY`), or the core's kinds."""
        if self.planner is None:
            raise PlanningError('no map received yet', 'no_map')
        if start is None:
            start = self.robot_pose()
        if profile is None:
            if self.profile is None:
                self._check_schedule()
            profile = self.profile
            if profile is None:
                raise PlanningError('the ROS clock reads 0 (use_sim_time without /clock?); no '
                                    'schedule time yet', 'no_profile')
        return self.planner.plan(start, goal, profile=profile)

    def publish_plan(self, plan: Plan) -> Path:
        """Publish ``plan`` on ``plan`` (stamped now) and return the message."""
        msg = path_msg(plan.poses(), max(self.now_ns(), 0), plan.frame_id)
        self.last_plan = plan
        self.plan_pub.publish(msg)
        return msg

    def _plan(self, active: _ActiveGoal, why: str) -> None:
        try:
            plan = self.plan_request(active.goal)
        except PlanningError as exc:
            if exc.kind not in NOT_READY:
                self.active_goal = None
            self.health.reject('goal', f'goal {active.text} ({why}): {exc}')
            return
        self.active_goal = active
        self.health.ok('plan')
        self.publish_plan(plan)
        self.get_logger().info(f'plan to {active.text} ({why}): {plan.summary()}')


def main(args: list[str] | None = None) -> None:
    try:
        run_node(SemanticPlannerNode, args)
    except (ConfigError, MapFileError, PlanningError, ValueError, FileNotFoundError) as exc:
        # a bad costs.yaml, map file or parameter: say which, without a traceback
        print(f'semantic_planner: error: {exc}', file=sys.stderr)
        sys.exit(2)
