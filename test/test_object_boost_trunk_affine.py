"""Shared-trunk input normalisation: the (3,) gain and offset built once per trunk give the
per-crop arithmetic (``pixel * gain - offset`` in float32, the spec's channel order), a mean
image replaced by its per-channel mean."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
import torch
from perception_fixtures import small_caffenet

from object_boost.shared_trunk import Region, SharedTrunk
from semantic_perception.network import load_network
from semantic_perception.network.caffe_io import write_caffemodel


@pytest.fixture(scope='module')
def caffenet(tmp_path_factory):
    path = tmp_path_factory.mktemp('w') / 'caffenet-small.caffemodel'
    write_caffemodel(small_caffenet(1000, seed=4), path)
    return load_network(path, vocabulary=None)


@pytest.mark.parametrize('mean_image', [False, True])
def test_region_input_is_the_spec_affine(caffenet, mean_image):
    spec = caffenet.spec
    h, w = spec.size
    rng = np.random.default_rng(2)
    if mean_image:
        spec = dataclasses.replace(spec, mean=rng.uniform(90, 130, (3, h, w)).astype(np.float32))
    caffenet.spec, original = spec, caffenet.spec
    try:
        trunk = SharedTrunk(caffenet, 'caffe', sides=(max(h, w),))
    finally:
        caffenet.spec = original
    image = rng.integers(0, 256, (h, w, 3), dtype=np.uint8)
    x, origin = trunk._region_input(image, Region(1.0, np.array([0.0, 0, w, h]), np.arange(1)))
    assert origin == (0, 0, 1.0, 1.0) and x.shape == (1, 3, h, w)
    mean = spec.mean if spec.mean.ndim == 1 else spec.mean.reshape(3, -1).mean(axis=1)
    gain = spec.scale / spec.std                   # float32: the scale is a Python float
    want = image[..., ::-1].astype(np.float32) * gain - (mean / spec.std)   # BGR, float32
    assert want.dtype == np.float32
    got = x[0].permute(1, 2, 0).to(torch.float32).numpy()
    assert np.array_equal(got.view(np.uint32), want.view(np.uint32))
