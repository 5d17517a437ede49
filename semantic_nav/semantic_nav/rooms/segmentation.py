"""Room segmentation of an occupancy map: free space split into rooms at doors.

Method (docs/rooms.md, "Segmentation", explains each step and why):

1. gaps of one or two cells in dotted (laser) walls are sealed; 2. small free-standing
obstacles (furniture, pillars, speckle) are seen through; 3. openings in straight thin walls
(a wall's end in line with the opening on one side) are closed along the wall's line;
4. the distance transform ``D`` of what is left is thresholded at ``t = T, T-1, ..., 0``
cells (``T`` half of ``max_door_width``): where two parts of free space first join at level
``t`` the passage between them is about ``2 t`` wide, and each part is kept as a room of its
own when it is clearly wider than the passage and still large at that erosion (a persistence
test on the merge tree of ``D``); parts joined by passages wider than ``max_door_width`` are
never separated, so a corridor stays one room unless a door-like narrowing crosses it;
5. the kept parts seed a watershed on ``-D``, so borders fall on the narrowest cells, the door
lines; 6. a corridor that opens onto a hall without a door is split off it; 7. small
segments merge into a neighbour. This is the distance-transform family of Bormann et al.
(ICRA 2016) with the per-map single threshold replaced by a per-junction decision, plus the
wall-line rule a person drawing borders follows.

Everything is local: a change in one part of the map changes the seeds and borders there only,
and :func:`segment_rooms` keeps the ids of rooms that persist (``previous``).

Conventions: grids are (H, W) with row 0 at y = origin (semantic_nav's grid convention);
cell coordinates are (row, col); areas in m², lengths in m.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import cv2
import numpy as np
from scipy import ndimage as ndi

from semantic_nav.rooms.seg_config import RoomConfig
from semantic_nav.rooms.seg_kernels import (
    first_cells,
    flood,
    label_counts,
    label_max,
    label_moments,
    parents,
    wall_openings,
)

KINDS = ('room', 'corridor', 'hall')
LEVELS_PER_CELL = 4
DEFAULT_CONFIG = RoomConfig()


@dataclass(frozen=True)
class Door:
    """A cut line between two rooms (the cells on both sides of the border)."""

    id: int
    rooms: tuple[int, int]
    """The two room ids it joins, ascending."""
    cells: np.ndarray
    """(K, 2) int32 (row, col) cells along the cut, on both sides of the border."""
    endpoints: np.ndarray
    """(2, 2) float64 (row, col) ends of the cut line [cells]."""
    width_m: float
    """Length of the cut line [m]."""


@dataclass(frozen=True)
class Room:
    id: int
    """>= 1, stable as the map grows."""
    area_m2: float
    centroid: tuple[float, float]
    """(row, col) mean cell coordinates (may lie outside the room for non-convex rooms)."""
    kind: str
    """'room' | 'corridor' | 'hall'."""


@dataclass(frozen=True, eq=False)
class RoomSegmentation:
    labels: np.ndarray
    """(H, W) int32: 0 = no room (occupied, unknown, too small), else the room id."""
    rooms: tuple[Room, ...]
    doors: tuple[Door, ...]
    resolution: float
    """[m/cell]."""
    next_id: int = 1
    """The id the next new room gets (ids are never reused within a sequence of calls)."""

    def room(self, room_id: int) -> Room:
        for r in self.rooms:
            if r.id == room_id:
                return r
        raise KeyError(f'no room with id {room_id}')


def empty_segmentation(shape: tuple[int, int], resolution: float,
                       next_id: int = 1) -> RoomSegmentation:
    """No rooms on a grid of ``shape`` (all labels 0)."""
    return RoomSegmentation(np.zeros(shape, np.int32), (), (), float(resolution), next_id)


def segment_rooms(free: np.ndarray, resolution: float, config: RoomConfig = DEFAULT_CONFIG,
                  previous: RoomSegmentation | None = None,
                  offset: tuple[int, int] = (0, 0)) -> RoomSegmentation:
    """Split the free cells of a map into rooms and find the doors between them.

    Args:
        free: (H, W) bool, known-free cells (row 0 at y = origin).
        resolution: cell edge [m/cell].
        config: segmentation parameters.
        previous: the last result on this map; ids of rooms that persist are kept (at another
            resolution only its ``next_id`` is: the new rooms get fresh ids).
        offset: (rows, cols) to add to a cell of ``previous`` to get the same cell in
            ``free`` (a growing grid that gained rows/cols below/left of its origin).

    Returns:
        The segmentation. Documented results for degenerate input: no free cell (an empty or
        all-unknown map), or no free area of at least ``min_room_area``: no rooms; free space
        without any door (an open hall, outdoors): one room per connected free area.

    Raises:
        ValueError: ``free`` is not 2-D, ``resolution`` is not a finite positive number, or the
            grid has more than ``config.max_cells`` cells.
    """
    free = np.asarray(free)
    if free.ndim != 2:
        raise ValueError(f'free must be a 2-D (H, W) array, got shape {free.shape}')
    if not (isinstance(resolution, (int, float, np.floating)) and math.isfinite(resolution)
            and resolution > 0):
        raise ValueError(f'resolution must be a finite number > 0 m/cell, got {resolution!r}')
    if free.size > config.max_cells:
        raise ValueError(f'map of {free.shape[0]}x{free.shape[1]} = {free.size} cells exceeds '
                         f'max_cells = {config.max_cells}')
    resolution = float(resolution)
    next_id = previous.next_id if previous is not None else 1
    if previous is not None and not math.isclose(previous.resolution, resolution,
                                                 rel_tol=1e-6):
        previous = None        # cells of another size: no overlap to match (ids stay unused)
    if free.size == 0 or not free.any():
        return empty_segmentation(free.shape, resolution, next_id)
    free = free.astype(bool, copy=False)

    # work on the bounding box of the free cells (plus a margin for the door lines); a big
    # growing grid is mostly unknown
    rows = np.flatnonzero(free.any(axis=1))
    cols = np.flatnonzero(free.any(axis=0))
    r0, r1 = max(rows[0] - 1, 0), min(rows[-1] + 2, free.shape[0])
    c0, c1 = max(cols[0] - 1, 0), min(cols[-1] + 2, free.shape[1])
    crop = np.ascontiguousarray(free[r0:r1, c0:c1])
    factor = int(math.ceil(math.sqrt(crop.size / config.max_work_cells)))
    if factor > 1:
        labels, dist = _segment_coarse(crop, resolution, config, factor)
    else:
        labels, dist = _segment(crop, resolution, config)
    labels, next_id = _assign_ids(labels, previous, (offset[0] - r0, offset[1] - c0), config,
                                  next_id)
    full = np.zeros(free.shape, np.int32)
    full[r0:r1, c0:c1] = labels
    rooms = _describe_rooms(labels, dist, resolution, config, (r0, c0))
    doors = find_doors(labels, resolution, (r0, c0), config.min_door_width)
    return RoomSegmentation(full, rooms, doors, resolution, next_id)


def _segment(free: np.ndarray, resolution: float,
             config: RoomConfig) -> tuple[np.ndarray, np.ndarray]:
    """(labels, D): (H, W) int32 segment labels (arbitrary ids) and float32 distance [cells]."""
    # free cells no 3x3 block of free cells covers (gaps in a laser map's dotted walls, one or
    # two cells wide) take no part in the segmentation: they are flooded at the end
    sealed = cv2.morphologyEx(free.view(np.uint8), cv2.MORPH_OPEN, np.ones((3, 3), np.uint8),
                              borderType=cv2.BORDER_CONSTANT, borderValue=0).view(bool)
    # small free-standing obstacles (furniture, chair legs, pillars, laser speckle) neither
    # separate rooms nor narrow them: the seeds and the flood see through them
    passable = sealed | clutter(sealed, resolution, config)
    if config.max_opening_width > 0:
        # doorways in straight thin walls are closed along the wall's line, where a person
        # draws the border; the cut cells are flooded from both sides afterwards
        px = 1.0 / resolution
        cut = wall_openings(~passable, 1, int(config.max_opening_width * px),
                            max(1, int(round(config.opening_jamb * px))),
                            max(1, int(round(config.opening_max_wall * px))))
    else:
        cut = np.zeros(free.shape, bool)
    closed = passable & ~cut
    dist = _distance(closed)
    seeds = _seeds(dist, resolution, config)
    labels = _grow(closed, dist, seeds)
    reach = passable | free
    if cut.any() or (free & ~sealed).any():
        level = np.round(_distance(reach) * LEVELS_PER_CELL).astype(np.int32)
        level[~reach] = -1
        labels = flood(level, labels)
    if config.hall_split_width > 0:
        labels = _split_halls(labels, dist, resolution, config)
    labels[~free] = 0
    return _absorb_small(labels, free, resolution, config), dist


def _segment_coarse(free: np.ndarray, resolution: float, config: RoomConfig,
                    factor: int) -> tuple[np.ndarray, np.ndarray]:
    """:func:`_segment` of a big map on cells ``factor`` times larger (a coarse cell is free
    when all its cells are, so no wall opens), its rooms then grown over the fine free cells
    (runtime and memory stay those of ``max_work_cells`` cells, plus two passes at full size)."""
    h, w = free.shape
    hp, wp = -(-h // factor) * factor, -(-w // factor) * factor
    padded = np.zeros((hp, wp), bool)
    padded[:h, :w] = free
    coarse = padded.reshape(hp // factor, factor, wp // factor, factor).all(axis=(1, 3))
    coarse_labels, _ = _segment(coarse, resolution * factor, config)
    seeds = np.repeat(np.repeat(coarse_labels, factor, 0), factor, 1)[:h, :w]
    seeds[~free] = 0
    dist = _distance(free)
    level = np.round(dist * LEVELS_PER_CELL).astype(np.int32)
    level[~free] = -1
    return flood(level, seeds), dist


def _split_halls(labels: np.ndarray, dist: np.ndarray, resolution: float,
                 config: RoomConfig) -> np.ndarray:
    """Split corridors off the halls they open onto without a door (documented rule: where
    a segment holds both a part at least ``hall_split_width`` wide of ``hall_min_area`` or
    more and a corridor narrower than that, elongated and of at least ``min_corridor_area``,
    the corridor is its own room)."""
    rho = config.hall_split_width / 2.0 / resolution
    wide = dist >= rho
    if rho < 1 or not wide.any():
        return labels
    # the union of all discs of radius rho in the free space (a morphological opening): the
    # wide parts; what is left are corridors, narrow rooms and the corners of wide rooms
    near_wide = _distance(~wide)
    hall = (near_wide < rho) & (labels > 0)
    # only large wide parts are halls (a wider stretch of a corridor is not)
    n, comp, area = _components(hall)
    big = area * resolution ** 2 >= config.hall_min_area
    big[0] = False
    hall = big[comp]
    rest = (labels > 0) & ~hall
    n, comp, _ = _components(rest)
    if n <= 1:
        return labels
    n_lab = int(labels.max()) + 1
    key = comp.astype(np.int64) * n_lab + labels
    key[~rest] = 0
    counts = np.bincount(key.ravel())
    hall_area = np.bincount(labels[hall], minlength=n_lab) * resolution ** 2
    peak = label_max(dist, key, len(counts))
    min_px = config.min_corridor_area / resolution ** 2
    out = labels.copy()
    next_label = n_lab
    for k in np.flatnonzero(counts >= max(min_px, 1)):
        if k == 0:
            continue
        seg = int(k % n_lab)
        width = 2.0 * peak[k]
        if seg == 0 or hall_area[seg] < config.hall_min_area:
            continue
        if counts[k] / max(width * width, 1.0) < config.corridor_min_elongation:
            continue
        out[key == k] = next_label
        next_label += 1
    return out


# -- distance transform and seeds -----------------------------------------------------------
def _distance(free: np.ndarray) -> np.ndarray:
    """(H, W) float32 Euclidean distance [cells] of each free cell to the nearest non-free
    cell or the grid's edge (beyond the grid is unknown, so it counts as a wall)."""
    padded = np.zeros((free.shape[0] + 2, free.shape[1] + 2), np.uint8)
    padded[1:-1, 1:-1] = free
    return cv2.distanceTransform(padded, cv2.DIST_L2, cv2.DIST_MASK_PRECISE)[1:-1, 1:-1]


