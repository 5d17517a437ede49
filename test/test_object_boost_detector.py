"""The pipeline proposals -> crops -> classifier -> boost, with known classifier confusions."""

from __future__ import annotations

import numpy as np
import pytest
from object_boost_fakes import (
    COFFEE_MUG,
    KITCHEN_CONFUSIONS,
    MICROWAVE,
    REFRIGERATOR,
    WASHBASIN,
    FakeClassifier,
    make_scene,
    office_priors,
)

from object_boost.annotate import annotate
from object_boost.classifier import (
    NO_WEIGHTS_MESSAGE,
    ClassifierError,
    ClassifierSpec,
    ClassifierUnavailable,
    imagenet_categories,
    load_classifier,
)
from object_boost.detector import ObjectBooster, check_boxes, crop_boxes
from object_boost.priors import MissingPriorError
from object_boost.proposals import ProposalError, ProposalSettings, box_iou
from semantic_perception.categories import parse_category_text
from semantic_perception.common.posterior import PlacePosterior


@pytest.fixture(scope='module')
def priors():
    return office_priors()


@pytest.fixture
def fake():
    return FakeClassifier(KITCHEN_CONFUSIONS)


def test_kitchen_objects_are_recognised_once_the_place_is_known(priors, fake):
    objects = [REFRIGERATOR, MICROWAVE, COFFEE_MUG, WASHBASIN]
    image, boxes = make_scene(5, count=4, colours=[fake.palette[w] for w in objects])
    booster = ObjectBooster(fake, priors, batch_size=16)
    result = booster.detect(image, place='kitchen')
    assert result.boosted and result.place == 'kitchen'
    assert result.before.shape == (len(result), 1000)
    assert max(fake.calls) <= 16  # batched
    cats = imagenet_categories()
    top = result.top(5)
    for wnid, box in zip(objects, boxes):
        best = int(np.argmax(box_iou(box, result.boxes)))
        assert box_iou(box, result.boxes)[best] >= 0.7, cats.descriptions[cats.index(wnid)]
        confuser = KITCHEN_CONFUSIONS[wnid][0]
        assert cats.names[top.before[best, 0]] == confuser   # the classifier alone is wrong
        assert cats.names[top.after[best, 0]] == wnid        # boosted by the kitchen: right
        assert cats.index(wnid) in top.before[best]          # it was in the top-5 before
    # the same image with a neutral place (corridor) keeps the classifier's answers
    neutral = booster.detect(image, place='corridor')
    np.testing.assert_allclose(neutral.after, neutral.before, atol=1e-12)


def test_posterior_map_and_soft(priors, fake):
    image, _ = make_scene(2, count=2, colours=[fake.palette[REFRIGERATOR],
                                               fake.palette[COFFEE_MUG]])
    booster = ObjectBooster(fake, priors)
    post = PlacePosterior(5, 'cam', ('office', 'corridor', 'kitchen', 'conference_room',
                                     'lobby'), np.array([0.3, 0.05, 0.4, 0.2, 0.05]))
    by_map = booster.detect(image, posterior=post, mode='map')
    assert by_map.place == 'kitchen'
    np.testing.assert_allclose(by_map.after, booster.detect(image, place='kitchen').after)
    soft = booster.detect(image, posterior=post, mode='soft')
    assert soft.place == 'soft:kitchen'
    assert not np.allclose(soft.after, by_map.after)
    unboosted = booster.detect(image)
    assert not unboosted.boosted
    np.testing.assert_array_equal(unboosted.after, unboosted.before)
    with pytest.raises(MissingPriorError, match="'garage'"):
        booster.detect(image, place='garage')


def test_external_boxes(priors, fake):
    image = np.zeros((100, 120, 3), np.uint8)
    image[10:50, 20:60] = fake.palette[REFRIGERATOR]
    booster = ObjectBooster(fake, priors)
    result = booster.detect(image, place='kitchen', boxes=[[20, 10, 60, 50], [-5, -5, 200, 30]])
    assert len(result) == 2 and np.isnan(result.proposal_scores).all()
    np.testing.assert_array_equal(result.boxes[1], [0, 0, 120, 30])  # clipped to the image
    assert result.categories.names[result.top(1).after[0, 0]] == REFRIGERATOR
    outside = booster.detect(image, boxes=[[130, 10, 140, 20]])   # wholly outside
    assert len(outside) == 0 and outside.discarded == 1
    with pytest.raises(ProposalError, match=r'shape \(N, 4\)'):
        check_boxes([[1, 2, 3]], 10, 10)
    with pytest.raises(ProposalError, match='NaN'):
        check_boxes([[1, 2, np.nan, 4]], 10, 10)
    assert len(booster.detect(image, boxes=np.zeros((0, 4)))) == 0


