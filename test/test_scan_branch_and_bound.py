"""The correlative search: the kept likelihood grid, its pooled levels, and branch and bound
against the exhaustive search over the same discretisation."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.ndimage import distance_transform_edt

from semantic_nav.geometry import Pose2D
from semantic_nav.mapping import synthetic as syn
from semantic_nav.mapping.config import load_mapping_config
from semantic_nav.mapping.correlative import (
    KERNEL_RADIUS,
    LikelihoodGrid,
    levels_for,
    search,
    window_levels,
)
from semantic_nav.mapping.scan import beam_lengths, hit_points

CONFIG = load_mapping_config()


def test_the_grid_is_the_distance_transform_field_within_the_kernel_radius():
    rng = np.random.default_rng(0)
    points = rng.uniform(-3, 3, (300, 2))
    grid = LikelihoodGrid(points, 0.1)
    occupied = np.zeros(grid.shape, bool)
    rows = np.floor((points[:, 1] - grid.y0) / 0.1).astype(int)
    cols = np.floor((points[:, 0] - grid.x0) / 0.1).astype(int)
    occupied[rows, cols] = True
    d = distance_transform_edt(~occupied)
    expected = np.exp(-0.5 * d ** 2).astype(np.float32)
    inside = d <= KERNEL_RADIUS
    np.testing.assert_array_equal(grid.field[inside], expected[inside])
    assert np.all(grid.field[~inside] == 0) and np.all(expected[~inside] < 4e-6)


def test_pooled_levels_hold_the_block_maxima():
    rng = np.random.default_rng(1)
    grid = LikelihoodGrid(rng.uniform(-2, 2, (80, 2)), 0.1)
    stack = grid.stack(3)
    field = grid.field
    h, w = field.shape
    for level in range(4):
        size = 1 << level
        for r, c in rng.integers(0, [h, w], (50, 2)):
            assert stack[level, r, c] == field[r:r + size, c:c + size].max()


def _random_case(rng):
    reference = rng.uniform(-6, 6, (int(rng.integers(40, 400)), 2))
    pick = rng.choice(len(reference), int(rng.integers(20, 150)))
    truth = rng.normal(0, [0.4, 0.4, 0.1])
    c, s = math.cos(truth[2]), math.sin(truth[2])
    local = reference[pick] - truth[:2]
    query = np.column_stack((c * local[:, 0] + s * local[:, 1],
                             -s * local[:, 0] + c * local[:, 1]))
    query += rng.normal(0, 0.02, query.shape)
    window = (rng.uniform(0.1, 2.5), rng.uniform(0.1, 2.5), math.radians(rng.uniform(0, 12)))
    return reference, query, rng.normal(0, 0.2, 3), window


@pytest.mark.parametrize('seed', range(6))
def test_branch_and_bound_finds_the_exhaustive_best_on_random_cases(seed):
    rng = np.random.default_rng(seed)
    for _ in range(8):
        reference, query, centre, window = _random_case(rng)
        grid = LikelihoodGrid(reference, float(rng.choice([0.05, 0.1])))
        step = math.radians(float(rng.choice([0.5, 1.0])))
        full = search(grid, query, centre, window, step, 'exhaustive', distinct=(10, 2))
        fast = search(grid, query, centre, window, step, 'bnb', distinct=(10, 2))
        assert fast.score == full.score
        assert fast.runner_up == full.runner_up           # the distinct best too
        if fast.score > full.runner_up:
            # the best pose is unique here (a tie could pick another)
            np.testing.assert_allclose(fast.pose, full.pose, atol=1e-12)
        # a runner-up searched only within a margin of the best: the same, or both bounded
        full = search(grid, query, centre, window, step, 'exhaustive', (10, 2), margin=0.05)
        fast = search(grid, query, centre, window, step, 'bnb', (10, 2), margin=0.05)
        assert (fast.runner_up, fast.runner_up_is_bound) == (full.runner_up,
                                                             full.runner_up_is_bound)
        if fast.runner_up_is_bound:
            assert fast.runner_up == pytest.approx(0.95 * fast.score)


def test_branch_and_bound_needs_a_fraction_of_the_evaluations_on_a_real_scan():
    world = syn.corridor_loop_world(width=30.0, height=20.0, corridor=4.0,
                                    rng=np.random.default_rng(2), pillars=30)
    points = []
    for pose in ((5.0, 2.0, 0.0), (6.5, 2.2, 0.3)):
        scan = syn.simulate_scan(world, Pose2D(*pose), 1, beams=360, range_max=15.0)
        lengths, _ = beam_lengths(scan, CONFIG.occupancy)
        points.append(hit_points(scan, lengths, CONFIG.laser))
    reference, query = points
    grid = LikelihoodGrid(reference, 0.1)
    truth = np.array([1.5, 0.2, 0.3])
    guess = truth + np.array([0.9, -0.7, 0.1])
    window = (3.0, 3.0, math.radians(15))
    full = search(grid, query, guess, window, math.radians(1), 'exhaustive')
    fast = search(grid, query, guess, window, math.radians(1), 'bnb')
    assert fast.score == full.score
    np.testing.assert_allclose(fast.pose, full.pose)
    np.testing.assert_allclose(fast.pose, truth, atol=0.15)
    assert full.evaluations >= 10 * fast.evaluations


def test_degenerate_inputs_give_a_score_not_an_error():
    grid = LikelihoodGrid(np.zeros((0, 2)), 0.1)
    result = search(grid, np.array([[1.0, 0.0], [0.0, 1.0]]), np.zeros(3), (0.5, 0.5, 0.1),
                    math.radians(1))
    assert result.score == 0.0 and np.all(np.isfinite(result.pose))
    with pytest.raises(ValueError, match='method'):
        search(grid, np.zeros((1, 2)), np.zeros(3), (0.5, 0.5, 0.1), 0.1, method='fast')
    assert levels_for(0, 0) == 0 and levels_for(6, 6) == 3 and levels_for(10_000, 1) == 7
    # window_levels: levels_for of the window's offsets in cells (negative windows: none)
    assert window_levels((0.6, 0.3, 0.1), 0.1) == levels_for(6, 3) == 3
    assert window_levels((-1.0, 0.0, 0.0), 0.1) == 0
