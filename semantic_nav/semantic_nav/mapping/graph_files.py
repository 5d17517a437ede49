"""2D pose-graph files: g2o (``VERTEX_SE2``/``EDGE_SE2``) and TORO (``VERTEX2``/``EDGE2``).

Line formats (information matrix entries as the formats store them):

* g2o  ``VERTEX_SE2 id x y th``; ``EDGE_SE2 i j dx dy dth I11 I12 I13 I22 I23 I33``;
  ``EDGE_PRIOR_SE2 id x y th I11 I12 I13 I22 I23 I33``; ``FIX id``
* TORO ``VERTEX2 id x y th``;     ``EDGE2 i j dx dy dth I11 I12 I22 I33 I13 I23``

The measurement of an edge is the pose of j in i's frame, z ≈ x_i⁻¹ ⊕ x_j. Files may be gzipped
(``.gz``). Files without vertices (edges only) get an initial guess by composing the
odometry edges ``i -> i+1``. Other 2D types (landmarks, ``EDGE_SE2_XY`` ...) are counted and
skipped. Every malformed line raises :class:`GraphFileError` naming file and line.

:func:`chi2_g2o` scores a graph with g2o's error ``e = toVector(z⁻¹ ⊕ (x_i⁻¹ ⊕ x_j))``; the
optimiser (:mod:`semantic_nav.mapping.pose_graph`) also reports GTSAM's own
``e = Logmap(z⁻¹ ⊕ x_i⁻¹ ⊕ x_j)``.
"""

from __future__ import annotations

import os
from collections import Counter
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from semantic_nav.geometry import wrap_angle
from semantic_nav.mapping.textfile import records
from semantic_perception.common.atomic import atomic_write_text


class GraphFileError(ValueError):
    """A pose-graph file cannot be read: names the file, the line and the problem."""

    def __init__(self, source: str | os.PathLike, line: int | None, problem: str):
        self.source = str(source)
        self.line = line
        self.problem = problem
        where = f'{self.source}:{line}' if line is not None else self.source
        super().__init__(f'{where}: {problem}')


@dataclass(frozen=True, eq=False)
class GraphEdge:
    """A relative-pose constraint: ``measurement`` (3,) = pose of j in i's frame, with its
    (3, 3) ``information`` (x, y, theta order)."""

    i: int
    j: int
    measurement: np.ndarray
    information: np.ndarray


@dataclass(frozen=True, eq=False)
class GraphPrior:
    """An absolute-pose constraint on one vertex."""

    key: int
    pose: np.ndarray
    information: np.ndarray


@dataclass(eq=False)
class PoseGraphData:
    """A pose graph as read from a file: vertex ids are kept as they are in the file."""

    vertices: dict[int, np.ndarray]
    edges: list[GraphEdge]
    priors: list[GraphPrior] = field(default_factory=list)
    fixed: set[int] = field(default_factory=set)
    skipped: Counter = field(default_factory=Counter)
    source: str = ''
    vertices_from_edges: bool = False
    """True when the file had no vertices and the initial guess was composed from edges."""

    def keys(self) -> list[int]:
        return sorted(self.vertices)

    def poses(self) -> np.ndarray:
        """(N, 3) vertex poses in key order."""
        return np.array([self.vertices[k] for k in self.keys()], dtype=np.float64) \
            .reshape(-1, 3)


def _numbers(tokens: list[str], count: int, source: Path, line: int, tag: str) -> list[float]:
    if len(tokens) < count:
        raise GraphFileError(source, line, f'{tag} needs {count} numbers, got {len(tokens)}')
    try:
        values = [float(t) for t in tokens[:count]]
    except ValueError as exc:
        raise GraphFileError(source, line, f'{tag}: not a number ({exc})') from exc
    if not all(np.isfinite(values)):
        raise GraphFileError(source, line, f'{tag}: NaN or inf in {tokens[:count]}')
    return values


