"""The pose-graph back end on GTSAM: an online iSAM2 graph of keyframes, and batch optimisation
of g2o/TORO files.

Online (:class:`PoseGraph`): one ``Pose2`` per keyframe, key = keyframe index; odometry and
sequential scan matches as ``BetweenFactorPose2``; loop closures as ``BetweenFactorPose2`` with
a robust (Cauchy/Huber) noise model; absolute poses from a localizer as ``PriorFactorPose2``
(robust too). iSAM2 receives only the new factors and values of each step.

Ill-conditioned information (a near-singular covariance, a huge information entry such as
INTEL's edge 160 -> 161 with I11 = 2.7e12) makes the Cholesky factorisation GTSAM uses by
default report an indeterminate system, or a damped solver stall. It is handled in two places:

* every information matrix entering the online graph is checked; one that is not symmetric
  positive definite or whose condition number exceeds ``max_condition`` is conditioned (its
  largest eigenvalues lowered — never raised, so the graph is never made over-confident —
  and non-positive ones raised to a floor) and a warning names the factor;
* if iSAM2 still raises, the graph is rebuilt with QR factorisation (slower, but it works on
  the square-root information directly) from the stored factors, with a warning.

Batch (:func:`optimize_graph`): Gauss-Newton on the file's own information matrices; with an
ill-conditioned matrix present it warns and solves with multifrontal QR instead of Cholesky.
Iterations continue through a temporary cost increase (INTEL's first step overshoots) and the
best iterate is kept.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field

import gtsam
import numpy as np

from semantic_nav.geometry import Pose2D
from semantic_nav.mapping.config import PoseGraphConfig
from semantic_nav.mapping.graph_files import (
    GraphEdge,
    GraphPrior,
    PoseGraphData,
    chi2_g2o,
    edge_arrays,
    write_g2o,
)


class PoseGraphError(RuntimeError):
    """The pose graph cannot be optimised (even after the fallbacks)."""


def condition_information(information: np.ndarray, max_condition: float,
                          floor: float = 1e-9) -> tuple[np.ndarray, str | None]:
    """(information', problem) — the matrix unchanged and None if it is symmetric positive
    definite with condition number <= ``max_condition``, else a conditioned copy and a short
    description of what was wrong. Large eigenvalues are lowered to
    ``max_condition * smallest``; eigenvalues <= 0 are raised to ``floor * largest``."""
    info = np.asarray(information, dtype=np.float64)
    if info.shape != (3, 3) or not np.all(np.isfinite(info)):
        raise ValueError(f'information must be a finite 3x3 matrix, got {info!r}')
    sym = 0.5 * (info + info.T)
    asym = float(np.max(np.abs(info - info.T)))
    w, u = np.linalg.eigh(sym)
    top = float(w[-1])
    if top <= 0:
        raise ValueError(f'information has no positive eigenvalue: {w}')
    problems = []
    if asym > 1e-9 * top:
        problems.append(f'not symmetric (max |I - Iᵀ| = {asym:.3g})')
    low = float(w[0]) if w[0] > 0 else floor * top
    if w[0] <= 0:
        problems.append(f'not positive definite (eigenvalues {w[0]:.3g} .. {top:.3g})')
    if top / low > max_condition:
        problems.append(f'condition number {top / low:.3g} > {max_condition:.3g}')
    if not problems:
        return sym, None
    w = np.clip(w, low, low * max_condition)
    return (u * w) @ u.T, '; '.join(problems)


def _pose(p) -> gtsam.Pose2:
    if isinstance(p, Pose2D):
        return gtsam.Pose2(p.x, p.y, p.theta)
    x, y, t = (float(v) for v in p)
    return gtsam.Pose2(x, y, t)


def _robust(base, kernel: str, width: float):
    if kernel == 'none':
        return base
    estimator = gtsam.noiseModel.mEstimator.Cauchy.Create(width) if kernel == 'cauchy' \
        else gtsam.noiseModel.mEstimator.Huber.Create(width)
    return gtsam.noiseModel.Robust.Create(estimator, base)


def propagate_covariance(covariance: np.ndarray, delta, delta_variances) -> np.ndarray:
    """Covariance of x ⊕ delta in its own tangent space, from x's (3, 3) ``covariance`` (x's
    tangent space) and independent ``delta_variances`` (3,) of the step [m², m², rad²]:
    Ad(delta⁻¹) Σ Ad(delta⁻¹)ᵀ + diag(delta_variances), GTSAM's first-order compose rule."""
    adj = _pose(delta).inverse().AdjointMap()
    return adj @ np.asarray(covariance) @ adj.T + np.diag(np.asarray(delta_variances, float))


