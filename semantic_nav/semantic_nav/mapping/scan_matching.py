"""2D scan matching for the pose graph: correlative search, then point-to-line ICP.

Written for the project on numpy/scipy (``scipy.spatial.cKDTree``) and the compiled
correlative search of :mod:`semantic_nav.mapping.correlative`:

1. **Correlative search** (Olson, ICRA 2009): the reference cloud keeps a likelihood grid
   ``exp(-d² / 2σ²)`` (σ = the search resolution) with max-pooled levels; a branch-and-bound
   search (Hess et al., ICRA 2016) finds the best pose of the window (x, y at the grid
   resolution, θ at ``angle_step``) by mean likelihood under the transformed query points,
   exactly as an exhaustive search would. The best pose seeds ICP; when the gates ask for a
   score margin, the best score among poses *distinct* from it (more than
   ``DISTINCT_CELLS`` cells or ``DISTINCT_STEPS`` angle steps away) measures ambiguity (a
   featureless corridor has a ridge).
2. **Point-to-line ICP** (Censi, ICRA 2008, in its Gauss-Newton form): reference normals from
   the principal axes of each point's neighbours; correspondences within
   ``icp_max_distance``; Huber-weighted residuals.
3. **Gates**: enough points, inlier fraction (query points within ``inlier_distance`` of the
   reference after ICP), inlier RMS, a non-degenerate solution (the weakest direction of the
   ICP Hessian not below ``degeneracy_ratio`` of the strongest) and, for loop closures, the
   correlative score margin. A rejected match says which gate failed.

Poses are [x, y, θ] of the query frame in the reference frame.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numba import njit
from scipy.spatial import cKDTree

from semantic_nav.mapping.correlative import (
    KERNEL_RADIUS,
    LikelihoodGrid,
    search,
    window_levels,
)
from semantic_nav.mapping.graph_files import compose


def thin_points(points: np.ndarray, spacing: float) -> np.ndarray:
    """Keep the first point of every ``spacing`` × ``spacing`` cell (order preserved)."""
    points = np.asarray(points, dtype=np.float64).reshape(-1, 2)
    if spacing <= 0 or len(points) == 0:
        return points
    cells = np.floor(points / spacing).astype(np.int64)
    cells -= cells.min(axis=0)
    # one int64 key per cell: np.unique on it is much faster than on rows (axis=0)
    keys = cells[:, 0] * (int(cells[:, 1].max()) + 1) + cells[:, 1]
    _, first = np.unique(keys, return_index=True)
    return points[np.sort(first)]


def _bounds(points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(lo (2,), hi (2,)) [m]: the bounding box of points (M, 2); zeros for none."""
    if len(points) == 0:
        return np.zeros(2), np.zeros(2)
    return points.min(axis=0), points.max(axis=0)


def transform(points: np.ndarray, pose) -> np.ndarray:
    """Points (N, 2) from a frame at ``pose`` [x, y, θ] into the parent frame."""
    c, s = math.cos(pose[2]), math.sin(pose[2])
    return np.column_stack((pose[0] + c * points[:, 0] - s * points[:, 1],
                            pose[1] + s * points[:, 0] + c * points[:, 1]))


