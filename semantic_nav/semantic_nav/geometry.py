"""SE(2) poses and angles for a planar robot (REP-103: x forward, y left, theta CCW [rad]).

Pure numpy; the one place for pose arithmetic in semantic_nav (mapping, planning, replay and
the demo world all use it).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np


def wrap_angle(angle):
    """Wrap an angle or array of angles [rad] to [-pi, pi)."""
    return (np.asarray(angle) + np.pi) % (2.0 * np.pi) - np.pi if isinstance(
        angle, np.ndarray) else (angle + math.pi) % (2.0 * math.pi) - math.pi


@dataclass(frozen=True)
class Pose2D:
    """A planar pose: position [m] and heading [rad] of a body frame in a parent frame."""

    x: float = 0.0
    y: float = 0.0
    theta: float = 0.0

    def compose(self, other: Pose2D) -> Pose2D:
        """``self ⊕ other``: ``other`` is expressed in this pose's frame."""
        c, s = math.cos(self.theta), math.sin(self.theta)
        return Pose2D(self.x + c * other.x - s * other.y,
                      self.y + s * other.x + c * other.y,
                      wrap_angle(self.theta + other.theta))

    def inverse(self) -> Pose2D:
        c, s = math.cos(self.theta), math.sin(self.theta)
        return Pose2D(-c * self.x - s * self.y, s * self.x - c * self.y, wrap_angle(-self.theta))

    def between(self, other: Pose2D) -> Pose2D:
        """``self⁻¹ ⊕ other``: ``other`` expressed in this pose's frame (odometry delta)."""
        return self.inverse().compose(other)

    def transform_points(self, points: np.ndarray) -> np.ndarray:
        """Map points (N, 2) from this pose's frame to the parent frame."""
        pts = np.asarray(points, dtype=np.float64).reshape(-1, 2)
        c, s = math.cos(self.theta), math.sin(self.theta)
        rot = np.array([[c, -s], [s, c]])
        return pts @ rot.T + np.array([self.x, self.y])

    def distance_to(self, other: Pose2D) -> float:
        """Euclidean distance between the positions [m]."""
        return math.hypot(other.x - self.x, other.y - self.y)

    def as_array(self) -> np.ndarray:
        return np.array([self.x, self.y, self.theta])

    @staticmethod
    def from_array(values) -> Pose2D:
        x, y, theta = (float(v) for v in values)
        return Pose2D(x, y, theta)

    def matrix(self) -> np.ndarray:
        """Homogeneous 3×3 transform."""
        c, s = math.cos(self.theta), math.sin(self.theta)
        return np.array([[c, -s, self.x], [s, c, self.y], [0.0, 0.0, 1.0]])


def interpolate_pose(a: Pose2D, b: Pose2D, t: float) -> Pose2D:
    """Pose at fraction ``t`` (0 → a, 1 → b); heading along the shorter arc."""
    dtheta = wrap_angle(b.theta - a.theta)
    return Pose2D(a.x + t * (b.x - a.x), a.y + t * (b.y - a.y), wrap_angle(a.theta + t * dtheta))


def yaw_from_quaternion(x: float, y: float, z: float, w: float) -> float:
    """Heading [rad] of a quaternion (rotation about z; roll and pitch ignored)."""
    return math.atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))


def pose2d_from_position_quaternion(x: float, y: float, qx: float, qy: float, qz: float,
                                    qw: float) -> Pose2D:
    """Planar pose from a 3-D position and orientation (z, roll and pitch dropped).

    Raises ValueError for NaN/inf values or a zero quaternion (the quaternion is normalised).
    """
    values = (x, y, qx, qy, qz, qw)
    if not all(math.isfinite(v) for v in values):
        raise ValueError('pose contains NaN or inf')
    norm = math.sqrt(qx * qx + qy * qy + qz * qz + qw * qw)
    if norm < 1e-6:
        raise ValueError('pose orientation is a zero quaternion')
    return Pose2D(float(x), float(y),
                  yaw_from_quaternion(qx / norm, qy / norm, qz / norm, qw / norm))


def planar_covariance(covariance) -> np.ndarray | None:
    """The (3, 3) x, y, yaw block of a row-major 6×6 pose covariance (geometry_msgs layout:
    x, y, z, roll, pitch, yaw); None when it is all zeros ("unknown" by convention)."""
    cov = np.asarray(covariance, dtype=np.float64).reshape(6, 6)
    planar = cov[np.ix_([0, 1, 5], [0, 1, 5])]
    return planar if np.any(planar) else None


def quaternion_from_yaw(theta: float) -> tuple[float, float, float, float]:
    """(x, y, z, w) of a rotation by ``theta`` [rad] about z."""
    return (0.0, 0.0, math.sin(theta / 2.0), math.cos(theta / 2.0))
