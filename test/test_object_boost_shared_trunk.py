"""Shared-trunk mode: the conv trunk once per image, boxes read off conv5 (Fast R-CNN style).

Small random networks in the real layouts (no ImageNet weights here). Where the sampled conv5
grid coincides with the per-crop network's own (an input-sized image, one box covering it,
one pyramid level at the input size) the result must be the exact network's; elsewhere it is
an approximation whose agreement bench/object_boost.py measures.
"""

from __future__ import annotations

import numpy as np
import pytest
import torch
from object_boost_fakes import make_scene, office_priors
from perception_fixtures import small_alexnet_state, small_caffenet

from object_boost.classifier import (
    ClassifierError,
    ClassifierSpec,
    SharedTrunkClassifier,
    load_classifier,
)
from object_boost.detector import ObjectBooster
from object_boost.shared_trunk import (
    SharedTrunk,
    TrunkError,
    choose_levels,
    packed_head,
    recipe_maps,
    split_network,
    view_regions,
    views_of,
)
from semantic_perception.network import load_network
from semantic_perception.network.caffe_io import write_caffemodel


@pytest.fixture(scope='module')
def weights(tmp_path_factory):
    folder = tmp_path_factory.mktemp('w')
    torch.save(small_alexnet_state(1000, seed=3), folder / 'alexnet-owt-small.pth')
    write_caffemodel(small_caffenet(1000, seed=4), folder / 'caffenet-small.caffemodel')
    return {'torchvision': folder / 'alexnet-owt-small.pth',
            'caffe': folder / 'caffenet-small.caffemodel'}


@pytest.mark.parametrize('family, side, centre', [('torchvision', 224, 15.0),
                                                  ('caffe', 227, 17.0)])