def clutter(free: np.ndarray, resolution: float, config: RoomConfig) -> np.ndarray:
    """(H, W) bool: cells of free-standing obstacles (8-connected non-free areas that do not
    touch the grid's edge) of at most ``max_clutter_area`` [m²] that are short (longest side
    <= ``clutter_max_length``) or thick (``clutter_min_thickness``); long thin ones are walls
    (a partition with a door at each end stands free too)."""
    obstacle = (~free).view(np.uint8)
    n, lab, stats, _ = cv2.connectedComponentsWithStats(obstacle, connectivity=8,
                                                        ltype=cv2.CV_32S)
    if n <= 1:
        return np.zeros(free.shape, bool)
    h, w = free.shape
    x, y = stats[:, cv2.CC_STAT_LEFT], stats[:, cv2.CC_STAT_TOP]
    bw, bh = stats[:, cv2.CC_STAT_WIDTH], stats[:, cv2.CC_STAT_HEIGHT]
    inside = (x > 0) & (y > 0) & (x + bw < w) & (y + bh < h)
    small = inside & (stats[:, cv2.CC_STAT_AREA] <= config.max_clutter_area / resolution ** 2)
    small[0] = False
    short = np.maximum(bw, bh) * resolution <= config.clutter_max_length
    candidates = np.flatnonzero(small & ~short)
    thick = np.zeros(n, bool)
    if len(candidates):
        half = label_max(_distance(obstacle.astype(bool)), lab, n)
        thick[candidates] = 2.0 * half[candidates] * resolution >= config.clutter_min_thickness
    keep = small & (short | thick)
    return keep[lab] & ~free


