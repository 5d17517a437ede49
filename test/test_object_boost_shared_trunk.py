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
    assign_levels,
    level_sizes,
    recipe_window,
    split_network,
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


def test_windows_levels_and_grid_geometry():
    boxes = np.array([[0, 0, 512, 256], [10, 10, 20, 20.]])
    # torchvision: short side to 256, then the central 224 x 224 square
    np.testing.assert_allclose(recipe_window(boxes[:1], 'torchvision', (224, 224)),
                               [[144, 16, 368, 240]])
    # caffe: 256 x 256 squash -> central 227 of each side
    w = recipe_window(boxes[:1], 'caffe', (227, 227))
    np.testing.assert_allclose(w[0, 2] - w[0, 0], 512 * 227 / 256)
    np.testing.assert_allclose(recipe_window(boxes, 'squeeze', (227, 227)), boxes)
    levels = level_sizes(480, 640, (320, 640))
    assert levels == [(240, 320), (480, 640)]
    # a big window goes to the coarse level, a small one to the fine level
    np.testing.assert_array_equal(
        assign_levels(np.array([[0, 0, 640, 480], [0, 0, 200, 200.]]), (480, 640), levels,
                      227.0), [0, 1])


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
    assert issubclass(TrunkError, ValueError) and ClassifierError

