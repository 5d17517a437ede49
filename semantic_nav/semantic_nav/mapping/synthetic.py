"""Synthetic worlds for tests, benchmarks and demos of the mapper: wall segments, a simulated
planar laser, trajectories, drifting odometry and place posteriors from labelled regions.

Everything is deterministic given a ``numpy.random.Generator``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from semantic_nav.geometry import Pose2D
from semantic_nav.mapping.graph_files import between, compose
from semantic_nav.mapping.scan import LaserScan2D
from semantic_perception.common.posterior import PlacePosterior


@dataclass(frozen=True)
class World:
    """Walls as segments (M, 4) [x0, y0, x1, y1] and labelled axis-aligned regions."""

    walls: np.ndarray
    regions: tuple[tuple[str, float, float, float, float], ...] = ()
    """(class name, x_min, y_min, x_max, y_max)."""

    def region_at(self, x: float, y: float) -> str | None:
        for name, x0, y0, x1, y1 in self.regions:
            if x0 <= x <= x1 and y0 <= y <= y1:
                return name
        return None


def _box(x0, y0, x1, y1) -> list[list[float]]:
    return [[x0, y0, x1, y0], [x1, y0, x1, y1], [x1, y1, x0, y1], [x0, y1, x0, y0]]


def corridor_loop_world(width: float = 20.0, height: float = 12.0, corridor: float = 2.0,
                        rng: np.random.Generator | None = None, pillars: int = 24) -> World:
    """A rectangular ring corridor (outer walls ``width`` × ``height``, ``corridor`` wide)
    with small pillars against the walls so that scan matching is not degenerate. Regions:
    bottom leg ``corridor``, right leg ``kitchen``, top leg ``office``, left leg ``lobby``."""
    rng = rng if rng is not None else np.random.default_rng(7)
    walls = _box(0.0, 0.0, width, height) + _box(corridor, corridor, width - corridor,
                                                 height - corridor)
    for _ in range(pillars):
        side = int(rng.integers(4))
        s = 0.2 + 0.3 * rng.random()
        t = rng.random()
        if side == 0:
            x, y = 1.0 + t * (width - 2.0), 0.0
        elif side == 1:
            x, y = width - s, 1.0 + t * (height - 2.0)
        elif side == 2:
            x, y = 1.0 + t * (width - 2.0), height - s
        else:
            x, y = 0.0, 1.0 + t * (height - 2.0)
        walls += _box(x, y, x + s, y + s)
    c = corridor
    regions = (('corridor', 0.0, 0.0, width, c), ('kitchen', width - c, c, width, height - c),
               ('office', 0.0, height - c, width, height), ('lobby', 0.0, c, c, height - c))
    return World(np.array(walls, dtype=np.float64), regions)


def cast(world: World, pose: Pose2D, angles: np.ndarray, max_range: float) -> np.ndarray:
    """Ranges (N,) from ``pose`` along ``angles`` (in the sensor frame) to the nearest wall;
    ``inf`` where nothing is hit within ``max_range``."""
    a = pose.theta + np.asarray(angles, dtype=np.float64)
    dx, dy = np.cos(a)[:, None], np.sin(a)[:, None]
    w = world.walls
    ex, ey = (w[:, 2] - w[:, 0])[None], (w[:, 3] - w[:, 1])[None]
    ox, oy = (w[:, 0] - pose.x)[None], (w[:, 1] - pose.y)[None]
    denom = dx * ey - dy * ex
    with np.errstate(divide='ignore', invalid='ignore'):
        t = (ox * ey - oy * ex) / denom
        u = (ox * dy - oy * dx) / denom
    ok = (np.abs(denom) > 1e-12) & (t > 1e-9) & (u >= 0) & (u <= 1)
    t = np.where(ok, t, np.inf).min(axis=1)
    return np.where(t <= max_range, t, np.inf)


def simulate_scan(world: World, pose: Pose2D, stamp_ns: int, beams: int = 360,
                  fov: float = 2 * math.pi, range_max: float = 20.0, noise: float = 0.0,
                  rng: np.random.Generator | None = None, frame_id: str = 'laser'
                  ) -> LaserScan2D:
    """A LaserScan2D from ``pose`` (the laser pose); no return is +inf (REP-117)."""
    inc = fov / beams if fov >= 2 * math.pi - 1e-9 else fov / (beams - 1)
    a0 = -math.pi if fov >= 2 * math.pi - 1e-9 else -0.5 * fov
    angles = a0 + inc * np.arange(beams)
    ranges = cast(world, pose, angles, range_max)
    if noise > 0 and rng is not None:
        ranges = ranges + rng.normal(0.0, noise, ranges.shape)
    return LaserScan2D(stamp_ns, frame_id, a0, inc, 0.05, range_max,
                       ranges.astype(np.float32))


def loop_path(width: float = 20.0, height: float = 12.0, corridor: float = 2.0,
              step: float = 0.1, laps: float = 1.0) -> np.ndarray:
    """(N, 3) poses along the corridor centre line, counter-clockwise, heading along the path,
    starting in the bottom leg; corners are rounded by turning in place over a few steps."""
    h = 0.5 * corridor
    corners = [(h, h), (width - h, h), (width - h, height - h), (h, height - h)]
    pts = []
    total = 4 * (int(math.ceil(laps)) + 1)
    for leg in range(total):
        a = np.array(corners[leg % 4])
        b = np.array(corners[(leg + 1) % 4])
        n = max(1, int(round(np.linalg.norm(b - a) / step)))
        heading = math.atan2(b[1] - a[1], b[0] - a[0])
        for i in range(n):
            p = a + (b - a) * i / n
            pts.append((p[0], p[1], heading))
        # turn in place at the corner
        nxt = np.array(corners[(leg + 2) % 4])
        new_heading = math.atan2(nxt[1] - b[1], nxt[0] - b[0])
        turn = (new_heading - heading + math.pi) % (2 * math.pi) - math.pi
        for k in range(1, 6):
            pts.append((b[0], b[1], heading + turn * k / 6))
    # start in the middle of the bottom leg so the loop closes on a straight
    poses = np.array(pts)
    per_lap = len(poses) // (total // 4)
    start = int(np.argmin(np.abs(poses[:per_lap // 4, 0] - 0.5 * width)))
    return poses[start:start + int(round(laps * per_lap))]


def drifting_odometry(truth: np.ndarray, heading_bias: float = 0.0, scale: float = 1.0,
                      noise: tuple[float, float] = (0.0, 0.0),
                      rng: np.random.Generator | None = None) -> np.ndarray:
    """Odometry (N, 3) that integrates the true increments with a heading bias [rad/m], a
    scale error and Gaussian noise (sigma translation [m], rotation [rad] per step)."""
    out = np.zeros_like(truth)
    out[0] = truth[0]
    for i in range(1, len(truth)):
        d = between(truth[i - 1], truth[i])
        step = math.hypot(d[0], d[1])
        d = d * np.array([scale, scale, 1.0])
        d[2] += heading_bias * step
        if rng is not None and (noise[0] > 0 or noise[1] > 0):
            d[:2] += rng.normal(0.0, noise[0], 2)
            d[2] += rng.normal(0.0, noise[1])
        out[i] = compose(out[i - 1], d)
    return out


def region_posterior(world: World, pose: Pose2D, names: tuple[str, ...], stamp_ns: int,
                     confidence: float = 0.8, frame_id: str = 'camera') -> PlacePosterior:
    """A posterior that puts ``confidence`` on the class of the region the robot is in (the
    rest spread evenly), uniform outside every region."""
    k = len(names)
    region = world.region_at(pose.x, pose.y)
    if region is None or region not in names:
        p = np.full(k, 1.0 / k)
    else:
        p = np.full(k, (1.0 - confidence) / max(k - 1, 1))
        p[names.index(region)] = confidence
    return PlacePosterior(stamp_ns, frame_id, names, p / p.sum())


def drifted_log(log, heading_bias: float, scale: float, noise: tuple[float, float] = (0.0, 0.0),
                rng: np.random.Generator | None = None):
    """A copy of a :class:`~semantic_nav.mapping.carmen.CarmenLog` whose robot poses are
    :func:`drifting_odometry` of its own (a corrected log turned into a drifting one: the
    drift a SLAM back end must remove, with the original poses as ground truth)."""
    import dataclasses

    odometry = drifting_odometry(log.robot_poses(), heading_bias, scale, noise, rng)
    scans = [dataclasses.replace(s, robot_pose=Pose2D(*p)) for s, p in zip(log.scans, odometry)]
    return dataclasses.replace(log, scans=scans, odometry=[])
