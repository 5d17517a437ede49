"""Room labels against a labelled floor plan: per-room label accuracy and room-layer map area.

* **room-label accuracy**: the fraction of rooms whose label is their true place class, the
  true class of a room being the floor plan's majority class over its free cells (rooms whose
  cells have no true label, e.g. outside the building, are left out; an unlabelled room counts
  as wrong: it names no class);
* **map-area accuracy on the room layer**: :func:`~semantic_nav.replay.evaluation.
  map_area_accuracy` of the room layer's label grid (every cell of a room carries the room's
  label) instead of the cell layer's.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from semantic_nav.geometry import Pose2D
from semantic_nav.ground_truth import FloorPlanTruth
from semantic_nav.replay.evaluation import AreaAccuracy, map_area_accuracy
from semantic_nav.rooms.layer import RoomLayer
from semantic_nav.semantic_map import SemanticMap


@dataclass(frozen=True)
class RoomTruth:
    """One room of the layer against the floor plan."""

    name: str
    label: str | None
    truth: str
    """Majority true class of its cells."""
    purity: float
    """Share of its cells (with a true label) that have that class."""
    area_m2: float

    @property
    def correct(self) -> bool:
        return self.label == self.truth


@dataclass(frozen=True)
class RoomAccuracy:
    rooms: tuple[RoomTruth, ...]
    area: AreaAccuracy
    """Map-area accuracy and coverage of the room layer's label grid."""

    @property
    def label_accuracy(self) -> float:
        """Fraction of rooms (with a true class) labelled with it; NaN without rooms."""
        if not self.rooms:
            return float('nan')
        return sum(r.correct for r in self.rooms) / len(self.rooms)

    @property
    def correct(self) -> int:
        return sum(r.correct for r in self.rooms)


def true_room_classes(layer: RoomLayer, plan: FloorPlanTruth,
                      world_from_map: Pose2D | None = None) -> dict[int, tuple[int, float]]:
    """Room id → (majority class index of ``plan.classes``, its share) over the room's cells
    that have a true label; rooms without any are absent."""
    world_from_map = world_from_map or plan.start_pose
    g = layer.geometry
    rows, cols = np.nonzero(layer.room_ids)
    if not len(rows):
        return {}
    x, y = g.cell_to_world(rows, cols)
    world = world_from_map.transform_points(np.c_[x, y])
    trow, tcol = plan.geometry.world_to_cell(world[:, 0], world[:, 1])
    inside = plan.geometry.contains(trow, tcol)
    true = np.full(len(rows), -1, np.int64)
    true[inside] = plan.labels[trow[inside], tcol[inside]]
    ids = layer.room_ids[rows, cols].astype(np.int64)
    keep = true >= 0
    k = len(plan.classes)
    counts = np.bincount(ids[keep] * k + true[keep], minlength=(ids.max() + 1) * k)
    counts = counts.reshape(-1, k)
    out = {}
    for room_id in np.flatnonzero(counts.sum(axis=1)):
        best = int(np.argmax(counts[room_id]))
        out[int(room_id)] = (best, float(counts[room_id, best] / counts[room_id].sum()))
    return out


def room_accuracy(layer: RoomLayer, smap: SemanticMap, plan: FloorPlanTruth,
                  world_from_map: Pose2D | None = None) -> RoomAccuracy:
    """Both measures of the module doc for ``layer`` (of ``smap``) against ``plan``."""
    truth = true_room_classes(layer, plan, world_from_map)
    rooms = tuple(RoomTruth(r.name, r.label, plan.classes[truth[r.id][0]], truth[r.id][1],
                            r.area_m2) for r in layer.rooms if r.id in truth)
    area = map_area_accuracy(smap, plan, world_from_map, label_grid=layer.class_grid())
    return RoomAccuracy(rooms, area)
