"""Node ``semantic_planner``: scheduled semantic costs, plans to poses and to place labels.

Subscribes

* the semantic map: ``semantic_map/occupancy`` and ``semantic_map/layer/<class>``
  (``nav_msgs/OccupancyGrid``, latched) for every class of the configured label set, or loads
  ``map_file`` once at start-up;
* ``goal_pose`` (``geometry_msgs/PoseStamped``, as RViz's "2D Goal Pose" sends) and
  ``semantic_goal`` (``std_msgs/String``: a place label — the nearest such place — or a region
  name such as ``office_2``);
* the robot pose: ``pose`` (``geometry_msgs/PoseWithCovarianceStamped``, e.g. from AMCL or a
  SLAM localizer) and ``odom`` (``nav_msgs/Odometry``); both must be in the map frame (tf2 is
  not available here), so ``odom`` is used only when its ``header.frame_id`` is the map frame
  or ``odom_frame_is_map`` is set (simulation with ground-truth odometry); odometry in another
  frame is refused with a warning until a ``pose`` arrives, then ignored (counted as
  ``odom_ignored``: the usual localizer setup). ``use_odom: false`` does not subscribe it. The
  newest accepted message wins.

Publishes (latched: reliable, transient local, depth 1)

* ``plan`` (``nav_msgs/Path``, map frame) for the latest goal;
* ``semantic_costmap`` (``nav_msgs/OccupancyGrid`` 0–100, -1 unknown) of the active profile, a
  Nav2 costmap filter mask (docs/planner.md);
* ``semantic_planner/profile`` (``std_msgs/String``) the active profile's name;
* ``semantic_planner/regions`` (``visualization_msgs/MarkerArray``) region names at their
  anchors, for RViz.

Time comes from the node's clock (ROS time; simulated with ``use_sim_time`` on recorded
data): every ``schedule_period`` seconds the schedule is evaluated and, when the profile
changes, the costmap is republished and the active goal re-planned from the current pose. A
goal that cannot be planned (outside the map, in an obstacle, unreachable, unknown label, no
pose or map yet) is logged with the reason, counted on ``/diagnostics`` and publishes no path.
"""

from __future__ import annotations

import sys
import time
from dataclasses import dataclass

from geometry_msgs.msg import PoseStamped, PoseWithCovarianceStamped
from nav_msgs.msg import OccupancyGrid, Odometry, Path
from rcl_interfaces.msg import SetParametersResult
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from rclpy.parameter import Parameter
from std_msgs.msg import String
from visualization_msgs.msg import Marker, MarkerArray

from semantic_nav.geometry import Pose2D
from semantic_nav.map_files import MapFileError, load_semantic_map
from semantic_nav.planning.astar import PlanningError
from semantic_nav.planning.config import load_cost_config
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
)
from semantic_nav.semantic_map import MapLabels, SemanticMap
from semantic_perception.common.config import ConfigError
from semantic_perception.common.labels import load_label_set
from semantic_perception.ros.conversions import stamp_to_ns
from semantic_perception.ros.node_tools import NodeHealth, Param, declare_parameters, run_node