class ReferenceCloud:
    """Reference points (thinned) and their normals, in the reference frame."""

    def __init__(self, points: np.ndarray, spacing: float):
        self.points = thin_points(points, spacing)
        self.normals, self.planarity = self._normals()
        self._grids: dict[float, LikelihoodGrid] = {}
        self._buckets: NeighbourBuckets | None = None
        # bounding box (2,), (2,) [m]: every match against this cloud asks for it (and its
        # neighbour buckets are laid out on it)
        self.lo, self.hi = _bounds(self.points)

    def __len__(self) -> int:
        return len(self.points)

    def _normals(self) -> tuple[np.ndarray, np.ndarray]:
        """(normals (n, 2), planarity (n,)) from the principal axes of each point's 6 nearest
        points (itself included; all n in a smaller cloud); zeros for fewer than 3 points."""
        n = len(self.points)
        if n < 3:
            return np.zeros((n, 2)), np.zeros(n)
        k = min(6, n)
        # the k-d tree serves only this query (ICP's neighbours come from the buckets), so
        # it is not kept with the cloud
        _, idx = cKDTree(self.points).query(self.points, k=k)
        nb = self.points[idx]                                   # (n, k, 2)
        centred = nb - nb.mean(axis=1, keepdims=True)
        a = np.einsum('nk,nk->n', centred[:, :, 0], centred[:, :, 0]) / k
        b = np.einsum('nk,nk->n', centred[:, :, 0], centred[:, :, 1]) / k
        c = np.einsum('nk,nk->n', centred[:, :, 1], centred[:, :, 1]) / k
        # closed-form eigen-decomposition of the 2 × 2 covariances [[a, b], [b, c]]
        mean, radius = 0.5 * (a + c), np.hypot(0.5 * (a - c), b)
        small, large = mean - radius, mean + radius
        # eigenvector of the small eigenvalue: the normal (any sign: ICP is sign-free)
        angle = 0.5 * np.arctan2(2.0 * b, a - c) + 0.5 * np.pi
        normals = np.column_stack((np.cos(angle), np.sin(angle)))
        planarity = 1.0 - np.maximum(small, 0.0) / np.maximum(large, 1e-12)
        return normals, planarity

    def likelihood_grid(self, resolution: float, levels: int = 0) -> LikelihoodGrid:
        """The reference's likelihood grid at ``resolution`` [m/cell] with at least
        ``levels`` pooled levels, built once and kept (every search against this cloud at
        that resolution reuses it)."""
        if resolution not in self._grids:
            self._grids = {resolution: LikelihoodGrid(self.points, resolution, levels)}
        return self._grids[resolution]

    def buckets(self, radius: float) -> NeighbourBuckets:
        """The points bucketed for nearest-neighbour queries within ``radius`` [m], built
        once (and again only for a larger radius)."""
        if self._buckets is None or self._buckets.cell < radius:
            self._buckets = NeighbourBuckets(self.points, radius, (self.lo, self.hi))
        return self._buckets


#: Most cells a :class:`NeighbourBuckets` allocates; a sparser, wider reference gets larger
#: cells (each query then tests more points, the answers stay the same).
MAX_BUCKET_CELLS = 1_000_000


