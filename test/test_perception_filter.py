"""Eq. (2) on a hand-computed example, and the forward Bayes filter: dense/structured
agreement, impossible classes, no underflow, suppression of outliers, bounded switching."""

from __future__ import annotations

import numpy as np
import pytest

from semantic_perception.bayes_filter import (
    FilterError,
    PlaceFilter,
    single_frame_odds_bound,
    switch_frames_bound,
)
from semantic_perception.likelihood import CombinedLikelihood, LikelihoodError, NoEvidenceError


# -- eq. (2) -------------------------------------------------------------------------------
def test_combined_likelihood_hand_computed():
    # network over 4 categories, one forest; domain: kitchen (kitchen + kitchenette),
    # office (office), elevator (forest only). 'beach' belongs to no class.
    model = CombinedLikelihood(
        ['kitchen', 'office', 'elevator'], ['kitchen', 'kitchenette', 'office', 'beach'],
        {'kitchen': ['kitchen', 'kitchenette'], 'office': ['office']},
        {'elevator': 'elevator'}, ['elevator'])
    prob = np.array([0.1, 0.2, 0.3, 0.4])
    forest = np.array([0.6])
    # stacked (0.1, 0.2, 0.3, 0.4, 0.6) / 1.6
    np.testing.assert_allclose(model.stacked(prob, forest),
                               [0.0625, 0.125, 0.1875, 0.25, 0.375])
    # classes: kitchen 0.1875, office 0.1875, elevator 0.375 -> / 0.75
    np.testing.assert_allclose(model(prob, forest), [0.25, 0.25, 0.5])
    batch = model(np.stack([prob, prob]), np.stack([forest, [0.0]]))
    np.testing.assert_allclose(batch[1], [0.5, 0.5, 0.0])
    assert model.unobservable == ()


def test_unobservable_and_no_evidence():
    model = CombinedLikelihood(['a', 'b'], ['x', 'y'], {'a': ['x']}, {'b': 'b_forest'}, [])
    assert model.unobservable == ('b',)
    np.testing.assert_allclose(model(np.array([0.3, 0.7])), [1.0, 0.0])
    with pytest.raises(NoEvidenceError):
        model(np.array([0.0, 1.0]))
    with pytest.raises(LikelihoodError, match="'z' is not an output"):
        CombinedLikelihood(['a'], ['x'], {'a': ['z']}, {})


# -- the filter ----------------------------------------------------------------------------
def test_structured_transition_equals_dense_matrix():
    prior = np.array([0.1, 0.0, 0.3, 0.2, 0.4])
    dense = PlaceFilter.structured_transition(prior, 0.8)
    assert np.allclose(dense[[0, 2, 3, 4]].sum(axis=1), 1.0)
    a = PlaceFilter(prior, 0.8)
    b = PlaceFilter(prior, 0.8, transition=dense)
    rng = np.random.default_rng(0)
    for _ in range(50):
        lik = rng.random(5)
        a.update(lik)
        b.update(lik)
        np.testing.assert_allclose(a.posterior, b.posterior, rtol=1e-10, atol=1e-14)
    assert a.posterior[1] == 0.0


def test_impossible_classes_stay_at_zero_and_prior_is_the_start():
    f = PlaceFilter(np.array([2.0, 0.0, 1.0, 1.0]), 0.9, labels=['a', 'b', 'c', 'd'])
    np.testing.assert_allclose(f.posterior, [0.5, 0, 0.25, 0.25])
    for _ in range(20):
        f.update(np.array([0.01, 0.97, 0.01, 0.01]))
    assert f.posterior[1] == 0.0 and f.map_label in ('a', 'c', 'd')
    f.reset()
    np.testing.assert_allclose(f.posterior, [0.5, 0, 0.25, 0.25])
    assert f.entropy == pytest.approx(-(0.5 * np.log(0.5) + 0.5 * np.log(0.25)))


def test_no_underflow_and_recovery_after_a_very_long_stay():
    """Eq. (3)/(4) without transitions would lose class 1 for good after this."""
    f = PlaceFilter(np.ones(3), 0.95)
    for _ in range(20000):
        f.update(np.array([1.0, 1e-30, 1e-30]))
    assert f.map_index == 0 and np.all(np.isfinite(f.log_posterior))
    frames = 0
    while f.map_index != 1:
        f.update(np.array([1e-30, 1.0, 1e-30]))
        frames += 1
    assert frames <= 2


@pytest.mark.parametrize('stay, ratio, n', [(0.95, 3.0, 2), (0.95, 3.0, 13), (0.99, 1.5, 13),
                                            (0.9, 2.0, 220)])
def test_switching_happens_within_the_bound(stay, ratio, n):
    bound = switch_frames_bound(stay, ratio, n)
    f = PlaceFilter(np.ones(n), stay)
    old = np.ones(n)
    old[0] = ratio
    for _ in range(500):  # settle hard in place 0
        f.update(old)
    new = np.ones(n)
    new[1] = ratio
    frames = 0
    while f.map_index != 1:
        f.update(new)
        frames += 1
        assert frames <= bound, f'not switched after the bound of {bound} frames'
    # the bound is not vacuous: from a settled belief it takes at least half of it
    assert frames >= bound // 2


@pytest.mark.parametrize('stay, ratio, n', [(0.95, 3.0, 13), (0.9, 2.0, 220), (0.98, 5.0, 5)])
def test_isolated_misclassifications_are_suppressed(stay, ratio, n):
    f = PlaceFilter(np.ones(n), stay)
    true = np.ones(n)
    true[0] = ratio
    outlier = np.ones(n)
    outlier[3] = ratio  # looks exactly like a frame of another place
    ml_flips = map_flips = 0
    for t in range(400):
        lik = outlier if t % 7 == 6 else true
        settled = f.posterior[0]
        f.update(lik)
        ml_flips += int(np.argmax(lik) != 0)
        if t % 7 == 6 and t > 50:
            # the analytic bound says the outlier cannot overturn the settled belief
            assert single_frame_odds_bound(stay, ratio, n, settled) < 1
        map_flips += int(t > 50 and f.map_index != 0)
    assert ml_flips == 400 // 7 and map_flips == 0


def test_uninformative_frame_only_predicts():
    f = PlaceFilter(np.ones(3), 0.9)
    f.update(np.array([5.0, 1.0, 1.0]))
    before = f.posterior
    assert f.update(np.zeros(3)) is False
    after = f.posterior
    assert after[0] < before[0] and np.isclose(after.sum(), 1)


@pytest.mark.parametrize('kwargs, match', [
    ({'prior': np.zeros(3)}, 'not all zero'),
    ({'prior': np.array([1.0, np.nan])}, 'finite'),
    ({'stay_probability': 1.0}, r'\[0, 1\)'),
    ({'transition': np.ones((3, 3))}, 'sum to 1'),
])
def test_bad_configuration(kwargs, match):
    args = {'prior': np.ones(3), 'stay_probability': 0.9} | kwargs
    with pytest.raises(FilterError, match=match):
        PlaceFilter(**args)


def test_bad_likelihoods():
    f = PlaceFilter(np.ones(3), 0.9)
    with pytest.raises(FilterError, match='3 entries, the filter 3|entries'):
        f.update(np.ones(4))
    with pytest.raises(FilterError, match='finite'):
        f.update(np.array([1.0, np.nan, 1.0]))


def test_single_possible_class():
    f = PlaceFilter(np.array([0.0, 1.0]), 0.9)
    f.update(np.array([0.9, 0.1]))
    assert f.map_index == 1 and f.posterior[0] == 0
