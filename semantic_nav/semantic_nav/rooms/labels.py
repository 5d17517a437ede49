"""Room labels: one place-class distribution per segmented room, and its MAP label.

Two kinds of evidence, in this order of preference:

1. **visits** — the Bayes filter's posterior at the times the robot's pose was inside the room
   (:class:`PlaceObservations`, taken from the mapper's semantic events on the optimised
   poses). This is what the paper's camera saw *from inside the room*, so the corridor seen
   through an office door does not leak into the office. The observations of one room are
   pooled linearly (a weighted mean of the posteriors): successive frames are strongly
   correlated (the filter has already fused them over time), and multiplying them as if they
   were independent would make every room 100 % sure after a few frames. An observation
   weighs ``min(1, depth / door_margin)``, ``depth`` [m] being the distance of the pose from
   the room's border: the filter still reports the previous room for a few frames after the
   robot passes a door, and those frames are taken near the door.
2. **cells** — when the room has too few visits (weight below ``min_visit_weight``), the
   share of each class among the room's cells that the cell layer labels (the paper's map,
   :meth:`~semantic_nav.semantic_map.SemanticMap.label_map`), if at least
   ``min_labelled_fraction`` of the room's cells carry a label.

A room with neither is *unlabelled* (label ``None``, confidence 0), never a guess. The label is
the distribution's most probable class and the confidence its probability.

The parameters are the ``labels`` section of ``config/rooms.yaml`` (:func:`load_label_config`).
"""

from __future__ import annotations

import os
from dataclasses import dataclass, fields

import numpy as np
from scipy import ndimage

from semantic_nav.rooms.seg_config import CONFIG_NAME, OTHER_SECTIONS, parse_room_config
from semantic_nav.semantic_map import UNKNOWN, GridGeometry
from semantic_perception.common.config import ConfigNode, find_config, load_config_file

SOURCE_VISITS = 'visits'
SOURCE_CELLS = 'cells'
SOURCE_NONE = 'none'


@dataclass(frozen=True)
class RoomLabelConfig:
    """How room labels are fused (see the module docstring)."""

    door_margin: float = 0.6
    """[m] observations closer than this to the room's border weigh less (linearly)."""
    min_visit_weight: float = 3.0
    """Summed observation weight a room needs to be labelled from visits."""
    min_labelled_fraction: float = 0.2
    """Share of a room's cells the cell layer must label for the cells fallback."""

    def __post_init__(self):
        if not (self.door_margin > 0 and self.min_visit_weight > 0
                and 0 < self.min_labelled_fraction <= 1):
            raise ValueError(f'bad room label config {self}: need door_margin > 0, '
                             'min_visit_weight > 0, 0 < min_labelled_fraction <= 1')


DEFAULT_LABEL_CONFIG = RoomLabelConfig()


def parse_label_config(node: ConfigNode) -> RoomLabelConfig:
    """Validate the ``labels`` mapping of rooms.yaml (ConfigError naming the key)."""
    node.require_mapping()
    node.reject_unknown([f.name for f in fields(RoomLabelConfig)])
    d = DEFAULT_LABEL_CONFIG
    return RoomLabelConfig(
        door_margin=node.get_float('door_margin', d.door_margin, min=0.0, max=100.0,
                                   min_inclusive=False),
        min_visit_weight=node.get_float('min_visit_weight', d.min_visit_weight, min=0.0,
                                        max=1e6, min_inclusive=False),
        min_labelled_fraction=node.get_float('min_labelled_fraction',
                                             d.min_labelled_fraction, min=0.0, max=1.0,
                                             min_inclusive=False))


# rooms.yaml's parser validates this section too (a typo anywhere in the file fails at once)
OTHER_SECTIONS['labels'] = parse_label_config


def load_label_config(path: str | os.PathLike | None = None) -> RoomLabelConfig:
    """The ``labels`` section of ``path`` (default: the shipped rooms.yaml), the whole file
    validated; the defaults when the section is absent."""
    root = load_config_file(find_config(CONFIG_NAME) if path is None else path)
    parse_room_config(root)
    node = root.mapping('labels', required=False)
    return DEFAULT_LABEL_CONFIG if node is None else parse_label_config(node)