class NeighbourBuckets:
    """Points (M, 2) sorted into square cells of side ``cell`` >= the query radius, so the
    nearest point within the radius lies in the query's cell or one of its 8 neighbours.

    The compiled ICP queries these instead of the k-d tree: a query is a few dozen distance
    tests in a loop that stays in compiled code, where the tree costs a Python call per
    iteration. The answer is the same point (nearest, ties aside: thinned points are never
    duplicates).

    ``box`` is the points' bounding box (lo (2,), hi (2,)) [m] where the caller keeps it
    (:class:`ReferenceCloud` does); without it the buckets compute it.
    """

    def __init__(self, points: np.ndarray, radius: float,
                 box: tuple[np.ndarray, np.ndarray] | None = None):
        points = np.ascontiguousarray(points, dtype=np.float64).reshape(-1, 2)
        lo, hi = _bounds(points) if box is None else box
        span = hi - lo
        cell = max(float(radius), 1e-9)
        # a wide, sparse reference: coarser cells rather than a huge, empty index
        cell = max(cell, math.sqrt(float((span[0] + cell) * (span[1] + cell))
                                   / MAX_BUCKET_CELLS))
        self.cell = cell
        self.origin = lo
        self.shape = (int(span[0] // cell) + 1, int(span[1] // cell) + 1)
        self.starts, self.order = _bucket(points, lo[0], lo[1], cell, *self.shape)
        self.points = points

    @property
    def kernel_args(self) -> tuple:
        """The buckets as the compiled queries (:func:`_nearest`, :func:`_icp`) take them:
        (points, starts, order, x0, y0, cell, nx, ny)."""
        return (self.points, self.starts, self.order, float(self.origin[0]),
                float(self.origin[1]), self.cell, self.shape[0], self.shape[1])


@dataclass(frozen=True)
class MatchResult:
    """Outcome of one match. ``pose`` is meaningful even when rejected (for diagnostics)."""

    accepted: bool
    pose: np.ndarray
    inlier_fraction: float = 0.0
    rmse: float = math.inf
    score: float = 0.0
    score_margin: float = 0.0
    hessian: np.ndarray | None = None
    """(3, 3) ICP Hessian over (x [m], y [m], θ [rad]) in the reference frame (None before
    ICP ran or if it is not finite): which directions the scans constrain."""
    reason: str = ''
    kind: str = ''
    """Short name of the gate that refused it (diagnostics key): ``too_few_points``,
    ``not_finite``, ``out_of_reach``, ``search_area``, ``inlier_fraction``, ``rmse``,
    ``degenerate`` or ``ambiguous``; '' if accepted."""


def translation_weakness(hessian: np.ndarray | None) -> float:
    """Smallest / largest eigenvalue of the translation block of an ICP Hessian (3, 3) over
    (x, y, θ): 0 (degenerate) for none, a non-finite one or a zero block."""
    if hessian is None or not np.all(np.isfinite(hessian)):
        return 0.0
    w = np.linalg.eigvalsh(hessian[:2, :2])
    return float(w[0] / w[1]) if w[1] > 0 else 0.0


#: Largest likelihood grid a search may build (5000 × 5000 cells, ~0.1 GB as float32 before
#: its pooled levels); a reference needing more is refused, not tried.
MAX_FIELD_CELLS = 25_000_000
#: Poses count as distinct from the best one (for the ambiguity margin) beyond this many
#: cells or angle steps from it.
DISTINCT_CELLS = 10.0
DISTINCT_STEPS = 2


def _out_of_reach(query: np.ndarray, reference: ReferenceCloud, centre: np.ndarray,
                  window: tuple[float, float, float], margin: float) -> bool:
    """True if no query point can come within ``margin`` of the reference anywhere in the
    window (a guess far from the reference: no search can succeed, so none is built)."""
    reach = float(np.max(np.hypot(query[:, 0], query[:, 1]))) if len(query) else 0.0
    lo, hi = reference.lo, reference.hi
    gap_x = max(lo[0] - (centre[0] + window[0] + reach), (centre[0] - window[0] - reach) - hi[0])
    gap_y = max(lo[1] - (centre[1] + window[1] + reach), (centre[1] - window[1] - reach) - hi[1])
    return max(gap_x, gap_y) > margin


def _grid_cells(reference: ReferenceCloud, resolution: float) -> float:
    span = reference.hi - reference.lo
    pad = 2 * (KERNEL_RADIUS + 2)
    return (span[0] / resolution + pad) * (span[1] / resolution + pad)


@njit(cache=True, nogil=True, boundscheck=False)
def _normal_equations(moved, dist, idx, points, normals, planarity, px, py, huber):
    """(Hessian (3, 3), gradient (3,), correspondences) of the Huber- and planarity-weighted
    point-to-line residuals n·(p - r) of the moved query points (N, 2) whose neighbour
    ``idx`` lies within the query's distance bound (finite ``dist``); pose (px, py)."""
    hessian = np.zeros((3, 3))
    gradient = np.zeros(3)
    count = 0
    jac = np.empty(3)
    for k in range(moved.shape[0]):
        if not math.isfinite(dist[k]):
            continue
        count += 1
        q = idx[k]
        nx, ny = normals[q, 0], normals[q, 1]
        x, y = moved[k, 0], moved[k, 1]
        residual = nx * (x - points[q, 0]) + ny * (y - points[q, 1])
        jac[0], jac[1] = nx, ny
        jac[2] = nx * -(y - py) + ny * (x - px)
        a = abs(residual)
        weight = (1.0 if a <= huber else huber / max(a, 1e-12)) * planarity[q]
        for i in range(3):
            gradient[i] += weight * jac[i] * residual
            for j in range(3):
                hessian[i, j] += weight * jac[i] * jac[j]
    return hessian, gradient, count


@njit(cache=True, nogil=True, boundscheck=False)
def _bucket(points, x0, y0, cell, nx, ny):
    """(starts (nx·ny + 1,), order (M,)): the points of cell k (x index · ny + y index) are
    ``order[starts[k]:starts[k + 1]]``."""
    counts = np.zeros(nx * ny + 1, dtype=np.int64)
    keys = np.empty(points.shape[0], dtype=np.int64)
    for k in range(points.shape[0]):
        i = min(int((points[k, 0] - x0) // cell), nx - 1)
        j = min(int((points[k, 1] - y0) // cell), ny - 1)
        keys[k] = i * ny + j
        counts[keys[k] + 1] += 1
    starts = np.cumsum(counts)
    order = np.empty(points.shape[0], dtype=np.int64)
    fill = starts[:-1].copy()
    for k in range(points.shape[0]):
        order[fill[keys[k]]] = k
        fill[keys[k]] += 1
    return starts, order


@njit(cache=True, nogil=True, boundscheck=False)
def _nearest(moved, points, starts, order, x0, y0, cell, nx, ny, bound, dist, idx):
    """Nearest reference point of each moved query point (N, 2) within ``bound`` [m]
    (<= ``cell``; strictly nearer, as the k-d tree's bound): its distance into ``dist``
    (inf if none) and its index into ``idx`` (M, the k-d tree's "none", if none)."""
    bound2 = bound * bound
    for k in range(moved.shape[0]):
        x, y = moved[k, 0], moved[k, 1]
        best, found = math.inf, -1
        fi = (x - x0) // cell
        fj = (y - y0) // cell
        if math.isfinite(fi) and math.isfinite(fj) and -2.0 < fi < nx + 1.0 and \
                -2.0 < fj < ny + 1.0:
            ci, cj = int(fi), int(fj)
            for i in range(max(ci - 1, 0), min(ci + 2, nx)):
                for j in range(max(cj - 1, 0), min(cj + 2, ny)):
                    c = i * ny + j
                    for m in range(starts[c], starts[c + 1]):
                        q = order[m]
                        dx, dy = x - points[q, 0], y - points[q, 1]
                        d2 = dx * dx + dy * dy
                        if d2 < bound2 and d2 < best:
                            best, found = d2, q
        dist[k] = math.sqrt(best) if found >= 0 else math.inf
        idx[k] = found if found >= 0 else points.shape[0]


@njit(cache=True, nogil=True, boundscheck=False)
def _transform_into(points, px, py, theta, out):
    c, s = math.cos(theta), math.sin(theta)
    for k in range(points.shape[0]):
        out[k, 0] = px + c * points[k, 0] - s * points[k, 1]
        out[k, 1] = py + s * points[k, 0] + c * points[k, 1]


@njit(cache=True, nogil=True, boundscheck=False)
def _icp(query, normals, planarity, points, starts, order, x0, y0, cell, nx, ny, initial,
         iterations, max_distance, huber, tol_xy, tol_theta):
    """The ICP loop of :func:`icp`, compiled whole: (pose (3,), Hessian (3, 3)); the buckets'
    arguments (``points`` .. ``ny``) in the order of :attr:`NeighbourBuckets.kernel_args`."""
    pose = initial.copy()
    hessian = np.zeros((3, 3))
    n = query.shape[0]
    moved = np.empty((n, 2))
    dist = np.empty(n)
    idx = np.empty(n, dtype=np.int64)
    damping = 1e-9 * np.eye(3)
    for _ in range(iterations):
        _transform_into(query, pose[0], pose[1], pose[2], moved)
        _nearest(moved, points, starts, order, x0, y0, cell, nx, ny, max_distance, dist, idx)
        h, gradient, count = _normal_equations(moved, dist, idx, points, normals, planarity,
                                               pose[0], pose[1], huber)
        if count < 3:
            break
        hessian = h
        try:
            # LAPACK's gesv, as numpy's solve: the same bits as the uncompiled loop had
            step = -np.linalg.solve(hessian + damping, gradient)
        except Exception:  # an exactly singular system: keep the pose reached
            break
        pose += step
        if abs(step[0]) < tol_xy and abs(step[1]) < tol_xy and abs(step[2]) < tol_theta:
            break
    return pose, hessian


def icp(query: np.ndarray, reference: ReferenceCloud, initial: np.ndarray, iterations: int,
        max_distance: float, huber: float = 0.05,
        tolerance: tuple[float, float] = (1e-5, 1e-6)) -> tuple[np.ndarray, np.ndarray]:
    """Point-to-line ICP from ``initial``, until a step is below ``tolerance`` ([m], [rad]);
    returns (pose, Hessian (3, 3) of the weighted residuals over (x [m], y [m], θ [rad]) in
    the reference frame, at the last linearisation).

    Correspondences: each moved query point (N, 2) with its nearest reference point within
    ``max_distance`` [m] (:class:`NeighbourBuckets`); the loop runs compiled, one call per
    match."""
    pose, hessian = _icp(np.ascontiguousarray(query, dtype=np.float64), reference.normals,
                         reference.planarity, *reference.buckets(max_distance).kernel_args,
                         np.asarray(initial, dtype=np.float64), int(iterations),
                         float(max_distance), float(huber), float(tolerance[0]),
                         float(tolerance[1]))
    pose[2] = (pose[2] + math.pi) % (2 * math.pi) - math.pi
    return pose, hessian


def nearest_distances(points: np.ndarray, reference: ReferenceCloud, pose,
                      bound: float) -> np.ndarray:
    """Distance [m] (N,) from each of ``points`` (N, 2), moved by ``pose``, to its nearest
    reference point, inf where none lies within ``bound`` [m]."""
    query = np.ascontiguousarray(points, dtype=np.float64)
    moved = np.empty_like(query)
    _transform_into(query, float(pose[0]), float(pose[1]), float(pose[2]), moved)
    dist = np.empty(len(query))
    idx = np.empty(len(query), dtype=np.int64)
    _nearest(moved, *reference.buckets(bound).kernel_args, float(bound), dist, idx)
    return dist


@dataclass(frozen=True)
class MatchGates:
    min_points: int
    inlier_distance: float
    min_inlier_fraction: float
    max_rmse: float
    degeneracy_ratio: float
    min_score_margin: float = 0.0


def _refused(kind: str, guess: np.ndarray | None, reason: str, **result) -> MatchResult:
    if guess is not None:
        result['pose'] = guess
    return MatchResult(False, reason=reason, kind=kind, **result)


def match(query: np.ndarray, reference: ReferenceCloud, guess: np.ndarray,
          window: tuple[float, float, float], resolution: float, angle_step: float,
          icp_iterations: int, icp_max_distance: float, gates: MatchGates,
          icp_tolerance: tuple[float, float] = (1e-5, 1e-6)) -> MatchResult:
    """Correlative search in ``window`` around ``guess``, ICP (until a step is below
    ``icp_tolerance`` [m], [rad]), then the gates."""
    guess = np.asarray(guess, dtype=np.float64)
    if len(query) < gates.min_points or len(reference) < gates.min_points:
        return _refused('too_few_points', guess, f'too few points ({len(query)} query, '
                        f'{len(reference)} reference; need {gates.min_points})')
    if not np.all(np.isfinite(guess)):
        return _refused('not_finite', guess, f'guess {guess} is not finite')
    if _out_of_reach(query, reference, guess, window,
                     max(icp_max_distance, gates.inlier_distance)):
        # ICP would find no correspondence from any seed in the window: rejected as before,
        # without a likelihood field spanning the guess and the reference
        return _refused('out_of_reach', guess, 'the window around the guess does not reach '
                        'the reference')
    cells = _grid_cells(reference, resolution)
    if cells > MAX_FIELD_CELLS:
        return _refused('search_area', guess, f'search area {cells:.3g} cells exceeds '
                        f'{MAX_FIELD_CELLS}')
    # the grid is allocated once with the pooled levels this window needs
    grid = reference.likelihood_grid(resolution, window_levels(window, resolution))
    found = search(grid, query, guess, window, angle_step,
                   distinct=(DISTINCT_CELLS, DISTINCT_STEPS) if gates.min_score_margin > 0
                   else None, margin=gates.min_score_margin)
    seed, score = found.pose, found.score
    # NaN when no margin is asked for (sequential matching): nothing to gate on; a lower
    # bound (>= the gate's margin) when no distinct pose scored within it
    margin = math.nan if math.isnan(found.runner_up) else \
        (score - found.runner_up) / score if score > 0 else 0.0
    pose, hessian = icp(query, reference, seed, icp_iterations, icp_max_distance,
                        tolerance=icp_tolerance)
    # only distances within the inlier bound matter (the rest are outliers: inf)
    dist = nearest_distances(query, reference, pose, gates.inlier_distance * (1 + 1e-9))
    inliers = dist <= gates.inlier_distance
    fraction = float(np.mean(inliers))
    rmse = float(np.sqrt(np.mean(dist[inliers] ** 2))) if np.any(inliers) else math.inf
    finite = bool(np.all(np.isfinite(hessian)))
    weakest = translation_weakness(hessian)
    result = {'pose': pose, 'inlier_fraction': fraction, 'rmse': rmse, 'score': score,
              'score_margin': margin, 'hessian': hessian if finite else None}
    if fraction < gates.min_inlier_fraction:
        return _refused('inlier_fraction', None, f'inlier fraction {fraction:.2f} < '
                        f'{gates.min_inlier_fraction:.2f}', **result)
    if rmse > gates.max_rmse:
        return _refused('rmse', None, f'inlier rms {rmse:.3f} m > {gates.max_rmse} m',
                        **result)
    if weakest < gates.degeneracy_ratio:
        return _refused('degenerate', None, f'degenerate (weakest direction {weakest:.3g} < '
                        f'{gates.degeneracy_ratio})', **result)
    if gates.min_score_margin > 0 and not found.runner_up_is_bound and \
            not margin >= gates.min_score_margin:
        return _refused('ambiguous', None, f'ambiguous (score margin {margin:.3f} < '
                        f'{gates.min_score_margin})', **result)
    return MatchResult(True, **result)


#: [m] standard deviation a degenerate match puts on the direction its scans do not
#: constrain (a corridor's axis): so large (information 1e-4 against 400 for 0.05 m) that the
#: odometry alone decides along it, yet finite, so the information stays positive definite.
UNCONSTRAINED_SIGMA = 100.0


def constrained_information(result: MatchResult, sigma, length: float,
                            degeneracy_ratio: float) -> np.ndarray | None:
    """(3, 3) information of a between factor carrying what a degenerate match does
    measure, or None if that is degenerate too.

    A match refused by the degeneracy gate (a corridor: the ICP Hessian's translation block
    has one eigenvalue below ``degeneracy_ratio`` of the other) still pins the heading and
    the offset across the corridor, usually well: on the drifted ACES log such refused
    sequential matches had heading errors of 0.0-0.8° where the odometry's were 1.2° (seen
    while investigating, with throwaway scripts).
    Keeping only those directions: the strong translation axis of the Hessian with
    ``sigma`` (3,) [m, m, rad] (its value along that axis), the heading with ``sigma[2]``,
    the weak axis with :data:`UNCONSTRAINED_SIGMA` (the odometry decides there, so the
    estimate cannot jump along the corridor). None unless the Hessian restricted to (strong
    axis, heading) is itself not degenerate by the same ratio, with the heading scaled by
    ``length`` [m], the rms range of the query points (a heading error δθ moves them by
    about ``length`` · δθ); and None without a Hessian (ICP did not run).

    ``result.hessian`` (3, 3) is over (x, y, θ) in the reference frame; the information is
    returned in the error coordinates of GTSAM's ``BetweenFactorPose2``: translation in the
    frame of the measured (query) pose, the reference axes rotated by -θ of ``result.pose``.
    """
    h = result.hessian
    if h is None or not np.all(np.isfinite(h)) or length <= 0:
        return None
    values, vectors = np.linalg.eigh(h[:2, :2])
    if not values[1] > 0:
        return None
    weak, strong = vectors[:, 0], vectors[:, 1]
    basis = np.zeros((3, 2))
    basis[:2, 0] = strong
    basis[2, 1] = 1.0 / length
    kept = np.linalg.eigvalsh(basis.T @ h @ basis)
    if not kept[1] > 0 or kept[0] / kept[1] < degeneracy_ratio:
        return None
    s = np.asarray(sigma, dtype=np.float64)
    info = np.zeros((3, 3))
    info[:2, :2] = (np.outer(strong, strong) * float(strong @ (strong / s[:2] ** 2))
                    + np.outer(weak, weak) / UNCONSTRAINED_SIGMA ** 2)
    info[2, 2] = 1.0 / s[2] ** 2
    # the factor's translation error is in the measured pose's frame: e_ref = R(θ) e_err
    c, sn = math.cos(result.pose[2]), math.sin(result.pose[2])
    rot = np.array([[c, -sn, 0.0], [sn, c, 0.0], [0.0, 0.0, 1.0]])
    return rot.T @ info @ rot


def points_length(points: np.ndarray) -> float:
    """RMS distance [m] of points (N, 2) from their frame's origin (0 for none)."""
    return float(np.sqrt(np.mean(np.sum(points ** 2, axis=1)))) if len(points) else 0.0


def submap_points(clouds: list[np.ndarray], poses: np.ndarray, frame: np.ndarray) -> np.ndarray:
    """Points of several keyframes (each (Ni, 2) in its own frame, with map poses (K, 3))
    expressed in the frame of the map pose ``frame``."""
    if not clouds:
        return np.zeros((0, 2))
    inv = np.array([-frame[0] * math.cos(frame[2]) - frame[1] * math.sin(frame[2]),
                    frame[0] * math.sin(frame[2]) - frame[1] * math.cos(frame[2]), -frame[2]])
    out = [transform(c, compose(inv, p)) for c, p in zip(clouds, poses) if len(c)]
    return np.concatenate(out) if out else np.zeros((0, 2))


def free_space_violation(angles: np.ndarray, lengths: np.ndarray, points: np.ndarray,
                         margin: float = 0.3, min_range: float = 0.3) -> tuple[float, int]:
    """(fraction, count) of reference ``points`` (M, 2), given in the query sensor's frame,
    that the query scan saw *through*: along the nearest beam the query measured (or, without
    a return, cleared) farther than the point plus ``margin``.

    At a correct alignment only moved objects and glass do that; at an aliased one (a
    corridor matched one door further) many reference points fall into space the query
    scan saw free. ``angles`` (N,) ascending beam angles [rad], ``lengths`` signed as in
    :func:`semantic_nav.mapping.scan.beam_lengths`.
    """
    if len(points) == 0 or len(angles) < 2:
        return 0.0, 0
    rho = np.hypot(points[:, 0], points[:, 1])
    phi = np.arctan2(points[:, 1], points[:, 0])
    step = float(np.median(np.diff(angles)))
    span = angles[-1] - angles[0] + step
    rel = (phi - angles[0]) % (2 * math.pi)
    index = np.rint(rel / step).astype(np.int64)
    full_turn = span >= 2 * math.pi - 1e-6
    index = index % len(angles) if full_turn else index
    inside = (index >= 0) & (index < len(angles)) & (rho >= min_range)
    if not full_turn:
        inside &= rel <= span
    if not np.any(inside):
        return 0.0, 0
    seen = np.abs(lengths[index[inside]]).astype(np.float64)
    valid = seen > 0
    violated = valid & (seen > rho[inside] + margin)
    considered = int(np.count_nonzero(valid))
    return (float(np.count_nonzero(violated)) / considered if considered else 0.0), considered