def _components(mask: np.ndarray) -> tuple[int, np.ndarray, np.ndarray]:
    """8-connected components: (count incl. background, (H, W) int32 labels, areas)."""
    # without OpenCV's statistics: they cost three times the labelling itself
    n, lab = cv2.connectedComponents(mask.view(np.uint8), connectivity=8, ltype=cv2.CV_32S)
    return n, lab, label_counts(lab, n)


def _seeds(dist: np.ndarray, resolution: float, config: RoomConfig) -> np.ndarray:
    """(H, W) int32 seed markers (0 = none, k = seed k) from the merge tree of ``D > t``."""
    top = max(1, int(math.ceil(config.max_door_width / 2.0 / resolution)))
    core_px = config.min_core_area / resolution ** 2
    large_px = config.large_core_area / resolution ** 2
    markers = np.zeros(dist.shape, np.int32)
    n_seeds = 0
    # state of the components of the level above: peak D [cells], has-seed flag
    prev_lab = None
    prev_peak = prev_seeded = prev_area = None
    for t in range(top, -1, -1):
        n, lab, area = _components(dist > t)
        peak = np.full(n, t + 1.0)
        seeded = np.zeros(n, bool)
        if prev_lab is None:
            # top level: parts already joined through passages wider than any door
            peak = label_max(dist, lab, n)
        else:
            parent = parents(prev_lab, lab, len(prev_peak))
            children = np.arange(1, len(prev_peak))
            parent = parent[children]
            np.maximum.at(peak, parent, prev_peak[children])
            # children that count as rooms at this junction
            ratio = prev_peak[children] / (t + 1.0)
            core = prev_area[children]
            significant = prev_seeded[children] | (
                (ratio >= config.min_width_ratio) & (core >= core_px)) | (
                (ratio >= config.large_width_ratio) & (core >= large_px))
            sig_count = np.bincount(parent[significant], minlength=n)
            new_seed = significant & (sig_count[parent] >= 2) & ~prev_seeded[children]
            if new_seed.any():
                ids = np.zeros(len(prev_peak), np.int32)
                ids[children[new_seed]] = np.arange(n_seeds + 1, n_seeds + 1 + new_seed.sum())
                n_seeds += int(new_seed.sum())
                fresh = ids[prev_lab]
                np.copyto(markers, fresh, where=(markers == 0) & (fresh > 0))
            seeded[parent[prev_seeded[children] | new_seed]] = True
        seeded[0] = False
        prev_lab, prev_peak, prev_seeded, prev_area = lab, peak, seeded, area
    # free areas that never met another room: one seed each, if the area is large enough
    room_px = config.min_room_area / resolution ** 2
    alone = ~prev_seeded & (prev_area >= max(room_px, 1))
    alone[0] = False
    if alone.any():
        ids = np.zeros(len(alone), np.int32)
        ids[alone] = np.arange(n_seeds + 1, n_seeds + 1 + alone.sum())
        fresh = ids[prev_lab]
        np.copyto(markers, fresh, where=fresh > 0)
    return markers


