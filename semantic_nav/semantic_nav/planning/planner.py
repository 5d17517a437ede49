"""The semantic planner on one map: goals by position, place label or region, at a given time.

:class:`SemanticPlanner` holds one :class:`~semantic_nav.semantic_map.SemanticMap` and the
planner configuration; it computes what the cost grids share once per map and each profile's
cost grid once, so a schedule switch or many goals cost one search each. Positions are (x, y)
[m] in the map's frame (``geometry.frame_id``, normally ``map``).

Goals:

* a position ``x,y`` (optionally with a heading): the least-cost path to that cell;
* a place label (``kitchen``): "the nearest kitchen", the reachable cell of that class with the
  least path cost, found by one multi-source search;
* a region name (``office_2``, see :mod:`~semantic_nav.planning.regions`): the region's anchor,
  the cell deepest inside it.

With a room layer (``rooms=``, :mod:`semantic_nav.rooms.layer`) names are rooms first:

* a room name (``office_3``): that room, reached at its *target* — its deepest cell (``centre``,
  the default) or, with ``goals.room_target: door`` in costs.yaml, the room's cell next to the
  middle of its cheapest-to-reach door;
* a place label (``kitchen``): "the nearest kitchen" is the room labelled kitchen (of at least
  ``goals.min_area``) whose target costs least to reach, one multi-source search over the
  targets of all of them;
* other names fall back to the cell regions above.

If a room's target cell is lethal in the profile, its deepest enterable cell is used instead.

A start cell the robot cannot be in — closer than the robot radius to an obstacle, in a lethal
label or unknown space, as happens when it was pushed against a wall or the map changed under
it — is escaped instead of refused (with ``escape_start``): the cells of that lethal patch get
the factor :data:`ESCAPE_FACTOR` for this one search, so the path leaves it by the cheapest way
and then continues optimally. A start on an occupied cell is always an error.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from datetime import datetime
from functools import cached_property
from typing import TYPE_CHECKING

import numpy as np
from scipy import ndimage

from semantic_nav.geometry import Pose2D, wrap_angle
from semantic_nav.planning.astar import (
    NoPathError,
    PlanningError,
    SearchResult,
    astar_search,
    nearest_search,
)
from semantic_nav.planning.config import CostConfig, load_cost_config
from semantic_nav.planning.costmap import (
    CostGrid,
    MapLayers,
    cost_grid,
    keepout_mask,
    speed_mask,
)
from semantic_nav.planning.goals import Goal, NamedGoal, PointGoal, parse_goal
from semantic_nav.planning.regions import Region, region_labels
from semantic_nav.planning.smoothing import resample, smooth_cells
from semantic_nav.semantic_map import OCCUPANCY_OCCUPIED, SemanticMap

if TYPE_CHECKING:
    from semantic_nav.rooms.layer import LabelledRoom, RoomLayer

ESCAPE_FACTOR = 1000.0
"""Cost factor of the lethal (but not occupied) patch a start cell is escaped from."""
_EIGHT = np.ones((3, 3), bool)


def as_goal(goal) -> Goal:
    """A Goal from a Goal, a string (:func:`parse_goal`), a Pose2D or an (x, y[, theta])."""
    if isinstance(goal, (PointGoal, NamedGoal)):
        return goal
    if isinstance(goal, str):
        try:
            return parse_goal(goal)
        except ValueError as exc:
            raise PlanningError(str(exc), 'invalid_goal') from None
    if isinstance(goal, Pose2D):
        return PointGoal(goal.x, goal.y, goal.theta)
    try:
        values = [float(v) for v in goal]
    except (TypeError, ValueError):
        raise PlanningError(f'goal {goal!r} is not a position, label or region',
                            'invalid_goal') from None
    if len(values) not in (2, 3):
        raise PlanningError(f'goal {goal!r} is not (x, y) or (x, y, theta)', 'invalid_goal')
    return PointGoal(*values)


@dataclass(frozen=True, eq=False)
class Plan:
    """One planned path and what it cost."""

    profile: str
    """The cost profile it was planned under."""
    cells: np.ndarray
    """(N, 2) int64 grid cells [row, col] of the optimal 8-connected path."""
    vertices: np.ndarray
    """(K, 2) int64 the cells of ``cells`` the smoothed polyline keeps (all when smoothing
    is off)."""
    points: np.ndarray
    """(M, 2) float64 [m] the path to drive in the map frame: from the exact start to the
    exact goal, smoothed and resampled at the map resolution when smoothing was on, else
    through the cell centres."""
    cost: float
    """Optimal path cost [m]: Σ step length [m] × mean factor of the step's cells."""
    length: float
    """Length of ``points`` [m]."""
    goal_cell: tuple[int, int]
    goal: Goal
    goal_label: str | None = None
    """For label and region goals, the class of the cell reached."""
    goal_room: str | None = None
    """For goals resolved on a room layer, the name of the room reached."""
    goal_theta: float | None = None
    escaped: bool = False
    """The start cell was lethal and the path first leaves that patch."""
    expanded: int = 0
    frame_id: str = 'map'
    when: datetime | None = None
    metadata: dict = field(default_factory=dict)

    def poses(self) -> list[Pose2D]:
        """Poses along ``points``, each heading to the next point; the last takes the goal's
        heading when one was given, else the last segment's."""
        pts = self.points
        if len(pts) == 1:
            return [Pose2D(float(pts[0, 0]), float(pts[0, 1]), self.goal_theta or 0.0)]
        d = np.diff(pts, axis=0)
        headings = np.arctan2(d[:, 1], d[:, 0])
        last = self.goal_theta if self.goal_theta is not None else float(headings[-1])
        headings = np.append(headings, last)
        return [Pose2D(float(x), float(y), float(wrap_angle(t)))
                for (x, y), t in zip(pts, headings)]

    def summary(self) -> str:
        goal = self.goal.name if isinstance(self.goal, NamedGoal) else \
            f'({self.goal.x:g}, {self.goal.y:g})'
        reached = f' -> {self.goal_label} at cell {self.goal_cell}' if self.goal_label else ''
        if self.goal_room:
            reached = f' -> room {self.goal_room} at cell {self.goal_cell}'
        return (f'profile {self.profile}: cost {self.cost:.2f}, length {self.length:.2f} m, '
                f'{len(self.points)} poses, goal {goal}{reached}'
                + (' (escaped a lethal start cell)' if self.escaped else ''))


