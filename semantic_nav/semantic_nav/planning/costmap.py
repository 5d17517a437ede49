"""From a semantic map and a cost profile to the planner's grid of cost factors.

Per cell (occupancy decides first, then the label):

=========================  ===============================================================
occupied                   lethal (``np.inf``)
within the robot radius    lethal (distance from cell centre to the nearest occupied cell
of an occupied cell        centre ≤ ``robot_radius``)
unknown (never observed)   ``profile.unknown`` (``lethal`` by default)
free, labelled class k     ``profile.factor(k)`` (``other_labels`` for classes it omits)
free, no confident label   ``profile.unlabelled``
=========================  ===============================================================

With a room layer (:mod:`semantic_nav.rooms.layer`) and a profile with ``by_room``, "labelled
class k" means the label of the room the free cell lies in (the whole office costs the office
factor, not only the cells that happened to be labelled office); cells outside every room and
in unlabelled rooms keep their own label.

and inside the inflation band (``robot_radius`` < d ≤ ``inflation.radius``) the penalty
``max_penalty · exp(−cost_scaling_factor · (d − robot_radius))`` is added to finite factors.
Only occupied cells are inflated (like Nav2's inflation layer, which inflates lethal cells, not
unknown space or keep-out labels).

Nav2 costmap filter masks (``nav_msgs/OccupancyGrid`` values 0..100; Nav2's filters treat -1
as unknown/invalid, so these masks never contain it):

* :func:`keepout_mask` (filter type :data:`FILTER_TYPE_KEEPOUT`, base 0, multiplier 1; the
  keepout filter maps mask 0..100 linearly onto costs 0..254): factor 1 → 0, lethal → 100,
  factors in between linearly to 1..99 (:func:`factors_to_mask`); never-observed space → 0
  (left to Nav2's static layer).
* :func:`speed_mask` (type :data:`FILTER_TYPE_SPEED_PERCENT`, base 0, multiplier 1: a value v
  in 1..100 limits the speed to v % of the maximum, 0 = no limit), from the place factors
  without the inflation band's penalty: factor 1 and never-observed space → 0, finite factors
  f > 1 → clip(round(100 / f), min_speed_percent, 100), lethal → min_speed_percent
  (:func:`factors_to_speed_mask`).

:func:`costmap_mask` is the earlier ``semantic_costmap`` variant with -1 for never-observed
lethal space; the node no longer publishes it.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np
from scipy.ndimage import distance_transform_edt

from semantic_nav.planning.config import CostProfile, Inflation
from semantic_nav.semantic_map import (
    OCCUPANCY_OCCUPIED,
    OCCUPANCY_UNKNOWN,
    UNKNOWN,
    GridGeometry,
    SemanticMap,
)

MASK_FREE = 0
MASK_LETHAL = 100
MASK_UNKNOWN = -1
"""Unknown in an OccupancyGrid; invalid in Nav2's filter masks (only :func:`costmap_mask`)."""

#: ``nav2_msgs/CostmapFilterInfo.type`` values (Nav2's ``filter_values.hpp``).
FILTER_TYPE_KEEPOUT = 0
FILTER_TYPE_SPEED_PERCENT = 1
FILTER_TYPE_SPEED_ABSOLUTE = 2
#: Speed-mask value without a limit.
SPEED_NO_LIMIT = 0


