"""Odometry from the laser alone, for recordings without an odometry topic.

Each scan is matched (the mapper's correlative search + point-to-line ICP, with its gates)
against a local map of the last few *inserted* scans, kept in the odometry frame, starting
from a constant-velocity guess. A scan is inserted (and the local map, with its likelihood
grid and k-d tree, rebuilt) only when the robot moved ``insert_distance`` or turned
``insert_angle`` since the last inserted one, so a fast laser on a slow robot matches many
scans against one kept target. A rejected match keeps the guess, so the estimate degrades
gracefully through featureless stretches; the count of rejected matches is reported. The
poses then drive the mapper exactly like wheel odometry (its own scan matching and loop
closures still run on top).
"""

from __future__ import annotations

from collections import Counter, deque
from dataclasses import dataclass, field

import numpy as np

from semantic_nav.geometry import Pose2D
from semantic_nav.mapping.config import MappingConfig
from semantic_nav.mapping.scan import LaserScan2D, beam_lengths, hit_points
from semantic_nav.mapping.scan_matching import (
    MatchGates,
    ReferenceCloud,
    match,
    thin_points,
    transform,
)


@dataclass
class LaserOdometryStats:
    scans: int = 0
    matched: int = 0
    rejected: int = 0
    too_few_points: int = 0
    stale: int = 0
    refused: Counter = field(default_factory=Counter)
    """Rejected matches by the gate that refused them (``MatchResult.kind``)."""


class LaserOdometry:
    """Incremental scan-to-local-map odometry (see module docstring)."""

    def __init__(self, config: MappingConfig, history: int = 5,
                 window: tuple[float, float, float] = (0.5, 0.5, 0.35),
                 max_range: float = 15.0, insert_distance: float = 0.1,
                 insert_angle: float = np.radians(3.0), max_points: int = 300,
                 angle_step: float = np.radians(1.0)):
        self.config = config
        self.history = history
        self.window = window
        self.insert_distance = insert_distance
        """[m] travel after which a scan joins the local map ..."""
        self.insert_angle = insert_angle
        """[rad] ... or turn."""
        self.max_points = max_points
        """Returns of each scan matched (at most ``scan_matching.max_points``): every scan is
        matched, so fewer than a keyframe's; ICP refines what the search finds."""
        self.angle_step = angle_step
        """[rad] rotation step of the correlative search (ICP refines it)."""
        self.max_range = max_range
        """Returns farther than this [m] are not matched: near structure constrains the motion
        best, and the matcher's likelihood field grows with the square of the extent."""
        sm = config.scan_matching
        self.gates = MatchGates(sm.min_points, sm.inlier_distance, sm.min_inlier_fraction,
                                sm.max_rmse, sm.degeneracy_ratio)
        self._clouds: deque[tuple[np.ndarray, np.ndarray]] = deque(maxlen=history)
        self._reference: ReferenceCloud | None = None   # the clouds in the odometry frame
        self._pose = np.zeros(3)
        self._velocity = np.zeros(3)          # per scan, in the previous scan's frame
        self._last_stamp: int | None = None
        self.stats = LaserOdometryStats()

    def _points(self, scan: LaserScan2D) -> np.ndarray:
        lengths, _ = beam_lengths(scan, self.config.occupancy)
        sm = self.config.scan_matching
        points = hit_points(scan, lengths, self.config.laser)
        points = thin_points(points[np.hypot(points[:, 0], points[:, 1]) <= self.max_range],
                             sm.point_spacing)
        limit = min(self.max_points, sm.max_points)
        if len(points) > limit:
            points = points[np.linspace(0, len(points) - 1, limit).astype(int)]
        return points

    def _moved_from(self, pose: np.ndarray) -> bool:
        step = _between(pose, self._pose)
        return bool(np.hypot(step[0], step[1]) >= self.insert_distance
                    or abs(step[2]) >= self.insert_angle)

    def add_scan(self, scan: LaserScan2D) -> tuple[int, Pose2D] | None:
        """(stamp_ns, pose of the base in the odometry frame) after this scan; None for a scan
        not newer than the last one (it must not move the estimate)."""
        if self._last_stamp is not None and scan.stamp_ns <= self._last_stamp:
            self.stats.stale += 1
            return None
        self._last_stamp = scan.stamp_ns
        self.stats.scans += 1
        points = self._points(scan)
        previous = self._pose.copy()
        guess = _compose(self._pose, self._velocity)
        if self._reference is not None and len(points) >= self.gates.min_points:
            sm = self.config.scan_matching
            # a coarse correlative grid (0.1 m) is enough: ICP refines the pose
            # ICP stops at steps below 0.1 mm / 1e-4 rad: the next scan comes 25 ms later
            result = match(points, self._reference, guess, self.window, 0.1,
                           self.angle_step, sm.icp_iterations, sm.icp_max_distance,
                           self.gates, icp_tolerance=(1e-4, 1e-4))
            if result.accepted:
                self._pose = result.pose
                self.stats.matched += 1
            else:
                self._pose = guess
                self.stats.rejected += 1
                self.stats.refused[result.kind] += 1
        else:
            self._pose = guess
            if self._clouds:
                self.stats.too_few_points += 1
        self._velocity = _between(previous, self._pose)
        if not self._clouds or self._moved_from(self._clouds[-1][0]):
            self._clouds.append((self._pose.copy(), points))
            self._reference = ReferenceCloud(
                np.vstack([transform(p, pose) for pose, p in self._clouds]),
                self.config.scan_matching.point_spacing)
        return scan.stamp_ns, Pose2D(*self._pose)


def _compose(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    return Pose2D(*a).compose(Pose2D(*b)).as_array()


def _between(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    return Pose2D(*a).between(Pose2D(*b)).as_array()
