"""The room layer: segmented rooms with names, labels and doors, beside the cell layers.

A :class:`RoomLayer` is what the mapper publishes and saves next to the semantic map, what the
report draws and what the planner plans with. It joins a room segmentation
(:mod:`semantic_nav.rooms.segmentation`: room id per cell, rooms, doors) with the room labels
(:mod:`semantic_nav.rooms.labels`). Positions are (x, y) [m] in the map frame
(``geometry.frame_id``); cells are (row, col) of the map's grid.

A room's *anchor* is its deepest cell (farthest from its border): unlike the centroid of an
L-shaped room it always lies inside the room, which makes it the goal "go to office_3".
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy import ndimage

from semantic_nav.rooms.labels import (
    DEFAULT_LABEL_CONFIG,
    PlaceObservations,
    RoomLabelConfig,
    label_rooms,
    room_depth,
    room_names,
)
from semantic_nav.semantic_map import OCCUPANCY_FREE, UNKNOWN, GridGeometry, SemanticMap


@dataclass(frozen=True, eq=False)
class LabelledRoom:
    """One room of the layer."""

    id: int
    """Segmentation id (>= 1, stable as the map grows)."""
    name: str
    """``<class>_<n>`` (``office_3``), ``room_<id>`` when unlabelled."""
    label: str | None
    """MAP class name; None when unlabelled."""
    confidence: float
    distribution: np.ndarray
    """(K,) float64 over the layer's classes (zeros when unlabelled)."""
    source: str
    """Where the label comes from: ``visits``, ``cells`` or ``none``."""
    visits: int
    """Posteriors taken while the robot was inside."""
    kind: str
    """``room``, ``corridor`` or ``hall`` (from the segmentation)."""
    cells: int
    area_m2: float
    centroid: tuple[float, float]
    """Mean (x, y) [m] of its cells; may lie outside an L-shaped room."""
    anchor: tuple[float, float]
    """(x, y) [m] of its deepest cell."""
    anchor_cell: tuple[int, int]
    doors: tuple[int, ...]
    """Ids of the doors on its border."""


@dataclass(frozen=True, eq=False)
class RoomDoor:
    """A door: the cut line between two rooms."""

    id: int
    rooms: tuple[int, int]
    cells: np.ndarray
    """(N, 2) int64 (row, col) of the cut."""
    endpoints: tuple[tuple[float, float], tuple[float, float]]
    """The cut line's ends (x, y) [m]."""
    width_m: float

    @property
    def midpoint(self) -> tuple[float, float]:
        (x0, y0), (x1, y1) = self.endpoints
        return ((x0 + x1) / 2.0, (y0 + y1) / 2.0)


