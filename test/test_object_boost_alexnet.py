"""The object classifier is the perception package's AlexNet, loaded from real file formats.

Small random networks with 1000 outputs are written as a torchvision ``alexnet-owt-*.pth``
state_dict and as a BVLC-style ``.caffemodel``; no real ImageNet weights are available here.
"""

from __future__ import annotations

import threading

import numpy as np
import pytest
import torch
from perception_fixtures import small_alexnet_state, small_caffenet

from object_boost.classifier import (
    IMAGENET_BGR_MEAN,
    AlexNetClassifier,
    ClassifierError,
    ClassifierSpec,
    imagenet_categories,
    load_classifier,
)
from semantic_perception.network import load_network
from semantic_perception.network.caffe_io import write_caffemodel

CROPS = [np.random.default_rng(i).integers(0, 256, (h, w, 3), dtype=np.uint8)
         for i, (h, w) in enumerate([(40, 30), (227, 227), (9, 120)])]


@pytest.fixture(scope='module')
def torchvision_weights(tmp_path_factory):
    path = tmp_path_factory.mktemp('w') / 'alexnet-owt-7be5be79.pth'
    torch.save(small_alexnet_state(1000, seed=11), path)
    return path


@pytest.fixture(scope='module')
def caffe_weights(tmp_path_factory):
    path = tmp_path_factory.mktemp('w') / 'bvlc_reference_caffenet.caffemodel'
    write_caffemodel(small_caffenet(1000, seed=12), path)
    return path


def test_torchvision_alexnet_is_the_perception_network(torchvision_weights):
    classifier = load_classifier(ClassifierSpec(torchvision_weights, batch_size=2,
                                                precision='float32'))
    assert isinstance(classifier, AlexNetClassifier)
    assert classifier.categories.names == imagenet_categories().names
    probs = classifier.predict(CROPS)
    assert probs.shape == (3, 1000) and np.allclose(probs.sum(axis=1), 1.0, atol=1e-5)
    # what the perception loader gives with torchvision's recipe on each crop (the batch
    # split differs, so float32 rounding may too)
    assert classifier.recipe == 'torchvision'
    direct = load_network(torchvision_weights).predict(CROPS, 'torchvision').prob
    np.testing.assert_allclose(probs, direct, rtol=1e-5, atol=1e-8)
    other = load_network(torchvision_weights).predict(CROPS, 'squeeze').prob
    assert not np.allclose(probs, other, rtol=1e-3)  # the recipe matters
    warped = load_classifier(ClassifierSpec(torchvision_weights, preprocessing='squeeze'))
    np.testing.assert_allclose(warped.predict(CROPS), other, rtol=1e-5, atol=1e-8)


def test_caffenet_uses_the_imagenet_mean_and_bgr(caffe_weights):
    classifier = load_classifier(ClassifierSpec(caffe_weights, format='caffe',
                                                precision='float32', preprocessing='squeeze'))
    assert load_classifier(ClassifierSpec(caffe_weights)).recipe == 'caffe'
    spec = classifier.model.spec
    assert spec.channel_order == 'BGR' and spec.size == (227, 227)
    np.testing.assert_allclose(spec.mean, IMAGENET_BGR_MEAN, rtol=1e-6)
    # the output is the network on BGR 0-255 pixels minus that mean (an input-sized crop
    # needs no resizing, so this reference is independent of the preprocessing code)
    crop = np.random.default_rng(4).integers(0, 256, (227, 227, 3), dtype=np.uint8)
    bgr = crop[:, :, ::-1].astype(np.float32) - np.array(IMAGENET_BGR_MEAN, np.float32)
    x = torch.from_numpy(np.ascontiguousarray(bgr.transpose(2, 0, 1)))[None]
    expected = classifier.model.forward(x)[0].numpy()
    np.testing.assert_allclose(classifier.predict([crop]), expected, rtol=1e-4, atol=1e-7)
    swapped = classifier.predict([np.ascontiguousarray(crop[:, :, ::-1])])
    assert not np.allclose(swapped, expected, rtol=1e-3)   # channel order matters
    custom = load_classifier(ClassifierSpec(caffe_weights, mean='100,110,120'))
    np.testing.assert_allclose(custom.model.spec.mean, [100, 110, 120])
    assert classifier.predict(CROPS).shape == (3, 1000)


def test_default_precision_is_exact_float32(torchvision_weights):
    from semantic_perception.network.model import native_bfloat16
    model = load_classifier(ClassifierSpec(torchvision_weights)).model
    assert model.requested_precision == 'float32' and model.precision == 'float32'
    auto = load_classifier(ClassifierSpec(torchvision_weights, precision='auto')).model
    assert auto.precision == ('bfloat16' if native_bfloat16() else 'float32')


