"""The layered grid: eq. (1) of the paper, field of view and range, clamping, LaserScan
conventions, the occupancy update and the grid's extent."""

from __future__ import annotations

import math

import numpy as np
import pytest
from mapping_helpers import LABELS, NS, cell, observe, plain_config, posterior, scan

from semantic_nav.geometry import Pose2D
from semantic_nav.mapping.grid import evidence_vector
from semantic_nav.mapping.mapper import SemanticMapper
from semantic_nav.mapping.synthetic import World, simulate_scan
from semantic_nav.semantic_map import logit, sigmoid


def eq1(p_obs: float, previous: float, prior: float) -> float:
    """Paper eq. (1): p_k(x_i | I_1:t) from the frame's p(x_i | I_t), the cell's previous
    estimate and the class prior, in probability form."""
    return 1.0 / (1.0 + (1 - p_obs) / p_obs * (1 - previous) / previous * prior / (1 - prior))


def test_eq1_against_the_log_odds_update_on_hand_computed_cells():
    mapper = SemanticMapper(plain_config(semantic={'clamp_min': -20.0, 'clamp_max': 20.0}),
                            LABELS)
    p = np.array([0.6, 0.25, 0.15, 0.0])
    expected = LABELS.prior.copy()
    for t in range(1, 4):
        # one beam along +x, return at 3.0 m
        observe(mapper, t * NS, scan([3.0], t * NS), post=posterior(p, t * NS))
        smap = mapper.snapshot()
        prob = smap.layer_probability()
        for k in range(3):
            expected[k] = eq1(p[k], expected[k], LABELS.prior[k])
        for x in (0.05, 1.05, 2.95):   # free cells passed by the beam
            r, c = cell(smap, x, 0.05)
            np.testing.assert_allclose(prob[:3, r, c], expected[:3], rtol=1e-5)
            # the stored evidence is the sum of logit(p) - logit(prior)
            np.testing.assert_allclose(smap.layers[:3, r, c],
                                       t * (logit(p[:3]) - logit(LABELS.prior[:3])),
                                       rtol=1e-5)
            assert smap.layers[3, r, c] == 0.0 and prob[3, r, c] == 0.0  # prior-0 class
    r, c = cell(smap, 3.05, 0.05)   # the hit cell is occupied, not a free cell of any class
    assert np.all(smap.layers[:, r, c] == 0)
    assert smap.occupancy[r, c] == pytest.approx(3 * math.log(0.7 / 0.3), rel=1e-5)


def test_uninformative_posterior_changes_nothing_because_the_prior_term_is_kept():
    mapper = SemanticMapper(plain_config(), LABELS)
    prior_like = LABELS.prior.copy()
    observe(mapper, NS, scan([3.0], NS), post=posterior(prior_like, NS))
    assert np.all(mapper.snapshot().layers == 0)
    # eq. (2) without the prior term would have pushed every possible layer down
    assert np.all(logit(prior_like[:3]) < 0)


def test_evidence_vector_floor_and_impossible_classes():
    v = evidence_vector(np.array([1.0, 0.0, 0.0, 0.0]), LABELS.prior, 1e-6)
    assert np.all(np.isfinite(v)) and v[3] == 0.0
    assert v[0] == pytest.approx(float(logit(1 - 1e-6) - logit(0.4)), rel=1e-5)


def test_clamping_bounds_every_layer():
    cfg = plain_config(semantic={'clamp_min': -2.0, 'clamp_max': 3.5})
    mapper = SemanticMapper(cfg, LABELS)
    p = np.array([0.97, 0.01, 0.02, 0.0])
    for t in range(1, 30):
        observe(mapper, t * NS, scan([3.0], t * NS), post=posterior(p, t * NS))
    smap = mapper.snapshot()
    r, c = cell(smap, 1.05, 0.05)
    assert smap.layers[0, r, c] == pytest.approx(3.5)
    assert smap.layers[1, r, c] == pytest.approx(-2.0)
    assert smap.layers[2, r, c] == pytest.approx(-2.0)
    assert smap.layers.max() <= 3.5 + 1e-6 and smap.layers.min() >= -2.0 - 1e-6
    # occupancy clamps at OctoMap's bounds
    assert smap.occupancy.max() == pytest.approx(float(logit(0.971)), rel=1e-4)
    assert smap.occupancy.min() == pytest.approx(float(logit(0.1192)), rel=1e-4)
    # clamping lets later evidence win back quickly (the paper's point): 3 contrary frames
    q = np.array([0.01, 0.97, 0.02, 0.0])
    for t in range(30, 33):
        observe(mapper, t * NS, scan([3.0], t * NS), post=posterior(q, t * NS))
    assert mapper.snapshot().label_map()[r, c] == LABELS.index('corridor')


