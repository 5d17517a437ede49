"""Correlative scan matching on a kept likelihood grid: exhaustive or branch-and-bound.

The match target is a :class:`LikelihoodGrid` built once per reference cloud (the matcher
keeps it with the cloud, so every search against that cloud reuses it): the likelihood
``exp(-d² / 2σ²)`` of each cell, ``d`` the distance [cells] to the nearest reference cell
centre and σ one cell (Olson, ICRA 2009), splatted point by point within ``KERNEL_RADIUS``
cells — O(points), where a Euclidean distance transform of the whole search area cost
O(area) per match — and a stack of max-pooled copies: level ``l`` holds at (r, c) the maximum
of level 0 over the cells [r, r + 2^l) × [c, c + 2^l) (Cartographer's precomputation grids,
Hess et al., ICRA 2016).

A pose of the search window is a rotation ``thetas[t]`` and an integer cell offset (i, j) of
the rotated query (poses [x, y, θ] of the query frame in the grid's frame: x = cx + i·res,
y = cy + j·res); its score is the mean likelihood under the query points. The exhaustive
search scores every pose; the branch-and-bound search scores blocks of 2^l × 2^l offsets at
level l (the pooled value bounds every pose of the block from above), expands the most
promising block first and prunes blocks that cannot beat the best pose found. It returns the
same best score as the exhaustive search over the same discretisation with a fraction of
the evaluations (``test/test_scan_branch_and_bound.py``, ``bench/mapping.py``).

Kernels take float32 grids, int64 cells and float64 scalars only, so the signatures numba
caches are the ones every caller uses.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numba import njit

#: Likelihood kernel radius [cells]: beyond it exp(-d²/2) < 4e-6 and is taken as 0.
KERNEL_RADIUS = 5
#: Most pooled levels a grid keeps (blocks of up to 2^7 = 128 cells a side).
MAX_LEVELS = 7


@njit(cache=True, nogil=True, boundscheck=False)
def _splat(field, rows, cols, stencil):
    """Max the ``stencil`` (2R+1, 2R+1) into ``field`` (H, W) around every (row, col)."""
    h, w = field.shape
    radius = stencil.shape[0] // 2
    for p in range(rows.shape[0]):
        r0 = rows[p]
        c0 = cols[p]
        for dr in range(-radius, radius + 1):
            r = r0 + dr
            if r < 0 or r >= h:
                continue
            for dc in range(-radius, radius + 1):
                c = c0 + dc
                if c < 0 or c >= w:
                    continue
                v = stencil[dr + radius, dc + radius]
                if v > field[r, c]:
                    field[r, c] = v


@njit(cache=True, nogil=True, boundscheck=False)
def _pool(finer, coarser, half):
    """coarser[r, c] = max of finer over {r, r + half} × {c, c + half} (0 outside)."""
    h, w = finer.shape
    for r in range(h):
        r2 = r + half
        for c in range(w):
            c2 = c + half
            v = finer[r, c]
            if c2 < w and finer[r, c2] > v:
                v = finer[r, c2]
            if r2 < h:
                if finer[r2, c] > v:
                    v = finer[r2, c]
                if c2 < w and finer[r2, c2] > v:
                    v = finer[r2, c2]
            coarser[r, c] = v


@njit(cache=True, nogil=True, inline='always')
def _block_value(grid, size, r, c):
    """Upper bound of ``grid``'s level-0 values over [r, r+size) × [c, c+size); exact for
    size 1. A block starting before the grid is bounded by the block at the edge (a
    superset of its part inside)."""
    h, w = grid.shape
    if r >= h or c >= w or r + size <= 0 or c + size <= 0:
        return 0.0
    return grid[max(r, 0), max(c, 0)]


@njit(cache=True, nogil=True, boundscheck=False)
def _block_score(grid, size, rows, cols, t, dj, di):
    total = 0.0
    for p in range(rows.shape[1]):
        total += _block_value(grid, size, rows[t, p] + dj, cols[t, p] + di)
    return total


@njit(cache=True, nogil=True, boundscheck=False)
def _exhaustive(grid, rows, cols, half_x, half_y, floor_total, ex):
    """(best total, t, j, i, evaluations) over every pose outside the exclusion ``ex`` (see
    :func:`_excluded`) whose total exceeds ``floor_total`` (total -1 if none); the first best
    in (t, j, i) order."""
    best = floor_total
    bt = bj = bi = 0
    found = False
    evaluations = 0
    for t in range(rows.shape[0]):
        for j in range(-half_y, half_y + 1):
            for i in range(-half_x, half_x + 1):
                if _excluded(t, j, i, 1, half_x, half_y, ex):
                    continue
                total = _block_score(grid, 1, rows, cols, t, j, i)
                evaluations += 1
                if total > best:
                    best = total
                    bt, bj, bi = t, j, i
                    found = True
    if not found:
        return -1.0, 0, 0, 0, evaluations
    return best, bt, bj, bi, evaluations


@njit(cache=True, nogil=True, inline='always')
def _excluded(t, j, i, size, half_x, half_y, ex):
    """Whether every pose of the block lies in the exclusion ``ex`` = (t, j, i, radius²
    [cells²], angle steps; steps < 0: none): |Δt| <= steps and the offset within the disc
    (all four corners inside, the disc being convex)."""
    if ex[4] < 0 or abs(t - ex[0]) > ex[4]:
        return False
    j1 = min(j + size - 1, half_y)
    i1 = min(i + size - 1, half_x)
    for jj in (j, j1):
        for ii in (i, i1):
            if (jj - ex[1]) ** 2 + (ii - ex[2]) ** 2 > ex[3]:
                return False
    return True


@njit(cache=True, nogil=True, boundscheck=False)
def _branch_and_bound(stack, levels, rows, cols, half_x, half_y, floor_total, ex):
    """(best total, t, j, i, evaluations): the best pose whose total exceeds
    ``floor_total`` outside the exclusion ``ex`` (total -1 if none), depth first, best
    child first, over the pooled ``stack`` (L+1, H, W) from level ``levels`` down."""
    n_t = rows.shape[0]
    top = 1 << levels
    nx = (2 * half_x) // top + 1
    ny = (2 * half_y) // top + 1
    n0 = n_t * nx * ny
    cap = n0 + 4 * (levels + 2)
    s_t = np.empty(cap, np.int64)
    s_l = np.empty(cap, np.int64)
    s_j = np.empty(cap, np.int64)
    s_i = np.empty(cap, np.int64)
    s_v = np.empty(cap, np.float64)
    evaluations = 0
    first = np.empty(n0, np.float64)
    ft = np.empty(n0, np.int64)
    fj = np.empty(n0, np.int64)
    fi = np.empty(n0, np.int64)
    k = 0
    for t in range(n_t):
        for a in range(ny):
            j = -half_y + a * top
            for b in range(nx):
                i = -half_x + b * top
                first[k] = _block_score(stack[levels], top, rows, cols, t, j, i)
                ft[k], fj[k], fi[k] = t, j, i
                evaluations += 1
                k += 1
    order = np.argsort(first, kind='mergesort')   # ascending: the best ends on top
    n = 0
    for q in range(n0):
        o = order[q]
        s_t[n], s_l[n], s_j[n], s_i[n], s_v[n] = ft[o], levels, fj[o], fi[o], first[o]
        n += 1
    best = floor_total
    bt = bj = bi = -1
    cv = np.empty(4, np.float64)
    cj = np.empty(4, np.int64)
    ci = np.empty(4, np.int64)
    while n > 0:
        n -= 1
        t, lev, j, i, v = s_t[n], s_l[n], s_j[n], s_i[n], s_v[n]
        if v <= best:
            continue
        if _excluded(t, j, i, 1 << lev, half_x, half_y, ex):
            continue
        if lev == 0:
            best = v
            bt, bj, bi = t, j, i
            continue
        half = 1 << (lev - 1)
        m = 0
        for jj in (j, j + half):
            if jj > half_y:
                continue
            for ii in (i, i + half):
                if ii > half_x:
                    continue
                score = _block_score(stack[lev - 1], half, rows, cols, t, jj, ii)
                evaluations += 1
                if score <= best:
                    continue
                # insertion sort, ascending, so the best child is popped first
                p = m
                while p > 0 and cv[p - 1] > score:
                    cv[p], cj[p], ci[p] = cv[p - 1], cj[p - 1], ci[p - 1]
                    p -= 1
                cv[p], cj[p], ci[p] = score, jj, ii
                m += 1
        for p in range(m):
            s_t[n], s_l[n], s_j[n], s_i[n], s_v[n] = t, lev - 1, cj[p], ci[p], cv[p]
            n += 1
    if bt < 0:
        return -1.0, 0, 0, 0, evaluations
    return best, bt, bj, bi, evaluations


class LikelihoodGrid:
    """The likelihood field of reference points (N, 2) [m] (in their own frame) at
    ``resolution`` [m/cell], covering their bounding box plus the kernel radius, with
    ``levels`` max-pooled levels (more are added on demand; see the module docstring). All
    levels live in one (L+1, H, W) float32 array, allocated once for the levels asked for."""

    def __init__(self, points: np.ndarray, resolution: float, levels: int = 0):
        points = np.asarray(points, dtype=np.float64).reshape(-1, 2)
        self.resolution = float(resolution)
        pad = (KERNEL_RADIUS + 1) * self.resolution
        lo = points.min(axis=0) if len(points) else np.zeros(2)
        hi = points.max(axis=0) if len(points) else np.zeros(2)
        self.x0, self.y0 = float(lo[0] - pad), float(lo[1] - pad)
        w = int(math.ceil((hi[0] + pad - self.x0) / self.resolution)) + 1
        h = int(math.ceil((hi[1] + pad - self.y0) / self.resolution)) + 1
        self.shape = (h, w)
        self._stack = np.zeros((int(levels) + 1, h, w), np.float32)
        if len(points):
            cols = np.floor((points[:, 0] - self.x0) / self.resolution).astype(np.int64)
            rows = np.floor((points[:, 1] - self.y0) / self.resolution).astype(np.int64)
            _splat(self._stack[0], rows, cols, _stencil(KERNEL_RADIUS))
        self._pool_from(1)

    def _pool_from(self, first: int) -> None:
        for level in range(first, len(self._stack)):
            _pool(self._stack[level - 1], self._stack[level], 1 << (level - 1))

    @property
    def field(self) -> np.ndarray:
        """(H, W) float32 likelihoods; row = y, column = x from (x0, y0)."""
        return self._stack[0]

    @property
    def nbytes(self) -> int:
        return self._stack.nbytes

    def stack(self, levels: int) -> np.ndarray:
        """(≥ levels+1, H, W) float32: level 0 and at least ``levels`` pooled levels."""
        if len(self._stack) <= levels:
            have = len(self._stack)
            grown = np.empty((levels + 1,) + self.shape, np.float32)
            grown[:have] = self._stack
            self._stack = grown
            self._pool_from(have)
        return self._stack

    def query_cells(self, query: np.ndarray, cx: float, cy: float, thetas: np.ndarray
                    ) -> tuple[np.ndarray, np.ndarray]:
        """(rows (T, N), cols (T, N)) int64: the cell of each query point (N, 2) at each
        rotation, translated to (cx, cy) [m]."""
        query = np.ascontiguousarray(query, dtype=np.float64)
        n_t, n = len(thetas), len(query)
        rows, cols = np.empty((n_t, n), np.int64), np.empty((n_t, n), np.int64)
        _query_cells(query, float(cx), float(cy), np.asarray(thetas, np.float64), self.x0,
                     self.y0, self.resolution, rows, cols)
        return rows, cols


@njit(cache=True, nogil=True, boundscheck=False)
def _query_cells(query, cx, cy, thetas, x0, y0, res, rows, cols):
    for t in range(thetas.shape[0]):
        c = math.cos(thetas[t])
        s = math.sin(thetas[t])
        for p in range(query.shape[0]):
            qx, qy = query[p, 0], query[p, 1]
            cols[t, p] = int(math.floor((cx + c * qx - s * qy - x0) / res))
            rows[t, p] = int(math.floor((cy + s * qx + c * qy - y0) / res))


_STENCILS: dict[int, np.ndarray] = {}


def _stencil(radius: int) -> np.ndarray:
    if radius not in _STENCILS:
        d = np.arange(-radius, radius + 1, dtype=np.float64)
        d2 = d[:, None] ** 2 + d[None, :] ** 2
        # the float32 of exp(-d²/2): what the distance-transform field held within the radius
        _STENCILS[radius] = np.where(d2 <= radius * radius, np.exp(-0.5 * d2),
                                     0.0).astype(np.float32)
    return _STENCILS[radius]


@dataclass(frozen=True)
class SearchResult:
    """Best pose [x, y, θ] of a search, its score (mean likelihood in [0, 1]), the best score
    of the poses distinct from it (NaN if not asked for) and the poses or blocks scored."""

    pose: np.ndarray
    score: float
    runner_up: float
    evaluations: int
    runner_up_is_bound: bool = False
    """True when no distinct pose scored above the floor (1 - margin) × best: ``runner_up``
    is then that floor, an upper bound of the runner-up."""


def levels_for(half_x: int, half_y: int) -> int:
    """Pooled levels for a window of (2·half_x+1) × (2·half_y+1) offsets: the top blocks are
    about half the window a side (2 × 2 blocks per rotation)."""
    span = 2 * max(half_x, half_y) + 1
    return int(min(MAX_LEVELS, max(0, math.ceil(math.log2(span)) - 1)))


def window_offsets(window: tuple[float, ...], resolution: float) -> tuple[int, int]:
    """(half_x, half_y): the window's ±x, ±y [m] in whole cells of ``resolution`` [m]."""
    return (max(0, int(round(window[0] / resolution))),
            max(0, int(round(window[1] / resolution))))


