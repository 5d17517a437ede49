"""The reference recipes give the probabilities of the originals' own code.

Each recipe is re-implemented here literally, with the libraries the originals used: PIL
(what torchvision's transforms run on a PIL image: CSAIL's ``run_placesCNN_basic.py`` and
torchvision's ImageNet evaluation) and scikit-image's ``resize(order=1)`` (what
``caffe.io.resize_image`` calls; ``caffe.Classifier`` / ``python/classify.py``). The project's
``predict(mode='auto')`` must match them within 1e-4 in every class probability (float32), on
images of several sizes and aspect ratios, enlarged and shrunk.
"""

from __future__ import annotations

import numpy as np
import pytest
import torch
from perception_fixtures import small_alexnet_state, small_caffenet

from semantic_perception.network import caffe_io, load_network
from semantic_perception.network.preprocessing import (
    IMAGENET_RGB_MEAN,
    IMAGENET_RGB_STD,
    RECIPES,
    InputSpec,
    center_crop_offset,
    preprocess,
    resize_caffe_bilinear,
    resize_pil_bilinear,
    resize_pil_bilinear_numpy,
    ten_crops,
)

PIL = pytest.importorskip('PIL.Image')
skimage_transform = pytest.importorskip('skimage.transform')
skimage = pytest.importorskip('skimage')

# (H, W): landscape, portrait, square, smaller than 256 (enlarged), wide strip, odd sizes
SIZES = [(480, 640), (640, 480), (256, 256), (100, 133), (240, 320), (227, 500), (375, 251)]
TOL = 1e-4


def _image(h: int, w: int, seed: int) -> np.ndarray:
    """Smooth structure plus noise (resizing matters for both)."""
    rng = np.random.default_rng(seed)
    yy, xx = np.mgrid[0:h, 0:w]
    base = np.stack([128 + 100 * np.sin(xx / (7 + c) + yy / (11 + 2 * c)) for c in range(3)],
                    axis=-1)
    return np.clip(base + rng.normal(0, 25, base.shape), 0, 255).astype(np.uint8)


@pytest.fixture(scope='module')
def places365(tmp_path_factory):
    path = tmp_path_factory.mktemp('w') / 'alexnet_places365.pth.tar'
    torch.save({'epoch': 1, 'arch': 'alexnet', 'best_prec1': 0.0,
                'state_dict': small_alexnet_state(365, seed=4)}, path)
    return load_network(path)


@pytest.fixture(scope='module')
def imagenet_alexnet(tmp_path_factory):
    path = tmp_path_factory.mktemp('w') / 'alexnet-owt.pth'
    torch.save(small_alexnet_state(1000, seed=5), path)
    return load_network(path)


@pytest.fixture(scope='module')
def caffenet(tmp_path_factory):
    path = tmp_path_factory.mktemp('w') / 'places205CNN_iter_300000.caffemodel'
    caffe_io.write_caffemodel(small_caffenet(205, seed=6), path)
    return load_network(path, mean=(104.0, 117.0, 123.0))


# ---- the originals, literally ---------------------------------------------------------------

def _to_tensor_normalize(img) -> torch.Tensor:
    """torchvision ToTensor + Normalize(ImageNet mean/std) on a PIL image."""
    x = torch.from_numpy(np.array(img, dtype=np.uint8)).permute(2, 0, 1).float().div(255)
    mean = torch.tensor(IMAGENET_RGB_MEAN)[:, None, None]
    std = torch.tensor(IMAGENET_RGB_STD)[:, None, None]
    return (x - mean) / std


def _pil_center_crop(img, size: int):
    """torchvision CenterCrop on a PIL image."""
    w, h = img.size
    top, left = int(round((h - size) / 2.0)), int(round((w - size) / 2.0))
    return img.crop((left, top, left + size, top + size))


def csail_places365_input(rgb: np.ndarray) -> torch.Tensor:
    """run_placesCNN_basic.py: Image.open(...).convert('RGB'), Resize((256, 256)),
    CenterCrop(224), ToTensor, Normalize."""
    img = PIL.fromarray(rgb).convert('RGB')
    img = img.resize((256, 256), PIL.BILINEAR)
    return _to_tensor_normalize(_pil_center_crop(img, 224))