def rotate_covariance(covariance: np.ndarray, theta: float) -> np.ndarray:
    """A pose covariance from the pose's own axes (GTSAM tangent space: x, y, yaw) to the
    axes of the frame the pose is expressed in (ROS messages' convention)."""
    c, s = math.cos(theta), math.sin(theta)
    rot = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
    return rot @ np.asarray(covariance) @ rot.T


def sigmas_information(sigmas) -> np.ndarray:
    s = np.asarray(sigmas, dtype=np.float64)
    return np.diag(1.0 / (s * s))


@dataclass(frozen=True, eq=False)
class FactorRecord:
    """One factor of the online graph, kept for rebuilds, export and re-weighting."""

    kind: str
    """``odometry``, ``sequential``, ``loop`` or ``prior``."""
    i: int
    j: int
    """``j == i`` for a prior."""
    measurement: np.ndarray
    information: np.ndarray
    robust: bool


@dataclass(frozen=True)
class GraphCheckpoint:
    """What :meth:`PoseGraph.rollback` returns to (cheap: counts and the estimate array)."""

    poses: int
    factors: int
    solves: int
    """iSAM2 updates attempted before the checkpoint."""
    estimate: np.ndarray


@dataclass
class GraphStats:
    updates: int = 0
    update_seconds: float = 0.0
    conditioned: int = 0
    rebuilds: int = 0
    loop_closures: int = 0
    priors: int = 0
    rollbacks: int = 0