def test_bfloat16_is_close_to_float32(torchvision_weights):
    exact = load_classifier(ClassifierSpec(torchvision_weights,
                                           precision='float32')).predict(CROPS)
    fast = load_classifier(ClassifierSpec(torchvision_weights,
                                          precision='bfloat16')).predict(CROPS)
    assert np.abs(exact - fast).max() < 0.02


def test_places_weights_are_refused_with_the_reason(tmp_path):
    places = tmp_path / 'alexnet_places365.pth'
    torch.save(small_alexnet_state(365, seed=1), places)
    with pytest.raises(ClassifierError, match='has 365 outputs; the object priors need the '
                                              '1000 ImageNet classes'):
        load_classifier(ClassifierSpec(places))


def test_truncated_caffemodel_is_a_clear_error(caffe_weights, tmp_path):
    cut = tmp_path / 'cut.caffemodel'
    cut.write_bytes(caffe_weights.read_bytes()[:5000])
    with pytest.raises(ClassifierError, match='cut.caffemodel'):
        load_classifier(ClassifierSpec(cut))


def test_detect_cli_prints_top5_before_and_after(torchvision_weights, tmp_path, capsys):
    import cv2

    from object_boost.cli import main
    image = np.full((120, 160, 3), 200, np.uint8)
    image[30:90, 40:120] = (30, 30, 200)
    path = tmp_path / 'scene.png'
    cv2.imwrite(str(path), image)
    assert main(['detect', str(path), '--place', 'kitchen', '--weights',
                 str(torchvision_weights), '--max-boxes', '5']) == 0
    out = capsys.readouterr().out
    assert 'before' in out and 'after' in out
    assert main(['detect', str(path), '--place', 'kitchen', '--weights',
                 str(torchvision_weights), '--max-boxes', '5', '--inference', 'shared_trunk',
                 '--preprocessing', 'squeeze']) == 0
    assert 'after' in capsys.readouterr().out


@pytest.mark.parametrize('family', ['torchvision', 'caffe'])
def test_many_crops_spread_over_cores_give_the_one_batch_result(family, torchvision_weights,
                                                                caffe_weights):
    """Exact mode with enough crops: one worker thread per core, each with one torch thread,
    each preparing and classifying its share -- the probabilities of the single-batch path
    (float rounding aside), in crop order; the caller's torch thread count is kept."""
    from object_boost import crop_recipes
    weights = torchvision_weights if family == 'torchvision' else caffe_weights
    classifier = load_classifier(ClassifierSpec(weights, batch_size=7, precision='float32'))
    rng = np.random.default_rng(5)
    crops = [rng.integers(0, 256, (int(h), int(w), 3), dtype=np.uint8)
             for h, w in rng.integers(5, 90, (37, 2))]
    before = torch.get_num_threads()
    calls = []
    original = crop_recipes.prepare_crop

    def counting(crop, spec, recipe, index=0):
        calls.append((index, threading.current_thread().name.startswith('crops')))
        return original(crop, spec, recipe, index)
    crop_recipes.prepare_crop = counting
    try:
        spread = classifier.predict(crops)
        spread_calls = list(calls)
        crop_recipes.SpreadOverCores.enabled = False
        one_batch = classifier.predict(crops)
    finally:
        crop_recipes.SpreadOverCores.enabled = True
        crop_recipes.prepare_crop = original
    assert torch.get_num_threads() == before
    assert sorted(i for i, _ in spread_calls) == list(range(37))   # each crop once
    assert sorted(i for i, _ in calls[37:]) == list(range(37))     # numbered as given
    # on the worker threads where there are several cores (CI may have one)
    on_workers = {worker for _, worker in spread_calls}
    assert on_workers == ({True} if crop_recipes.available_cores() > 1 else {False})
    np.testing.assert_allclose(spread, one_batch, rtol=1e-5, atol=1e-8)
    assert (spread.argmax(1) == one_batch.argmax(1)).all()
    # few crops: no workers (below MIN_CROPS each)
    few = classifier.predict(crops[:3])
    np.testing.assert_allclose(few, one_batch[:3], rtol=1e-5, atol=1e-8)
    # a caller who lets torch use one thread gets no workers either
    torch.set_num_threads(1)
    calls.clear()
    crop_recipes.prepare_crop = counting
    try:
        capped = classifier.predict(crops)
    finally:
        crop_recipes.prepare_crop = original
        torch.set_num_threads(before)
    assert {worker for _, worker in calls} == {False}
    np.testing.assert_allclose(capped, one_batch, rtol=1e-5, atol=1e-8)
