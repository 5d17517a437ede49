"""The weights' reference recipes applied to many box crops, fast, with the perception
package's recipe definitions (``semantic_perception.network.preprocessing.RECIPES``).

Each crop (the box widened by the detector's context) is treated as the whole image of the
recipe:

* ``torchvision`` (``alexnet-owt``): the crop's shorter side resized to 256 with PIL's
  bilinear filter (antialiased when shrinking), the longer side ``int(256 * long / short)``,
  then the central 224 x 224 (offsets rounded), with Pillow itself: it is the recipe's own
  library (torchvision resizes PIL images with it) and its C resize is several times faster
  than the perception package's pixel-exact numpy copy of the kernel, used without Pillow.
  (Resizing only the window, ``Image.resize(box=...)``, is faster still but not exact: the
  rounded box moves the filter taps, 1-level differences in up to 9 % of the pixels and
  probabilities off by 5e-4.)
* ``caffe`` (``bvlc_reference_caffenet``): the crop squashed to 256 x 256 bilinearly as
  ``caffe.io.resize_image`` does (float values kept, no antialiasing), then the central
  227 x 227 (offset 14). For crops of at least 9 px per side the central window never
  reaches beyond the outermost pixel centres, where OpenCV's float bilinear resize and
  scikit-image's agree; smaller crops go through the perception package's
  ``resize_caffe_bilinear`` (Caffe's border blend with the image minimum).

Then one vectorised step for the whole batch: channel order, ``(pixel * scale - mean) / std``
(mean per channel or the mean image), channels-last (N, 3, H, W) float32.
``test/test_object_boost_recipes.py`` checks both against the recipes written literally with
PIL and scikit-image (probabilities within 1e-4).
"""

from __future__ import annotations

from collections.abc import Sequence

import cv2
import numpy as np
import torch

from semantic_perception.network.preprocessing import (
    RECIPES,
    InputSpec,
    center_crop_offset,
    resize_caffe_bilinear,
    resize_pil_bilinear,
)

#: Recipes this module prepares for crops; any other mode goes through ``preprocess``.
FAST_RECIPES = ('torchvision', 'caffe')
#: Smallest crop side [px] whose central 227 of 256 samples stay between pixel centres.
_CAFFE_INTERIOR = 9

try:
    from PIL import Image as _PILImage
except ImportError:  # pragma: no cover - Pillow comes with matplotlib
    _PILImage = None


def torchvision_crop(crop: np.ndarray, size: tuple[int, int] = (224, 224)) -> np.ndarray:
    """(h, w, 3) uint8 -> the (224, 224, 3) uint8 input torchvision's recipe makes of it."""
    recipe = RECIPES['torchvision']
    h, w = crop.shape[:2]
    new_h, new_w = recipe.resized_size(h, w, size)
    top = center_crop_offset(new_h, size[0], recipe.crop_rounding)
    left = center_crop_offset(new_w, size[1], recipe.crop_rounding)
    if _PILImage is None:
        resized = resize_pil_bilinear(crop, (new_h, new_w))
    else:
        image = _PILImage.fromarray(np.ascontiguousarray(crop))
        resized = np.asarray(image.resize((new_w, new_h), _PILImage.BILINEAR))
    return resized[top:top + size[0], left:left + size[1]]


def caffe_crop(crop: np.ndarray, size: tuple[int, int] = (227, 227)) -> np.ndarray:
    """(h, w, 3) uint8 -> the (227, 227, 3) float32 (0-255) input of Caffe's recipe."""
    recipe = RECIPES['caffe']
    h, w = crop.shape[:2]
    new_h, new_w = recipe.resized_size(h, w, size)
    top = center_crop_offset(new_h, size[0], recipe.crop_rounding)
    left = center_crop_offset(new_w, size[1], recipe.crop_rounding)
    if min(h, w) >= _CAFFE_INTERIOR:
        resized = cv2.resize(crop.astype(np.float32), (new_w, new_h),
                             interpolation=cv2.INTER_LINEAR)
    else:
        resized = resize_caffe_bilinear(crop, (new_h, new_w))
    return resized[top:top + size[0], left:left + size[1]]


def recipe_batch(crops: Sequence[np.ndarray], spec: InputSpec, recipe: str) -> torch.Tensor:
    """RGB uint8 crops (h, w, 3), any sizes -> (N, 3, H, W) float32 channels-last network
    input prepared by ``recipe`` (one of :data:`FAST_RECIPES`) and ``spec``'s values."""
    if recipe == 'torchvision':
        inputs = [torchvision_crop(c, spec.size) for c in crops]
    elif recipe == 'caffe':
        inputs = [caffe_crop(c, spec.size) for c in crops]
    else:
        raise ValueError(f'no fast crop path for recipe {recipe!r} (have '
                         f'{", ".join(FAST_RECIPES)})')
    batch = np.stack(inputs)                              # (N, H, W, 3)
    if spec.channel_order == 'BGR':
        batch = batch[..., ::-1]
    x = torch.from_numpy(np.ascontiguousarray(batch, dtype=np.float32))
    gain = torch.from_numpy(spec.scale / spec.std)
    if spec.mean.ndim == 1:
        offset = torch.from_numpy(spec.mean / spec.std)
    else:
        offset = torch.from_numpy(np.ascontiguousarray(
            (spec.mean / spec.std[:, None, None]).transpose(1, 2, 0)))
    x.mul_(gain).sub_(offset)
    return x.permute(0, 3, 1, 2)                          # NHWC memory = channels-last