def _grow(free: np.ndarray, dist: np.ndarray, seeds: np.ndarray) -> np.ndarray:
    """Watershed of the seeds over the free cells on ``-D``: (H, W) int32 labels."""
    if not seeds.any():
        return np.zeros(free.shape, np.int32)
    # quarter-cell levels: fine enough to put borders on the narrowest cells
    level = np.round(dist * LEVELS_PER_CELL).astype(np.int32)
    level[~free] = -1
    return flood(level, seeds)


# -- clean-up --------------------------------------------------------------------------------
def _absorb_small(labels: np.ndarray, free: np.ndarray, resolution: float,
                  config: RoomConfig) -> np.ndarray:
    """Merge segments below ``min_room_area`` into their longest-border neighbour; attach
    unlabelled free specks to the nearest room within ``attach_distance``."""
    room_px = config.min_room_area / resolution ** 2
    for _ in range(8):  # merges can cascade (a small segment next to another small one)
        areas = np.bincount(labels.ravel())
        small = np.flatnonzero((areas > 0) & (areas < room_px))
        small = small[small > 0]
        if len(small) == 0:
            break
        pairs = _border_pairs(labels)
        changed = False
        mapping = np.arange(len(areas))
        for s in small:
            touching = pairs[(pairs[:, 0] == s) | (pairs[:, 1] == s)]
            if len(touching) == 0:
                continue
            other = np.where(touching[:, 0] == s, touching[:, 1], touching[:, 0])
            counts = np.bincount(other, minlength=len(areas))
            large = counts.copy()
            large[small] = 0   # prefer a neighbour that stays
            target = int(np.argmax(large if large.any() else counts))
            if target != s and counts[target] > 0 and mapping[target] == target:
                mapping[s] = target
                changed = True
        labels = mapping[labels].astype(np.int32)
        if not changed:
            break
    # isolated specks: nearest labelled cell
    loose = free & (labels == 0)
    reach = int(config.attach_distance / resolution)
    if loose.any() and labels.any() and reach > 0:
        # nearest room cell, in windows around the specks (most of the map has none)
        n, comp, stats, _ = cv2.connectedComponentsWithStats(loose.view(np.uint8),
                                                             connectivity=8, ltype=cv2.CV_32S)
        h, w = labels.shape
        for k in range(1, n):
            x, y, bw, bh = stats[k, :4]
            ys = slice(max(0, y - reach), min(h, y + bh + reach))
            xs = slice(max(0, x - reach), min(w, x + bw + reach))
            win = labels[ys, xs]
            if not win.any():
                continue
            d, (ri, ci) = ndi.distance_transform_edt(win == 0, return_indices=True)
            near = (comp[ys, xs] == k) & (d <= reach)
            win[near] = win[ri[near], ci[near]]
    return labels


