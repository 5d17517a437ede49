"""The robot's pose in the map frame between keyframes: the latest keyframe's estimate
carried by the odometry since it, with its covariance (the keyframe's iSAM2 marginal
propagated through the odometry noise model). What a planner needs when no external
localizer runs; the ``semantic_mapper`` node publishes it."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from semantic_nav.geometry import Pose2D
from semantic_nav.mapping.config import MappingConfig
from semantic_nav.mapping.keyframes import odometry_sigma
from semantic_nav.mapping.pose_graph import PoseGraph, propagate_covariance, rotate_covariance


@dataclass(frozen=True)
class RobotPose:
    """The robot's base pose in the map frame (see :meth:`SemanticMapper.robot_pose`)."""

    stamp_ns: int
    """Stamp of the newest odometry message it was computed from."""
    pose: Pose2D
    covariance: np.ndarray
    """(3, 3) over x [m], y [m], yaw [rad] with x, y along the map axes: the latest keyframe's
    iSAM2 marginal carried through the odometry since it (NaN if iSAM2 could not give it)."""
    map_from_odom: Pose2D
    """The correction map ← odom it used (what ``map -> odom`` would be in tf)."""


class RobotPoseEstimator:
    """Computes :class:`RobotPose`; keeps the latest keyframe's marginal until the graph
    changes (iSAM2's marginals cost a Bayes-tree traversal)."""

    def __init__(self, config: MappingConfig, warn: Callable[[str], None]):
        self.config = config
        self._warn = warn
        self._marginal: tuple[int, int, np.ndarray] | None = None

    def forget(self) -> None:
        """Drop the kept marginal (after a rollback: the graph may be the same size)."""
        self._marginal = None

    def _marginal_of(self, graph: PoseGraph, key: int) -> np.ndarray:
        cached = self._marginal
        if cached is None or cached[:2] != (key, graph.stats.updates):
            try:
                marginal = graph.marginal_covariance(key)
            except Exception as exc:  # an ill-conditioned graph: the pose is still right
                self._warn(f'no marginal covariance for keyframe {key}: '
                           f'{type(exc).__name__}: {exc}')
                marginal = np.full((3, 3), np.nan)
            cached = self._marginal = (key, graph.stats.updates, marginal)
        return cached[2]

    def estimate(self, graph: PoseGraph, key: int, keyframe_odom: Pose2D, stamp_ns: int,
                 odom: Pose2D, map_from_corrected: Pose2D, odom_correction: Pose2D
                 ) -> RobotPose:
        """The pose at ``odom`` (the mapper's continuous odometry at ``stamp_ns``) from
        keyframe ``key`` (odometry pose ``keyframe_odom``); ``map_from_corrected`` = map ←
        continuous odometry, ``odom_correction`` = continuous ← raw odometry."""
        pose = map_from_corrected.compose(odom)
        delta = keyframe_odom.between(odom)
        local = propagate_covariance(self._marginal_of(graph, key), delta.as_array(),
                                     np.square(odometry_sigma(delta, self.config)))
        return RobotPose(stamp_ns, pose, rotate_covariance(local, pose.theta),
                         map_from_corrected.compose(odom_correction))