def square_room(half: float) -> World:
    h = half
    return World(np.array([[-h, -h, h, -h], [h, -h, h, h], [h, h, -h, h], [-h, h, -h, -h]]))


def test_field_of_view_and_semantic_range():
    cfg = plain_config(semantic={'hfov': math.radians(60), 'max_range': 5.0,
                                 'camera_yaw': 0.0})
    mapper = SemanticMapper(cfg, LABELS)
    the_scan = simulate_scan(square_room(8.0), Pose2D(), NS, beams=720)
    observe(mapper, NS, the_scan, post=posterior([0.7, 0.1, 0.2, 0.0], NS))
    smap = mapper.snapshot()
    rows, cols = np.nonzero(np.any(smap.layers != 0, axis=0))
    x, y = smap.geometry.cell_to_world(rows, cols)
    bearing = np.degrees(np.arctan2(y, x))
    distance = np.hypot(x, y)
    half_cell = 0.5 * math.sqrt(2) * smap.geometry.resolution
    assert np.all(distance <= 5.0 + half_cell)
    # cells are traversed by in-view rays; a cell centre may lie up to half a cell off the ray
    slack = np.degrees(np.arcsin(np.minimum(1.0, half_cell / distance)))
    assert np.all(np.abs(bearing) <= 30.0 + slack)
    assert distance.max() > 4.8 and np.abs(bearing).max() > 28.0
    # the occupancy reaches the walls all around, outside the view too
    known_rows, known_cols = np.nonzero(smap.occupancy_known)
    kx, _ = smap.geometry.cell_to_world(known_rows, known_cols)
    assert kx.min() < -7.9 and kx.max() > 7.9
    # a camera looking left (90°) labels the other side
    left = SemanticMapper(cfg.with_section('semantic', camera_yaw=math.radians(90)), LABELS)
    observe(left, NS, the_scan, post=posterior([0.7, 0.1, 0.2, 0.0], NS))
    rows, cols = np.nonzero(np.any(left.snapshot().layers != 0, axis=0))
    x, y = smap.geometry.cell_to_world(rows, cols)
    assert np.all(y > -0.2) and np.median(np.degrees(np.arctan2(y, x))) == pytest.approx(90,
                                                                                      abs=5)


def test_each_cell_is_updated_once_per_scan():
    mapper = SemanticMapper(plain_config(), LABELS)
    # 200 beams fanning over 20° all cross the sensor's own cell and its neighbours
    observe(mapper, NS, scan(np.full(200, 4.0), NS, angle_min=math.radians(-10),
                             increment=math.radians(0.1)),
            post=posterior([0.7, 0.1, 0.2, 0.0], NS))
    smap = mapper.snapshot()
    r, c = cell(smap, 0.05, 0.05)
    assert smap.occupancy[r, c] == pytest.approx(math.log(0.4 / 0.6), rel=1e-5)
    assert smap.layers[0, r, c] == pytest.approx(float(logit(0.7) - logit(0.4)), rel=1e-5)