def _border_pairs(labels: np.ndarray) -> np.ndarray:
    """(P, 2) label pairs (a, b), a != b, both > 0, of 4-adjacent cells (with repeats)."""
    out = []
    for a, b in ((labels[:, :-1], labels[:, 1:]), (labels[:-1, :], labels[1:, :])):
        m = (a != b) & (a > 0) & (b > 0)
        out.append(np.stack([a[m], b[m]], axis=1))
    return np.concatenate(out).astype(np.int64)


# -- ids ------------------------------------------------------------------------------------
def _assign_ids(labels: np.ndarray, previous: RoomSegmentation | None,
                offset: tuple[int, int], config: RoomConfig,
                next_id: int) -> tuple[np.ndarray, int]:
    """Renumber the segments: ids of ``previous`` where a segment overlaps one of its rooms
    enough (greedy, largest overlap first, one to one), fresh ids from ``next_id`` else
    (in raster order of the segments' first cells, so a fresh map is numbered 1, 2, ...)."""
    flat = labels.ravel()
    n = int(flat.max()) + 1
    first = first_cells(labels, n)
    present = np.flatnonzero(first >= 0)
    order = present[np.argsort(first[present], kind='stable')]
    new_id = np.zeros(n, np.int64)
    taken: set[int] = set()
    if previous is not None and previous.labels.size:
        ov = _overlaps(labels, previous.labels, offset)
        if ov:
            area_new = np.bincount(flat)
            area_old = np.bincount(previous.labels.ravel())
            for count, seg, old in sorted(((c, s, o) for (s, o), c in ov.items()),
                                          reverse=True):
                if new_id[seg] or old in taken:
                    continue
                if count >= config.min_id_overlap * min(area_new[seg], area_old[old]):
                    new_id[seg] = old
                    taken.add(old)
        if taken:
            next_id = max(next_id, max(taken) + 1)
    for seg in order:
        if not new_id[seg]:
            new_id[seg] = next_id
            next_id += 1
    return new_id[labels].astype(np.int32), next_id