class PoseGraph:
    """Keyframe pose graph on iSAM2 (keys 0..n-1, one per keyframe, in creation order).

    ``warn`` receives human-readable warnings (conditioned matrices, solver fallbacks).
    """

    def __init__(self, config: PoseGraphConfig, warn: Callable[[str], None] | None = None):
        self.config = config
        self._warn = warn or (lambda message: None)
        self.factors: list[FactorRecord] = []
        self.stats = GraphStats()
        self._initial: list[np.ndarray] = []
        self._estimate = np.zeros((0, 3))
        self._factorization = 'CHOLESKY'
        self._isam = self._new_isam()
        self._pending_graph = gtsam.NonlinearFactorGraph()
        self._pending_values = gtsam.Values()
        self._solves = 0            # iSAM2 updates attempted (a rollback rebuilds after one)
        self._sent = (0, 0)         # (poses, factors) iSAM2 holds after its last good update

    def _new_isam(self) -> gtsam.ISAM2:
        params = gtsam.ISAM2Params()
        params.setRelinearizeThreshold(self.config.relinearize_threshold)
        params.relinearizeSkip = self.config.relinearize_skip
        params.setFactorization(self._factorization)
        return gtsam.ISAM2(params)

    # -- building ----------------------------------------------------------------------------
    @property
    def size(self) -> int:
        return len(self._initial)

    def add_pose(self, initial) -> int:
        """Add the next keyframe variable with its initial guess; returns its key."""
        key = len(self._initial)
        guess = np.array([initial.x, initial.y, initial.theta]) if isinstance(initial, Pose2D) \
            else np.asarray(initial, dtype=np.float64).copy()
        self._initial.append(guess)
        self._pending_values.insert(key, _pose(guess))
        return key

    def _checked(self, information: np.ndarray, what: str) -> np.ndarray:
        info, problem = condition_information(information, self.config.max_condition)
        if problem is not None:
            self.stats.conditioned += 1
            self._warn(f'{what}: ill-conditioned information ({problem}); conditioned to '
                       f'condition number <= {self.config.max_condition:.3g}')
        return info

    def add_between(self, i: int, j: int, measurement, information: np.ndarray, kind: str,
                    robust: bool = False) -> FactorRecord:
        """Constraint ``x_i⁻¹ ⊕ x_j = measurement`` (pose of j in i's frame)."""
        if kind == 'loop':
            self.stats.loop_closures += 1
        return self._add(kind, i, j, measurement, information, robust,
                         f'{kind} factor {i}->{j}')

    def add_prior(self, key: int, pose, information: np.ndarray, kind: str = 'prior',
                  robust: bool = True) -> FactorRecord:
        """Constraint ``x_key = pose`` (an anchor, or an absolute pose from a localizer)."""
        if kind == 'prior':
            self.stats.priors += 1
        return self._add(kind, key, key, pose, information, robust, f'{kind} on keyframe {key}')

    def _add(self, kind, i, j, value, information, robust, what) -> FactorRecord:
        z = np.array([value.x, value.y, value.theta]) if isinstance(value, Pose2D) \
            else np.asarray(value, np.float64)
        record = FactorRecord(kind, i, j, z, self._checked(information, what), robust)
        self.factors.append(record)
        self._pending_graph.add(self._factor(record))
        return record

    def _factor(self, record: FactorRecord):
        noise = gtsam.noiseModel.Gaussian.Information(record.information)
        if record.robust:
            noise = _robust(noise, self.config.robust_kernel, self.config.robust_width)
        if record.i == record.j:
            return gtsam.PriorFactorPose2(record.i, _pose(record.measurement), noise)
        return gtsam.BetweenFactorPose2(record.i, record.j, _pose(record.measurement), noise)

    # -- solving -----------------------------------------------------------------------------
    def update(self, extra_iterations: int = 0) -> np.ndarray:
        """Send the pending factors/values to iSAM2 (plus ``extra_iterations`` relinearising
        iterations); returns the new estimate (N, 3)."""
        start = time.perf_counter()
        self._solves += 1
        try:
            self._isam.update(self._pending_graph, self._pending_values)
            for _ in range(extra_iterations):
                self._isam.update()
        except RuntimeError as exc:  # gtsam's IndeterminantLinearSystemException
            self._rebuild(f'iSAM2 failed ({_first_line(exc)})')
        self._pending_graph = gtsam.NonlinearFactorGraph()
        self._pending_values = gtsam.Values()
        values = self._isam.calculateEstimate()
        self._estimate = gtsam.utilities.extractPose2(values).reshape(-1, 3)
        self._sent = (len(self._initial), len(self.factors))
        self.stats.updates += 1
        self.stats.update_seconds += time.perf_counter() - start
        return self._estimate

    def _rebuild(self, reason: str) -> None:
        """Start iSAM2 afresh with QR factorisation from every stored factor."""
        self.stats.rebuilds += 1
        if self._factorization == 'QR':
            raise PoseGraphError(f'{reason}, and QR factorisation failed too')
        self._warn(f'{reason}; rebuilding the pose graph with QR factorisation')
        self._factorization = 'QR'
        try:
            self._fresh_isam(self._estimate)
        except RuntimeError as exc:
            raise PoseGraphError(f'{reason}; QR rebuild failed too ({_first_line(exc)})') \
                from exc

    def _fresh_isam(self, estimate: np.ndarray) -> None:
        """A new iSAM2 holding every stored factor, linearised at ``estimate`` (the initial
        guesses for keys beyond it)."""
        self._isam = self._new_isam()
        self._pending_graph = gtsam.NonlinearFactorGraph()
        self._pending_values = gtsam.Values()
        if not self._initial:
            return
        graph = gtsam.NonlinearFactorGraph()
        for record in self.factors:
            graph.add(self._factor(record))
        values = gtsam.Values()
        for key, guess in enumerate(self._initial):
            values.insert(key, _pose(estimate[key] if key < len(estimate) else guess))
        self._isam.update(graph, values)

    # -- transactions ------------------------------------------------------------------------
    def checkpoint(self) -> GraphCheckpoint:
        """The state to return to if what follows fails (see :meth:`rollback`)."""
        return GraphCheckpoint(len(self._initial), len(self.factors), self._solves,
                               self._estimate)

    def changed_since(self, checkpoint: GraphCheckpoint) -> bool:
        return (len(self._initial), len(self.factors), self._solves) != (
            checkpoint.poses, checkpoint.factors, checkpoint.solves)

    def rollback(self, checkpoint: GraphCheckpoint) -> None:
        """Forget the variables and factors added since ``checkpoint``. If iSAM2 was not
        touched since, only the unsent items go (exact); if an update ran or failed half-way
        (GTSAM may then hold a Bayes tree that no longer matches its keys), iSAM2 is rebuilt
        from the kept factors at the checkpoint's estimate (QR if Cholesky fails)."""
        del self._initial[checkpoint.poses:]
        del self.factors[checkpoint.factors:]
        self.stats.rollbacks += 1
        self.stats.loop_closures = sum(f.kind == 'loop' for f in self.factors)
        self.stats.priors = sum(f.kind == 'prior' for f in self.factors)
        if self._solves == checkpoint.solves:
            poses, factors = self._sent
            self._pending_graph = gtsam.NonlinearFactorGraph()
            self._pending_values = gtsam.Values()
            for record in self.factors[factors:]:
                self._pending_graph.add(self._factor(record))
            for key in range(poses, len(self._initial)):
                self._pending_values.insert(key, _pose(self._initial[key]))
            self._estimate = checkpoint.estimate
            return
        self._solves += 1
        self.stats.updates += 1       # invalidates marginals cached by update count
        estimate = checkpoint.estimate
        try:
            self._fresh_isam(estimate)
        except Exception as exc:  # any GTSAM failure: try QR, then give up
            if self._factorization == 'QR':
                raise PoseGraphError(f'rollback: rebuilding iSAM2 failed '
                                     f'({_first_line(exc)})') from exc
            self._warn(f'rollback: iSAM2 rebuild failed ({_first_line(exc)}); retrying '
                       'with QR factorisation')
            self._factorization = 'QR'
            try:
                self._fresh_isam(estimate)
            except Exception as exc2:
                raise PoseGraphError(f'rollback: QR rebuild failed too '
                                     f'({_first_line(exc2)})') from exc2
        self._estimate = gtsam.utilities.extractPose2(
            self._isam.calculateEstimate()).reshape(-1, 3) if self._initial else np.zeros((0, 3))
        self._sent = (len(self._initial), len(self.factors))

    def relative_covariance(self, i: int, j: int) -> np.ndarray:
        """(3, 3) covariance of x_i⁻¹ ⊕ x_j (in j's tangent space, GTSAM's convention) from
        iSAM2's joint marginal of the two keyframes (both must be in the solved graph)."""
        joint = self._isam.jointMarginalCovariance(gtsam.KeyVector([i, j]))
        s_ii, s_ij, s_jj = joint.at(i, i), joint.at(i, j), joint.at(j, j)
        z = _pose(self._estimate[i]).between(_pose(self._estimate[j]))
        adj = z.inverse().AdjointMap()
        return adj @ s_ii @ adj.T + s_jj - adj @ s_ij - s_ij.T @ adj.T

    def marginal_covariance(self, key: int) -> np.ndarray:
        """(3, 3) marginal covariance of keyframe ``key`` in its own tangent space (GTSAM's
        convention: x, y along the keyframe's axes, then yaw); the key must be solved."""
        return np.asarray(self._isam.marginalCovariance(key), dtype=np.float64)

    def consistency(self, i: int, j: int, measurement, information: np.ndarray) -> float:
        """Squared Mahalanobis distance of a candidate constraint x_i⁻¹ ⊕ x_j = measurement
        from the current estimate, under the graph's own uncertainty plus the measurement's
        (χ² with 3 degrees of freedom for a consistent constraint)."""
        predicted = _pose(self._estimate[i]).between(_pose(self._estimate[j]))
        innovation = gtsam.Pose2.Logmap(predicted.between(_pose(measurement)))
        covariance = self.relative_covariance(i, j) + np.linalg.inv(information)
        return float(innovation @ np.linalg.solve(covariance, innovation))

    def estimate(self) -> np.ndarray:
        """(N, 3) current keyframe poses [x, y, theta] in the map frame (after update())."""
        return self._estimate

    # -- export ------------------------------------------------------------------------------
    def edges(self) -> list[GraphEdge]:
        return [GraphEdge(f.i, f.j, f.measurement, f.information) for f in self.factors
                if f.i != f.j]

    def priors(self) -> list[GraphPrior]:
        return [GraphPrior(f.i, f.measurement, f.information) for f in self.factors
                if f.i == f.j]

    def write_g2o(self, path) -> None:
        """The graph as g2o: optimised vertices, every edge and prior (robust factors are
        written with their Gaussian information; g2o files carry no kernel)."""
        estimate = self.estimate()
        vertices = {k: estimate[k] if k < len(estimate) else self._initial[k]
                    for k in range(self.size)}
        write_g2o(path, vertices, self.edges(), self.priors())


