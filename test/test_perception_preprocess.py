"""Preprocessing: value conventions of both weight families, geometry modes, batching."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from perception_fixtures import random_images, small_caffenet

from semantic_perception.images import ImageError
from semantic_perception.network import InputSpec, caffe_io, load_network, preprocess
from semantic_perception.network.preprocessing import (
    IMAGENET_RGB_MEAN,
    IMAGENET_RGB_STD,
    crops_for,
    mean_image_to_input,
    tile_boxes,
)


def test_caffe_convention_is_bgr_minus_mean():
    spec = InputSpec.caffe((4, 4), mean=(10.0, 20.0, 30.0))
    rgb = np.zeros((4, 4, 3), np.uint8)
    rgb[..., 0], rgb[..., 1], rgb[..., 2] = 200, 100, 50  # R, G, B
    batch, owner = preprocess([rgb], spec)
    assert batch.shape == (1, 3, 4, 4) and list(owner) == [0]
    assert batch.is_contiguous(memory_format=torch.channels_last)
    assert batch[0, :, 0, 0].tolist() == [50 - 10, 100 - 20, 200 - 30]  # B, G, R


def test_torchvision_convention_is_rgb_normalised():
    spec = InputSpec.torchvision((4, 4))
    rgb = np.full((4, 4, 3), 255, np.uint8)
    batch, _ = preprocess([rgb], spec)
    expected = [(1 - m) / s for m, s in zip(IMAGENET_RGB_MEAN, IMAGENET_RGB_STD)]
    np.testing.assert_allclose(batch[0, :, 2, 2].numpy(), expected, rtol=1e-6)


def test_mean_image_is_subtracted_per_pixel():
    mean = np.arange(3 * 4 * 4, dtype=np.float32).reshape(3, 4, 4)
    spec = InputSpec((4, 4), 'BGR', 1.0, mean, np.ones(3, np.float32))
    batch, _ = preprocess([np.zeros((4, 4, 3), np.uint8)], spec)
    np.testing.assert_array_equal(batch[0].numpy(), -mean)


def test_mean_image_crop_and_resize():
    mean = np.zeros((3, 8, 8), np.float32)
    mean[:, 2:6, 2:6] = 1
    assert np.all(mean_image_to_input(mean, (4, 4)) == 1)  # central crop
    assert mean_image_to_input(mean, (16, 16)).shape == (3, 16, 16)


def test_squeeze_ignores_aspect_ratio():
    img = np.zeros((100, 400, 3), np.uint8)
    img[:, :200] = 255  # left half white
    [crop] = crops_for(img, (10, 10), 'squeeze')
    assert crop.shape == (10, 10, 3)
    assert crop[:, :5].min() == 255 and crop[:, 5:].max() == 0


def test_center_crop_keeps_aspect_ratio():
    img = np.zeros((100, 400, 3), np.uint8)
    img[:, 150:250] = 255  # a central band
    [crop] = crops_for(img, (224, 224), 'center_crop')
    assert crop.shape == (224, 224, 3)
    # shorter side -> 256, so 400 -> 1024 wide; the central 224 lie inside the band
    assert crop.min() == 255


@pytest.mark.parametrize('h, w, n', [(100, 100, 1), (100, 133, 2), (100, 400, 4),
                                     (400, 100, 4), (100, 401, 5)])
def test_tiles_cover_the_image(h, w, n):
    boxes = tile_boxes(h, w)
    assert len(boxes) == n
    covered = np.zeros((h, w), bool)
    for top, left, th, tw in boxes:
        assert th == tw == min(h, w) and top + th <= h and left + tw <= w
        covered[top:top + th, left:left + tw] = True
    assert covered.all()


def test_batched_prediction_equals_one_by_one(tmp_path):
    path = tmp_path / 'net.caffemodel'
    caffe_io.write_caffemodel(small_caffenet(205, seed=2), path)
    model = load_network(path)
    images = random_images(5, 90, 130, seed=1) + random_images(2, 300, 120, seed=2)
    for mode in ('squeeze', 'center_crop', 'tiles'):
        batched = model.predict(images, mode, batch_size=4)
        single = [model.predict([im], mode, batch_size=1) for im in images]
        np.testing.assert_allclose(batched.prob, np.concatenate([s.prob for s in single]),
                                   rtol=2e-5, atol=1e-7)
        np.testing.assert_allclose(batched.features,
                                   np.concatenate([s.features for s in single]), rtol=2e-5,
                                   atol=1e-5)
        np.testing.assert_allclose(batched.prob.sum(1), 1, rtol=1e-5)


def test_tiles_average_the_crop_predictions(tmp_path):
    path = tmp_path / 'net.caffemodel'
    caffe_io.write_caffemodel(small_caffenet(205, seed=2), path)
    model = load_network(path)
    [wide] = random_images(1, 100, 300, seed=3)
    crops = [wide[:, off:off + 100] for off in (0, 100, 200)]
    tiled = model.predict([wide], 'tiles')
    each = model.predict(crops, 'squeeze')
    np.testing.assert_allclose(tiled.prob[0], each.prob.mean(0), rtol=1e-5, atol=1e-7)


@pytest.mark.parametrize('image, match', [
    (np.zeros((0, 5, 3), np.uint8), 'zero size'),
    (np.zeros((5, 5), np.uint8), r'\(H, W, 3\) uint8'),
    (np.zeros((5, 5, 3), np.float32), r'\(H, W, 3\) uint8'),
])
def test_bad_arrays_are_refused(image, match):
    with pytest.raises(ImageError, match=match):
        preprocess([image], InputSpec.caffe())


def test_unknown_mode():
    with pytest.raises(ValueError, match='squeeze, center_crop, tiles'):
        preprocess(random_images(1), InputSpec.caffe(), 'letterbox')


@pytest.mark.parametrize('family', ['caffe', 'caffe_mean_image', 'torchvision'])
@pytest.mark.parametrize('count', [1, 3, 11])
def test_batch_writer_equals_the_array_wide_formula(family, count):
    """Crop by crop into the batch (many crops over threads) gives the bits of the
    array-wide float32 form: stack, channel swap, one multiply, one subtraction."""
    from semantic_perception.network.preprocessing import normalised_batch
    rng = np.random.default_rng(count)
    h, w = 6, 5
    if family == 'torchvision':
        spec = InputSpec.torchvision((h, w))
        crops = [rng.integers(0, 256, (h, w, 3), dtype=np.uint8) for _ in range(count)]
    else:
        mean = rng.uniform(0, 255, (3, h, w)) if family == 'caffe_mean_image' else (1, 2, 3.5)
        spec = InputSpec.caffe((h, w), mean=mean)
        # float32 crops as Caffe's recipe makes them, some of them strided views
        crops = [rng.uniform(0, 255, (h + 2, w + 3, 3)).astype(np.float32)[1:h + 1, 2:w + 2]
                 for _ in range(count)]
    stack = np.stack(crops)
    if spec.channel_order == 'BGR':
        stack = stack[..., ::-1]
    expected = stack.astype(np.float32) * (spec.scale / spec.std).astype(np.float32)
    mean = spec.mean / spec.std if spec.mean.ndim == 1 else \
        (spec.mean / spec.std[:, None, None]).transpose(1, 2, 0)
    expected -= mean.astype(np.float32)
    batch = normalised_batch(crops, spec)
    assert batch.shape == (count, 3, h, w)
    assert batch.is_contiguous(memory_format=torch.channels_last)
    np.testing.assert_array_equal(batch.permute(0, 2, 3, 1).numpy(), expected)


def test_parallel_tasks_cover_every_index_and_raise_the_first_error():
    from semantic_perception.network.preprocessing import for_each_parallel
    seen = np.zeros(100, int)

    def task(i):
        seen[i] += 1
    for_each_parallel(100, task)
    assert (seen == 1).all()

    def failing(i):
        if i in (60, 70):
            raise ImageError(f'image {i}: bad')
    with pytest.raises(ImageError, match='image 60'):
        for_each_parallel(100, failing)
    with pytest.raises(ImageError, match='image 3: expected an'):
        preprocess([np.zeros((4, 4, 3), np.uint8)] * 3 + [np.zeros((4, 4), np.uint8)] * 9,
                   InputSpec.torchvision((4, 4)), 'squeeze')


@pytest.mark.parametrize('shape', [(480, 640), (9, 300), (300, 9), (8, 8), (5, 700), (227, 227)])
def test_caffe_recipe_fast_path_equals_the_caffe_kernel(shape):
    """Where the central 227 of 256 samples lie between the outermost pixel centres the
    Caffe recipe resizes with OpenCV; it must give Caffe's kernel's values (to float32
    rounding), and images too small for that take the kernel itself (its border blend)."""
    from semantic_perception.network.preprocessing import (
        RECIPES,
        _between_centres,
        resize_caffe_bilinear,
    )
    rng = np.random.default_rng(shape[0])
    image = rng.integers(20, 240, shape + (3,), dtype=np.uint8)   # minimum above 0
    crop = RECIPES['caffe'].crops(image, (227, 227))[0]
    kernel = resize_caffe_bilinear(image, (256, 256))[14:241, 14:241]
    np.testing.assert_allclose(crop, kernel, rtol=0, atol=1e-3)
    fast = _between_centres(shape[0], 256, 14, 227) and _between_centres(shape[1], 256, 14, 227)
    assert fast == (min(shape) >= 9)


def test_parallel_tasks_nested_or_capped_run_inline():
    """A task that itself spreads work runs it inline (no pool thread waits for the pool),
    and a caller who lets torch use one thread gets no worker threads."""
    import threading

    from semantic_perception.network.preprocessing import for_each_parallel
    names = []

    def inner(i):
        names.append(threading.current_thread().name)

    def outer(i):
        for_each_parallel(10, inner)
    done = threading.Event()
    t = threading.Thread(target=lambda: (for_each_parallel(10, outer), done.set()))
    t.start()
    t.join(60)
    assert done.is_set(), 'nested for_each_parallel did not finish (deadlock)'
    assert len(names) == 100
    before = torch.get_num_threads()
    torch.set_num_threads(1)
    try:
        names.clear()
        for_each_parallel(20, inner)
        assert set(names) == {threading.current_thread().name}
    finally:
        torch.set_num_threads(before)
