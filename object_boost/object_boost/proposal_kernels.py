"""Compiled (numba) loops of the proposal generator: contour chains and exact box scores.

Both were numpy/Python before and grew with the number of edge groups G: on a 640x480
noise image (9,300 groups at the 320 px working size) ``score_boxes`` took 22 s, because
every candidate box was compared with every group and every affinity pair as dense
(boxes, G) and (boxes, pairs) arrays. The compiled score visits, per box, only the groups
whose bounding box overlaps it, and propagates the straddling weight only along their
pairs; its cost is O(boxes x (G + pairs of overlapping groups)), and the result is the same
formula (see :mod:`object_boost.proposals`).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit, prange

_STEPS_Y = np.array([-1, -1, -1, 0, 0, 1, 1, 1], dtype=np.int64)
_STEPS_X = np.array([-1, 0, 1, -1, 1, -1, 0, 1], dtype=np.int64)


@njit(cache=True, nogil=True, boundscheck=False)
def chain_labels(mag: np.ndarray, theta: np.ndarray) -> tuple[np.ndarray, int]:
    """Greedy contour chains (EdgeBoxes): from each unassigned edge pixel (row-major order)
    walk to the free 8-neighbour whose orientation differs least (first in the order
    up-left .. down-right on ties) until the summed turn exceeds pi/2.

    mag, theta: (H, W) float32. Returns (labels (H, W) int32, group id + 1; group count).
    """
    h, w = mag.shape
    labels = np.zeros((h, w), dtype=np.int32)
    free = mag > 0
    half_pi = math.pi / 2
    groups = 0
    for sy in range(h):
        for sx in range(w):
            if not free[sy, sx]:
                continue
            groups += 1
            free[sy, sx] = False
            labels[sy, sx] = groups
            y, x = sy, sx
            turned = 0.0
            while turned <= half_pi:
                t0 = np.float64(theta[y, x])
                best_y, best_x, best_d = -1, -1, 4.0
                for k in range(8):
                    yy, xx = y + _STEPS_Y[k], x + _STEPS_X[k]
                    if 0 <= yy < h and 0 <= xx < w and free[yy, xx]:
                        d = abs(np.float64(theta[yy, xx]) - t0)
                        d = min(d, math.pi - d)
                        if d < best_d:
                            best_y, best_x, best_d = yy, xx, d
                if best_y < 0:
                    break
                turned += best_d
                if turned > half_pi:
                    break
                free[best_y, best_x] = False
                labels[best_y, best_x] = groups
                y, x = best_y, best_x
    return labels, groups


@njit(cache=True, nogil=True, parallel=True, boundscheck=False)
def enclosed_mass(boxes: np.ndarray, gbox: np.ndarray, magnitude: np.ndarray,
                  offsets: np.ndarray, neighbours: np.ndarray, affinity: np.ndarray,
                  steps: int) -> np.ndarray:
    """sum_i w_b(i) m_i per box (the numerator of EdgeBoxes' score before the inner box).

    boxes (B, 4) int64 ``x0, y0, x1, y1`` (x1, y1 exclusive); gbox (G, 4) int64 inclusive
    group bounds; magnitude (G,) float64; the directed affinity pairs of group i are
    ``neighbours[offsets[i]:offsets[i + 1]]`` with ``affinity`` (float32). A group straddling
    the box boundary gets reach 1; ``steps`` Jacobi steps spread reach = max over neighbours
    of reach * affinity through groups that overlap the box; groups inside weigh 1 - reach.
    """
    n_boxes = boxes.shape[0]
    n_groups = gbox.shape[0]
    out = np.zeros(n_boxes)
    for b in prange(n_boxes):
        x0, y0, x1, y1 = boxes[b, 0], boxes[b, 1], boxes[b, 2], boxes[b, 3]
        reach = np.zeros(n_groups, dtype=np.float32)
        state = np.zeros(n_groups, dtype=np.int8)     # 0 outside, 1 inside, 2 straddling
        touching = np.empty(n_groups, dtype=np.int64)
        count = 0
        for g in range(n_groups):
            gx0, gy0, gx1, gy1 = gbox[g, 0], gbox[g, 1], gbox[g, 2], gbox[g, 3]
            if gx1 >= x0 and gx0 < x1 and gy1 >= y0 and gy0 < y1:
                touching[count] = g
                count += 1
                if gx0 >= x0 and gx1 < x1 and gy0 >= y0 and gy1 < y1:
                    state[g] = 1
                else:
                    state[g] = 2
                    reach[g] = 1.0
        spread = np.empty(count, dtype=np.float32)
        for _ in range(steps):
            for t in range(count):
                g = touching[t]
                best = reach[g]
                for k in range(offsets[g], offsets[g + 1]):
                    v = reach[neighbours[k]] * affinity[k]
                    if v > best:
                        best = v
                spread[t] = best
            for t in range(count):
                reach[touching[t]] = spread[t]
        total = 0.0
        for t in range(count):
            g = touching[t]
            if state[g] == 1:
                total += np.float64(np.float32(1.0) - reach[g]) * magnitude[g]
        out[b] = total
    return out
