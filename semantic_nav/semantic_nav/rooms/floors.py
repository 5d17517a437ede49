"""Generated floor plans with ground-truth rooms, for the segmentation's tests and bench.

A floor is a corridor (straight, or with a perpendicular branch: a T junction) lined with rooms
on both sides, each opening onto the corridor through one door (0.8-1.0 m); some neighbouring
rooms share an inner door, and one end of the corridor may lead through a double door
(1.1-1.3 m) into a hall. Room sizes, door positions and furniture vary with the seed.
Doorways (the cells inside a wall's thickness) belong to no room in the ground truth, as the
drawn borders of the Bormann et al. benchmark.

Grid convention: (H, W), row 0 at y = 0, cell edge ``resolution`` [m].
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

WALL = 0.15
"""Wall thickness [m]."""


@dataclass(frozen=True, eq=False)
class GeneratedFloor:
    free: np.ndarray
    """(H, W) bool free cells."""
    rooms: np.ndarray
    """(H, W) int32 ground-truth room id of each free cell (0: doorway, wall, outside)."""
    kinds: dict[int, str]
    """Room id -> 'room' | 'corridor' | 'hall'."""
    resolution: float
    """[m/cell]."""


class _Plan:
    def __init__(self, width: float, height: float, resolution: float):
        self.res = resolution
        self.free = np.zeros((int(round(height / resolution)), int(round(width / resolution))),
                             bool)
        self.rooms = np.zeros(self.free.shape, np.int32)
        self.kinds: dict[int, str] = {}

    def _span(self, x0, y0, x1, y1):
        r = self.res
        return (slice(max(0, int(round(y0 / r))), max(0, int(round(y1 / r)))),
                slice(max(0, int(round(x0 / r))), max(0, int(round(x1 / r)))))

    def room(self, x0, y0, x1, y1, kind='room') -> int:
        """A free rectangle inside walls (the rectangle is the room's outer wall line)."""
        rid = len(self.kinds) + 1
        self.kinds[rid] = kind
        span = self._span(x0 + WALL / 2, y0 + WALL / 2, x1 - WALL / 2, y1 - WALL / 2)
        self.free[span] = True
        self.rooms[span] = rid
        return rid

    def door(self, x0, y0, x1, y1):
        """An opening through a wall (free, in no room)."""
        span = self._span(x0, y0, x1, y1)
        self.free[span] = True

    def block(self, x0, y0, x1, y1):
        """Furniture: not free, in no room."""
        span = self._span(x0, y0, x1, y1)
        self.free[span] = False
        self.rooms[span] = 0


def random_floor(seed: int, resolution: float = 0.05, furniture: bool = False) -> GeneratedFloor:
    """A floor plan (see module docstring), deterministic for a seed."""
    rng = np.random.default_rng(seed)
    corridor_w = float(rng.uniform(1.6, 2.6))
    depth_s, depth_n = float(rng.uniform(3.5, 6.0)), float(rng.uniform(3.5, 6.0))
    length = float(rng.uniform(18.0, 32.0))
    hall = bool(rng.random() < 0.5)
    hall_w = float(rng.uniform(6.0, 10.0)) if hall else 0.0
    branch = bool(rng.random() < 0.5)
    branch_len = float(rng.uniform(6.0, 10.0)) if branch else 0.0
    x_start = 0.5 + hall_w
    width = x_start + length + 0.5
    y_c0 = 0.5 + depth_s
    y_c1 = y_c0 + corridor_w
    height = y_c1 + depth_n + 0.5 + branch_len
    plan = _Plan(width, height, resolution)
    corridor = plan.room(x_start, y_c0, x_start + length, y_c1, 'corridor')

    branch_x = None
    if branch:
        # a perpendicular corridor leaving the north side: the north rooms skip its footprint
        branch_x = x_start + float(rng.uniform(0.3, 0.6)) * length
        bx0, bx1 = branch_x, branch_x + corridor_w
        span = plan._span(bx0 + WALL / 2, y_c1 - WALL / 2, bx1 - WALL / 2, height - 0.5)
        plan.free[span] = True
        plan.rooms[span] = corridor

    def row(y0, y1, door_y, north):
        xs = [x_start]
        while xs[-1] < x_start + length - 1e-6:
            xs.append(min(xs[-1] + float(rng.uniform(3.0, 5.5)), x_start + length))
        if xs[-1] - xs[-2] < 2.5:
            xs.pop(-2)
        made = []
        for a, b in zip(xs[:-1], xs[1:]):
            if north and branch_x is not None and a < branch_x + corridor_w and b > branch_x:
                made.append(None)
                continue
            rid = plan.room(a, y0, b, y1)
            dw = float(rng.uniform(0.8, 1.0))
            dx = float(rng.uniform(a + 0.3, b - 0.3 - dw))
            plan.door(dx, door_y - WALL, dx + dw, door_y + WALL)
            made.append((rid, a, b))
            if furniture:
                w, h = b - a, y1 - y0
                fx = a + float(rng.uniform(0.3, max(0.35, w - 2.0)))
                fy = (y1 - 1.0) if not north else (y0 + 0.5)
                fy = fy if south_desk_clear(fy, door_y) else y0 + h / 2
                plan.block(fx, fy, fx + 1.4, fy + 0.6)
        # some neighbours share an inner door
        for left, right in zip(made[:-1], made[1:]):
            if left is None or right is None or rng.random() > 0.3:
                continue
            x = left[2]
            dy = float(rng.uniform(y0 + 0.4, y1 - 1.3))
            plan.door(x - WALL, dy, x + WALL, dy + 0.9)

    def south_desk_clear(fy, door_y):
        return abs(fy - door_y) > 0.8

    row(0.5, y_c0, y_c0, north=False)
    row(y_c1, y_c1 + depth_n, y_c1, north=True)
    if hall:
        plan.room(0.5, 0.5, x_start, y_c1 + depth_n, 'hall')
        dw = float(rng.uniform(1.1, 1.3))          # a double door, narrower than the corridor
        y = y_c0 + (corridor_w - dw) / 2
        plan.door(x_start - WALL, y, x_start + WALL, y + dw)
        if furniture:
            for _ in range(3):
                px = float(rng.uniform(1.5, x_start - 1.5))
                py = float(rng.uniform(1.5, y_c1 + depth_n - 1.5))
                plan.block(px - 0.3, py - 0.3, px + 0.3, py + 0.3)
    return GeneratedFloor(plan.free, plan.rooms, dict(plan.kinds), resolution)