def test_degenerate_duplicate_and_too_many_boxes(priors, fake):
    image = np.zeros((100, 120, 3), np.uint8)
    image[10:50, 20:60] = fake.palette[REFRIGERATOR]
    booster = ObjectBooster(fake, priors, ProposalSettings(max_boxes=100))
    boxes = [[20, 10, 60, 50], [20, 10, 20, 50],     # a box, then one of zero width
             [20.5, 10, 60, 50.5],                   # near-identical to the first: merged
             [60, 50, 20, 10],                       # inverted: no area
             [-50, -50, -10, -10],                   # outside
             [0, 0, 120, 100]]
    result = booster.detect(image, place='kitchen', boxes=boxes)
    np.testing.assert_array_equal(result.boxes, [[20, 10, 60, 50], [0, 0, 120, 100]])
    assert result.discarded == 4
    # 10,000 boxes: capped at max_boxes, in the given order (no scores), never all classified
    rng = np.random.default_rng(0)
    xy = rng.uniform(0, 100, (10000, 2))
    many = np.concatenate([xy, xy + rng.uniform(2, 40, (10000, 2))], axis=1)
    fake.calls.clear()
    result = booster.detect(image, place='kitchen', boxes=many)
    assert len(result) == 100 and result.discarded == 9900 and sum(fake.calls) == 100
    assert (result.after.shape == (100, 1000))
    # tiny images: no proposals, or a 1 px box classified from a 1 px crop
    tiny = np.full((1, 1, 3), 200, np.uint8)
    assert len(booster.detect(tiny, place='kitchen')) == 0
    assert len(booster.detect(tiny, place='kitchen', boxes=[[0, 0, 1, 1]])) == 1
    assert len(booster.detect(np.zeros((3, 2, 3), np.uint8))) == 0


def test_select_boxes_rule():
    from object_boost.detector import select_boxes
    boxes = np.array([[0, 0, 10, 10], [0, 0, 10, 10.5], [0, 0, 10, 20], [50, 50, 60, 60.]])
    scores = np.array([0.5, 0.9, 0.7, 0.1])
    # IoU(0, 1) = 0.95 > 0.9: the better-scored box 1 stands for both
    np.testing.assert_array_equal(select_boxes(boxes, scores, 0.9, 10), [1, 2, 3])
    np.testing.assert_array_equal(select_boxes(boxes, scores, 0.9, 2), [1, 2])
    np.testing.assert_array_equal(select_boxes(boxes, scores, 1.0, 10), [1, 2, 0, 3])
    unscored = np.full(4, np.nan)
    np.testing.assert_array_equal(select_boxes(boxes, unscored, 0.9, 10), [0, 2, 3])


def test_crops_get_context_and_never_vanish():
    image = np.arange(20 * 30 * 3, dtype=np.uint8).reshape(20, 30, 3)
    a, b = crop_boxes(image, np.array([[10, 5, 20, 15], [29.6, 19.6, 30, 20]]), context=0.1)
    assert a.shape == (12, 12, 3)
    np.testing.assert_array_equal(a, image[4:16, 9:21])
    assert b.shape[:2] == (1, 1)


def test_classifiers_with_the_wrong_categories_or_output_are_refused(priors):
    places = parse_category_text('\n'.join(f'/k/place{i} {i}' for i in range(365)), 'p365')
    with pytest.raises(ClassifierError, match='365 categories'):
        ObjectBooster(FakeClassifier({}, categories=places), priors)

    class Broken(FakeClassifier):
        def predict(self, crops):
            out = super().predict(crops)
            out[0, 0] = np.nan
            return out
    image, _ = make_scene(0, count=1)
    with pytest.raises(ClassifierError, match='NaN'):
        ObjectBooster(Broken({}), priors).detect(image)
    short = FakeClassifier({}, rows=999)
    with pytest.raises(ClassifierError, match=r'expected shape \(\d+, 1000\)'):
        ObjectBooster(short, priors).detect(image)


def test_the_factory_refuses_rather_than_pretends(tmp_path):
    with pytest.raises(ClassifierUnavailable) as no_weights:
        load_classifier(ClassifierSpec())
    assert str(no_weights.value) == NO_WEIGHTS_MESSAGE
    with pytest.raises(ClassifierError, match='weights file not found'):
        load_classifier(ClassifierSpec(tmp_path / 'alexnet-owt-7be5be79.pth'))
    weights = tmp_path / 'alexnet-owt-7be5be79.pth'
    weights.write_bytes(b'\0' * 16)
    with pytest.raises(ClassifierError, match='alexnet-owt-7be5be79.pth: refused by the '
                                              'restricted'):
        load_classifier(ClassifierSpec(weights))
    bad_categories = tmp_path / 'categories.txt'
    bad_categories.write_text('/k/kitchen 0\n/o/office 1\n', encoding='utf-8')
    with pytest.raises(ClassifierError, match='2 categories'):
        load_classifier(ClassifierSpec(weights, categories=bad_categories))


def test_annotation_draws_on_a_copy(priors, fake):
    image, _ = make_scene(4, count=2, colours=[fake.palette[MICROWAVE], fake.palette[WASHBASIN]])
    result = ObjectBooster(fake, priors).detect(image, place='kitchen')
    drawn = annotate(image, result, boxes=5)
    assert drawn.shape == image.shape and drawn.dtype == np.uint8
    assert not np.array_equal(drawn, image)
    np.testing.assert_array_equal(image, make_scene(4, count=2, colours=[
        fake.palette[MICROWAVE], fake.palette[WASHBASIN]])[0])  # the input is untouched