@dataclass(frozen=True, eq=False)
class PlaceObservations:
    """Place posteriors with the position they were taken from.

    ``positions`` (N, 2) float64 [m]: sensor position in the map frame; ``probabilities``
    (N, K) float64: the filter's per-class probabilities, classes in the map's order.
    """

    positions: np.ndarray
    probabilities: np.ndarray

    def __post_init__(self):
        pos = np.asarray(self.positions, dtype=np.float64).reshape(-1, 2)
        prob = np.asarray(self.probabilities, dtype=np.float64)
        if prob.ndim != 2 or prob.shape[0] != pos.shape[0]:
            raise ValueError(f'observations: {pos.shape[0]} positions but probabilities of '
                             f'shape {prob.shape}')
        object.__setattr__(self, 'positions', pos)
        object.__setattr__(self, 'probabilities', prob)

    def __len__(self) -> int:
        return self.positions.shape[0]

    @staticmethod
    def empty(num_classes: int) -> PlaceObservations:
        return PlaceObservations(np.zeros((0, 2)), np.zeros((0, num_classes)))


@dataclass(frozen=True, eq=False)
class RoomLabel:
    """The label of one room."""

    room_id: int
    label: int
    """Class index of the MAP class, :data:`~semantic_nav.semantic_map.UNKNOWN` when
    unlabelled."""
    confidence: float
    """Probability of ``label`` in ``distribution``; 0 when unlabelled."""
    distribution: np.ndarray
    """(K,) float64 summing to 1, or all zeros when unlabelled."""
    source: str
    """:data:`SOURCE_VISITS`, :data:`SOURCE_CELLS` or :data:`SOURCE_NONE`."""
    visit_weight: float
    """Summed weight of the observations made inside the room."""
    visits: int
    """Number of observations made inside the room."""

    @property
    def labelled(self) -> bool:
        return self.label != UNKNOWN


def room_depth(room_ids: np.ndarray, resolution: float) -> np.ndarray:
    """(H, W) float64 [m]: per cell of a room, the distance to the nearest cell outside that
    room (walls, doors, other rooms, unknown space); 0 outside rooms."""
    room_ids = np.asarray(room_ids)
    depth = np.zeros(room_ids.shape, np.float64)
    if room_ids.size == 0:
        return depth
    for index, box in enumerate(ndimage.find_objects(room_ids), start=1):
        if box is None:
            continue
        rows = slice(max(box[0].start - 1, 0), box[0].stop + 1)
        cols = slice(max(box[1].start - 1, 0), box[1].stop + 1)
        inside = room_ids[rows, cols] == index
        # pad so that the grid's edge counts as outside the room
        d = ndimage.distance_transform_edt(np.pad(inside, 1))[1:-1, 1:-1]
        depth[rows, cols][inside] = d[inside] * resolution
    return depth


