"""Run a planner's code paths once, in-process, before a node takes requests.

Why: the first call of each numba kernel in a process loads its machine code from the cache
(or compiles it), and the first use of a lazily imported module imports it; both hold
Python's global interpreter lock for tens to hundreds of milliseconds. In a running
``semantic_planner`` that happens at the first map (its layers and labels), the first mask,
the first plan and the first plan from a lethal start cell, the first room layer -- and in
``semantic_nav_stack``, where all nodes share one process, every other node waits meanwhile
(the mapper's map -> odom broadcaster misses its period). :func:`warm_planner` pays those costs
at configure time instead: on a small synthetic floor (the example office floor of
:mod:`semantic_nav.planning.examples`, with the node's classes), converted the way the node
receives its maps (``to_node_map``: numba kernels are compiled per dtype, dimension and
layout, so the arrays must be the node's), a throwaway :class:`SemanticPlanner` with the
node's arguments computes, for every profile of the cost configuration, the keepout and speed
masks, the regions, a plan to a pose, a plan to a place label and a plan out of a lethal start
cell; then the same with a room layer (one room per region): by-room costs, a room goal and a
label goal on rooms.

``test/test_planner_warm_up.py`` checks that after it, plans on another map (another size,
resolution, origin and layout, with rooms) load no kernel signature and import no module that
the warm-up did not.

Pure core: no rclpy, no messages (the node passes the message round trip as ``to_node_map``).
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from semantic_nav.planning.astar import PlanningError
from semantic_nav.planning.config import CostConfig
from semantic_nav.planning.examples import GOAL, START, office_floor_layout, office_floor_map
from semantic_nav.planning.planner import SemanticPlanner
from semantic_nav.semantic_map import OCCUPANCY_FREE, GridGeometry, MapLabels, SemanticMap

#: The example floor's classes; a label set without them gets the floor with its own classes.
_FLOOR_CLASSES = ('office', 'corridor', 'kitchen')


@dataclass
class PlannerWarmUp:
    """What :func:`warm_planner` ran: ``plans`` made (all profiles, without and with rooms),
    ``refused`` (plans the configuration refused, e.g. a label lethal in a profile) and
    ``seconds`` taken."""

    plans: int
    refused: int
    seconds: float


def warm_map(labels: MapLabels | None = None) -> SemanticMap:
    """The warm-up floor: :func:`~semantic_nav.planning.examples.office_floor_map` with
    ``labels`` (default: the office domain's). A label set without office, corridor and
    kitchen gets the same floor with its own first classes in their places."""
    if labels is None or set(_FLOOR_CLASSES) <= set(labels.names):
        return office_floor_map(labels)
    if len(labels) == 0:
        raise ValueError('the map label set has no class to plan to')
    walls, areas = office_floor_layout()
    example = office_floor_map()
    layers = np.zeros((len(labels), *walls.shape), np.float32)
    evidence = float(example.layers.max())
    for k, cells in enumerate(areas.values()):
        layers[k % len(labels)][cells] = evidence
    return SemanticMap(example.geometry, labels, example.occupancy, example.occupancy_known,
                       layers, metadata={'source': 'semantic_nav.planning.warm.warm_map'})


def warm_planner(config: CostConfig, *, smooth: bool, escape_start: bool,
                 min_region_cells: int, min_speed_percent: int,
                 to_node_map: Callable[[SemanticMap], SemanticMap] | None = None,
                 labels: MapLabels | None = None, rooms: bool = True) -> PlannerWarmUp:
    """Plan on the warm-up floor (:func:`warm_map` with ``labels``, the node's map classes;
    passed through ``to_node_map`` when given) with a throwaway :class:`SemanticPlanner` of
    the node's ``smooth``, ``escape_start`` and ``min_region_cells``, as the node does under
    every profile of ``config`` (masks with ``min_speed_percent``, regions, a pose goal, a
    label goal, a lethal start); with ``rooms``, again on a room layer (module doc).

    Raises when the floor cannot be used with ``config`` (no profile lets a pose plan, a label
    plan or, with ``escape_start``, an escape through), or what the conversion raises: the
    node logs it and goes on."""
    start_time = time.perf_counter()
    smap = warm_map(labels)
    if to_node_map is not None:
        smap = to_node_map(smap)
    kw = {'smooth': smooth, 'escape_start': escape_start,
          'min_region_cells': min_region_cells}
    done: dict[str, int] = {}
    refused = 0
    planners = [SemanticPlanner(smap, config, **kw)]
    if rooms:
        planners.append(SemanticPlanner(smap, config, rooms=rooms_of(planners[0]), **kw))
    for planner in planners:
        for profile in config.profiles:
            planner.costmap(profile)
            planner.speed_mask(profile, min_speed_percent)
            planned: set[str] = set()       # one plan of each kind per profile
            for kind, start, goal in _requests(planner, profile, escape_start):
                if kind in planned:
                    continue
                try:
                    plan = planner.plan(start, goal, profile=profile)
                except PlanningError:
                    refused += 1
                    continue
                plan.poses()                    # what the node publishes and answers with
                planner.region_at(*plan.points[-1])
                planned.add(kind)
                done[kind] = done.get(kind, 0) + 1
    wanted = ['pose', 'label'] + (['escape'] if escape_start else [])
    missing = [kind for kind in wanted if not done.get(kind)]
    if missing:
        raise RuntimeError(f'no {" or ".join(missing)} plan on the warm-up floor under any '
                           f'profile of {config.source} ({refused} refused)')
    return PlannerWarmUp(sum(done.values()), refused, time.perf_counter() - start_time)


def rooms_of(planner: SemanticPlanner):
    """A room layer of ``planner``'s map with one room per region (named and labelled as
    the region, no doors): enough for the room code paths."""
    from semantic_nav.planning.regions import region_labels
    from semantic_nav.rooms.layer import LabelledRoom, RoomLayer

    smap = planner.map
    ids, regions = region_labels(smap, planner.min_region_cells)
    names = smap.labels.names
    rooms = []
    for r in regions:
        distribution = np.zeros(len(names))
        distribution[names.index(r.label)] = 1.0
        rooms.append(LabelledRoom(
            id=r.id, name=r.name, label=r.label, confidence=1.0, distribution=distribution,
            source='cells', visits=0, kind='room', cells=r.cells, area_m2=r.area,
            centroid=r.centroid, anchor=r.anchor, anchor_cell=r.anchor_cell, doors=()))
    return RoomLayer(smap.geometry, names, ids.astype(np.int32), tuple(rooms), ())


def _requests(planner: SemanticPlanner, profile: str, escape_start: bool):
    """(kind, start, goal) of the plans to try under ``profile`` (the caller makes the first
    of each kind that succeeds): the example's pose goal; the labels of the regions the start
    is not in, and with rooms the rooms it is not in (a goal the start is in needs no
    search); the pose goal from the lethal free cell nearest the start."""
    geometry: GridGeometry = planner.map.geometry
    yield 'pose', START, GOAL
    here = planner.region_at(*START)
    labels = dict.fromkeys(r.label for r in planner.regions
                           if here is None or r.label != here.label)
    for label in labels:
        yield 'label', START, label
    if planner.rooms is not None:
        for room in planner.rooms.rooms:
            if here is None or room.label != here.label:
                yield 'room', START, room.name
    if escape_start:
        grid = planner.cost_grid(profile)
        lethal_free = ~np.isfinite(grid.factors) & (planner.layers.state == OCCUPANCY_FREE)
        cells = np.argwhere(lethal_free)
        if len(cells):
            row, col = geometry.world_to_cell(*START)
            nearest = cells[np.argmin(np.abs(cells - (int(row), int(col))).sum(axis=1))]
            x, y = geometry.cell_to_world(int(nearest[0]), int(nearest[1]))
            yield 'escape', (float(x), float(y)), GOAL
