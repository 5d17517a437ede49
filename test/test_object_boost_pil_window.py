"""The windowed Pillow resize of the torchvision crop recipe against Pillow itself."""

from __future__ import annotations

import numpy as np
import pytest
from PIL import Image

from object_boost.pil_window import resize_pil_window
from semantic_perception.network.preprocessing import RECIPES, pil_vertical_first

SHAPES = [(1, 1), (2, 3), (7, 300), (300, 7), (90, 600), (600, 90), (224, 224), (256, 256),
          (256, 341), (341, 256), (479, 640), (480, 640), (100, 133), (133, 100), (500, 120),
          (120, 500), (57, 58), (1000, 31), (900, 300), (2000, 400)]


def _pillow(image, size):
    return np.asarray(Image.fromarray(image).resize((size[1], size[0]), Image.BILINEAR))


@pytest.mark.parametrize('shape', SHAPES)
def test_the_recipe_window_is_pillows_to_the_pixel(shape):
    rng = np.random.default_rng(shape[0] * 1000 + shape[1])
    image = rng.integers(0, 256, (*shape, 3), dtype=np.uint8)
    recipe = RECIPES['torchvision']
    new, top, left = recipe.window(shape[0], shape[1], (224, 224))
    expected = _pillow(image, new)[top:top + 224, left:left + 224]
    np.testing.assert_array_equal(resize_pil_window(image, new, top, left, (224, 224)),
                                  expected)


@pytest.mark.parametrize('seed', range(40))
def test_any_window_of_any_resize_is_pillows(seed):
    rng = np.random.default_rng(seed)
    in_h, in_w = (int(v) for v in rng.integers(1, 400, 2))
    h, w = (int(v) for v in rng.integers(1, 400, 2))
    if seed % 4 == 0:
        h = in_h                       # one axis unchanged: Pillow skips its pass
    if seed % 4 == 1:
        w = in_w
    wh, ww = int(rng.integers(1, h + 1)), int(rng.integers(1, w + 1))
    top, left = int(rng.integers(0, h - wh + 1)), int(rng.integers(0, w - ww + 1))
    image = rng.integers(0, 256, (in_h, in_w, 3), dtype=np.uint8)
    got = resize_pil_window(image, (h, w), top, left, (wh, ww))
    np.testing.assert_array_equal(got, _pillow(image, (h, w))[top:top + wh, left:left + ww])


def test_both_pass_orders_are_covered():
    orders = {pil_vertical_first(*s, *RECIPES['torchvision'].window(*s, (224, 224))[0])
              for s in SHAPES}
    assert orders == {True, False}


def test_a_window_outside_the_resized_image_is_refused():
    image = np.zeros((10, 10, 3), np.uint8)
    with pytest.raises(ValueError, match='not inside'):
        resize_pil_window(image, (20, 20), 5, 0, (16, 16))


@pytest.mark.parametrize('sizes', [(1, 1), (1, 300), (300, 1), (7, 300), (640, 341), (480, 256),
                                   (200, 256), (1000, 31), (31, 1000), (257, 256)])
def test_the_compiled_taps_are_the_transcriptions(sizes):
    from object_boost.pil_window import _taps
    from semantic_perception.network.preprocessing import pil_taps
    index, weight = pil_taps(*sizes)
    first, count, got = _taps(*sizes, 0, sizes[1])
    np.testing.assert_array_equal(first, index[:, 0])
    for o in range(sizes[1]):
        np.testing.assert_array_equal(index[o, :count[o]], first[o] + np.arange(count[o]))
        np.testing.assert_array_equal(got[o, :count[o]], weight[o, :count[o]])
        assert not weight[o, count[o]:].any()


def test_pillows_own_box_resize_is_not_the_windowed_resize():
    """Why pil_window exists: Pillow's resize(box=...) of the same window differs (by 1 in
    some pixels) from the whole-image resize cropped, on some of these recipe crops."""
    rng = np.random.default_rng(3)
    recipe = RECIPES['torchvision']
    differ = 0
    for shape in SHAPES:
        image = rng.integers(0, 256, (*shape, 3), dtype=np.uint8)
        new, top, left = recipe.window(shape[0], shape[1], (224, 224))
        sy, sx = shape[0] / new[0], shape[1] / new[1]
        boxed = np.asarray(Image.fromarray(image).resize(
            (224, 224), Image.BILINEAR,
            box=(left * sx, top * sy, (left + 224) * sx, (top + 224) * sy)))
        differ += not np.array_equal(boxed, _pillow(image, new)[top:top + 224, left:left + 224])
    assert differ > 0