def _first_line(exc: BaseException) -> str:
    """The first paragraph of a (GTSAM) error message on one line: GTSAM breaks "...near
    variable" and the variable's id over two lines."""
    text = str(exc).strip()
    if not text:
        return type(exc).__name__
    return ' '.join(text.split('\n\n')[0].split())


# -- batch optimisation of files ---------------------------------------------------------------

@dataclass
class OptimizationReport:
    """Result of :func:`optimize_graph`; chi² values use the file's own information."""

    poses: np.ndarray
    """(N, 3) optimised poses in key order."""
    keys: list[int]
    chi2_initial: float
    """GTSAM convention, e = Logmap(z⁻¹ ⊕ x_i⁻¹ ⊕ x_j), at the file's vertices."""
    chi2_final: float
    chi2_g2o_initial: float
    """g2o convention, e = toVector(z⁻¹ ⊕ x_i⁻¹ ⊕ x_j)."""
    chi2_g2o_final: float
    iterations: int
    linear_solver: str
    seconds: float
    ill_conditioned: list[tuple[int, int, float]] = field(default_factory=list)
    """(i, j, condition number) of edges whose information exceeded the limit."""
    warnings: list[str] = field(default_factory=list)


def information_condition(info: np.ndarray) -> float:
    w = np.linalg.eigvalsh(0.5 * (info + info.T))
    return math.inf if w[0] <= 0 else float(w[-1] / w[0])


