"""Keyframing: when a scan becomes a keyframe, what a keyframe keeps, and the odometry noise
between two keyframes (the pose graph's odometry factor).

A scan becomes a keyframe when the robot moved ``keyframes.distance`` or turned
``keyframes.angle`` since the last keyframe (the first scan always does). A keyframe keeps
its odometry pose, the path length driven so far and its returns, thinned for matching.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from semantic_nav.geometry import Pose2D
from semantic_nav.mapping.config import MappingConfig
from semantic_nav.mapping.scan import LaserScan2D, hit_points
from semantic_nav.mapping.scan_matching import thin_points


@dataclass
class Keyframe:
    stamp_ns: int
    odom: Pose2D
    points: np.ndarray
    """(N, 2) thinned returns of the keyframe scan in the base frame (at most
    ``scan_matching.max_points``: 9.6 kB)."""
    travel: float
    """Odometry path length from the start [m]."""


def is_keyframe(last: Keyframe | None, odom: Pose2D, config: MappingConfig) -> bool:
    """Whether a scan at odometry pose ``odom`` becomes a keyframe after ``last``."""
    if last is None:
        return True
    step = last.odom.between(odom)
    return math.hypot(step.x, step.y) >= config.keyframes.distance or \
        abs(step.theta) >= config.keyframes.angle


def keyframe_points(scan: LaserScan2D, lengths: np.ndarray, config: MappingConfig
                    ) -> np.ndarray:
    """(N, 2) [m] returns of ``scan`` in the base frame, thinned to one per
    ``scan_matching.point_spacing`` and evenly to at most ``scan_matching.max_points``."""
    sm = config.scan_matching
    pts = thin_points(hit_points(scan, lengths, config.laser), sm.point_spacing)
    if len(pts) > sm.max_points:
        pts = pts[np.linspace(0, len(pts) - 1, sm.max_points).astype(np.int64)]
    return pts


def odometry_sigma(delta: Pose2D, config: MappingConfig) -> np.ndarray:
    """(3,) standard deviations [m, m, rad] of an odometry step ``delta`` (config model)."""
    pg = config.pose_graph
    dist, turn = math.hypot(delta.x, delta.y), abs(delta.theta)
    return (np.asarray(pg.odometry_sigma) + dist * np.asarray(pg.odometry_sigma_per_metre)
            + turn * np.asarray(pg.odometry_sigma_per_radian))
