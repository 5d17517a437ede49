"""A simulated office floor for the demo: rooms, walls, doors, furniture, ground-truth labels.

The floor is a ring corridor (the loop a pose graph has to close) with offices along its
outer side, a lobby at the west end, and an inner block holding a kitchenette, a conference
room and two more offices. Room sizes and furniture vary with the seed; the topology does not.

Frames: the floor plan's ``world`` frame has x east, y north, origin at the building's
south-west corner; the grid's row 0 is at y = 0 (as everywhere in semantic_nav).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from semantic_nav.semantic_map import GridGeometry

WALL = 0.15
"""Wall thickness [m]."""
DOOR = 1.0
"""Door width [m]."""


@dataclass(frozen=True)
class Room:
    """An axis-aligned room [m] with its place class and the door the robot uses."""

    name: str
    label: str
    x0: float
    y0: float
    x1: float
    y1: float
    door: tuple[float, float]
    """A point in the doorway the robot uses (on the wall line) [m]."""
    other_doors: tuple[tuple[float, float], ...] = ()
    """Further doorways (the inner offices open onto both legs of the ring: a shortcut the
    planner may take at night but should avoid in working hours)."""

    @property
    def centre(self) -> tuple[float, float]:
        return ((self.x0 + self.x1) / 2.0, (self.y0 + self.y1) / 2.0)

    def contains(self, x: float, y: float) -> bool:
        return self.x0 <= x <= self.x1 and self.y0 <= y <= self.y1


@dataclass(frozen=True, eq=False)
class FloorPlan:
    """Ground truth of the demo world.

    Attributes:
        geometry: the grid, in the ``world`` frame.
        occupied: (H, W) bool, walls and furniture.
        labels: (H, W) int16, class index into ``classes`` for every free cell inside the
            building, -1 elsewhere (walls, furniture, outside).
        classes: class names, in the order of the label set used (office domain).
        rooms: the rooms, including the corridor ring and the lobby.
        obstacles: the exact obstacle rectangles.
    """

    geometry: GridGeometry
    occupied: np.ndarray
    labels: np.ndarray
    classes: tuple[str, ...]
    rooms: tuple[Room, ...]
    obstacles: np.ndarray
    """(R, 4) obstacle rectangles x0, y0, x1, y1 [m] (exact; ``occupied`` rasterises them)."""

    def label_at(self, x: float, y: float) -> int:
        """Class index at a world point (-1 outside / in an obstacle)."""
        rows, cols = self.geometry.world_to_cell(x, y)
        if not self.geometry.contains(rows, cols):
            return -1
        return int(self.labels[rows, cols])

    def room_at(self, x: float, y: float) -> Room | None:
        for room in self.rooms:
            if room.contains(x, y):
                return room
        return None

    def room(self, name: str) -> Room:
        for room in self.rooms:
            if room.name == name:
                return room
        raise KeyError(name)


def _subtract(rect: tuple, hole: tuple) -> list[tuple]:
    """Parts of axis-aligned ``rect`` outside ``hole`` (both (x0, y0, x1, y1))."""
    x0, y0, x1, y1 = rect
    hx0, hy0, hx1, hy1 = hole
    if hx0 >= x1 or hx1 <= x0 or hy0 >= y1 or hy1 <= y0:
        return [rect]
    parts = []
    if hy0 > y0:
        parts.append((x0, y0, x1, hy0))
    if hy1 < y1:
        parts.append((x0, hy1, x1, y1))
    my0, my1 = max(y0, hy0), min(y1, hy1)
    if hx0 > x0:
        parts.append((x0, my0, hx0, my1))
    if hx1 < x1:
        parts.append((hx1, my0, x1, my1))
    return parts


class _Canvas:
    """Obstacles as exact axis-aligned rectangles (the laser ray-casts them), labels as a
    raster."""

    def __init__(self, width_m: float, height_m: float, resolution: float):
        self.geometry = GridGeometry(resolution, 0.0, 0.0, int(round(width_m / resolution)),
                                     int(round(height_m / resolution)), 'world')
        self.rects: list[tuple[float, float, float, float]] = []
        self.labels = np.full(self.geometry.shape, -1, np.int16)

    def _span(self, x0, y0, x1, y1):
        r = self.geometry.resolution
        c0, c1 = int(round(x0 / r)), int(round(x1 / r))
        r0, r1 = int(round(y0 / r)), int(round(y1 / r))
        return slice(max(r0, 0), max(r1, 0)), slice(max(c0, 0), max(c1, 0))

    def fill(self, x0, y0, x1, y1, value=True):
        if value:
            self.rects.append((x0, y0, x1, y1))
        else:
            self.rects = [part for rect in self.rects
                          for part in _subtract(rect, (x0, y0, x1, y1))]

    def label(self, x0, y0, x1, y1, k):
        self.labels[self._span(x0, y0, x1, y1)] = k

    def hwall(self, y, x0, x1):
        self.fill(x0, y - WALL / 2, x1, y + WALL / 2)

    def vwall(self, x, y0, y1):
        self.fill(x - WALL / 2, y0, x + WALL / 2, y1)

    def hdoor(self, x, y):
        self.fill(x - DOOR / 2, y - WALL, x + DOOR / 2, y + WALL, False)

    def raster(self) -> np.ndarray:
        """(H, W) bool: cells whose centre lies in an obstacle."""
        occupied = np.zeros(self.geometry.shape, bool)
        xs, ys = self.geometry.cell_to_world(np.arange(self.geometry.height),
                                             np.arange(self.geometry.width))
        for x0, y0, x1, y1 in self.rects:
            cols = np.flatnonzero((xs >= x0) & (xs < x1))
            rows = np.flatnonzero((ys >= y0) & (ys < y1))
            if cols.size and rows.size:
                occupied[rows[0]:rows[-1] + 1, cols[0]:cols[-1] + 1] = True
        return occupied


def office_floor(seed: int = 7, resolution: float = 0.05,
                 classes: tuple[str, ...] = ('office', 'corridor', 'kitchen', 'conference_room',
                                             'lobby')) -> FloorPlan:
    """Generate the demo office floor (see module docstring). Deterministic for a seed."""
    rng = np.random.default_rng(seed)
    k = {name: i for i, name in enumerate(classes)}
    for needed in ('office', 'corridor', 'kitchen', 'conference_room', 'lobby'):
        if needed not in k:
            raise ValueError(f'the demo floor needs class {needed!r} in {classes}')

    ring_x0, ring_x1, ring_y0, ring_y1 = 6.0, 35.0, 5.0, 17.0   # outer edge of the ring
    width, height = ring_x1 + 0.3, 22.0
    corridor = 2.0
    inner = (ring_x0 + corridor, ring_y0 + corridor, ring_x1 - corridor, ring_y1 - corridor)
    canvas = _Canvas(width, height, resolution)
    rooms: list[Room] = []

    # labels first (walls overwrite nothing: occupancy is separate and labels are cleared
    # under obstacles at the end)
    canvas.label(ring_x0, ring_y0, ring_x1, ring_y1, k['corridor'])
    rooms.append(Room('corridor', 'corridor', ring_x0, ring_y0, ring_x1, ring_y1,
                      (ring_x0, (ring_y0 + ring_y1) / 2)))
    canvas.label(0.3, 0.3, ring_x0, height - 0.3, k['lobby'])
    rooms.append(Room('lobby', 'lobby', 0.3, 0.3, ring_x0, height - 0.3,
                      (ring_x0, (ring_y0 + ring_y1) / 2)))

    def row_of_offices(y0, y1, door_y, prefix):
        xs = [ring_x0]
        while xs[-1] < ring_x1 - 1e-6:
            step = float(rng.uniform(3.6, 4.8))
            xs.append(min(xs[-1] + step, ring_x1))
        if xs[-1] - xs[-2] < 2.5:  # no sliver office at the end
            xs.pop(-2)
        for i, (a, b) in enumerate(zip(xs[:-1], xs[1:])):
            door_x = float(rng.uniform(a + 0.9, b - 0.9))
            rooms.append(Room(f'{prefix}{i + 1}', 'office', a, y0, b, y1, (door_x, door_y)))
            canvas.label(a, y0, b, y1, k['office'])
        return xs

    north = row_of_offices(ring_y1, height - 0.3, ring_y1, 'office N')
    south = row_of_offices(0.3, ring_y0, ring_y0, 'office S')

    # the inner block: kitchenette, conference room, two offices
    ix0, iy0, ix1, iy1 = inner
    split1 = ix0 + float(rng.uniform(5.0, 6.5))
    split2 = split1 + float(rng.uniform(7.0, 9.0))
    split3 = (split2 + ix1) / 2.0
    inner_rooms = [('kitchenette', 'kitchen', ix0, split1), ('conference', 'conference_room',
                                                                split1, split2),
                   ('office C1', 'office', split2, split3), ('office C2', 'office', split3, ix1)]
    for i, (name, label, a, b) in enumerate(inner_rooms):
        on_south = i % 2 == 0
        through = label == 'office'
        door = (float(rng.uniform(a + (1.5 if through else 1.0), b - 1.0)),
                iy0 if on_south else iy1)
        other = ((door[0], iy1 if on_south else iy0),) if through else ()
        rooms.append(Room(name, label, a, iy0, b, iy1, door, other))
        canvas.label(a, iy0, b, iy1, k[label])

    # walls: building outline, ring, office partitions, inner block
    canvas.hwall(0.3, 0.3, width - 0.3)
    canvas.hwall(height - 0.3, 0.3, width - 0.3)
    canvas.vwall(0.3, 0.3, height - 0.3)
    canvas.vwall(width - 0.3, 0.3, height - 0.3)
    canvas.hwall(ring_y0, ring_x0, width - 0.3)
    canvas.hwall(ring_y1, ring_x0, width - 0.3)
    for x in north[1:-1]:
        canvas.vwall(x, ring_y1, height - 0.3)
    for x in south[1:-1]:
        canvas.vwall(x, 0.3, ring_y0)
    canvas.vwall(ring_x0, 0.3, ring_y0)                     # offices start east of the lobby
    canvas.vwall(ring_x0, ring_y1, height - 0.3)
    canvas.hwall(iy0, ix0, ix1)
    canvas.hwall(iy1, ix0, ix1)
    canvas.vwall(ix0, iy0, iy1)
    canvas.vwall(ix1, iy0, iy1)
    for x in (split1, split2, split3):
        canvas.vwall(x, iy0, iy1)
    # the lobby hall opens onto the ring's west leg through a wide opening
    canvas.vwall(ring_x0, ring_y0, ring_y1)
    canvas.fill(ring_x0 - WALL, ring_y0 + 2.5, ring_x0 + WALL, ring_y1 - 2.5, False)
    for room in rooms:
        if room.label in ('office', 'kitchen', 'conference_room'):
            for door in (room.door, *room.other_doors):
                canvas.hdoor(*door)

    # furniture: desks in offices, a table in the conference room, counters in the kitchen,
    # a reception desk and plants in the lobby; pillars on the ring's inner wall
    for room in rooms:
        w, h = room.x1 - room.x0, room.y1 - room.y0
        if room.label == 'office' and room.other_doors:
            # a through-office: the desk stands against the west wall, clear of the passage
            canvas.fill(room.x0 + 0.15, room.y0 + h * 0.3, room.x0 + 0.75, room.y0 + h * 0.3 + 1.6)
            canvas.fill(room.x1 - 0.6, room.y0 + h * 0.6, room.x1 - 0.15, room.y0 + h * 0.6 + 0.9)
        elif room.label == 'office':
            door_side_low = abs(room.door[1] - room.y0) < abs(room.door[1] - room.y1)
            desk_y = room.y1 - 0.9 if door_side_low else room.y0 + 0.3
            dx = float(rng.uniform(0.4, max(0.5, w - 2.2)))
            canvas.fill(room.x0 + dx, desk_y, room.x0 + dx + 1.6, desk_y + 0.6)
            if rng.random() < 0.7:  # a cabinet
                cx = room.x1 - 0.6 if rng.random() < 0.5 else room.x0 + 0.15
                canvas.fill(cx, room.y0 + h * 0.4, cx + 0.45, room.y0 + h * 0.4 + 0.9)
        elif room.label == 'conference_room':
            cx, cy = room.centre
            canvas.fill(cx - w * 0.25, cy - 0.7, cx + w * 0.25, cy + 0.7)
        elif room.label == 'kitchen':
            canvas.fill(room.x0 + 0.15, room.y0 + 0.8, room.x0 + 0.75, room.y1 - 0.8)
            canvas.fill(room.x1 - 2.0, room.y1 - 0.75, room.x1 - 0.2, room.y1 - 0.15)
        elif room.label == 'lobby':
            canvas.fill(1.2, ring_y1 - 3.0, 2.0, ring_y1 - 1.0)   # reception desk
            for px, py in ((1.0, 2.0), (4.5, 1.5), (4.6, height - 2.0), (1.5, height - 1.5),
                           (3.0, ring_y0 + 1.0)):
                canvas.fill(px - 0.25, py - 0.25, px + 0.25, py + 0.25)   # plants, pillars

    occupied = canvas.raster()
    labels = canvas.labels.copy()
    labels[occupied] = -1
    return FloorPlan(canvas.geometry, occupied, labels, tuple(classes), tuple(rooms),
                     np.array(canvas.rects, dtype=np.float64))