def optimize_graph(data: PoseGraphData, max_iterations: int = 50, tolerance: float = 1e-9,
                   max_condition: float = 1e8, linear_solver: str = 'auto',
                   warn: Callable[[str], None] | None = None,
                   on_iteration: Callable[[int, float], None] | None = None
                   ) -> OptimizationReport:
    """Gauss-Newton on a pose-graph file with its own information matrices.

    ``on_iteration(iteration, chi2)`` is called after each iteration (a progress bar).

    The first vertex (or every ``FIX`` vertex) is held by a tight prior. ``linear_solver``:
    ``auto`` (Cholesky, or QR when an information matrix is worse conditioned than
    ``max_condition``), ``cholesky`` or ``qr``. Stops when the relative cost change falls
    below ``tolerance`` for two iterations; returns the best iterate.
    """
    warnings: list[str] = []

    def note(message: str) -> None:
        warnings.append(message)
        if warn is not None:
            warn(message)

    keys = data.keys()
    graph = gtsam.NonlinearFactorGraph()
    values = gtsam.Values()
    for k in keys:
        values.insert(k, _pose(data.vertices[k]))
    anchors = sorted(data.fixed) or [keys[0]]
    for k in anchors:
        graph.add(gtsam.PriorFactorPose2(k, _pose(data.vertices[k]),
                                         gtsam.noiseModel.Isotropic.Sigma(3, 1e-6)))
    ill: list[tuple[int, int, float]] = []
    for edge in data.edges:
        info = 0.5 * (edge.information + edge.information.T)
        condition = information_condition(info)
        if condition > max_condition:
            ill.append((edge.i, edge.j, condition))
        if not math.isfinite(condition):
            info, problem = condition_information(info, max_condition)
            note(f'edge {edge.i}->{edge.j}: information {problem}; conditioned')
        graph.add(gtsam.BetweenFactorPose2(edge.i, edge.j, _pose(edge.measurement),
                                           gtsam.noiseModel.Gaussian.Information(info)))
    for prior in data.priors:
        info, _ = condition_information(prior.information, max_condition)
        graph.add(gtsam.PriorFactorPose2(prior.key, _pose(prior.pose),
                                         gtsam.noiseModel.Gaussian.Information(info)))
    solver = linear_solver
    if solver == 'auto':
        solver = 'qr' if ill else 'cholesky'
        if ill:
            worst = max(ill, key=lambda t: t[2])
            note(f'{len(ill)} edge(s) with ill-conditioned information (worst {worst[0]}->'
                 f'{worst[1]}, condition number {worst[2]:.3g} > {max_condition:.3g}): '
                 'solving with QR instead of Cholesky')
    idx_i, idx_j, z, info_all = edge_arrays(data)
    chi2_g2o_initial = chi2_g2o(data.poses(), idx_i, idx_j, z, info_all)
    start = time.perf_counter()
    params = gtsam.GaussNewtonParams()
    params.setLinearSolverType('MULTIFRONTAL_QR' if solver == 'qr' else 'MULTIFRONTAL_CHOLESKY')
    optimizer = gtsam.GaussNewtonOptimizer(graph, values, params)
    initial_error = graph.error(values)
    best_values, best_error = values, initial_error
    previous = initial_error
    calm = 0
    iterations = 0
    while iterations < max_iterations:
        iterations += 1
        try:
            optimizer.iterate()
        except RuntimeError as exc:
            if solver == 'cholesky':
                note(f'Cholesky failed ({_first_line(exc)}); retrying with QR')
                return optimize_graph(data, max_iterations, tolerance, max_condition, 'qr', warn,
                                      on_iteration)
            raise PoseGraphError(f'Gauss-Newton failed: {_first_line(exc)}') from exc
        current = gtsam.Values(optimizer.values())  # a copy: the optimiser reuses its own
        error = graph.error(current)
        if on_iteration is not None:
            on_iteration(iterations, 2.0 * error)
        if not math.isfinite(error):
            break
        if error < best_error:
            best_values, best_error = current, error
        change = abs(previous - error) / max(previous, 1e-300)
        calm = calm + 1 if change < tolerance else 0
        previous = error
        if calm >= 2 or error < 1e-12:
            break
    poses = gtsam.utilities.extractPose2(best_values).reshape(-1, 3)
    return OptimizationReport(
        poses=poses, keys=keys, chi2_initial=2.0 * initial_error, chi2_final=2.0 * best_error,
        chi2_g2o_initial=chi2_g2o_initial,
        chi2_g2o_final=chi2_g2o(poses, idx_i, idx_j, z, info_all), iterations=iterations,
        linear_solver=solver, seconds=time.perf_counter() - start, ill_conditioned=ill,
        warnings=warnings)