PARAMS = [
    Param('map_file', '', 'semantic map to load at start-up (NAME.semantic.yaml, a map_server '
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
]
_MAP_SYNC_WARN_S = 5.0


@dataclass
class _ActiveGoal:
    goal: Goal
    text: str


class SemanticPlannerNode(Node):
    """See the module docstring. ``**kwargs`` go to ``Node`` (tests pass ``context`` and
    ``parameter_overrides``)."""

    def __init__(self, **kwargs):
        super().__init__('semantic_planner', **kwargs)
        self.health = NodeHealth(self)
        self.params = declare_parameters(self, PARAMS)
        self.config = load_cost_config(self.params['costs_file'] or None)
        self._check_profile_name(self.params['force_profile'])
        self.planner: SemanticPlanner | None = None
        self.profile: str | None = None
        self.robot: Pose2D | None = None
        self.active: _ActiveGoal | None = None
        self.last_plan: Plan | None = None
        self._layers: dict[str, OccupancyGrid] = {}
        self._occupancy: OccupancyGrid | None = None
        self._map_dirty = False
        self._unsynced_since: float | None = None

        self.plan_pub = self.create_publisher(Path, 'plan', LATCHED_QOS)
        self.costmap_pub = self.create_publisher(OccupancyGrid, 'semantic_costmap', LATCHED_QOS)
        self.profile_pub = self.create_publisher(String, 'semantic_planner/profile', LATCHED_QOS)
        self.regions_pub = self.create_publisher(MarkerArray, 'semantic_planner/regions',
                                                 LATCHED_QOS)
        self.create_subscription(PoseStamped, 'goal_pose', self._on_goal_pose, 10)
        self.create_subscription(String, 'semantic_goal', self._on_semantic_goal, 10)
        self.create_subscription(PoseWithCovarianceStamped, 'pose', self._on_pose, 10)
        self._pose_seen = False             # a map-frame pose arrived on `pose`
        if self.params['use_odom']:
            self.create_subscription(Odometry, 'odom', self._on_odom, 10)
        self.add_on_set_parameters_callback(self._on_set_parameters)

        wall = Clock(clock_type=ClockType.STEADY_TIME)
        sched = self.config.schedule
        self.get_logger().info(
            f'profiles {", ".join(self.config.profiles)}; schedule in {sched.time_zone}: '
            + ''.join(f'{rule.describe()}, ' for rule in sched.rules)
            + f'otherwise {sched.default}' + (f'; forced: {self.params["force_profile"]}'
                                              if self.params['force_profile'] else ''))
        if self.params['map_file']:
            try:
                self._set_map(load_semantic_map(self.params['map_file']))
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
            self.create_timer(0.2, self._rebuild_map, clock=wall)
        self.create_timer(self.params['schedule_period'], self._check_schedule, clock=wall)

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
        profile = self.current_profile()
        if profile is None:
            return
        if profile != self.profile:
            previous, self.profile = self.profile, profile
            self.get_logger().info(f'cost profile {profile}' if previous is None
                                   else f'cost profile {previous} -> {profile}')
            self.profile_pub.publish(String(data=profile))
            self._publish_costmap()
            if self.params['replan'] and self.active is not None and previous is not None:
                self._plan(self.active, 'profile change')

    def _check_profile_name(self, name: str) -> None:
        if name and name not in self.config.profiles:
            raise ValueError(f'force_profile {name!r} is not a profile of '
                             f'{self.config.source} ({", ".join(self.config.profiles)})')

    def _on_set_parameters(self, params: list[Parameter]) -> SetParametersResult:
        for p in params:
            if p.name == 'force_profile':
                try:
                    self._check_profile_name(p.value)
                except ValueError as exc:
                    return SetParametersResult(successful=False, reason=str(exc))
        return SetParametersResult(successful=True)

    # -- the map ------------------------------------------------------------------------------
    def _on_occupancy(self, msg: OccupancyGrid) -> None:
        self._occupancy = msg
        self._map_dirty = True

    def _on_layer(self, name: str, msg: OccupancyGrid) -> None:
        self._layers[name] = msg
        self._map_dirty = True

    def _rebuild_map(self) -> None:
        """Rebuild the map once the occupancy and every layer carry the same stamp (the mapper
        publishes them together)."""
        if not self._map_dirty or self._occupancy is None:
            return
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
            return
        self._map_dirty = False
        self._unsynced_since = None
        try:
            smap = semantic_map_from_msgs(self._occupancy, self._layers, self.map_labels,
                                          self.get_parameter('label_threshold').value)
            self._set_map(smap)
        except (MessageError, ValueError) as exc:
            self.health.reject('map', str(exc))

    def _set_map(self, smap: SemanticMap) -> None:
        self.planner = SemanticPlanner(smap, self.config, smooth=self.params['smooth'],
                                       escape_start=self.params['escape_start'],
                                       min_region_cells=self.params['min_region_cells'])
        self.health.ok('map')
        if self.profile is None:
            self._check_schedule()
        else:
            self._publish_costmap()
        self._publish_regions()
        if self.params['replan'] and self.active is not None:
            self._plan(self.active, 'map update')

    def _publish_costmap(self) -> None:
        if self.planner is None or self.profile is None:
            return
        grid = grid_to_msg(self.planner.costmap(self.profile), self.planner.map.geometry,
                           max(self.now_ns(), 0))
        self.costmap_pub.publish(grid)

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
    def _map_frame(self) -> str:
        return self.planner.map.geometry.frame_id if self.planner is not None else 'map'

    def _on_pose(self, msg: PoseWithCovarianceStamped) -> None:
        if msg.header.frame_id not in ('', self._map_frame()):
            self.health.reject('pose', f'pose is in frame {msg.header.frame_id!r}, not the map '
                                       f'frame {self._map_frame()!r} (no tf here)')
            return
        self._take_pose(msg.pose.pose, 'pose')

    def _on_odom(self, msg: Odometry) -> None:
        if msg.header.frame_id not in ('', self._map_frame()) and \
                not self.get_parameter('odom_frame_is_map').value:
            if self._pose_seen:
                # the usual setup: poses come from a localizer, odometry is in odom
                self.health.ok('odom_ignored')
                return
            self.health.reject('odom', f'odom is in frame {msg.header.frame_id!r}, not the map '
                                       f'frame {self._map_frame()!r}; set odom_frame_is_map '
                                       'if they coincide')
            return
        self._take_pose(msg.pose.pose, 'odom')

    def _take_pose(self, pose, kind: str) -> None:
        try:
            self.robot = pose2d_from_msg(pose)
            self.health.ok(kind)
            self._pose_seen = self._pose_seen or kind == 'pose'
        except MessageError as exc:
            self.health.reject(kind, str(exc))

    # -- goals --------------------------------------------------------------------------------
    def _on_goal_pose(self, msg: PoseStamped) -> None:
        if msg.header.frame_id not in ('', self._map_frame()):
            self.health.reject('goal', f'goal is in frame {msg.header.frame_id!r}, not the map '
                                       f'frame {self._map_frame()!r} (no tf here)')
            return
        try:
            pose = pose2d_from_msg(msg.pose)
        except MessageError as exc:
            self.health.reject('goal', f'bad goal_pose: {exc}')
            return
        goal = PointGoal(pose.x, pose.y, pose.theta)
        self._plan(_ActiveGoal(goal, f'({pose.x:.2f}, {pose.y:.2f})'), 'goal_pose')

    def _on_semantic_goal(self, msg: String) -> None:
        try:
            goal = parse_goal(msg.data)
        except ValueError as exc:
            self.health.reject('goal', str(exc))
            return
        text = goal.name if isinstance(goal, NamedGoal) else msg.data
        self._plan(_ActiveGoal(goal, text), 'semantic_goal')

    def _plan(self, active: _ActiveGoal, why: str) -> None:
        if self.planner is None:
            self.health.reject('goal', f'goal {active.text} ({why}): no map received yet')
            return
        if self.robot is None:
            self.health.reject('goal', f'goal {active.text} ({why}): no robot pose yet '
                                       '(publish pose or odom in the map frame)')
            return
        if self.profile is None:
            self._check_schedule()
        if self.profile is None:
            self.health.reject('goal', f'goal {active.text} ({why}): the ROS clock reads 0 '
                                       '(use_sim_time without /clock?); no schedule time yet')
            return
        try:
            plan = self.planner.plan(self.robot, active.goal, profile=self.profile)
        except PlanningError as exc:
            self.active = None
            self.health.reject('goal', f'goal {active.text} ({why}): {exc}')
            return
        self.active = active
        self.last_plan = plan
        self.health.ok('plan')
        self.plan_pub.publish(path_msg(plan.poses(), max(self.now_ns(), 0), plan.frame_id))
        self.get_logger().info(f'plan to {active.text} ({why}): {plan.summary()}')


def main(args: list[str] | None = None) -> None:
    try:
        run_node(SemanticPlannerNode, args)
    except (ConfigError, MapFileError, PlanningError, ValueError, FileNotFoundError) as exc:
        # a bad costs.yaml, map file or parameter: say which, without a traceback
        print(f'semantic_planner: error: {exc}', file=sys.stderr)
        sys.exit(2)
