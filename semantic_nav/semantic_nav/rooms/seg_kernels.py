"""Compiled loops of the room segmentation (numba): the seeded watershed flood, per-label
reductions.

The flood uses a hierarchical queue. scipy's ``watershed_ift`` breaks ties in an order that
lets one seed's front run along the equal-distance plateaus beside walls into the
neighbouring rooms; this flood is the classic one (Meyer): cells are taken level by level,
highest first, and first in, first out within a level, so on a plateau each seed's front
advances one cell per step.
"""

from __future__ import annotations

import numpy as np
from numba import njit


@njit(cache=True, nogil=True, boundscheck=False)
def _flood(level: np.ndarray, labels: np.ndarray, n_levels: int) -> None:
    h, w = level.shape
    n = h * w
    lev = level.ravel()
    lab = labels.ravel()
    nxt = np.full(n, -1, np.int64)
    head = np.full(n_levels, -1, np.int64)
    tail = np.full(n_levels, -1, np.int64)
    queued = np.zeros(n, np.bool_)
    for p in range(n):
        if lab[p] > 0:
            queued[p] = True
    for p in range(n):
        if lab[p] <= 0 or lev[p] < 0:
            continue
        # only seed cells on a front (next to a cell still to flood) need to be queued
        r = p // w
        c = p - r * w
        front = False
        for rr in range(max(r - 1, 0), min(r + 2, h)):
            for cc in range(max(c - 1, 0), min(c + 2, w)):
                q = rr * w + cc
                if not queued[q] and lev[q] >= 0:
                    front = True
        if front:
            q = lev[p]
            if tail[q] < 0:
                head[q] = p
            else:
                nxt[tail[q]] = p
            tail[q] = p
    cur = n_levels - 1
    while cur >= 0:
        p = head[cur]
        if p < 0:
            cur -= 1
            continue
        head[cur] = nxt[p]
        if head[cur] < 0:
            tail[cur] = -1
        r = p // w
        c = p - r * w
        for dr in range(-1, 2):
            rr = r + dr
            if rr < 0 or rr >= h:
                continue
            for dc in range(-1, 2):
                cc = c + dc
                if (dr == 0 and dc == 0) or cc < 0 or cc >= w:
                    continue
                q = rr * w + cc
                if queued[q] or lev[q] < 0:
                    continue
                queued[q] = True
                lab[q] = lab[p]
                ql = min(lev[q], cur)
                if tail[ql] < 0:
                    head[ql] = q
                else:
                    nxt[tail[ql]] = q
                tail[ql] = q


def flood(level: np.ndarray, seeds: np.ndarray) -> np.ndarray:
    """Grow ``seeds`` over the cells with ``level >= 0``, high levels first.

    Args:
        level: (H, W) int32 flooding level (higher is flooded earlier; < 0: never flooded).
        seeds: (H, W) int32 seed labels (0 = none).

    Returns:
        (H, W) int32 labels: every cell reachable from a seed through cells of level >= 0
        (8-connected) gets the label of the seed whose front reaches it first along the path
        of highest minimum level; others keep 0.
    """
    level = np.ascontiguousarray(level, dtype=np.int32)
    labels = np.ascontiguousarray(seeds, dtype=np.int32).copy()
    if level.size == 0:
        return labels
    n_levels = int(max(level.max(), 0)) + 1
    _flood(level, labels, n_levels)
    return labels


@njit(cache=True, nogil=True, boundscheck=False)
def _label_max(values: np.ndarray, labels: np.ndarray, n: int) -> np.ndarray:
    out = np.full(n, -np.inf)
    v = values.ravel()
    lab = labels.ravel()
    for p in range(lab.size):
        k = lab[p]
        if k > 0 and v[p] > out[k]:
            out[k] = v[p]
    return out


def label_max(values: np.ndarray, labels: np.ndarray, n: int) -> np.ndarray:
    """(n,) float64 largest ``values`` per label 1..n-1 of ``labels`` (-inf where a label has
    no cell; entry 0 is -inf): scipy's ``ndimage.maximum`` without its sort."""
    return _label_max(np.ascontiguousarray(values), np.ascontiguousarray(labels), int(n))


@njit(cache=True, nogil=True, boundscheck=False)
def _parents(child: np.ndarray, parent: np.ndarray, n_child: int) -> np.ndarray:
    out = np.zeros(n_child, np.int64)
    c = child.ravel()
    p = parent.ravel()
    for i in range(c.size):
        if c[i] > 0:
            out[c[i]] = p[i]
    return out


def parents(child: np.ndarray, parent: np.ndarray, n_child: int) -> np.ndarray:
    """(n_child,) label in ``parent`` of each label of ``child`` (nested partitions: every
    child label lies inside one parent label); entry 0 is 0."""
    return _parents(np.ascontiguousarray(child), np.ascontiguousarray(parent), int(n_child))