@dataclass(frozen=True, eq=False)
class MapLayers:
    """What the cost grid needs from a :class:`SemanticMap`, computed once per map.

    Profiles and schedule switches reuse it: only the per-class lookup changes.
    """

    geometry: GridGeometry
    class_names: tuple[str, ...]
    state: np.ndarray
    """(H, W) int8 occupancy: -1 unknown, 0 free, 100 occupied."""
    labels: np.ndarray
    """(H, W) int16 class index, -1 where no class is confident."""
    obstacle_distance: np.ndarray
    """(H, W) float64 [m] from each cell centre to the nearest occupied cell centre
    (inf when the map has no occupied cell)."""
    room_labels: np.ndarray | None = None
    """(H, W) int16 class index of each cell's room (-1 outside rooms and in unlabelled
    ones), None without a room layer; used by profiles with ``by_room``."""

    def with_rooms(self, room_labels: np.ndarray | None) -> MapLayers:
        """These layers with a room layer's class grid
        (:meth:`~semantic_nav.rooms.layer.RoomLayer.class_grid`)."""
        if room_labels is not None:
            room_labels = np.asarray(room_labels, dtype=np.int16)
            if room_labels.shape != self.labels.shape:
                raise ValueError(f'room labels are {room_labels.shape}, the map '
                                 f'{self.labels.shape}')
            room_labels = room_labels.copy()
            room_labels.setflags(write=False)
        return replace(self, room_labels=room_labels)

    def profile_labels(self, profile: CostProfile) -> np.ndarray:
        """(H, W) int16 the labels ``profile`` costs by: the room labels where it is
        ``by_room`` and a room is labelled, else the cells' own."""
        if not profile.by_room or self.room_labels is None:
            return self.labels
        return np.where(self.room_labels != UNKNOWN, self.room_labels, self.labels)

    @staticmethod
    def from_map(smap: SemanticMap) -> MapLayers:
        state = smap.occupancy_state()
        occupied = state == OCCUPANCY_OCCUPIED
        if occupied.any():
            distance = distance_transform_edt(~occupied) * smap.geometry.resolution
        else:
            distance = np.full(state.shape, np.inf)
        for arr in (state, distance):
            arr.setflags(write=False)
        labels = smap.label_map()
        labels.setflags(write=False)
        return MapLayers(smap.geometry, smap.labels.names, state, labels, distance)


@dataclass(frozen=True, eq=False)
class CostGrid:
    """The cost factors of one map under one profile."""

    geometry: GridGeometry
    profile: str
    factors: np.ndarray
    """(H, W) float64 cost factors ≥ 1; ``np.inf`` = lethal."""
    layers: MapLayers
    inflation: Inflation
    cost_profile: CostProfile | None = None
    """The profile the factors come from (None: :meth:`place_factors` are the factors)."""

    def place_factors(self) -> np.ndarray:
        """(H, W) float64 factors without the inflation band's penalty: the places' own
        factors, lethal where :attr:`factors` is lethal because of an obstacle (occupied or
        within the robot radius) or a lethal label or unknown space."""
        if self.cost_profile is None:
            return self.factors
        return cost_factors(self.layers, self.cost_profile,
                            replace(self.inflation, max_penalty=0.0))

    def why_lethal(self, row: int, col: int) -> str:
        """Why cell (row, col) cannot be entered, in words (for error messages)."""
        state = self.layers.state[row, col]
        if state == OCCUPANCY_OCCUPIED:
            return 'an obstacle'
        distance = self.layers.obstacle_distance[row, col]
        if distance <= self.inflation.robot_radius:
            return (f'{distance:.2f} m from an obstacle, inside the robot radius '
                    f'{self.inflation.robot_radius:g} m')
        if state == OCCUPANCY_UNKNOWN:
            return f'unknown space (lethal in profile {self.profile!r})'
        label = self.layers.labels[row, col] if self.cost_profile is None else \
            self.layers.profile_labels(self.cost_profile)[row, col]
        if label != UNKNOWN:
            return f'labelled {self.layers.class_names[label]!r} (lethal in profile ' \
                   f'{self.profile!r})'
        return f'unlabelled free space (lethal in profile {self.profile!r})'


def cost_factors(layers: MapLayers, profile: CostProfile, inflation: Inflation) -> np.ndarray:
    """(H, W) float64 cost factors of ``layers`` under ``profile`` (see module doc)."""
    lookup = np.append(profile.class_factors(layers.class_names), profile.unlabelled)
    # label -1 (no confident class) indexes the appended last entry
    factors = lookup[layers.profile_labels(profile).astype(np.intp)]
    factors[layers.state == OCCUPANCY_UNKNOWN] = profile.unknown
    finite = np.isfinite(factors)
    penalty = inflation.penalty(layers.obstacle_distance)
    factors[finite] += penalty[finite]
    factors[layers.state == OCCUPANCY_OCCUPIED] = np.inf
    return factors


def cost_grid(smap_or_layers: SemanticMap | MapLayers, profile: CostProfile,
              inflation: Inflation) -> CostGrid:
    """The :class:`CostGrid` of a map (or its precomputed :class:`MapLayers`)."""
    layers = smap_or_layers if isinstance(smap_or_layers, MapLayers) \
        else MapLayers.from_map(smap_or_layers)
    factors = cost_factors(layers, profile, inflation)
    factors.setflags(write=False)
    return CostGrid(layers.geometry, profile.name, factors, layers, inflation, profile)


