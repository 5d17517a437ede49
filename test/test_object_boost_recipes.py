"""The object classifier prepares each proposal crop by its weights' reference recipe.

Each recipe is written here literally, with the libraries the originals used, the crop
standing for the whole image: torchvision's ``Resize(256)`` / ``CenterCrop(224)`` /
``ToTensor`` / ``Normalize`` on a PIL image, and Caffe's ``caffe.Classifier`` with
``center_only`` (``caffe.io.resize_image`` = scikit-image ``resize(order=1, mode='constant')``
on the image scaled to [0, 1] by its range, without antialiasing as the scikit-image of
Caffe's time; the crop at ``int(128 -/+ 113.5)``; ``Transformer``: BGR, raw scale 255, mean
subtracted). The classifier's probabilities must match within 1e-4 in float32 on crops of
many sizes and aspect ratios (small random networks in the real file formats).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import torch
from perception_fixtures import small_alexnet_state, small_caffenet
from PIL import Image

from object_boost.classifier import IMAGENET_BGR_MEAN, ClassifierSpec, load_classifier
from object_boost.crop_recipes import caffe_crop, recipe_batch
from semantic_perception.network.caffe_io import write_caffemodel

skimage_transform = pytest.importorskip('skimage.transform')

SHAPES = [(40, 30), (224, 224), (227, 227), (256, 256), (9, 120), (300, 500), (600, 90),
          (17, 400), (7, 5), (1, 1), (2, 13), (257, 255), (480, 640)]
MEAN_RGB = np.array([0.485, 0.456, 0.406])
STD_RGB = np.array([0.229, 0.224, 0.225])


def _crops(seed: int = 0) -> list[np.ndarray]:
    rng = np.random.default_rng(seed)
    out = []
    for i, (h, w) in enumerate(SHAPES):
        # smooth content with texture, so resampling differences would show
        base = rng.integers(0, 256, (max(2, h // 8), max(2, w // 8), 3)).astype(np.uint8)
        smooth = np.asarray(Image.fromarray(base).resize((w, h), Image.BICUBIC))
        noise = rng.integers(-30, 30, (h, w, 3))
        out.append(np.clip(smooth.astype(int) + noise * (i % 2), 0, 255).astype(np.uint8))
    return out


def torchvision_reference(crop: np.ndarray) -> np.ndarray:
    """torchvision: Resize(256) (PIL bilinear, shorter side), CenterCrop(224), ToTensor,
    Normalize; returns (3, 224, 224) float32."""
    image = Image.fromarray(crop)
    w, h = image.size
    if w <= h:
        new_w, new_h = 256, int(256 * h / w)
    else:
        new_w, new_h = int(256 * w / h), 256
    image = image.resize((new_w, new_h), Image.BILINEAR)
    top, left = int(round((new_h - 224) / 2.0)), int(round((new_w - 224) / 2.0))
    image = image.crop((left, top, left + 224, top + 224))
    x = np.asarray(image, dtype=np.float32) / 255.0
    x = (x - MEAN_RGB) / STD_RGB
    return x.transpose(2, 0, 1).astype(np.float32)


def caffe_reference(crop: np.ndarray, mean_bgr=IMAGENET_BGR_MEAN) -> np.ndarray:
    """caffe.Classifier(image_dims=(256, 256), raw_scale=255, channel_swap=(2, 1, 0),
    mean=per-channel).predict([caffe.io.load_image(...)], oversample=False);
    returns (3, 227, 227) float32."""
    im = crop.astype(np.float64) / 255.0                     # caffe.io.load_image
    lo, hi = im.min(), im.max()                              # caffe.io.resize_image
    if hi > lo:
        scaled = (im - lo) / (hi - lo)
        resized = skimage_transform.resize(scaled, (256, 256), order=1, mode='constant',
                                           anti_aliasing=False)
        resized = resized * (hi - lo) + lo
    else:
        resized = np.full((256, 256, 3), lo)
    resized = resized.astype(np.float32)
    center = np.array((256, 256)) / 2.0                      # Classifier.predict
    box = (np.tile(center, (1, 2))[0] + np.concatenate([-np.array([227, 227]) / 2.0,
                                                         np.array([227, 227]) / 2.0]))
    box = box.astype(int)
    window = resized[box[0]:box[2], box[1]:box[3], :]
    x = window.transpose(2, 0, 1)[(2, 1, 0), :, :] * 255.0   # Transformer.preprocess
    x = x - np.asarray(mean_bgr, np.float32)[:, None, None]
    return x.astype(np.float32)


@pytest.fixture(scope='module')
def classifiers(tmp_path_factory):
    folder = tmp_path_factory.mktemp('recipes')
    torch.save(small_alexnet_state(1000, seed=21), folder / 'alexnet-owt-small.pth')
    write_caffemodel(small_caffenet(1000, seed=22), folder / 'bvlc_reference_caffenet.caffemodel')
    return {family: load_classifier(ClassifierSpec(folder / name, batch_size=4))
            for family, name in (('torchvision', 'alexnet-owt-small.pth'),
                                 ('caffe', 'bvlc_reference_caffenet.caffemodel'))}


def _forward(classifier, inputs: list[np.ndarray]) -> np.ndarray:
    x = torch.from_numpy(np.stack(inputs))
    return classifier.model.forward(x)[0].numpy()


@pytest.mark.parametrize('family, reference', [('torchvision', torchvision_reference),
                                               ('caffe', caffe_reference)])
def test_probabilities_match_the_literal_recipe(classifiers, family, reference):
    classifier = classifiers[family]
    assert classifier.recipe == family
    crops = _crops()
    got = classifier.predict(crops)
    expected = _forward(classifier, [reference(c) for c in crops])
    np.testing.assert_allclose(got, expected, rtol=0, atol=1e-4)
    # the inputs themselves: pixel-exact for PIL (uint8), float rounding for Caffe's
    ours = recipe_batch(crops, classifier.model.spec, family).numpy()
    literal = np.stack([reference(c) for c in crops])
    tolerance = 1e-6 if family == 'torchvision' else 2e-3      # 0-255 units for Caffe
    np.testing.assert_allclose(ours, literal, rtol=0, atol=tolerance)
    # and the recipe matters: the former warp gives other inputs
    warped = load_classifier(ClassifierSpec(Path(classifier.model.source),
                                            preprocessing='squeeze')).predict(crops)
    assert np.abs(warped - got).max() > 1e-3


def test_single_crop_shapes_and_types():
    crop = np.zeros((30, 50, 3), np.uint8)
    assert caffe_crop(crop).shape == (227, 227, 3)
    assert caffe_crop(crop).dtype == np.float32
    flat = np.full((4, 4, 3), 77, np.uint8)                  # constant: Caffe fills the value
    np.testing.assert_array_equal(caffe_crop(flat), np.full((227, 227, 3), 77, np.float32))