def _key(token: str, source: Path, line: int) -> int:
    try:
        key = int(token)
    except ValueError as exc:
        raise GraphFileError(source, line, f'vertex id {token!r} is not an integer') from exc
    if key < 0:
        raise GraphFileError(source, line, f'negative vertex id {key}')
    return key


def information_g2o(v: list[float]) -> np.ndarray:
    """(3, 3) from g2o's upper triangle I11 I12 I13 I22 I23 I33."""
    i11, i12, i13, i22, i23, i33 = v
    return np.array([[i11, i12, i13], [i12, i22, i23], [i13, i23, i33]])


def information_toro(v: list[float]) -> np.ndarray:
    """(3, 3) from TORO's order I11 I12 I22 I33 I13 I23."""
    i11, i12, i22, i33, i13, i23 = v
    return np.array([[i11, i12, i13], [i12, i22, i23], [i13, i23, i33]])


_SKIPPED_TAGS = ('VERTEX_XY', 'EDGE_SE2_XY', 'EDGE_BEARING_SE2_XY', 'EDGE_SE2_POINTXY',
                 'PARAMS_SE2OFFSET', 'VERTEX_SE3:QUAT', 'EDGE_SE3:QUAT', 'EDGE_XY', 'FIX3',
                 'EQUIV')


def read_pose_graph(path: str | os.PathLike) -> PoseGraphData:
    """Read a g2o or TORO 2D pose graph (optionally gzipped)."""
    path = Path(path)
    vertices: dict[int, np.ndarray] = {}
    edges: list[GraphEdge] = []
    priors: list[GraphPrior] = []
    fixed: set[int] = set()
    skipped: Counter = Counter()
    for number, tokens in records(path, 'ascii', GraphFileError):
        tag, rest = tokens[0], tokens[1:]
        if tag in ('VERTEX_SE2', 'VERTEX2'):
            if not rest:
                raise GraphFileError(path, number, f'{tag} without an id')
            key = _key(rest[0], path, number)
            if key in vertices:
                raise GraphFileError(path, number, f'vertex {key} defined twice')
            vertices[key] = np.array(_numbers(rest[1:], 3, path, number, tag))
        elif tag in ('EDGE_SE2', 'EDGE2'):
            if len(rest) < 2:
                raise GraphFileError(path, number, f'{tag} needs two vertex ids')
            i, j = _key(rest[0], path, number), _key(rest[1], path, number)
            if i == j:
                raise GraphFileError(path, number, f'{tag} from vertex {i} to itself')
            v = _numbers(rest[2:], 9, path, number, tag)
            info = information_g2o(v[3:]) if tag == 'EDGE_SE2' \
                else information_toro(v[3:])
            edges.append(GraphEdge(i, j, np.array(v[:3]), info))
        elif tag == 'EDGE_PRIOR_SE2':
            key = _key(rest[0], path, number) if rest else None
            if key is None:
                raise GraphFileError(path, number, 'EDGE_PRIOR_SE2 without an id')
            v = _numbers(rest[1:], 9, path, number, tag)
            priors.append(GraphPrior(key, np.array(v[:3]), information_g2o(v[3:])))
        elif tag == 'FIX':
            fixed.update(_key(t, path, number) for t in rest)
        elif tag in _SKIPPED_TAGS:
            skipped[tag] += 1
        else:
            raise GraphFileError(path, number, f'unknown record type {tag!r} (not a '
                                 '2D g2o/TORO pose graph?)')
    if not edges:
        raise GraphFileError(path, None, 'no edges: not a pose graph')
    data = PoseGraphData(vertices, edges, priors, fixed, skipped, str(path))
    used = {e.i for e in edges} | {e.j for e in edges}
    if not vertices:
        data.vertices = initial_guess_from_odometry(edges)
        data.vertices_from_edges = True
        missing = sorted(used - set(data.vertices))
        if missing:
            raise GraphFileError(path, None, f'no vertices and no odometry chain reaches '
                                 f'vertices {missing[:5]}')
    else:
        missing = sorted(used - set(vertices))
        if missing:
            raise GraphFileError(path, None, f'edges reference undefined vertices '
                                 f'{missing[:5]}{" ..." if len(missing) > 5 else ""}')
    return data