def test_aligned_grid_reproduces_the_exact_network(weights, family, side, centre):
    model = load_network(weights[family], vocabulary=None)
    assert split_network(model.network).first_centre == centre
    rng = np.random.default_rng(0)
    image = rng.integers(0, 256, (side, side, 3), dtype=np.uint8)
    trunk = SharedTrunk(model, 'squeeze', sides=(side,))
    got = trunk.predict_boxes(image, np.array([[0, 0, side, side]]))
    exact = model.predict([image], mode='squeeze').prob
    np.testing.assert_allclose(got, exact, rtol=1e-4, atol=1e-6)
    # a box elsewhere reads other cells: the result differs
    other = trunk.predict_boxes(image, np.array([[0, 0, side // 2, side // 2]]))
    assert not np.allclose(other, exact, atol=1e-4)


def test_a_region_is_the_crop_the_exact_network_sees(weights):
    # a box alone in its level: its region is its own view, zero-padded beyond like the
    # crop; read at the box's own scale it gives the exact network's output
    model = load_network(weights['torchvision'], vocabulary=None)
    rng = np.random.default_rng(1)
    image = rng.integers(0, 256, (400, 400, 3), dtype=np.uint8)
    box = np.array([[100, 100, 324, 324]])
    exact = model.predict([image[100:324, 100:324]], mode='squeeze').prob
    trunk = SharedTrunk(model, 'squeeze', sides=(400,))
    np.testing.assert_allclose(trunk.predict_boxes(image, box), exact, rtol=1e-4, atol=1e-6)
    assert trunk.last_pixels == 224 * 224
    # the whole image as the trunk input: the box sees its surroundings, not zeros
    whole = SharedTrunk(model, 'squeeze', sides=(400,), regions=False)
    assert not np.allclose(whole.predict_boxes(image, box), exact, atol=1e-4)
    assert whole.last_pixels == 400 * 400


def test_views_levels_and_regions():
    boxes = np.array([[0, 0, 512, 256], [10, 10, 20, 20]])
    # torchvision: short side to 256 (no change here), then the central 224 x 224
    maps = recipe_maps(boxes[:1], 'torchvision', (224, 224))
    np.testing.assert_allclose(maps, [[1.0, 144.0, 1.0, 16.0]])
    np.testing.assert_allclose(views_of(maps, (224, 224), 256, 512), [[144, 16, 368, 240]])
    # caffe: 256 x 256 squash (2x, 1x here), then offset 14 of the central 227
    np.testing.assert_allclose(recipe_maps(boxes[:1], 'caffe', (227, 227)),
                               [[2.0, 28.5, 1.0, 14.0]])
    # squeeze: the whole crop to the input
    np.testing.assert_allclose(recipe_maps(boxes[1:], 'squeeze', (20, 20)),
                               [[0.5, 9.75, 0.5, 9.75]])
    # a big box goes to the coarse level, a small one to the fine level
    np.testing.assert_array_equal(choose_levels(np.array([0.3, 1.1]), [0.5, 1.0]), [0, 1])
    # shrinking counts worse than enlarging: 0.75x is nearer in log scale than 1.4x
    assert choose_levels(np.array([1.0]), [0.75, 1.4])[0] == 0
    assert choose_levels(np.array([1.0]), [0.75, 1.4], shrink_penalty=1.6)[0] == 1
    # overlapping views make one region, a distant one its own
    rects, region = view_regions(np.array([[0, 0, 50, 50], [40, 40, 90, 80.],
                                           [200, 100, 260, 150]]), 240, 320)
    assert region[0] == region[1] != region[2]
    np.testing.assert_allclose(rects[region[0]], [0, 0, 90, 80])
    np.testing.assert_allclose(rects[region[2]], [200, 100, 260, 150])


def test_packed_head_is_the_same_head(weights):
    model = load_network(weights['caffe'], vocabulary=None)
    split = split_network(model.network)
    head = packed_head(split.head, 4, 'cpu', torch.float32)
    if head is None:
        pytest.skip('no MKL packed GEMM in this torch build')
    assert packed_head(split.head, 4, 'cuda', torch.float32) is None
    first = next(m for m in split.head.body if isinstance(m, torch.nn.Linear))
    x = torch.rand(4, first.in_features // 36, 6, 6)   # the packed batch size, and another
    with torch.inference_mode():
        for rows in (x, x[:3]):
            np.testing.assert_allclose(head(rows).numpy(), split.head(rows).numpy(),
                                       rtol=1e-4, atol=1e-7)


def test_shared_trunk_classifier_in_the_detector(weights):
    image, _ = make_scene(1, width=320, height=240)
    for family in ('torchvision', 'caffe'):
        spec = ClassifierSpec(weights[family], inference='shared_trunk',
                              trunk_sides=(160, 320))
        classifier = load_classifier(spec)
        assert isinstance(classifier, SharedTrunkClassifier)
        booster = ObjectBooster(classifier, office_priors())
        result = booster.detect(image, place='kitchen')
        assert 0 < len(result) <= 100
        assert result.before.shape == (len(result), 1000)
        np.testing.assert_allclose(result.before.sum(axis=1), 1.0, atol=1e-4)
        # the crops' own classification stays exact
        exact = load_classifier(ClassifierSpec(weights[family]))
        crop = image[:50, :60]
        np.testing.assert_allclose(classifier.predict([crop]), exact.predict([crop]),
                                   rtol=1e-5, atol=1e-7)
        # tiny image, boxes outside, zero boxes: documented results, no crash
        tiny = np.full((2, 3, 3), 90, np.uint8)
        assert len(booster.detect(tiny, boxes=[[0, 0, 3, 2]])) == 1
        assert len(booster.detect(tiny, boxes=[[5, 5, 9, 9]])) == 0
        assert len(booster.detect(image, boxes=np.zeros((0, 4)))) == 0


def test_bad_settings_are_refused(weights):
    with pytest.raises(ValueError, match='inference'):
        ClassifierSpec(weights['caffe'], inference='roi')
    with pytest.raises(ValueError, match='trunk_sides'):
        ClassifierSpec(weights['caffe'], trunk_sides=(16,))
    with pytest.raises(TrunkError):
        split_network(torch.nn.Linear(3, 3))
    model = load_network(weights['caffe'], vocabulary=None)
    with pytest.raises(ValueError, match='sides'):
        SharedTrunk(model, 'caffe', sides=())
    with pytest.raises(ValueError, match='shrink_penalty'):
        SharedTrunk(model, 'caffe', shrink_penalty=0.5)
    assert issubclass(TrunkError, ValueError) and ClassifierError

