"""Trajectory and map quality measures for evaluating the mapper on recorded data.

* :func:`align_se2` — the rigid planar transform that best aligns one trajectory's positions
  onto another's (least squares, Umeyama/Horn without scale).
* :func:`trajectory_error` — absolute trajectory error after that alignment (RMS and maximum
  position error [m], RMS heading error [rad]), the usual ATE of SLAM benchmarks.
* :func:`match_scans_by_ranges` — pairs the scans of two logs that carry the same range
  readings (a corrected CARMEN log is a subset of the raw log's scans), which is how the
  MIT CSAIL raw trajectory is compared with the corrected one: the corrected log's stamps
  have only six significant digits and cannot be used.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from semantic_nav.geometry import wrap_angle


def align_se2(source: np.ndarray, target: np.ndarray) -> np.ndarray:
    """[x, y, θ] of the transform T minimising Σ |T(source_i) - target_i|² over positions
    (``source``/``target`` (N, 2+) arrays, corresponding rows)."""
    a = np.asarray(source, dtype=np.float64)[:, :2]
    b = np.asarray(target, dtype=np.float64)[:, :2]
    ca, cb = a.mean(axis=0), b.mean(axis=0)
    h = (a - ca).T @ (b - cb)
    theta = math.atan2(h[0, 1] - h[1, 0], h[0, 0] + h[1, 1])
    c, s = math.cos(theta), math.sin(theta)
    t = cb - np.array([[c, -s], [s, c]]) @ ca
    return np.array([t[0], t[1], theta])


def apply_se2(transform: np.ndarray, poses: np.ndarray) -> np.ndarray:
    """Poses (N, 3) mapped by the transform [x, y, θ]."""
    c, s = math.cos(transform[2]), math.sin(transform[2])
    p = np.asarray(poses, dtype=np.float64)
    out = np.empty_like(p)
    out[:, 0] = transform[0] + c * p[:, 0] - s * p[:, 1]
    out[:, 1] = transform[1] + s * p[:, 0] + c * p[:, 1]
    out[:, 2] = wrap_angle(p[:, 2] + transform[2])
    return out


@dataclass(frozen=True)
class TrajectoryError:
    rms: float
    """RMS position error after alignment [m]."""
    max: float
    mean: float
    heading_rms: float
    """RMS heading error after alignment [rad]."""
    count: int

    def summary(self) -> str:
        return (f'ATE rms {self.rms:.3f} m, mean {self.mean:.3f} m, max {self.max:.3f} m, '
                f'heading rms {math.degrees(self.heading_rms):.2f}° over {self.count} poses')


def trajectory_error(estimate: np.ndarray, reference: np.ndarray) -> TrajectoryError:
    """ATE of ``estimate`` against ``reference`` (both (N, 3), corresponding rows) after the
    best rigid alignment."""
    aligned = apply_se2(align_se2(estimate, reference), estimate)
    d = np.hypot(aligned[:, 0] - reference[:, 0], aligned[:, 1] - reference[:, 1])
    heading = wrap_angle(aligned[:, 2] - np.asarray(reference)[:, 2])
    return TrajectoryError(float(np.sqrt(np.mean(d ** 2))), float(d.max()), float(d.mean()),
                           float(np.sqrt(np.mean(heading ** 2))), int(len(d)))


def match_scans_by_ranges(ranges_a: list[np.ndarray], ranges_b: list[np.ndarray],
                          decimals: int = 2) -> list[tuple[int, int]]:
    """(index in a, index in b) of scans whose readings agree to ``decimals`` places; scans
    of ``b`` without a unique partner are left out."""
    def key(r):
        return np.round(np.asarray(r, dtype=np.float64), decimals).tobytes()

    index: dict[bytes, list[int]] = {}
    for i, r in enumerate(ranges_a):
        index.setdefault(key(r), []).append(i)
    pairs = []
    for j, r in enumerate(ranges_b):
        hits = index.get(key(r))
        if hits is not None and len(hits) == 1:
            pairs.append((hits[0], j))
    return pairs


def occupied_cells(state: np.ndarray) -> int:
    """Number of occupied cells of a trinary map: a blurred (mis-aligned) map has more."""
    return int(np.count_nonzero(np.asarray(state) == 100))


def wall_agreement(smap, reference, transform: np.ndarray, tolerance: float = 0.1) -> float:
    """Fraction of ``smap``'s occupied cells that lie within ``tolerance`` [m] of an occupied
    cell of ``reference`` once carried into its frame by ``transform`` [x, y, θ] (e.g. the
    trajectory alignment of :func:`align_se2`). A smeared or doubled map scores low; unlike a
    count of occupied cells this stays meaningful for badly distorted maps."""
    from scipy.ndimage import distance_transform_edt

    rows, cols = np.nonzero(smap.occupancy_state() == 100)
    if rows.size == 0:
        return 0.0
    x, y = smap.geometry.cell_to_world(rows, cols)
    moved = apply_se2(transform, np.column_stack((x, y, np.zeros_like(x))))
    g = reference.geometry
    distance = distance_transform_edt(reference.occupancy_state() != 100) * g.resolution
    r, c = g.world_to_cell(moved[:, 0], moved[:, 1])
    inside = g.contains(r, c)
    near = np.zeros(rows.size, bool)
    near[inside] = distance[r[inside], c[inside]] <= tolerance
    return float(np.mean(near))
