"""A simulated planar laser scanner: exact ray casting against the floor's obstacle rectangles.

Ranges follow REP-117: a beam with no return within ``range_max`` reads ``+inf``; a dropped
reading (dust, glass) reads ``NaN``. Gaussian range noise is added to returns.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class LaserConfig:
    beams: int = 360
    angle_min: float = -np.pi
    """First beam angle in the laser frame [rad]; beams cover ``beams * angle_increment``."""
    angle_increment: float = 2 * np.pi / 360
    range_min: float = 0.05
    range_max: float = 12.0
    noise: float = 0.01
    """Range noise standard deviation [m]."""
    dropout: float = 0.002
    """Probability that a reading is NaN."""
    rate_hz: float = 10.0

    @property
    def angles(self) -> np.ndarray:
        return self.angle_min + self.angle_increment * np.arange(self.beams)


def cast(obstacles: np.ndarray, origin: tuple[float, float], directions: np.ndarray,
         max_range: float) -> np.ndarray:
    """Distance [m] from ``origin`` along unit ``directions`` (B, 2) to the first obstacle
    rectangle (R, 4: x0, y0, x1, y1); ``inf`` beyond ``max_range``. An origin inside a
    rectangle reads 0."""
    ox, oy = origin
    # only rectangles that can be within range
    near = ((obstacles[:, 2] >= ox - max_range) & (obstacles[:, 0] <= ox + max_range)
            & (obstacles[:, 3] >= oy - max_range) & (obstacles[:, 1] <= oy + max_range))
    rects = obstacles[near]
    if rects.size == 0:
        return np.full(len(directions), np.inf)
    dx = directions[:, 0:1]
    dy = directions[:, 1:2]
    # avoid 0/0: a beam parallel to a slab never enters it unless it starts inside
    dx = np.where(np.abs(dx) < 1e-12, 1e-12, dx)
    dy = np.where(np.abs(dy) < 1e-12, 1e-12, dy)
    tx0 = (rects[None, :, 0] - ox) / dx
    tx1 = (rects[None, :, 2] - ox) / dx
    ty0 = (rects[None, :, 1] - oy) / dy
    ty1 = (rects[None, :, 3] - oy) / dy
    t_enter = np.maximum(np.minimum(tx0, tx1), np.minimum(ty0, ty1))
    t_exit = np.minimum(np.maximum(tx0, tx1), np.maximum(ty0, ty1))
    hit = (t_exit >= np.maximum(t_enter, 0.0))
    t = np.where(hit, np.maximum(t_enter, 0.0), np.inf)
    ranges = t.min(axis=1)
    ranges[ranges > max_range] = np.inf
    return ranges


def scan(obstacles: np.ndarray, pose: np.ndarray, config: LaserConfig,
         rng: np.random.Generator) -> np.ndarray:
    """(beams,) float32 ranges of a scan taken at world pose (x, y, θ) [m, m, rad]."""
    x, y, theta = pose
    angles = theta + config.angles
    dirs = np.stack([np.cos(angles), np.sin(angles)], axis=1)
    ranges = cast(obstacles, (x, y), dirs, config.range_max)
    finite = np.isfinite(ranges)
    ranges[finite] += rng.normal(0.0, config.noise, int(finite.sum()))
    ranges[finite & (ranges > config.range_max)] = np.inf
    ranges[finite & (ranges < config.range_min)] = config.range_min
    ranges[rng.random(config.beams) < config.dropout] = np.nan
    return ranges.astype(np.float32)