@dataclass(frozen=True, eq=False)
class RoomLayer:
    """Rooms and doors of a map (module doc)."""

    geometry: GridGeometry
    class_names: tuple[str, ...]
    room_ids: np.ndarray
    """(H, W) int32 room id per cell, 0 = no room."""
    rooms: tuple[LabelledRoom, ...]
    doors: tuple[RoomDoor, ...]

    def __post_init__(self):
        ids = np.asarray(self.room_ids, dtype=np.int32)
        if ids.shape != self.geometry.shape:
            raise ValueError(f'room ids must be {self.geometry.shape}, got {ids.shape}')
        ids = ids.copy() if ids is self.room_ids else ids
        ids.setflags(write=False)
        object.__setattr__(self, 'room_ids', ids)

    def room(self, name: str) -> LabelledRoom | None:
        return next((r for r in self.rooms if r.name == name), None)

    def by_id(self, room_id: int) -> LabelledRoom | None:
        return next((r for r in self.rooms if r.id == room_id), None)

    def room_at(self, x: float, y: float) -> LabelledRoom | None:
        """The room containing (x, y) [m]; None outside every room."""
        if not (math.isfinite(x) and math.isfinite(y)):
            return None
        rows, cols = self.geometry.world_to_cell(x, y)
        row, col = int(rows), int(cols)
        if not self.geometry.contains(row, col) or not self.room_ids[row, col]:
            return None
        return self.by_id(int(self.room_ids[row, col]))

    def labelled(self, label: str) -> list[LabelledRoom]:
        return [r for r in self.rooms if r.label == label]

    def class_grid(self) -> np.ndarray:
        """(H, W) int16: per cell the class index of its room's label, -1 (UNKNOWN) outside
        rooms and in unlabelled rooms (the room layer's label map)."""
        lookup = np.full(int(self.room_ids.max(initial=0)) + 1, UNKNOWN, np.int16)
        for r in self.rooms:
            if r.label is not None:
                lookup[r.id] = self.class_names.index(r.label)
        return lookup[self.room_ids]

    def door_cell(self, door: RoomDoor, room_id: int) -> tuple[int, int] | None:
        """The cell of ``room_id`` next to the middle of ``door`` (where "reach the room at its
        door" ends); None if the room has no cell there."""
        if len(door.cells) == 0:
            return None
        mid = door.cells[len(door.cells) // 2]
        h, w = self.geometry.shape
        for reach in (8, max(h, w)):       # near the door first, the whole grid if need be
            r0, c0 = max(int(mid[0]) - reach, 0), max(int(mid[1]) - reach, 0)
            window = self.room_ids[r0:int(mid[0]) + reach + 1, c0:int(mid[1]) + reach + 1]
            inside = np.argwhere(window == room_id)
            if len(inside):
                inside += (r0, c0)
                best = inside[np.argmin(np.abs(inside - mid).max(axis=1))]
                return int(best[0]), int(best[1])
        return None


def free_cells(smap: SemanticMap) -> np.ndarray:
    """(H, W) bool: the cells a room segmentation splits (occupancy free)."""
    return smap.occupancy_state() == OCCUPANCY_FREE


def build_room_layer(smap: SemanticMap, segmentation,
                     observations: PlaceObservations | None = None,
                     config: RoomLabelConfig = DEFAULT_LABEL_CONFIG) -> RoomLayer:
    """Label the rooms of ``segmentation`` (a ``RoomSegmentation`` of ``smap``'s grid) from
    ``observations`` and the cell layers (see :mod:`semantic_nav.rooms.labels`)."""
    g = smap.geometry
    room_ids = np.asarray(segmentation.labels, dtype=np.int32)
    if room_ids.shape != g.shape:
        raise ValueError(f'segmentation is {room_ids.shape}, the map {g.shape}')
    seg_rooms = sorted(segmentation.rooms, key=lambda r: r.id)
    ids = [int(r.id) for r in seg_rooms]
    names = smap.labels.names
    labels = label_rooms(room_ids, ids, len(names), g, smap.label_map(), observations, config)
    by_id = {lab.room_id: lab for lab in labels}
    room_name = room_names(labels, names)
    depth = room_depth(room_ids, g.resolution)
    boxes = ndimage.find_objects(room_ids) if room_ids.size else []
    doors_of: dict[int, list[int]] = {}
    doors = []
    for d in segmentation.doors:
        cells = np.asarray(d.cells, dtype=np.int64).reshape(-1, 2)
        ends = np.asarray(d.endpoints, dtype=np.float64).reshape(2, 2)
        xs, ys = g.cell_to_world(ends[:, 0], ends[:, 1])  # fractional (row, col)
        door = RoomDoor(int(d.id), (int(d.rooms[0]), int(d.rooms[1])), cells,
                        ((float(xs[0]), float(ys[0])), (float(xs[1]), float(ys[1]))),
                        float(d.width_m))
        doors.append(door)
        for rid in door.rooms:
            doors_of.setdefault(rid, []).append(door.id)
    rooms = []
    for seg in seg_rooms:
        lab = by_id[seg.id]
        box = boxes[seg.id - 1] if seg.id - 1 < len(boxes) else None
        if box is None:
            continue  # a room without cells (cannot be planned to or drawn)
        local = room_ids[box] == seg.id
        rows, cols = np.nonzero(local)
        rows, cols = rows + box[0].start, cols + box[1].start
        deepest = np.argmax(depth[rows, cols])
        a_row, a_col = int(rows[deepest]), int(cols[deepest])
        ax, ay = g.cell_to_world(a_row, a_col)
        cx, cy = g.cell_to_world(rows.mean(), cols.mean())
        rooms.append(LabelledRoom(
            id=int(seg.id), name=room_name[seg.id],
            label=names[lab.label] if lab.labelled else None, confidence=lab.confidence,
            distribution=lab.distribution, source=lab.source, visits=lab.visits,
            kind=str(seg.kind), cells=int(len(rows)), area_m2=float(len(rows) * g.resolution
                                                                   ** 2),
            centroid=(float(cx), float(cy)), anchor=(float(ax), float(ay)),
            anchor_cell=(a_row, a_col), doors=tuple(sorted(doors_of.get(seg.id, ())))))
    return RoomLayer(g, tuple(names), room_ids, tuple(rooms), tuple(doors))


def room_layer_from_map(smap: SemanticMap, observations: PlaceObservations | None = None,
                        config: RoomLabelConfig = DEFAULT_LABEL_CONFIG, segmentation_config=None,
                        previous=None) -> RoomLayer:
    """Segment ``smap``'s free space into rooms and label them (the whole room pipeline)."""
    from semantic_nav.rooms.segmentation import segment_rooms

    kwargs = {} if segmentation_config is None else {'config': segmentation_config}
    seg = segment_rooms(free_cells(smap), smap.geometry.resolution, previous=previous,
                        **kwargs)
    return build_room_layer(smap, seg, observations, config)


def room_outline(layer: RoomLayer, room_id: int) -> np.ndarray:
    """(N, 2) float64 [m]: the outer boundary of room ``room_id``'s largest connected part, as
    the centres of its boundary cells in order (OpenCV's border following); empty if the room
    has no cells."""
    import cv2

    mask = (layer.room_ids == room_id).astype(np.uint8)
    if not mask.any():
        return np.zeros((0, 2))
    contours, _ = cv2.findContours(mask, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_SIMPLE)
    contour = max(contours, key=len)[:, 0, :]          # (N, 2) (col, row)
    x, y = layer.geometry.cell_to_world(contour[:, 1], contour[:, 0])
    return np.stack([x, y], axis=1)
