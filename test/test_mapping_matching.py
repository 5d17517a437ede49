"""Scan matching (correlative search + ICP, gates) and the real-data mapping results."""

from __future__ import annotations

import math

import numpy as np
import pytest
from mapping_helpers import DATA

from semantic_nav.geometry import Pose2D
from semantic_nav.mapping import synthetic as syn
from semantic_nav.mapping.carmen import read_carmen_log
from semantic_nav.mapping.commands import (
    carmen_config,
    compare_with_reference,
    feed_carmen,
    reference_map_agreement,
)
from semantic_nav.mapping.config import load_mapping_config
from semantic_nav.mapping.evaluation import align_se2, apply_se2, occupied_cells
from semantic_nav.mapping.mapper import SemanticMapper
from semantic_nav.mapping.scan import beam_lengths, hit_points
from semantic_nav.mapping.scan_matching import (
    MatchGates,
    ReferenceCloud,
    free_space_violation,
    match,
    transform,
)
from semantic_perception.common.labels import load_label_set

CONFIG = load_mapping_config()
GATES = MatchGates(60, 0.1, 0.6, 0.06, 0.02, 0.05)


def points(world, pose, beams=360):
    scan = syn.simulate_scan(world, Pose2D(*pose), 1, beams=beams, range_max=15.0)
    lengths, _ = beam_lengths(scan, CONFIG.occupancy)
    return hit_points(scan, lengths, CONFIG.laser), scan, lengths


def test_icp_and_correlative_search_recover_a_known_offset():
    world = syn.corridor_loop_world()
    ref_pts, _, _ = points(world, (5.0, 1.0, 0.0))
    query, _, _ = points(world, (5.4, 1.1, 0.08))
    reference = ReferenceCloud(ref_pts, 0.05)
    truth = np.array([0.4, 0.1, 0.08])
    for guess, window in [(np.zeros(3), (0.6, 0.6, math.radians(10))),
                          (np.array([-1.5, 0.3, -0.1]), (3.0, 3.0, math.radians(15)))]:
        result = match(query, reference, guess, window, 0.05, math.radians(0.5), 30, 0.3,
                       GATES)
        assert result.accepted, result.reason
        np.testing.assert_allclose(result.pose, truth, atol=0.02)


def test_featureless_corridor_is_refused_as_ambiguous():
    corridor = syn.World(np.array([[-50, -1, 50, -1], [-50, 1, 50, 1]], float))
    ref_pts, _, _ = points(corridor, (0, 0, 0))
    query, _, _ = points(corridor, (1.0, 0, 0))
    result = match(query, ReferenceCloud(ref_pts, 0.05), np.zeros(3),
                   (2.0, 0.5, math.radians(5)), 0.05, math.radians(0.5), 30, 0.3, GATES)
    assert not result.accepted
    assert 'degenerate' in result.reason or 'ambiguous' in result.reason


def test_free_space_violation_tells_aliased_alignments():
    world = syn.corridor_loop_world()
    _, scan, lengths = points(world, (10.0, 1.0, 0.0), beams=720)
    angles = scan.angles()
    reference = points(world, (12.0, 1.0, 0.0))[0] + np.array([2.0, 0.0])  # truth frame
    ok, n = free_space_violation(angles, lengths, reference)
    assert n > 100 and ok < 0.05
    # a box seen from its outside wrongly placed in the middle of the corridor: the query saw
    # that space free
    box = np.array([[x, y] for x in np.linspace(1, 3, 20) for y in (-0.3, 0.3)])
    bad, _ = free_space_violation(angles, lengths, np.vstack([reference[:40], box]))
    assert bad > 0.3
    assert transform(np.array([[1.0, 0.0]]), (0, 0, math.pi / 2))[0] == pytest.approx([0, 1])


def _map_log(name, **sections):
    log = read_carmen_log(DATA / 'carmen' / name)
    config = carmen_config(CONFIG, log)
    for section, changes in sections.items():
        config = config.with_section(section, **changes)
    mapper = SemanticMapper(config, load_label_set())
    feed_carmen(mapper, log)
    return log, mapper


@pytest.mark.slow
def test_loop_closures_remove_the_drift_of_the_raw_mit_csail_log():
    log, mapper = _map_log('mit-csail.clf.gz')
    reference = read_carmen_log(DATA / 'carmen' / 'csail-corrected.log.gz')
    odometry, estimate, pairs = compare_with_reference(log, reference,
                                                       mapper.scan_trajectory()[1])
    assert pairs == 406
    assert odometry.rms > 5.0                 # raw odometry drifts by metres
    assert estimate.rms < 0.4 and estimate.max < 1.0
    assert len(mapper.loop_closures) >= 20
    # and the map's walls fall onto the walls of the map built from the corrected poses
    raw_walls, our_walls = reference_map_agreement(log, reference, CONFIG, mapper.snapshot(),
                                                   mapper.scan_trajectory()[1])
    assert raw_walls[0] < 0.2 and our_walls[0] > 0.5 and our_walls[1] > 0.8
    # without loop closures, scan matching alone still leaves metres of error
    _, open_loop = _map_log('mit-csail.clf.gz', loop_closure={'enabled': False})
    _, drift, _ = compare_with_reference(log, reference, open_loop.scan_trajectory()[1])
    assert drift.rms > 2.0


@pytest.mark.slow
def test_corrected_logs_give_clean_maps():
    for name in ('aces-corrected.log.gz',):
        log, plain = _map_log(name, scan_matching={'enabled': False},
                              loop_closure={'enabled': False})
        _, slam = _map_log(name)
        # the SLAM back end must not degrade already corrected poses: its map is about as
        # crisp (a blurred or doubled wall has more occupied cells; a wrong closure, several
        # per cent more). It settles ~0.18 m rms from GMapping's poses, and the count moves
        # by about 1 % with numerically tiny changes of the matcher (11172-11330 measured
        # against 11173 with the poses as given)
        crisp = occupied_cells(slam.snapshot().occupancy_state())
        assert crisp <= 1.02 * occupied_cells(plain.snapshot().occupancy_state()), name
        _, estimate, _ = compare_with_reference(log, log, slam.scan_trajectory()[1])
        assert estimate.rms < 0.25, name


def test_alignment_helpers():
    rng = np.random.default_rng(0)
    a = rng.normal(size=(50, 3))
    t = np.array([1.0, -2.0, 0.7])
    b = apply_se2(t, a)
    np.testing.assert_allclose(align_se2(a, b), t, atol=1e-9)
