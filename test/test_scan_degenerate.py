"""Degenerate scans (all beams at max range, a featureless corridor, two points) give refused
matches with a named reason, counted in the mapper's statistics, and never move the estimate
away from the odometry."""

from __future__ import annotations

import math

import numpy as np
from mapping_helpers import LABELS, NS, scan

from semantic_nav.geometry import Pose2D
from semantic_nav.mapping import synthetic as syn
from semantic_nav.mapping.config import load_mapping_config
from semantic_nav.mapping.mapper import SemanticMapper
from semantic_nav.mapping.scan_matching import MatchGates, ReferenceCloud, match
from semantic_nav.replay.laser_odometry import LaserOdometry

GATES = MatchGates(60, 0.1, 0.6, 0.06, 0.02, 0.05)
CONFIG = load_mapping_config().with_section('laser', min_valid_beams=1)


def _drive(mapper: SemanticMapper, scans, step: float = 0.6) -> np.ndarray:
    """Odometry straight along x, ``step`` m per scan; returns the odometry poses (N, 3)."""
    poses = []
    for i, ranges in enumerate(scans):
        t = (i + 1) * NS
        pose = Pose2D(i * step, 0.0, 0.0)
        mapper.add_odometry(t, pose)
        mapper.add_scan(scan(ranges, t, angle_min=-math.pi / 2, increment=math.radians(1),
                             range_max=30.0))
        mapper.add_odometry(t + NS // 2, pose)
        poses.append(pose.as_array())
    mapper.flush()
    return np.array(poses)


def _no_jump(mapper: SemanticMapper, odometry: np.ndarray) -> None:
    """The keyframe estimate is the odometry (no factor but the odometry moved it)."""
    np.testing.assert_allclose(mapper.keyframe_poses(), odometry[:mapper.num_keyframes],
                               atol=1e-6)


def test_scans_at_max_range_refuse_every_match_and_keep_the_odometry():
    mapper = SemanticMapper(CONFIG, LABELS)
    odometry = _drive(mapper, [np.full(181, 30.0, np.float32)] * 6)
    assert mapper.num_keyframes == 6 and mapper.stats.sequential_matches == 0
    assert mapper.stats.match_refused['sequential/too_few_points'] == 5
    _no_jump(mapper, odometry)


def test_two_point_scans_are_refused_for_too_few_points():
    ranges = np.full(181, np.inf, np.float32)
    ranges[[60, 120]] = 3.0
    mapper = SemanticMapper(CONFIG, LABELS)
    odometry = _drive(mapper, [ranges] * 5)
    assert mapper.stats.match_refused == {'sequential/too_few_points': 4}
    _no_jump(mapper, odometry)


def test_a_featureless_corridor_is_refused_as_degenerate_in_the_mapper():
    corridor = syn.World(np.array([[-100, -1, 100, -1], [-100, 1, 100, 1]], float))
    scans = [syn.simulate_scan(corridor, Pose2D(0.6 * i, 0, 0), 1, beams=360,
                               range_max=15.0).ranges for i in range(6)]
    mapper = SemanticMapper(CONFIG, LABELS)
    poses = []
    for i, ranges in enumerate(scans):
        t = (i + 1) * NS
        pose = Pose2D(0.6 * i, 0.0, 0.0)
        mapper.add_odometry(t, pose)
        mapper.add_scan(scan(ranges, t, angle_min=-math.pi, increment=2 * math.pi / 360,
                             range_max=15.0))
        mapper.add_odometry(t + NS // 2, pose)
        poses.append(pose.as_array())
    mapper.flush()
    refused = mapper.stats.match_refused
    assert sum(refused.values()) == mapper.num_keyframes - 1 == 5
    assert set(refused) <= {'sequential/degenerate', 'sequential/ambiguous'}
    _no_jump(mapper, np.array(poses))


def test_match_names_the_gate_that_refused_it():
    corridor = syn.World(np.array([[-50, -1, 50, -1], [-50, 1, 50, 1]], float))
    cfg = load_mapping_config()
    from semantic_nav.mapping.scan import beam_lengths, hit_points

    def points(pose):
        s = syn.simulate_scan(corridor, Pose2D(*pose), 1, beams=360, range_max=15.0)
        return hit_points(s, beam_lengths(s, cfg.occupancy)[0], cfg.laser)

    reference = ReferenceCloud(points((0, 0, 0)), 0.05)
    refused = match(points((1.0, 0, 0)), reference, np.zeros(3), (2.0, 0.5, math.radians(5)),
                    0.05, math.radians(0.5), 30, 0.3, GATES)
    assert not refused.accepted and refused.kind in ('degenerate', 'ambiguous')
    assert refused.kind in refused.reason
    two = match(np.array([[1.0, 0.0], [0.0, 1.0]]), reference, np.zeros(3), (0.3, 0.3, 0.1),
                0.05, math.radians(0.5), 30, 0.3, GATES)
    assert two.kind == 'too_few_points' and 'too few points' in two.reason
    far = match(points((1.0, 0, 0)), reference, np.array([1e5, 0.0, 0.0]), (0.3, 0.3, 0.1),
                0.05, math.radians(0.5), 30, 0.3, GATES)
    assert far.kind == 'out_of_reach' and np.all(far.pose == [1e5, 0.0, 0.0])


def test_laser_odometry_keeps_its_guess_on_scans_without_structure():
    lo = LaserOdometry(load_mapping_config())
    for i in range(5):
        out = lo.add_scan(scan(np.full(181, np.inf, np.float32), (i + 1) * NS // 10))
        assert out is not None and out[1].distance_to(Pose2D()) == 0.0
    assert lo.stats.matched == 0 and lo.stats.too_few_points == 4
