"""Sequential matching: each new keyframe against the few keyframes before it, in a small
window around the odometry guess (``scan_matching.sequential_window``).

The reference is the previous ``scan_matching.sequential_keyframes`` keyframes on the current
estimate, in the frame of the one just before; an accepted match becomes a Gaussian factor
between the two (``scan_matching.sigma``), so it averages with the odometry by their sigmas.

A match refused as degenerate (a corridor: one translation direction unconstrained) still
measures what the scans do constrain: the heading and the offset across the corridor. The
mapper adds those as a factor
(:func:`~semantic_nav.mapping.scan_matching.constrained_information`: ``scan_matching.sigma``
along them, nothing along the corridor, where the odometry alone decides), so the estimate
cannot jump along the corridor and the heading does not drift with the odometry's bias where
a building is all corridors.
"""

from __future__ import annotations

import math

import numpy as np

from semantic_nav.mapping.config import MappingConfig
from semantic_nav.mapping.graph_files import between
from semantic_nav.mapping.keyframes import Keyframe
from semantic_nav.mapping.scan_matching import (
    MatchGates,
    MatchResult,
    ReferenceCloud,
    match,
    submap_points,
)


def match_gates(config: MappingConfig, loop: bool) -> MatchGates:
    """The fitness gates of a sequential match, or (``loop``) of a loop closure."""
    sm, lc = config.scan_matching, config.loop_closure
    return MatchGates(sm.min_points, sm.inlier_distance,
                      lc.min_inlier_fraction if loop else sm.min_inlier_fraction,
                      lc.max_rmse if loop else sm.max_rmse, sm.degeneracy_ratio,
                      lc.min_score_margin if loop else 0.0)


def sequential_match(keyframes: list[Keyframe], key: int, poses: np.ndarray,
                     config: MappingConfig) -> MatchResult:
    """Match keyframe ``key`` (> 0) against the keyframes before it; ``poses`` (≥ key+1, 3)
    map poses of the keyframes, the last one the odometry guess. The result's pose is
    keyframe ``key`` in the frame of keyframe ``key - 1``."""
    sm = config.scan_matching
    prev = key - 1
    first = max(0, key - sm.sequential_keyframes)
    clouds = [keyframes[i].points for i in range(first, key)]
    reference = ReferenceCloud(submap_points(clouds, poses[first:key], poses[prev]),
                               sm.point_spacing)
    guess = between(poses[prev], poses[key])
    return match(keyframes[key].points, reference, guess, sm.sequential_window,
                 max(sm.point_spacing, 0.025), math.radians(0.5), sm.icp_iterations,
                 sm.icp_max_distance, match_gates(config, loop=False))
