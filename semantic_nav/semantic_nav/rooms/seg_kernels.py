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
def _label_counts(labels: np.ndarray, n: int) -> np.ndarray:
    """(n,) cells per label 0..n-1 of ``labels`` (2-D, < n; negative entries skipped)."""
    count = np.zeros(n, np.int64)
    h, w = labels.shape
    for r in range(h):
        for c in range(w):
            k = labels[r, c]
            if k >= 0:
                count[k] += 1
    return count


def label_counts(labels: np.ndarray, n: int) -> np.ndarray:
    """(n,) cells per label 0..n-1 of ``labels`` (2-D, non-negative, < n): ``np.bincount``
    without its conversion to 64 bits."""
    return _label_counts(np.ascontiguousarray(labels), int(n))


@njit(cache=True, nogil=True, boundscheck=False)
def _label_moments(labels: np.ndarray, n: int):
    """(n,) cells, sums of rows and sums of columns per label 0..n-1 of ``labels`` (2-D,
    < n; negative entries skipped)."""
    count = np.zeros(n, np.int64)
    srow = np.zeros(n, np.float64)
    scol = np.zeros(n, np.float64)
    h, w = labels.shape
    for r in range(h):
        for c in range(w):
            k = labels[r, c]
            if k >= 0:
                count[k] += 1
                srow[k] += r
                scol[k] += c
    return count, srow, scol


def label_moments(labels: np.ndarray, n: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(n,) cell count, sum of rows and sum of columns per label of ``labels`` (2-D); label 0
    (and anything below) is background: its entries are 0."""
    count, srow, scol = _label_moments(np.ascontiguousarray(labels), int(n))
    # label 0 goes through the loop like any label and is zeroed here, so the loop's one test
    # (negative entries) does not branch between background and room cells
    count[:1] = 0
    srow[:1] = 0.0
    scol[:1] = 0.0
    return count, srow, scol


@njit(cache=True, nogil=True, boundscheck=False)
def _ob(obstacle: np.ndarray, r: int, c: int) -> bool:
    """Obstacle at (r, c); outside the grid counts as free (nothing known there)."""
    h, w = obstacle.shape
    return 0 <= r < h and 0 <= c < w and obstacle[r, c]


@njit(cache=True, nogil=True, boundscheck=False)
def _across(obstacle: np.ndarray, r: int, c: int, pr: int, pc: int, max_wall: int) -> int:
    """Thickness [steps of (pr, pc)] of the obstacle through cell (r, c), or
    ``3 * max_wall`` if it reaches more than ``max_wall`` steps beyond it on a side (a
    crossing wall, a block)."""
    up = 0
    while _ob(obstacle, r - (up + 1) * pr, c - (up + 1) * pc) and up <= max_wall:
        up += 1
    down = 0
    while _ob(obstacle, r + (down + 1) * pr, c + (down + 1) * pc) and down <= max_wall:
        down += 1
    if up > max_wall or down > max_wall:
        return 3 * max_wall
    return up + down + 1


@njit(cache=True, nogil=True, boundscheck=False)
def _jamb_kind(obstacle: np.ndarray, r: int, c: int, dr: int, dc: int, pr: int, pc: int,
               jamb: int, max_wall: int) -> int:
    """What ends a free run at obstacle cell (r, c), the run coming from the -(dr, dc) side:
    1 a straight wall's end in line with the run (obstacle goes on along (dr, dc) for
    ``jamb`` steps, thin across (pr, pc) and not widening: not a pillar), 2 a wall crossing
    the line or turning there, 0 anything else."""
    tip = _across(obstacle, r, c, pr, pc, max_wall)
    if tip > 2 * max_wall:
        return 2
    along = 0
    while _ob(obstacle, r + along * dr, c + along * dc) and along <= jamb:
        along += 1
    if along < jamb:
        return 0
    widen = max(2, max_wall // 2)      # a rounded, anti-aliased end; a pillar widens more
    for k in range(1, jamb):
        if _across(obstacle, r + k * dr, c + k * dc, pr, pc, max_wall) > tip + widen:
            return 0
    return 1


@njit(cache=True, nogil=True, boundscheck=False)
def _line_openings(obstacle: np.ndarray, r: int, c: int, dr: int, dc: int, pr: int, pc: int,
                   min_gap: int, max_gap: int, jamb: int, max_wall: int,
                   out: np.ndarray) -> None:
    """The openings on the line of cells from (r, c) along (dr, dc) to the grid's edge."""
    h, w = obstacle.shape
    while 0 <= r < h and 0 <= c < w:
        if obstacle[r, c]:
            r += dr
            c += dc
            continue
        r0, c0 = r, c
        n = 0
        while 0 <= r < h and 0 <= c < w and not obstacle[r, c]:
            r += dr
            c += dc
            n += 1
        if not (0 <= r < h and 0 <= c < w) or not _ob(obstacle, r0 - dr, c0 - dc):
            continue                       # the run reaches the grid's edge
        if n < min_gap or n > max_gap:
            continue
        before = _jamb_kind(obstacle, r0 - dr, c0 - dc, -dr, -dc, pr, pc, jamb, max_wall)
        after = _jamb_kind(obstacle, r, c, dr, dc, pr, pc, jamb, max_wall)
        # a wall's end on at least one side, a wall's end or a crossing wall on the other
        if before > 0 and after > 0 and (before == 1 or after == 1):
            for k in range(n):
                out[r0 + k * dr, c0 + k * dc] = True


@njit(cache=True, nogil=True, boundscheck=False)
def _openings(obstacle: np.ndarray, along_rows: bool, min_gap: int, max_gap: int, jamb: int,
              max_wall: int, out: np.ndarray) -> None:
    h, w = obstacle.shape
    if along_rows:
        for r in range(h):
            _line_openings(obstacle, r, 0, 0, 1, 1, 0, min_gap, max_gap, jamb, max_wall, out)
    else:
        for c in range(w):
            _line_openings(obstacle, 0, c, 1, 0, 0, 1, min_gap, max_gap, jamb, max_wall, out)


def wall_openings(obstacle: np.ndarray, min_gap: int, max_gap: int, jamb: int,
                  max_wall: int) -> np.ndarray:
    """(H, W) bool free cells of openings in thin straight walls along rows and columns.

    An opening is a run of ``min_gap``..``max_gap`` free cells along a row or a column
    between the end of a straight wall in line with it (at least ``jamb`` obstacle cells
    continue the line, at most ``max_wall`` cells thick across, not widening) and another
    such end or a wall crossing or turning there. The runs of all lines of a wall's thickness
    are returned: closing them closes the doorway along the wall's line. (Diagonal lines were
    tried: on the benchmark maps they cut more wrong than right.)
    """
    obstacle = np.ascontiguousarray(obstacle, dtype=np.bool_)
    out = np.zeros(obstacle.shape, np.bool_)
    _openings(obstacle, True, min_gap, max_gap, jamb, max_wall, out)
    _openings(obstacle, False, min_gap, max_gap, jamb, max_wall, out)
    return out