def test_laserscan_conventions():
    cfg = plain_config(occupancy={'max_range': 8.0, 'no_return_range': 2.0})
    mapper = SemanticMapper(cfg, LABELS)
    # beam i points at i × 45°: a return, negative, NaN, beyond range_max, +inf, beyond
    # occupancy.max_range, -inf, below range_min
    ranges = [3.0, -1.0, math.nan, 40.0, math.inf, 12.0, -math.inf, 0.05]
    the_scan = scan(ranges, NS, angle_min=0.0, increment=math.radians(45), range_max=30.0)
    observe(mapper, NS, the_scan)
    smap = mapper.snapshot()
    state = smap.occupancy_state()

    def along(deg, d):
        return state[cell(smap, d * math.cos(math.radians(deg)) + 0.001,
                          d * math.sin(math.radians(deg)) + 0.001)]

    assert along(0, 1.5) == 0 and along(0, 3.0) == 100          # a return
    assert along(90, 1.0) == -1                                  # NaN: ignored
    assert along(180, 1.5) == 0 and along(180, 3.0) == -1       # +inf: clears 2 m only
    assert along(270, 1.0) == -1                                 # -inf: ignored
    assert along(45, 1.0) == -1                                  # negative: ignored
    assert along(135, 1.5) == 0 and along(135, 3.0) == -1       # >= range_max: no return
    assert along(225, 7.5) == 0 and along(225, 9.0) == -1       # beyond max_range: free
    assert np.count_nonzero(state == 100) == 1                   # only the real return hit
    assert along(315, 1.0) == -1                                 # < range_min: ignored


def test_a_scan_without_usable_beams_is_rejected_and_counted():
    rejected = []
    mapper = SemanticMapper(plain_config(laser={'min_valid_beams': 3}), LABELS,
                            on_reject=lambda kind, problem: rejected.append(kind))
    observe(mapper, NS, scan([math.nan, -math.inf, 3.0], NS))
    assert rejected == ['scan_no_valid_beams']
    assert not mapper.snapshot().occupancy_known.any()


def test_growing_grid_keeps_cells_in_place():
    cfg = plain_config(grid={'extent': 'growing', 'size': (4.0, 4.0), 'grow_margin': 1.0})
    mapper = SemanticMapper(cfg, LABELS)
    observe(mapper, NS, scan([1.5], NS))
    first = mapper.snapshot()
    r, c = cell(first, 1.55, 0.05)
    assert first.occupancy_state()[r, c] == 100
    observe(mapper, 2 * NS, scan([9.0], 2 * NS, angle_min=math.pi), pose=Pose2D())
    grown = mapper.snapshot()
    assert grown.geometry.origin_x < -8.5
    assert grown.occupancy_state()[cell(grown, 1.55, 0.05)] == 100
    assert grown.occupancy_state()[cell(grown, -8.95, 0.05)] == 100
    # cell boundaries stay on the same lattice
    assert (grown.geometry.origin_x - first.geometry.origin_x) / 0.1 == pytest.approx(
        round((grown.geometry.origin_x - first.geometry.origin_x) / 0.1), abs=1e-6)


def test_fixed_grid_clips_rays_and_refuses_nothing():
    cfg = plain_config(grid={'extent': 'fixed', 'origin': (-2.0, -2.0), 'size': (4.0, 4.0)})
    mapper = SemanticMapper(cfg, LABELS)
    observe(mapper, NS, scan([10.0], NS))
    smap = mapper.snapshot()
    assert smap.geometry.width == 40 and smap.geometry.height == 40
    assert np.count_nonzero(smap.occupancy_state() == 0) == 20   # x = 0 .. 2 m, free
    assert np.count_nonzero(smap.occupancy_state() == 100) == 0


def test_label_map_threshold_and_unknown():
    cfg = plain_config(semantic={'label_threshold': 0.9})
    mapper = SemanticMapper(cfg, LABELS)
    observe(mapper, NS, scan([3.0], NS), post=posterior([0.6, 0.3, 0.1, 0.0], NS))
    smap = mapper.snapshot()
    r, c = cell(smap, 1.05, 0.05)
    assert smap.label_map()[r, c] == -1          # best class below the threshold
    assert smap.label_map(threshold=0.5)[r, c] == 0
    assert float(sigmoid(smap.layers[0, r, c] + logit(0.4))) == pytest.approx(0.6, rel=1e-4)
