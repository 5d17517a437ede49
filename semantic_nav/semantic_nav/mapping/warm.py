"""Run a mapper's code paths once, in-process, before a node starts mapping.

Why: the first call of each numba kernel in a process loads its machine code from the cache
(or compiles it), and the first use of a lazily imported module imports it; both hold
Python's global interpreter lock for tens to hundreds of milliseconds. In a running
``semantic_mapper`` that happens at the first scan, the first loop-closure search, the first
re-render and the first room segmentation -- minutes apart -- and each time every other
thread of the process waits: the map -> odom broadcaster (``/tf``) misses its period, and the
scan that triggered it is late. :func:`warm_mapper` pays those costs at configure time
instead: a throwaway :class:`SemanticMapper` with the node's own configuration and classes
maps a short synthetic drive (a ring corridor driven a little more than once with drifting
odometry, so that loop closure searches, matches and re-renders run), takes a snapshot, and,
when rooms are segmented, segments its map once on a throwaway room worker.

``test/test_mapper_warm_up.py`` checks that after it another, longer drive through a fresh
mapper loads no kernel signature (``semantic_nav.warmup.kernel_signatures``) and imports no
module that the warm-up did not.

Pure core: no rclpy, no messages (the node converts the returned map once itself, so that the
message conversions are warm too).
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from semantic_nav.geometry import Pose2D
from semantic_nav.mapping.config import MappingConfig
from semantic_nav.mapping.graph_files import compose
from semantic_nav.mapping.mapper import SemanticMapper
from semantic_nav.mapping.synthetic import (
    corridor_loop_world,
    drifting_odometry,
    loop_path,
    region_posterior,
    simulate_scan,
)

if TYPE_CHECKING:
    from semantic_nav.rooms.worker import RoomResult
    from semantic_nav.semantic_map import SemanticMap

#: The warm-up world: a ring corridor (outer walls, m) with a lap (~30 m) longer than the
#: default loop closure ``min_travel`` (10 m), driven this many laps at ``_STEP`` m per scan.
_WIDTH, _HEIGHT, _CORRIDOR = 10.0, 7.0, 2.0
_LAPS, _STEP = 1.3, 0.2
#: Scans between map snapshots (the node publishes every ``publish_period``, 1 s at 10 Hz).
_PUBLISH_EVERY = 10


@dataclass
class WarmUp:
    """What :func:`warm_mapper` ran: ``scans`` mapped, ``seconds`` taken, the throwaway
    mapper's final ``map`` (its snapshot, for the caller's own conversions), its ``rooms``
    result (None without rooms) and ``loop_closures``."""

    scans: int
    seconds: float
    map: SemanticMap | None
    rooms: RoomResult | None
    loop_closures: int


def warm_mapper(config: MappingConfig, labels, room_configs: tuple | None = None,
                timeout_s: float = 60.0) -> WarmUp:
    """Map the warm-up drive with a throwaway mapper of ``config`` and ``labels`` (a
    LabelSet); with ``room_configs`` = (segmentation config, label config), also segment its
    map once into rooms (on a RoomWorker, as the node does, waiting at most ``timeout_s``).

    Exceptions propagate: a configuration that cannot map a plain corridor is better refused
    at start-up than at the first scan."""
    start = time.perf_counter()
    mapper = SemanticMapper(config, labels)
    world = corridor_loop_world(_WIDTH, _HEIGHT, _CORRIDOR, rng=np.random.default_rng(3),
                                pillars=4)
    truth = loop_path(_WIDTH, _HEIGHT, _CORRIDOR, step=_STEP, laps=_LAPS)
    # drift, so that the closures correct something and the re-render has keyframes to move
    odometry = drifting_odometry(truth, heading_bias=0.004, scale=1.03)
    mount = np.array(config.laser.mount, dtype=np.float64)
    rng = np.random.default_rng(0)
    names = tuple(labels.names)
    for i, (true_pose, odom) in enumerate(zip(truth, odometry)):
        stamp = (i + 1) * 100_000_000              # 10 Hz
        mapper.add_odometry(stamp, Pose2D(*odom))
        laser = Pose2D(*compose(true_pose, mount))
        mapper.add_scan(simulate_scan(world, laser, stamp, beams=360, range_max=12.0,
                                      noise=0.01, rng=rng,
                                      frame_id=config.laser.frame_id or 'laser'))
        mapper.add_posterior(region_posterior(world, Pose2D(*true_pose), names, stamp))
        mapper.map_from_odom()       # what the node reads after every scan and odometry
        mapper.robot_pose()
        if i % _PUBLISH_EVERY == _PUBLISH_EVERY - 1:
            # the node's map publication: settles (re-renders what closures moved)
            mapper.snapshot()
            mapper.keyframe_poses()
    # a closure that moves part of the map: the tile-wise re-render (a drive this short
    # may not move a keyframe beyond the thresholds by itself), then the whole-map one
    moved = mapper.keyframe_poses().copy()
    moved[0, :2] += 0.1
    mapper.rerender(moved[:1])
    mapper.rerender_all()
    smap = mapper.snapshot()
    rooms = None
    if room_configs is not None:
        rooms = _segment_once(mapper, smap, room_configs, timeout_s)
    return WarmUp(len(truth), time.perf_counter() - start, smap, rooms,
                  len(mapper.loop_closures))


def _segment_once(mapper: SemanticMapper, smap, room_configs: tuple, timeout_s: float):
    from semantic_nav.rooms.observations import mapper_observations
    from semantic_nav.rooms.worker import RoomWorker

    errors: list[Exception] = []
    worker = RoomWorker(*room_configs, on_error=errors.append)
    try:
        worker.submit(smap, mapper_observations(mapper), mapper.map_version)
        if not worker.idle(timeout_s):
            raise TimeoutError(f'room segmentation of the warm-up map took over {timeout_s} s')
        if errors:
            raise errors[0]
        return worker.take()
    finally:
        worker.stop()