def factors_to_mask(factors: np.ndarray, max_factor: float,
                    unknown: np.ndarray | None = None) -> np.ndarray:
    """(H, W) int8 0–100 mask of a factor grid for ``nav_msgs/OccupancyGrid``.

    factor 1 → 0; 1 < f → 1 + round(98 · (f − 1)/(max_factor − 1)), clipped to 1..99 so that
    any extra cost shows and only lethal cells reach 100; lethal → 100; cells of ``unknown``
    (H, W bool, e.g. never-observed space) → -1, which Nav2's filters leave to the other
    costmap layers.
    """
    factors = np.asarray(factors, dtype=np.float64)
    extra = np.clip((factors - 1.0) / (max_factor - 1.0), 0.0, 1.0)
    mask = np.where(factors > 1.0, 1 + np.rint(98.0 * np.nan_to_num(extra, posinf=1.0)), 0)
    mask = mask.astype(np.int8)
    mask[~np.isfinite(factors)] = MASK_LETHAL
    if unknown is not None:
        mask[np.asarray(unknown, dtype=bool)] = MASK_UNKNOWN
    return mask


def unobserved(grid: CostGrid) -> np.ndarray:
    """(H, W) bool: cells never observed and farther than the robot radius from an obstacle
    (closer ones are lethal because of the obstacle, whatever their own state)."""
    return (grid.layers.state == OCCUPANCY_UNKNOWN) \
        & (grid.layers.obstacle_distance > grid.inflation.robot_radius)


def keepout_mask(grid: CostGrid, max_factor: float) -> np.ndarray:
    """(H, W) int8 0..100 Nav2 keepout-filter mask of a cost grid (never -1).

    :func:`factors_to_mask` of the factors (``max_factor`` shows as 99), with never-observed
    cells (:func:`unobserved`) 0 whatever the profile's ``unknown`` factor: unknown space is
    the business of Nav2's static layer, and -1 is not a valid filter value.
    """
    mask = factors_to_mask(grid.factors, max_factor)
    mask[unobserved(grid)] = MASK_FREE
    return mask


def factors_to_speed_mask(factors: np.ndarray, min_speed_percent: int,
                          unknown: np.ndarray | None = None) -> np.ndarray:
    """(H, W) int8 0..100 Nav2 speed-filter mask [% of the maximum speed] of a factor grid.

    factor 1 (no extra cost) → 0 (no limit); finite f > 1 → clip(round(100 / f),
    ``min_speed_percent``, 100) (a place that costs f times as much is driven at 1/f of the
    speed); lethal → ``min_speed_percent``; cells of ``unknown`` (H, W bool) → 0. Factors
    below 1 (not produced by :func:`cost_factors`) count as 1.
    """
    if not (isinstance(min_speed_percent, (int, np.integer))
            and 1 <= min_speed_percent <= 100):
        raise ValueError(f'min_speed_percent must be an integer in 1..100, got '
                         f'{min_speed_percent!r}')
    factors = np.asarray(factors, dtype=np.float64)
    finite = np.isfinite(factors)
    with np.errstate(divide='ignore', invalid='ignore'):
        percent = np.rint(100.0 / np.where(finite & (factors > 1.0), factors, 1.0))
    mask = np.clip(percent, min_speed_percent, 100).astype(np.int8)
    mask[finite & (factors <= 1.0)] = SPEED_NO_LIMIT
    mask[~finite] = min_speed_percent
    if unknown is not None:
        mask[np.asarray(unknown, dtype=bool)] = SPEED_NO_LIMIT
    return mask


def speed_mask(grid: CostGrid, min_speed_percent: int) -> np.ndarray:
    """(H, W) int8 0..100 Nav2 speed-filter mask of a cost grid: :func:`factors_to_speed_mask`
    of its :meth:`~CostGrid.place_factors` (without the inflation band, so the robot is not
    slowed down near every wall; Nav2's controller handles obstacles), never-observed cells
    (:func:`unobserved`) → 0."""
    return factors_to_speed_mask(grid.place_factors(), min_speed_percent, unobserved(grid))


def costmap_mask(grid: CostGrid, max_factor: float) -> np.ndarray:
    """The earlier ``semantic_costmap`` values of a cost grid: never-observed cells are -1
    (unknown) unless the profile gives them a cost. Nav2's filters reject -1; publish
    :func:`keepout_mask` instead."""
    unknown = grid.layers.state == OCCUPANCY_UNKNOWN
    return factors_to_mask(grid.factors, max_factor, unknown & ~np.isfinite(grid.factors)
                           & (grid.layers.obstacle_distance > grid.inflation.robot_radius))
