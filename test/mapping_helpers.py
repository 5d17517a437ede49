"""Shared fixtures of the mapping tests: configs, label sets and small scenes."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from semantic_nav.geometry import Pose2D
from semantic_nav.mapping.config import MappingConfig, load_mapping_config
from semantic_nav.mapping.mapper import SemanticMapper
from semantic_nav.mapping.scan import LaserScan2D
from semantic_nav.semantic_map import MapLabels
from semantic_perception.common.posterior import PlacePosterior

DATA = Path(__file__).resolve().parent / 'data'
NS = 1_000_000_000

LABELS = MapLabels(('office', 'corridor', 'kitchen', 'lab'),
                   ('office', 'corridor', 'kitchen', 'lab'),
                   np.array([[255, 127, 0], [178, 223, 138], [51, 160, 44], [0, 0, 255]],
                            np.uint8),
                   np.array([0.4, 0.4, 0.2, 0.0]))
"""Four classes; ``lab`` is impossible (prior 0)."""


def plain_config(**sections) -> MappingConfig:
    """The shipped config with movement gating, scan matching and loop closure off, on a
    fixed 20 m × 20 m grid at 0.1 m around the origin (cells are easy to compute by hand)."""
    cfg = load_mapping_config()
    cfg = cfg.with_section('grid', extent='fixed', origin=(-10.0, -10.0), size=(20.0, 20.0),
                           resolution=0.1)
    cfg = cfg.with_section('integration', min_travel=0.0, min_rotation=0.0)
    cfg = cfg.with_section('semantic', min_travel=0.0, min_rotation=0.0)
    cfg = cfg.with_section('laser', min_valid_beams=1)
    cfg = cfg.with_section('scan_matching', enabled=False)
    cfg = cfg.with_section('loop_closure', enabled=False)
    for name, changes in sections.items():
        cfg = cfg.with_section(name, **changes)
    return cfg


def scan(ranges, stamp_ns: int, angle_min: float = 0.0, increment: float = math.radians(1),
         range_min: float = 0.1, range_max: float = 30.0, frame: str = 'laser') -> LaserScan2D:
    return LaserScan2D(stamp_ns, frame, angle_min, increment, range_min, range_max,
                       np.asarray(ranges, np.float32))


def posterior(p, stamp_ns: int, labels: MapLabels = LABELS) -> PlacePosterior:
    return PlacePosterior(stamp_ns, 'camera', labels.names, np.asarray(p, np.float64))


def observe(mapper: SemanticMapper, stamp_ns: int, the_scan: LaserScan2D,
            pose: Pose2D | None = None, post: PlacePosterior | None = None) -> None:
    """Odometry at the scan stamp (and a little after, so the scan is processed), the scan and
    optionally a posterior with the same stamp."""
    mapper.add_odometry(stamp_ns, pose if pose is not None else Pose2D())
    mapper.add_scan(the_scan)
    if post is not None:
        mapper.add_posterior(post)


def cell(smap, x: float, y: float) -> tuple[int, int]:
    rows, cols = smap.geometry.world_to_cell(x, y)
    return int(rows), int(cols)


def synthetic_drive(world, path, names: tuple[str, ...], beams: int = 180,
                    range_max: float = 15.0, seed: int = 0):
    """(index, stamp_ns, true pose, scan, region posterior) along ``path`` at 10 Hz: what the
    node and stack tests publish as odometry, LaserScan and place messages."""
    from semantic_nav.mapping import synthetic as syn

    rng = np.random.default_rng(seed)
    for i, p in enumerate(path):
        t = (i + 1) * 100_000_000
        pose = Pose2D(*p)
        yield (i, t, pose, syn.simulate_scan(world, pose, t, beams=beams, range_max=range_max,
                                             rng=rng),
               syn.region_posterior(world, pose, names, t))