def window_levels(window: tuple[float, ...], resolution: float) -> int:
    """Pooled levels :func:`search` uses for ``window`` (±x [m], ±y [m], ...) at
    ``resolution`` [m/cell] (what a :class:`LikelihoodGrid` must be built with)."""
    return levels_for(*window_offsets(window, resolution))


def search(grid: LikelihoodGrid, query: np.ndarray, centre: np.ndarray,
           window: tuple[float, float, float], angle_step: float, method: str = 'bnb',
           distinct: tuple[float, int] | None = None, margin: float = 1.0) -> SearchResult:
    """Best pose of ``query`` (N, 2) [m] within ``window`` (±x [m], ±y [m], ±θ [rad]) of
    ``centre`` [x, y, θ], at the grid's resolution and ``angle_step`` [rad].

    ``method``: ``'bnb'`` (branch and bound) or ``'exhaustive'``; both give the same best
    score. ``distinct`` = (radius [cells], angle steps): also find the best score among the
    poses farther than that from the best one (ambiguity: a corridor has a ridge), looking
    only above (1 - ``margin``) × the best score: below, it is reported as that floor (the
    runner-up is at most that, so the margin at least ``margin``), which prunes most of the
    second search when all a gate needs to know is whether the margin reaches ``margin``.
    """
    if method not in ('bnb', 'exhaustive'):
        raise ValueError(f'method {method!r}: expected bnb or exhaustive')
    res = grid.resolution
    half_t = max(0, int(round(window[2] / angle_step)))
    thetas = float(centre[2]) + angle_step * np.arange(-half_t, half_t + 1, dtype=np.float64)
    half_x, half_y = window_offsets(window, res)
    query = np.asarray(query, dtype=np.float64).reshape(-1, 2)
    n = max(len(query), 1)
    rows, cols = grid.query_cells(query, float(centre[0]), float(centre[1]), thetas)
    levels = levels_for(half_x, half_y)

    def best(floor_total, ex):
        if method == 'exhaustive':
            return _exhaustive(grid.field, rows, cols, half_x, half_y, floor_total, ex)
        return _branch_and_bound(grid.stack(levels), levels, rows, cols, half_x, half_y,
                                 floor_total, ex)

    total, t, j, i, evaluations = best(-1.0, np.array([0, 0, 0, 0, -1], np.int64))
    pose = np.array([centre[0] + i * res, centre[1] + j * res, thetas[t]])
    runner_up = math.nan
    if distinct is not None:
        radius, steps = distinct
        floor_total = (1.0 - margin) * total if 0.0 < margin < 1.0 else -1.0
        second, _, _, _, more = best(floor_total, np.array(
            [t, j, i, int(math.floor(radius * radius)), int(steps)], np.int64))
        evaluations += more
        bounded = second < 0 <= floor_total
        runner_up = max(floor_total if bounded else second, 0.0) / n
        return SearchResult(pose, max(total, 0.0) / n, runner_up, int(evaluations), bounded)
    return SearchResult(pose, max(total, 0.0) / n, runner_up, int(evaluations))
