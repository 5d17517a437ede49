"""Shared-trunk region affine: the (3,) gain and offset, a mean image averaged per channel
before the division by std, bit for bit those of the computation it replaced (which built the
per-crop (H, W, 3) offset image first and then discarded it)."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from object_boost.shared_trunk import _region_affine
from semantic_perception.network.preprocessing import InputSpec, input_affine


def _former_region_affine(spec) -> tuple[np.ndarray, np.ndarray]:
    """A literal copy of the former ``_region_affine`` (numpy arrays in place of tensors)."""
    gain, offset = input_affine(spec)
    if offset.ndim != 1:
        offset = (spec.mean.reshape(3, -1).mean(axis=1) / spec.std).astype(np.float32)
    return gain, offset


def _specs():
    rng = np.random.default_rng(5)
    caffe = InputSpec.caffe()
    torchvision = InputSpec.torchvision()
    yield 'caffe', caffe
    yield 'torchvision', torchvision
    yield 'caffe, mean image', dataclasses.replace(
        caffe, mean=rng.uniform(90, 130, (3, 227, 227)).astype(np.float32))
    # a float64 mean image (the spec stores float32) with a non-unit std and scale
    yield 'torchvision, mean image', dataclasses.replace(
        torchvision, mean=rng.uniform(0.3, 0.6, (3, 224, 224)))
    yield 'odd size, mean image', InputSpec((31, 17), 'BGR', 1.0 / 3.0,
                                            rng.uniform(-5, 200, (3, 31, 17)),
                                            np.array([0.7, 1.9, 13.0]))


@pytest.mark.parametrize('name, spec', list(_specs()), ids=[n for n, _ in _specs()])
def test_region_affine_is_the_former_computation_bit_for_bit(name, spec):
    gain, offset = _region_affine(spec)
    want_gain, want_offset = _former_region_affine(spec)
    for got, want in ((gain.numpy(), want_gain), (offset.numpy(), want_offset)):
        assert got.dtype == want.dtype == np.float32 and got.shape == want.shape == (3,)
        assert got.tobytes() == want.tobytes()
