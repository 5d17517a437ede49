"""Eq. (6) and its soft form, checked against hand computations."""

from __future__ import annotations

import numpy as np
import pytest

from object_boost.boost import boost, top_k
from object_boost.nyu import OccurrenceCounts
from object_boost.priors import (
    ClassMapping,
    MissingPriorError,
    PlaceSceneMap,
    build_place_priors,
    table_from_counts,
)


def test_eq6_matches_a_hand_computation():
    # p(c | pi) for two patches over 4 classes, p(c | kitchen) over the same classes.
    p = np.array([[0.50, 0.30, 0.15, 0.05],
                  [0.10, 0.10, 0.10, 0.70]])
    prior = np.array([0.10, 0.20, 0.60, 0.10])
    # patch 0: products 0.05, 0.06, 0.09, 0.005 -> sum 0.205
    # patch 1: products 0.01, 0.02, 0.06, 0.07  -> sum 0.16
    expected = np.array([[0.05 / 0.205, 0.06 / 0.205, 0.09 / 0.205, 0.005 / 0.205],
                         [0.01 / 0.16, 0.02 / 0.16, 0.06 / 0.16, 0.07 / 0.16]])
    out = boost(p, prior)
    np.testing.assert_allclose(out, expected, rtol=1e-12)
    np.testing.assert_allclose(out.sum(axis=1), 1.0)
    # The prior changes the winner of patch 0 (class 0 -> class 2), not of patch 1.
    assert out.argmax(axis=1).tolist() == [2, 3]


def test_uniform_prior_changes_nothing():
    rng = np.random.default_rng(1)
    p = rng.dirichlet(np.ones(10), size=7)
    np.testing.assert_allclose(boost(p, np.full(10, 0.1)), p, rtol=1e-12)


def test_boost_rejects_mismatched_or_zero_priors():
    p = np.full((2, 3), 1 / 3)
    with pytest.raises(ValueError, match='do not match'):
        boost(p, np.ones(4) / 4)
    with pytest.raises(ValueError, match='> 0'):
        boost(p, np.array([0.5, 0.5, 0.0]))
    with pytest.raises(ValueError, match='> 0'):
        boost(p, np.array([0.5, np.nan, 0.5]))


def test_top_k_is_sorted_and_orders_ties_by_index():
    p = np.array([[0.1, 0.4, 0.2, 0.4],
                  [0.7, 0.05, 0.2, 0.05]])
    idx, val = top_k(p, 3)
    assert idx.tolist() == [[1, 3, 2], [0, 2, 1]]  # ties in index order, also at the cut
    big, _ = top_k(np.tile(p, (1, 5)), 17)  # the sorting path gives the same order
    assert big[0, :3].tolist() == [1, 3, 5]
    np.testing.assert_allclose(val, [[0.4, 0.4, 0.2], [0.7, 0.2, 0.05]])
    idx, _ = top_k(p, 10)  # capped at the number of classes
    assert idx.shape == (2, 4)


C = tuple(f'n0000000{i}' for i in range(5))  # five categories c0..c4 (wnid-shaped ids)


def _toy_priors(default: float = 0.01):
    """Two scenes, three NYU classes, five categories -- small enough to compute by hand."""
    counts = OccurrenceCounts(
        level='toy', classes=('bed', 'props', 'wall'), scenes=('bedroom', 'kitchen'),
        counts=np.array([[8, 4, 10], [0, 10, 10]]), images=np.array([10, 10]),
        all_images=np.array([10, 10]), statistic='presence', min_pixels=1)
    mapping = {'bed': ClassMapping({'bed': (C[0],)}),
               'props': ClassMapping({'cup': (C[1], C[2]), 'pan': (C[2],)})}
    table = table_from_counts(counts, mapping, {})
    places = PlaceSceneMap('home', {'bedroom': ('bedroom',), 'kitchen': ('kitchen',),
                                    'hall': ()})
    return build_place_priors(table, places, C, default)


def test_place_priors_match_a_hand_computation():
    priors = _toy_priors(default=0.01)
    # bedroom: o = (8, 4, 10)/22 over bed, props, wall; wall maps to nothing.
    # mapped mass 12/22: q(c0) = 8/12; props 4/12 shared by 2 names: cup -> c1, c2 (1/4 each
    # of the props share), pan -> c2 (1/2): q(c1) = 4/12 * 1/4, q(c2) = 4/12 * 3/4.
    q = np.array([8 / 12, 4 / 12 / 4, 4 / 12 * 3 / 4, 0, 0])
    np.testing.assert_allclose(priors.row('bedroom'), (1 - 5 * 0.01) * q + 0.01)
    # kitchen: only props are mapped: q = (0, 1/4, 3/4, 0, 0)
    q = np.array([0, 0.25, 0.75, 0, 0])
    np.testing.assert_allclose(priors.row('kitchen'), 0.95 * q + 0.01)
    # a place mapped to no scene is neutral
    np.testing.assert_allclose(priors.row('hall'), np.full(5, 0.2))
    np.testing.assert_allclose(priors.matrix.sum(axis=1), 1.0)
    assert priors.matrix.min() >= 0.01 - 1e-15


def test_map_and_soft_priors_from_a_posterior():
    priors = _toy_priors()
    labels = ('kitchen', 'bedroom', 'hall')
    post = np.array([0.6, 0.3, 0.1])
    prior, used = priors.prior(labels, post, 'map')
    assert used == 'kitchen'
    np.testing.assert_array_equal(prior, priors.row('kitchen'))
    soft, used = priors.prior(labels, post, 'soft')
    assert used == 'soft:kitchen'
    expected = 0.6 * priors.row('kitchen') + 0.3 * priors.row('bedroom') + \
        0.1 * priors.row('hall')
    np.testing.assert_allclose(soft, expected)
    # eq. (6) with the soft prior, by hand for one patch
    p = np.array([[0.2, 0.2, 0.2, 0.2, 0.2]])
    np.testing.assert_allclose(boost(p, soft), (expected / expected.sum())[None, :])


def test_posterior_with_an_unmapped_place_is_refused():
    priors = _toy_priors()
    with pytest.raises(MissingPriorError, match="no object prior for place 'garage'"):
        priors.prior(('kitchen', 'garage'), np.array([0.5, 0.5]))
    with pytest.raises(ValueError, match='mode'):
        priors.prior(('kitchen',), np.array([1.0]), 'median')