def compose(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Row-wise SE(2) composition a ⊕ b of (..., 3) arrays."""
    c, s = np.cos(a[..., 2]), np.sin(a[..., 2])
    return np.stack([a[..., 0] + c * b[..., 0] - s * b[..., 1],
                     a[..., 1] + s * b[..., 0] + c * b[..., 1],
                     wrap_angle(a[..., 2] + b[..., 2])], axis=-1)


def between(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Row-wise a⁻¹ ⊕ b of (..., 3) arrays (b expressed in a's frame)."""
    c, s = np.cos(a[..., 2]), np.sin(a[..., 2])
    dx, dy = b[..., 0] - a[..., 0], b[..., 1] - a[..., 1]
    return np.stack([c * dx + s * dy, -s * dx + c * dy, wrap_angle(b[..., 2] - a[..., 2])],
                    axis=-1)


def initial_guess_from_odometry(edges: list[GraphEdge]) -> dict[int, np.ndarray]:
    """Vertices by composing edges ``i -> i+1`` from the smallest id (at the origin)."""
    chain = {e.i: e for e in edges if e.j == e.i + 1}
    start = min(min(e.i, e.j) for e in edges)
    poses = {start: np.zeros(3)}
    key = start
    while key in chain:
        poses[key + 1] = compose(poses[key], chain[key].measurement)
        key += 1
    return poses


def edge_arrays(data: PoseGraphData) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """(i, j, measurements (E, 3), information (E, 3, 3)) with i, j as row indices into
    :meth:`PoseGraphData.poses`."""
    index = {k: n for n, k in enumerate(data.keys())}
    i = np.array([index[e.i] for e in data.edges], dtype=np.int64)
    j = np.array([index[e.j] for e in data.edges], dtype=np.int64)
    z = np.array([e.measurement for e in data.edges], dtype=np.float64).reshape(-1, 3)
    info = np.array([e.information for e in data.edges], dtype=np.float64).reshape(-1, 3, 3)
    return i, j, z, info


def chi2_g2o(poses: np.ndarray, i: np.ndarray, j: np.ndarray, z: np.ndarray,
             information: np.ndarray) -> float:
    """Σ eᵀ Ω e with g2o's EDGE_SE2 error e = toVector(z⁻¹ ⊕ (x_i⁻¹ ⊕ x_j))."""
    zinv = between(z, np.zeros_like(z))
    e = compose(zinv, between(poses[i], poses[j]))
    return float(np.einsum('ni,nij,nj->', e, information, e))


def _fmt(v: float) -> str:
    return f'{float(v):.9g}'


def _upper(info: np.ndarray) -> str:
    return ' '.join(_fmt(info[a, b]) for a, b in ((0, 0), (0, 1), (0, 2), (1, 1), (1, 2),
                                                  (2, 2)))


def format_g2o(vertices: dict[int, np.ndarray], edges: list[GraphEdge],
               priors: list[GraphPrior] = (), fixed: set[int] = frozenset()) -> str:
    lines = [f'VERTEX_SE2 {k} {" ".join(_fmt(v) for v in vertices[k])}'
             for k in sorted(vertices)]
    lines += [f'FIX {k}' for k in sorted(fixed)]
    lines += [f'EDGE_SE2 {e.i} {e.j} {" ".join(_fmt(v) for v in e.measurement)} '
              f'{_upper(e.information)}' for e in edges]
    lines += [f'EDGE_PRIOR_SE2 {p.key} {" ".join(_fmt(v) for v in p.pose)} '
              f'{_upper(p.information)}' for p in priors]
    return '\n'.join(lines) + '\n'


def write_g2o(path: str | os.PathLike, vertices: dict[int, np.ndarray], edges: list[GraphEdge],
              priors: list[GraphPrior] = (), fixed: set[int] = frozenset()) -> Path:
    """Write a g2o file atomically (uncompressed)."""
    path = Path(path)
    atomic_write_text(path, format_g2o(vertices, edges, priors, fixed))
    return path
