"""Degenerate scans (all beams at max range, a featureless corridor, two points) give refused
matches with a named reason, counted in the mapper's statistics, and never move the estimate
away from the odometry where they carry no information; a corridor still corrects the
heading and the offset across it (the directions it does constrain)."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest
from mapping_helpers import LABELS, NS, scan

from semantic_nav.geometry import Pose2D
from semantic_nav.mapping import synthetic as syn
from semantic_nav.mapping.config import load_mapping_config
from semantic_nav.mapping.graph_files import compose
from semantic_nav.mapping.mapper import SemanticMapper
from semantic_nav.mapping.scan_matching import (
    MatchGates,
    MatchResult,
    ReferenceCloud,
    constrained_information,
    match,
)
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


def _corridor_scans(poses, ranges_max=15.0):
    corridor = syn.World(np.array([[-100, -1, 100, -1], [-100, 1, 100, 1]], float))
    return [syn.simulate_scan(corridor, Pose2D(*p), 1, beams=360, range_max=ranges_max).ranges
            for p in poses]


def test_a_corridor_corrects_the_odometry_heading_but_not_its_travel():
    """A degenerate match still measures the heading and the offset across the corridor: the
    estimate follows the scans there and the odometry along the corridor (no jump)."""
    truth = np.array([(0.6 * i, 0.0, 0.0) for i in range(8)])
    bias = math.radians(1.0)          # odometry turns 1° a step and reports 0.7 m for 0.6 m
    odometry = [np.zeros(3)]
    for _ in range(len(truth) - 1):
        odometry.append(compose(odometry[-1], np.array([0.7, 0.0, bias])))
    mapper = SemanticMapper(CONFIG, LABELS)
    for i, (ranges, pose) in enumerate(zip(_corridor_scans(truth), odometry)):
        t = (i + 1) * NS
        mapper.add_odometry(t, Pose2D(*pose))
        mapper.add_scan(scan(ranges, t, angle_min=-math.pi, increment=2 * math.pi / 360,
                             range_max=15.0))
        mapper.add_odometry(t + NS // 2, Pose2D(*pose))
    mapper.flush()
    stats = mapper.stats
    assert mapper.num_keyframes == len(truth)
    assert stats.sequential_matches == 0
    assert stats.match_refused['sequential/degenerate'] == stats.sequential_constrained > 0
    est = mapper.keyframe_poses()
    # the odometry's heading is off by 7° at the end, its cross-track position by 0.3 m
    assert math.degrees(odometry[-1][2]) == pytest.approx(7.0)
    assert np.max(np.abs(np.degrees(est[:, 2]))) < 0.3
    assert np.max(np.abs(est[:, 1])) < 0.03
    # along the corridor the scans say nothing: each step keeps the odometry's 0.7 m
    steps = np.hypot(*np.diff(est[:, :2], axis=0).T)
    np.testing.assert_allclose(steps, 0.7, atol=0.01)


def test_constrained_information_leaves_the_weak_axis_to_the_odometry():
    """The factor's information, in GTSAM's between-factor error coordinates: a pose moved
    along the Hessian's weak axis (in the reference frame) costs nothing, across it or in
    heading the configured sigma; a Hessian without heading information gives no factor."""
    import gtsam

    theta = math.radians(70.0)
    axis = np.array([math.cos(0.3), math.sin(0.3)])      # the corridor in the reference frame
    across = np.array([-axis[1], axis[0]])
    hessian = np.zeros((3, 3))
    hessian[:2, :2] = 400.0 * np.outer(across, across) + 0.01 * np.outer(axis, axis)
    hessian[2, 2] = 400.0 * 4.0                            # points ~2 m away
    z = np.array([1.0, 2.0, theta])
    result = MatchResult(False, z, hessian=hessian, kind='degenerate')
    sigma = (0.05, 0.05, 0.02)
    info = constrained_information(result, sigma, 2.0, 0.02)
    factor = gtsam.BetweenFactorPose2(0, 1, gtsam.Pose2(*z),
                                      gtsam.noiseModel.Gaussian.Information(info))

    def cost(offset, dtheta=0.0):
        values = gtsam.Values()
        values.insert(0, gtsam.Pose2())
        values.insert(1, gtsam.Pose2(z[0] + offset[0], z[1] + offset[1], theta + dtheta))
        return 2.0 * factor.error(values)                  # squared Mahalanobis distance

    assert cost(0.5 * axis) < 1e-3
    assert cost(0.05 * across) == pytest.approx(1.0, rel=1e-3)
    assert cost(np.zeros(2), 0.02) == pytest.approx(1.0, rel=1e-3)
    no_heading = hessian.copy()
    no_heading[2, 2] = 0.0
    assert constrained_information(replace(result, hessian=no_heading), sigma, 2.0,
                                   0.02) is None
    assert constrained_information(replace(result, hessian=None), sigma, 2.0, 0.02) is None