class SemanticPlanner:
    """Plans on one semantic map under the profiles and schedule of a :class:`CostConfig`.

    ``smooth``: straighten the optimal grid path (never through dearer cells, never at a
    higher cost; see :mod:`~semantic_nav.planning.smoothing`). ``escape_start``: plan out of
    a lethal, unoccupied start patch instead of refusing (module doc). ``min_region_cells``:
    smaller label components are not regions. ``rooms``: the map's room layer (room goals and
    the ``by_room`` profiles; module doc), None for a map without one.
    """

    def __init__(self, smap: SemanticMap, config: CostConfig, *, smooth: bool = True,
                 escape_start: bool = True, min_region_cells: int = 4,
                 rooms: RoomLayer | None = None):
        if smap.geometry.width == 0 or smap.geometry.height == 0:
            raise PlanningError(f'the map is empty ({smap.geometry.width}×'
                                f'{smap.geometry.height} cells)', 'no_map')
        self.map = smap
        self.config = config
        self.smooth = smooth
        self.escape_start = escape_start
        self.min_region_cells = min_region_cells
        self.layers = MapLayers.from_map(smap)
        if rooms is not None:
            if not rooms.geometry.same_grid(smap.geometry):
                raise PlanningError('the room layer is not on the map\'s grid', 'no_map')
            self.layers = self.layers.with_rooms(rooms.class_grid())
        self.rooms = rooms
        self._grids: dict[str, CostGrid] = {}

    # -- costs --------------------------------------------------------------------------------
    def profile_at(self, when: int | datetime) -> str:
        """Name of the profile the schedule selects at ``when`` (ns since the epoch, or a
        datetime; naive = schedule time zone)."""
        return self.config.schedule.profile_at(when)

    def cost_grid(self, profile: str) -> CostGrid:
        """The cost grid of profile ``profile`` (computed once)."""
        if profile not in self._grids:
            try:
                chosen = self.config.profile(profile)
            except KeyError as exc:
                raise PlanningError(exc.args[0], 'unknown_profile') from None
            self._grids[profile] = cost_grid(self.layers, chosen, self.config.inflation)
        return self._grids[profile]

    def costmap(self, profile: str) -> np.ndarray:
        """(H, W) int8 0..100 Nav2 keepout-filter mask of ``profile`` (never -1; see
        :func:`~semantic_nav.planning.costmap.keepout_mask`)."""
        return keepout_mask(self.cost_grid(profile), self.config.mask_max_factor)

    def speed_mask(self, profile: str, min_speed_percent: int) -> np.ndarray:
        """(H, W) int8 0..100 Nav2 speed-filter mask of ``profile`` [% of the maximum speed,
        0 = no limit] (see :func:`~semantic_nav.planning.costmap.speed_mask`)."""
        return speed_mask(self.cost_grid(profile), min_speed_percent)

    @cached_property
    def _regions(self) -> tuple[np.ndarray, list[Region]]:
        return region_labels(self.map, self.min_region_cells)

    @property
    def regions(self) -> list[Region]:
        """The named regions of the map (see :mod:`~semantic_nav.planning.regions`)."""
        return self._regions[1]

    def region_at(self, x: float, y: float) -> Region | None:
        """The region that contains the point (x, y) [m, map frame]; None outside the map or
        every region."""
        g = self.map.geometry
        if not (math.isfinite(x) and math.isfinite(y)):
            return None
        rows, cols = g.world_to_cell(x, y)
        row, col = int(rows), int(cols)
        if not g.contains(row, col):
            return None
        ids, regions = self._regions
        region_id = int(ids[row, col])
        return next((r for r in regions if r.id == region_id), None) if region_id else None

    # -- planning -----------------------------------------------------------------------------
    def plan(self, start, goal, *, when: int | datetime | None = None,
             profile: str | None = None) -> Plan:
        """Plan from ``start`` ((x, y) [m] or Pose2D) to ``goal`` (see :func:`as_goal`).

        The profile is ``profile`` if given, else the schedule's at ``when`` (ns since the
        epoch or a datetime), else the schedule's default. Raises :class:`PlanningError`
        (:class:`NoPathError` when nothing connects) with a message for people.
        """
        goal = as_goal(goal)
        if profile is None:
            profile = self.config.schedule.default if when is None else self.profile_at(when)
        grid = self.cost_grid(profile)
        sx, sy = (start.x, start.y) if isinstance(start, Pose2D) else \
            (float(start[0]), float(start[1]))
        s_cell = self._cell(sx, sy, 'start')
        factors, escaped = self._start_factors(grid, s_cell)

        goal_label = None
        goal_theta = None
        goal_room = None
        if isinstance(goal, PointGoal):
            g_cell = self._cell(goal.x, goal.y, 'goal')
            if not np.isfinite(grid.factors[g_cell]):
                raise PlanningError(f'goal ({goal.x:g}, {goal.y:g}) is '
                                    f'{grid.why_lethal(*g_cell)}', 'goal_blocked')
            result = self._search(lambda: astar_search(factors, s_cell, g_cell), grid,
                                  f'({goal.x:g}, {goal.y:g})', (sx, sy))
            end = (goal.x, goal.y)
            goal_theta = goal.theta
        else:
            room_goal = self._room_targets(goal.name, grid) if self.rooms is not None else None
            if room_goal is not None:
                targets, goal_label = room_goal
                end_hint = None
            else:
                targets, goal_label, end_hint = self._named_targets(goal.name, grid)
            result = self._search(lambda: nearest_search(factors, s_cell, targets), grid,
                                  goal.name, (sx, sy))
            end = end_hint
            if room_goal is not None:
                reached = self.rooms.room_ids[int(result.path[-1, 0]), int(result.path[-1, 1])]
                room = self.rooms.by_id(int(reached))
                goal_room = room.name if room is not None else None
                goal_label = room.label if room is not None and room.label else goal_label
        cells = result.path
        g_cell = (int(cells[-1, 0]), int(cells[-1, 1]))
        if end is None:
            end = tuple(float(v) for v in self.map.geometry.cell_to_world(*g_cell))
        vertices = cells[smooth_cells(factors, cells)] if self.smooth else cells
        points = self._points(vertices, (sx, sy), end)
        res = self.map.geometry.resolution
        length = float(np.sum(np.hypot(*np.diff(points, axis=0).T))) if len(points) > 1 \
            else 0.0
        when_dt = self.config.schedule.local_time(when) if when is not None else None
        return Plan(profile=profile, cells=cells, vertices=vertices, points=points,
                    cost=result.cost * res,
                    length=length, goal_cell=g_cell, goal=goal, goal_label=goal_label,
                    goal_room=goal_room, goal_theta=goal_theta, escaped=escaped,
                    expanded=result.expanded,
                    frame_id=self.map.geometry.frame_id, when=when_dt)

    def _cell(self, x: float, y: float, what: str) -> tuple[int, int]:
        g = self.map.geometry
        if not (math.isfinite(x) and math.isfinite(y)):
            raise PlanningError(f'{what} ({x}, {y}) is not finite', f'invalid_{what}')
        rows, cols = g.world_to_cell(x, y)
        row, col = int(rows), int(cols)
        if not g.contains(row, col):
            raise PlanningError(
                f'{what} ({x:g}, {y:g}) is outside the map (x {g.origin_x:g} .. '
                f'{g.origin_x + g.width * g.resolution:g} m, y {g.origin_y:g} .. '
                f'{g.origin_y + g.height * g.resolution:g} m in {g.frame_id!r})',
                f'{what}_outside_map')
        return row, col

    def _start_factors(self, grid: CostGrid, cell: tuple[int, int]) -> tuple[np.ndarray, bool]:
        if np.isfinite(grid.factors[cell]):
            return grid.factors, False
        why = grid.why_lethal(*cell)
        if self.layers.state[cell] == OCCUPANCY_OCCUPIED or not self.escape_start:
            x, y = self.map.geometry.cell_to_world(*cell)
            raise PlanningError(f'start cell at ({float(x):g}, {float(y):g}) is {why}',
                                'start_blocked')
        lethal_free = ~np.isfinite(grid.factors) & (self.layers.state != OCCUPANCY_OCCUPIED)
        patches, _ = ndimage.label(lethal_free, structure=_EIGHT)
        factors = grid.factors.copy()
        factors[patches == patches[cell]] = ESCAPE_FACTOR
        return factors, True

    def _named_targets(self, name: str, grid: CostGrid
                       ) -> tuple[np.ndarray, str, tuple[float, float] | None]:
        """(target mask, class reached, exact end point or None) of a label or region."""
        names = self.map.labels.names
        if name in names:
            k = names.index(name)
            cells = self.layers.labels == k
            if not cells.any():
                raise PlanningError(f'no cell of the map is labelled {name!r} yet',
                                    'label_not_in_map')
            ids, regions = self._regions
            big = [r.id for r in regions if r.label == name
                   and r.area >= self.config.goal_min_area]
            if not big:
                largest = max((r.area for r in regions if r.label == name), default=0.0)
                raise PlanningError(f'no {name!r} area of at least '
                                    f'{self.config.goal_min_area:g} m² in the map yet (the '
                                    f'largest is {largest:.2f} m²; goals.min_area in '
                                    'costs.yaml)', 'label_not_in_map')
            cells = cells & np.isin(ids, big)
            targets = cells & np.isfinite(grid.factors)
            if not targets.any():
                example = grid.why_lethal(*np.argwhere(cells)[0])
                raise PlanningError(f'every {name!r} cell is lethal in profile '
                                    f'{grid.profile!r} (e.g. {example})', 'goal_blocked')
            return targets, name, None
        ids, regions = self._regions
        region = next((r for r in regions if r.name == name), None)
        if region is None:
            listing = ', '.join(names) if names else 'none'
            known = ', '.join(r.name for r in regions[:12]) + (' ...' if len(regions) > 12
                                                                else '')
            raise PlanningError(f'unknown goal {name!r}: not a class of this map ({listing}) '
                                f'nor a region ({known or "none"})', 'unknown_label')
        inside = ids == region.id
        anchor = region.anchor_cell
        if np.isfinite(grid.factors[anchor]):
            target = np.zeros_like(inside)
            target[anchor] = True
            return target, region.label, region.anchor
        usable = inside & np.isfinite(grid.factors)
        if not usable.any():
            raise PlanningError(f'region {name!r} has no cell the robot can enter in profile '
                                f'{grid.profile!r}', 'goal_blocked')
        depth = ndimage.distance_transform_edt(usable)
        target = np.zeros_like(inside)
        target[np.unravel_index(np.argmax(depth), depth.shape)] = True
        return target, region.label, None

    def _room_targets(self, name: str, grid: CostGrid) -> tuple[np.ndarray, str] | None:
        """(target mask, class or room name) of a room name or a place label on the room
        layer; None when ``name`` is neither (cell regions then)."""
        rooms = self.rooms
        room = rooms.room(name)
        if room is not None:
            chosen = [room]
        elif name in self.map.labels.names:
            labelled = rooms.labelled(name)
            chosen = [r for r in labelled if r.area_m2 >= self.config.goal_min_area]
            if not chosen:
                listing = ', '.join(f'{r.name} ({r.label or "unlabelled"})'
                                    for r in rooms.rooms[:12]) or 'none'
                raise PlanningError(f'no room of the map is labelled {name!r} yet'
                                    + (f' with at least {self.config.goal_min_area:g} m²'
                                       if labelled else '') + f' (rooms: {listing})',
                                    'label_not_in_map')
        else:
            return None
        targets = np.zeros(grid.factors.shape, bool)
        for r in chosen:
            for cell in self._room_goal_cells(r, grid):
                targets[cell] = True
        if not targets.any():
            what = f'room {name!r}' if room is not None else f'every {name!r} room'
            raise PlanningError(f'{what} has no cell the robot can enter in profile '
                                f'{grid.profile!r}', 'goal_blocked')
        return targets, room.label if room is not None else name

    def _room_goal_cells(self, room: LabelledRoom, grid: CostGrid) -> list[tuple[int, int]]:
        """The target cells of one room (module doc), [] if the robot cannot enter it."""
        enterable = np.isfinite(grid.factors)
        cells = []
        if self.config.room_target == 'door':
            doors = [d for d in self.rooms.doors if d.id in room.doors]
            cells = [c for c in (self.rooms.door_cell(d, room.id) for d in doors)
                     if c is not None and enterable[c]]
        if not cells and enterable[room.anchor_cell]:
            cells = [room.anchor_cell]
        if not cells:
            usable = (self.rooms.room_ids == room.id) & enterable
            if usable.any():
                depth = ndimage.distance_transform_edt(usable)
                best = np.unravel_index(np.argmax(depth), depth.shape)
                cells = [(int(best[0]), int(best[1]))]
        return cells

    def _search(self, run, grid: CostGrid, goal_text: str, start_xy) -> SearchResult:
        try:
            return run()
        except NoPathError:
            raise NoPathError(f'no path from ({start_xy[0]:g}, {start_xy[1]:g}) to '
                              f'{goal_text} in profile {grid.profile!r}: every way is blocked '
                              'by obstacles, unknown space or lethal labels') from None

    def _points(self, vertices: np.ndarray, start, end) -> np.ndarray:
        g = self.map.geometry
        x, y = g.cell_to_world(vertices[:, 0], vertices[:, 1])
        points = np.stack([x, y], axis=1)
        points[0] = start
        if len(points) > 1:
            points[-1] = end
        elif tuple(start) != tuple(end):
            points = np.array([start, end], dtype=np.float64)
        return resample(points, g.resolution) if self.smooth else points


def plan_path(smap: SemanticMap, start, goal, when: int | datetime | None = None,
              config: CostConfig | None = None, *, profile: str | None = None,
              smooth: bool = True) -> Plan:
    """One plan on ``smap`` at ``when`` (ns since the epoch or a datetime; naive = schedule
    time zone) under ``config`` (default: the shipped ``costs.yaml``): the entry point for
    scripts and the replay tool. For several plans on one map, keep a
    :class:`SemanticPlanner` (it caches the cost grids)."""
    if config is None:
        config = load_cost_config()
    return SemanticPlanner(smap, config, smooth=smooth).plan(start, goal, when=when,
                                                             profile=profile)