def torchvision_imagenet_input(rgb: np.ndarray) -> torch.Tensor:
    """torchvision evaluation: Resize(256) (shorter side; the longer int(256 * long /
    short)), CenterCrop(224), ToTensor, Normalize."""
    img = PIL.fromarray(rgb).convert('RGB')
    w, h = img.size
    size = (256, int(256 * h / w)) if w <= h else (int(256 * w / h), 256)
    img = img.resize(size, PIL.BILINEAR)
    return _to_tensor_normalize(_pil_center_crop(img, 224))


def caffe_io_resize_image(im: np.ndarray, new_dims) -> np.ndarray:
    """caffe.io.resize_image, interp_order 1, with the scikit-image of Caffe's time (constant
    mode, no antialiasing: today's defaults are reflect and antialiased)."""
    im_min, im_max = im.min(), im.max()
    im_std = (im - im_min) / (im_max - im_min)
    resized_std = skimage_transform.resize(im_std, new_dims, order=1, mode='constant',
                                           anti_aliasing=False)
    return (resized_std * (im_max - im_min) + im_min).astype(np.float32)


def caffe_transformer_preprocess(crop: np.ndarray, mean: np.ndarray) -> np.ndarray:
    """caffe.io.Transformer.preprocess: transpose (2, 0, 1), channel_swap (2, 1, 0),
    raw_scale 255, mean subtraction."""
    x = crop.astype(np.float32).transpose(2, 0, 1)[[2, 1, 0]]
    x = x * 255.0
    return x - mean[:, None, None]


def caffe_classifier_inputs(rgb: np.ndarray, mean: np.ndarray, oversample: bool) -> np.ndarray:
    """caffe.Classifier.predict with image_dims 256x256 and crop 227 (classify.py)."""
    im = skimage.img_as_float(rgb).astype(np.float32)  # caffe.io.load_image
    resized = caffe_io_resize_image(im, (256, 256))
    crop_dims = np.array([227, 227])
    if oversample:  # caffe.io.oversample
        center = np.array(resized.shape[:2]) / 2.0
        boxes = [(i, j, i + 227, j + 227) for i in (0, 256 - 227) for j in (0, 256 - 227)]
        c = (np.tile(center, (1, 2))[0] + np.concatenate([-crop_dims / 2.0,
                                                         crop_dims / 2.0])).astype(int)
        boxes.append(tuple(c))
        crops = [resized[a:c_, b:d] for a, b, c_, d in boxes]
        crops += [cr[:, ::-1] for cr in crops]
    else:
        center = np.array([256, 256]) / 2.0
        c = (np.tile(center, (1, 2))[0] + np.concatenate([-crop_dims / 2.0,
                                                         crop_dims / 2.0])).astype(int)
        crops = [resized[c[0]:c[2], c[1]:c[3]]]
    return np.stack([caffe_transformer_preprocess(cr, mean) for cr in crops])


def _prob(model, batch) -> np.ndarray:
    prob, _ = model.forward(torch.as_tensor(batch, dtype=torch.float32))
    return prob.numpy()


# ---- the tests ------------------------------------------------------------------------------

def test_families_default_to_their_reference_recipes(places365, imagenet_alexnet, caffenet):
    assert places365.spec.reference == 'places365_csail'
    assert imagenet_alexnet.spec.reference == 'torchvision'
    assert caffenet.spec.reference == 'caffe'


@pytest.mark.parametrize('h, w', SIZES)
def test_places365_default_is_csails_demo(places365, h, w):
    rgb = _image(h, w, seed=h + w)
    expected = _prob(places365, csail_places365_input(rgb)[None])
    got = places365.predict([rgb]).prob
    np.testing.assert_allclose(got, expected, atol=TOL, rtol=0)
    assert np.abs(got - expected).max() < TOL


@pytest.mark.parametrize('h, w', SIZES)
def test_imagenet_alexnet_default_is_torchvisions_transform(imagenet_alexnet, h, w):
    rgb = _image(h, w, seed=2 * h + w)
    expected = _prob(imagenet_alexnet, torchvision_imagenet_input(rgb)[None])
    np.testing.assert_allclose(imagenet_alexnet.predict([rgb]).prob, expected, atol=TOL,
                               rtol=0)