def _overlaps(labels: np.ndarray, old: np.ndarray,
              offset: tuple[int, int]) -> dict[tuple[int, int], int]:
    """{(segment, previous id): shared cells} with ``old`` shifted by ``offset``."""
    dr, dc = int(offset[0]), int(offset[1])
    h, w = labels.shape
    r0, c0 = max(0, dr), max(0, dc)
    r1, c1 = min(h, old.shape[0] + dr), min(w, old.shape[1] + dc)
    if r1 <= r0 or c1 <= c0:
        return {}
    a = labels[r0:r1, c0:c1].ravel().astype(np.int64)
    b = old[r0 - dr:r1 - dr, c0 - dc:c1 - dc].ravel().astype(np.int64)
    m = (a > 0) & (b > 0)
    if not m.any():
        return {}
    base = int(b.max()) + 1
    counts = np.bincount(a[m] * base + b[m])
    keys = np.flatnonzero(counts)
    return {(int(k // base), int(k % base)): int(counts[k]) for k in keys}


# -- description ----------------------------------------------------------------------------
def _describe_rooms(labels: np.ndarray, dist: np.ndarray, resolution: float,
                    config: RoomConfig, origin: tuple[int, int] = (0, 0)) -> tuple[Room, ...]:
    """The rooms of ``labels`` (a window whose cell (0, 0) is ``origin`` of the full grid)."""
    n = int(labels.max()) + 1
    area, srow, scol = label_moments(labels, n)
    ids = np.flatnonzero(area)
    if len(ids) == 0:
        return ()
    cr = srow[ids] / area[ids] + origin[0]
    ccol = scol[ids] / area[ids] + origin[1]
    peak = label_max(dist, labels, n)[ids]
    rooms = []
    for i, rid in enumerate(ids):
        area_m2 = float(area[rid]) * resolution ** 2
        width_m = 2.0 * float(peak[i]) * resolution
        elongation = area_m2 / max(width_m ** 2, 1e-9)
        if elongation >= config.corridor_min_elongation and width_m <= config.corridor_max_width:
            kind = 'corridor'
        elif area_m2 >= config.hall_min_area:
            kind = 'hall'
        else:
            kind = 'room'
        rooms.append(Room(int(rid), area_m2, (float(cr[i]), float(ccol[i])), kind))
    return tuple(rooms)


def find_doors(labels: np.ndarray, resolution: float, origin: tuple[int, int] = (0, 0),
               min_width: float = 0.0) -> tuple[Door, ...]:
    """The cut lines between 4-adjacent rooms of ``labels``: one door per stretch of shared
    border (pieces at most ``DOOR_JOIN`` cells apart in rows and in columns, i.e. with fewer
    than ``DOOR_JOIN`` cells between them, diagonally too, are one stretch: a jagged laser-map
    border), ids 1, 2, ... in (rooms, first cell) order; two doorways between the same rooms
    are two doors. Stretches shorter than ``min_width`` [m] are not doors (two rooms touching
    at a corner or through a gap in a wall). ``origin``: (row, col) added to the cells
    (``labels`` is a window of a larger grid)."""
    cells: dict[tuple[int, int], list[np.ndarray]] = {}
    for axis in (0, 1):
        a = labels[:, :-1] if axis == 1 else labels[:-1, :]
        b = labels[:, 1:] if axis == 1 else labels[1:, :]
        r, c = np.nonzero((a != b) & (a > 0) & (b > 0))
        if len(r) == 0:
            continue
        la, lb = a[r, c], b[r, c]
        r2, c2 = (r, c + 1) if axis == 1 else (r + 1, c)
        lo, hi = np.minimum(la, lb), np.maximum(la, lb)
        order = np.lexsort((hi, lo))
        keys = np.stack([lo[order], hi[order]], 1)
        starts = np.flatnonzero(np.r_[True, np.any(keys[1:] != keys[:-1], axis=1)])
        for k0, k1 in zip(starts, np.r_[starts[1:], len(order)]):
            m = order[k0:k1]
            key = (int(keys[k0, 0]), int(keys[k0, 1]))
            cells.setdefault(key, []).append(
                np.concatenate([np.stack([r[m], c[m]], 1), np.stack([r2[m], c2[m]], 1)]))
    doors = []
    for key in sorted(cells):
        pts = np.unique(np.concatenate(cells[key]), axis=0).astype(np.int32)
        for part in _stretches(pts):
            door = _door(len(doors) + 1, key, part + np.array(origin, np.int32), resolution)
            if door.width_m >= min_width:
                doors.append(door)
    return tuple(doors)


#: Border pieces of two rooms are one door if cells of theirs are at most this many cells
#: apart in rows and in columns (Chebyshev distance; fewer than this many cells between them).
DOOR_JOIN = 3


def _stretches(pts: np.ndarray) -> list[np.ndarray]:
    """Split (K, 2) cells into stretches (sorted by first cell): chains of cells each at most
    ``DOOR_JOIN`` rows and columns from the next."""
    # A k×k dilation grows each cell into a k×k square; two squares overlap or touch
    # (8-connected) exactly when their cells are at most k apart in rows and in columns, so
    # the kernel size is the joining distance itself.
    lo = pts.min(axis=0) - DOOR_JOIN
    img = np.zeros(tuple(pts.max(axis=0) - lo + 1 + DOOR_JOIN), np.uint8)
    img[pts[:, 0] - lo[0], pts[:, 1] - lo[1]] = 1
    img = cv2.dilate(img, np.ones((DOOR_JOIN, DOOR_JOIN), np.uint8))
    n, lab = cv2.connectedComponents(img, connectivity=8)
    which = lab[pts[:, 0] - lo[0], pts[:, 1] - lo[1]]
    # no component is empty: the image is the union of the cells' squares
    return [pts[which == k] for k in range(1, n)]


def _door(door_id: int, rooms: tuple[int, int], pts: np.ndarray, resolution: float) -> Door:
    p = pts.astype(np.float64)
    centre = p.mean(axis=0)
    if len(p) > 1:
        _, _, vt = np.linalg.svd(p - centre, full_matrices=False)
        axis = vt[0]
    else:
        axis = np.array([0.0, 1.0])
    s = (p - centre) @ axis
    ends = np.stack([p[np.argmin(s)], p[np.argmax(s)]])
    width = (float(s.max() - s.min()) + 1.0) * resolution
    return Door(door_id, (int(rooms[0]), int(rooms[1])), pts, ends, width)
