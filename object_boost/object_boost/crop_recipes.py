"""The weights' reference recipes applied to many box crops, with the perception package's
recipe definitions (``semantic_perception.network.preprocessing.RECIPES``).

Each crop (the box widened by the detector's context) is treated as the whole image of the
recipe:

* ``torchvision`` (``alexnet-owt``): the crop's shorter side resized to 256 with PIL's
  bilinear filter (antialiased when shrinking), the longer side ``int(256 * long / short)``,
  then the central 224 x 224 (offsets rounded). This is the perception package's own
  recipe (``RECIPES['torchvision']``, Pillow itself), used as it is.
* ``caffe`` (``bvlc_reference_caffenet``): the crop squashed to 256 x 256 bilinearly as
  ``caffe.io.resize_image`` does (float values kept, no antialiasing), then the central
  227 x 227 (offset 14). For crops of at least 9 px per side the central window never
  reaches beyond the outermost pixel centres, where OpenCV's float bilinear resize equals
  scikit-image's: about twice as fast as the perception package's numpy kernel
  (``resize_caffe_bilinear``), which smaller crops still go through (Caffe's border blend
  with the image minimum).

Then channel order and ``(pixel * scale - mean) / std``, crop by crop into the batch
(``BatchWriter``); each crop's resize and write is one task, spread over one thread per core.

``test/test_object_boost_recipes.py`` checks both against the recipes written literally with
PIL and scikit-image (probabilities within 1e-4).
"""

from __future__ import annotations

from collections.abc import Sequence

import cv2
import numpy as np
import torch

from semantic_perception.images import ImageError
from semantic_perception.network.preprocessing import (
    RECIPES,
    BatchWriter,
    InputSpec,
    center_crop_offset,
    check_rgb,
    for_each_parallel,
    resize_caffe_bilinear,
)

#: Recipes :func:`recipe_batch` prepares; the classifier sends any other mode to the
#: perception package's ``preprocess``.
FAST_RECIPES = ('torchvision', 'caffe')
#: Smallest crop side [px] whose central 227 of 256 samples stay between pixel centres.
_CAFFE_INTERIOR = 9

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
    input prepared by ``recipe`` (one of :data:`FAST_RECIPES`) and ``spec``'s values.

    Each crop is resized and written into its slot of the batch in one task, the tasks spread
    over the preprocessing threads (Pillow, OpenCV and numpy release the GIL)."""
    if recipe not in FAST_RECIPES:
        raise ValueError(f'no crop path for recipe {recipe!r} (have '
                         f'{", ".join(FAST_RECIPES)})')
    if not len(crops):
        raise ImageError('no crops to prepare')
    writer = BatchWriter(spec, len(crops))
    if recipe == 'caffe':
        def task(i: int) -> None:
            writer.write(i, caffe_crop(crops[i], spec.size))
    else:
        steps = RECIPES['torchvision']

        def task(i: int) -> None:
            writer.write(i, steps.crops(check_rgb(crops[i], i), spec.size)[0])
    for_each_parallel(len(crops), task)
    return writer.batch