@pytest.mark.parametrize('h, w', SIZES)
def test_caffe_default_is_caffe_classifier_center_only(caffenet, h, w):
    rgb = _image(h, w, seed=3 * h + w)
    mean = caffenet.spec.mean.astype(np.float64)
    expected = _prob(caffenet, caffe_classifier_inputs(rgb, mean, oversample=False))
    np.testing.assert_allclose(caffenet.predict([rgb]).prob, expected, atol=TOL, rtol=0)


@pytest.mark.parametrize('h, w', SIZES[:4])
def test_caffe_10crop_averages_caffes_oversampling(caffenet, h, w):
    rgb = _image(h, w, seed=5 * h + w)
    mean = caffenet.spec.mean.astype(np.float64)
    expected = _prob(caffenet, caffe_classifier_inputs(rgb, mean, oversample=True)).mean(0)
    got = caffenet.predict([rgb], 'caffe_10crop').prob[0]
    np.testing.assert_allclose(got, expected, atol=TOL, rtol=0)
    # the ten crops differ: averaging them is not the centre crop alone
    assert np.abs(got - caffenet.predict([rgb], 'caffe').prob[0]).max() > 10 * TOL


def test_recipes_differ_from_the_papers_squeeze(places365, caffenet):
    """The check above can fail: the old default (squeeze) is measurably off."""
    rgb = _image(480, 640, seed=9)
    for model in (places365, caffenet):
        ref = model.predict([rgb]).prob
        assert np.abs(model.predict([rgb], 'squeeze').prob - ref).max() > 10 * TOL


def test_pil_kernel_is_pil_to_the_pixel():
    rng = np.random.default_rng(7)
    for h, w, out in [(480, 640, (256, 256)), (100, 133, (256, 256)), (300, 200, (256, 256)),
                      (666, 185, (47, 56)), (257, 255, (224, 224)), (1080, 1920, (256, 341))]:
        rgb = rng.integers(0, 256, (h, w, 3), dtype=np.uint8)
        expected = np.asarray(PIL.fromarray(rgb).resize((out[1], out[0]), PIL.BILINEAR))
        np.testing.assert_array_equal(resize_pil_bilinear(rgb, out), expected)
        # the transcription used without Pillow gives the same pixels
        np.testing.assert_array_equal(resize_pil_bilinear_numpy(rgb, out), expected)


def test_caffe_kernel_is_caffe_io():
    rng = np.random.default_rng(8)
    for h, w in [(480, 640), (100, 133), (300, 200), (257, 255)]:
        rgb = rng.integers(0, 256, (h, w, 3), dtype=np.uint8)
        im = skimage.img_as_float(rgb).astype(np.float32)
        expected = caffe_io_resize_image(im, (256, 256)) * 255
        np.testing.assert_allclose(resize_caffe_bilinear(rgb, (256, 256)), expected,
                                   atol=1e-3, rtol=0)


def test_crop_offsets_follow_each_library():
    assert center_crop_offset(256, 224, 'round') == 16
    assert center_crop_offset(256, 227, 'truncate') == 14   # int(128 - 113.5)
    assert center_crop_offset(341, 224, 'round') == 58      # round(58.5) is 58 in Python
    crops = ten_crops(np.arange(256 * 256 * 3).reshape(256, 256, 3), (227, 227))
    assert len(crops) == 10
    assert crops[1][0, 0, 0] == 29 * 3 and crops[4][0, 0, 0] == (14 * 256 + 14) * 3
    np.testing.assert_array_equal(crops[5], crops[0][:, ::-1])


def test_every_recipe_has_a_source_and_runs():
    rgb = _image(120, 170, seed=1)
    for name, recipe in RECIPES.items():
        assert recipe.source and recipe.name == name
        spec = InputSpec.caffe() if recipe.kernel == 'caffe_bilinear' else \
            InputSpec.torchvision()
        batch, owner = preprocess([rgb, rgb], spec, name)
        per_image = 10 if recipe.ten_crop else 1
        assert batch.shape == (2 * per_image, 3, *spec.size)
        assert list(owner) == [0] * per_image + [1] * per_image