def visit_evidence(room_ids: np.ndarray, geometry: GridGeometry,
                   observations: PlaceObservations, num_rooms: int,
                   config: RoomLabelConfig = DEFAULT_LABEL_CONFIG
                   ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(sums (R+1, K), weights (R+1,), counts (R+1,)) of the observations per room id 0..R:
    weighted sums of the normalised posteriors, summed weights and numbers of observations
    (row 0 collects those outside every room)."""
    k = observations.probabilities.shape[1]
    sums = np.zeros((num_rooms + 1, k))
    weights = np.zeros(num_rooms + 1)
    counts = np.zeros(num_rooms + 1, np.int64)
    if not len(observations):
        return sums, weights, counts
    rows, cols = geometry.world_to_cell(observations.positions[:, 0],
                                        observations.positions[:, 1])
    inside = geometry.contains(rows, cols)
    ids = np.zeros(len(observations), np.int64)
    ids[inside] = room_ids[rows[inside], cols[inside]]
    ids[(ids < 0) | (ids > num_rooms)] = 0
    depth = np.zeros(len(observations))
    depth[inside] = room_depth(room_ids, geometry.resolution)[rows[inside], cols[inside]]
    w = np.clip(depth / config.door_margin, 0.0, 1.0)
    p = np.clip(observations.probabilities, 0.0, None)
    total = p.sum(axis=1, keepdims=True)
    p = np.divide(p, total, out=np.zeros_like(p), where=total > 0)
    w = np.where(total[:, 0] > 0, w, 0.0)
    np.add.at(sums, ids, p * w[:, None])
    np.add.at(weights, ids, w)
    np.add.at(counts, ids, 1)
    return sums, weights, counts


def cell_votes(room_ids: np.ndarray, cell_labels: np.ndarray, num_rooms: int,
               num_classes: int) -> tuple[np.ndarray, np.ndarray]:
    """(votes (R+1, K), cells (R+1,)): per room id, the number of its cells the cell layer
    gives each class, and its number of cells."""
    ids = np.asarray(room_ids).ravel().astype(np.int64)
    labels = np.asarray(cell_labels).ravel().astype(np.int64)
    keep = (ids > 0) & (ids <= num_rooms)
    cells = np.bincount(ids[keep], minlength=num_rooms + 1)
    voted = keep & (labels != UNKNOWN) & (labels >= 0) & (labels < num_classes)
    flat = np.bincount(ids[voted] * num_classes + labels[voted],
                       minlength=(num_rooms + 1) * num_classes)
    return flat.reshape(num_rooms + 1, num_classes).astype(np.float64), cells


def label_rooms(room_ids: np.ndarray, ids: list[int] | tuple[int, ...], num_classes: int,
                geometry: GridGeometry, cell_labels: np.ndarray | None = None,
                observations: PlaceObservations | None = None,
                config: RoomLabelConfig = DEFAULT_LABEL_CONFIG) -> tuple[RoomLabel, ...]:
    """The :class:`RoomLabel` of each room id in ``ids`` (module doc).

    ``room_ids`` (H, W) int: room id per cell, 0 = none; ``cell_labels`` (H, W) int16: the
    cell layer's label map (None: no cells fallback); ``observations``: visits (None: none).
    """
    room_ids = np.asarray(room_ids)
    num_rooms = int(max(max(ids, default=0), room_ids.max(initial=0)))
    if observations is not None and len(observations) \
            and observations.probabilities.shape[1] != num_classes:
        raise ValueError(f'observations have {observations.probabilities.shape[1]} classes, '
                         f'the map {num_classes}')
    obs = observations if observations is not None else PlaceObservations.empty(num_classes)
    sums, weights, counts = visit_evidence(room_ids, geometry, obs, num_rooms, config)
    if cell_labels is not None:
        votes, cells = cell_votes(room_ids, cell_labels, num_rooms, num_classes)
    else:
        votes = np.zeros((num_rooms + 1, num_classes))
        cells = np.ones(num_rooms + 1, np.int64)
    out = []
    for room_id in ids:
        dist = np.zeros(num_classes)
        source = SOURCE_NONE
        if weights[room_id] >= config.min_visit_weight:
            dist, source = sums[room_id] / weights[room_id], SOURCE_VISITS
        elif cells[room_id] and votes[room_id].sum() >= config.min_labelled_fraction \
                * cells[room_id]:
            dist, source = votes[room_id] / votes[room_id].sum(), SOURCE_CELLS
        if source == SOURCE_NONE or num_classes == 0:
            label, confidence = UNKNOWN, 0.0
        else:
            label = int(np.argmax(dist))
            confidence = float(dist[label])
        dist = dist.copy()
        dist.setflags(write=False)
        out.append(RoomLabel(int(room_id), label, confidence, dist, source,
                             float(weights[room_id]), int(counts[room_id])))
    return tuple(out)


def room_names(labels: tuple[RoomLabel, ...], class_names: tuple[str, ...]) -> dict[int, str]:
    """Room id → name: ``<class>_<n>``, n counting the rooms of that label in id order (ids are
    stable as the map grows, so names are too, unless a room's label changes);
    ``room_<id>`` for an unlabelled room."""
    seen: dict[int, int] = {}
    names = {}
    for r in sorted(labels, key=lambda r: r.room_id):
        if r.labelled:
            seen[r.label] = seen.get(r.label, 0) + 1
            names[r.room_id] = f'{class_names[r.label]}_{seen[r.label]}'
        else:
            names[r.room_id] = f'room_{r.room_id}'
    return names