@njit(cache=True, nogil=True, boundscheck=False)
def _first_cells(labels: np.ndarray, n: int) -> np.ndarray:
    out = np.full(n, -1, np.int64)
    lab = labels.ravel()
    for p in range(lab.size):
        k = lab[p]
        if k > 0 and out[k] < 0:
            out[k] = p
    return out


def first_cells(labels: np.ndarray, n: int) -> np.ndarray:
    """(n,) flat index of the first cell (raster order) of each label 1..n-1, -1 if absent."""
    return _first_cells(np.ascontiguousarray(labels), int(n))


@njit(cache=True, nogil=True, boundscheck=False)
def _label_moments(labels: np.ndarray, n: int):
    count = np.zeros(n, np.int64)
    srow = np.zeros(n, np.float64)
    scol = np.zeros(n, np.float64)
    h, w = labels.shape
    for r in range(h):
        for c in range(w):
            k = labels[r, c]
            if k > 0:
                count[k] += 1
                srow[k] += r
                scol[k] += c
    return count, srow, scol


def label_moments(labels: np.ndarray, n: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(n,) cell count, sum of rows and sum of columns per label of ``labels`` (2-D)."""
    return _label_moments(np.ascontiguousarray(labels), int(n))


@njit(cache=True, nogil=True, boundscheck=False)
def _across(obstacle: np.ndarray, r: int, c: int, max_wall: int) -> int:
    """Thickness [cells] along the column of the obstacle through cell (r, c), or
    ``3 * max_wall`` if it reaches more than ``max_wall`` cells beyond row r on a side (a
    crossing wall, a block)."""
    h = obstacle.shape[0]
    up = 0
    while r - up - 1 >= 0 and obstacle[r - up - 1, c] and up <= max_wall:
        up += 1
    down = 0
    while r + down + 1 < h and obstacle[r + down + 1, c] and down <= max_wall:
        down += 1
    if up > max_wall or down > max_wall:
        return 3 * max_wall
    return up + down + 1


@njit(cache=True, nogil=True, boundscheck=False)
def _jamb_kind(obstacle: np.ndarray, r: int, c: int, step: int, jamb: int,
               max_wall: int) -> int:
    """What ends a free run at obstacle cell (r, c) (the run lies on the -step side):
    1 a straight wall's end in line with the run (obstacle goes on along the row for ``jamb``
    cells, thin across and not widening: not a pillar), 2 a wall crossing the row or turning
    there, 0 anything else."""
    w = obstacle.shape[1]
    tip = _across(obstacle, r, c, max_wall)
    if tip > 2 * max_wall:
        return 2
    along = 0
    cc = c
    while 0 <= cc < w and obstacle[r, cc] and along <= jamb:
        along += 1
        cc += step
    if along < jamb:
        return 0
    widen = max(2, max_wall // 2)      # a rounded, anti-aliased end; a pillar widens more
    for k in range(1, jamb):
        if _across(obstacle, r, c + step * k, max_wall) > tip + widen:
            return 0
    return 1


@njit(cache=True, nogil=True, boundscheck=False)
def _row_openings(obstacle: np.ndarray, min_gap: int, max_gap: int, jamb: int,
                  max_wall: int, out: np.ndarray) -> None:
    h, w = obstacle.shape
    for r in range(1, h - 1):
        c = 0
        while c < w:
            if obstacle[r, c]:
                c += 1
                continue
            c0 = c
            while c < w and not obstacle[r, c]:
                c += 1
            c1 = c - 1                     # free run c0..c1
            n = c1 - c0 + 1
            if c0 == 0 or c1 == w - 1 or n < min_gap or n > max_gap:
                continue
            left = _jamb_kind(obstacle, r, c0 - 1, -1, jamb, max_wall)
            right = _jamb_kind(obstacle, r, c1 + 1, 1, jamb, max_wall)
            # a wall's end on at least one side, a wall's end or a crossing wall on the other
            if left > 0 and right > 0 and (left == 1 or right == 1):
                for cc in range(c0, c1 + 1):
                    out[r, cc] = True


def wall_openings(obstacle: np.ndarray, min_gap: int, max_gap: int, jamb: int,
                  max_wall: int) -> np.ndarray:
    """(H, W) bool free cells of openings in thin straight walls along rows and columns.

    An opening is a run of ``min_gap``..``max_gap`` free cells along a row (column) between
    the end of a straight wall in line with it (at least ``jamb`` obstacle cells continue the
    row, at most ``max_wall`` cells thick across) and another such end or a wall crossing the
    row (at most ``max_wall`` thick along it).
    The runs of all rows (columns) of a wall's thickness are returned: closing them closes
    the doorway along the wall's line.
    """
    obstacle = np.ascontiguousarray(obstacle, dtype=np.bool_)
    out = np.zeros(obstacle.shape, np.bool_)
    _row_openings(obstacle, min_gap, max_gap, jamb, max_wall, out)
    out_t = np.zeros(obstacle.shape[::-1], np.bool_)
    _row_openings(np.ascontiguousarray(obstacle.T), min_gap, max_gap, jamb, max_wall, out_t)
    return out | out_t.T
