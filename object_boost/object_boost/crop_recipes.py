"""The weights' reference recipes applied to many box crops, with the perception package's
recipe definitions (``semantic_perception.network.preprocessing.RECIPES``).

Each crop (the box widened by the detector's context) is treated as the whole image of the
recipe:

* ``torchvision`` (``alexnet-owt``): the crop's shorter side resized to 256 with PIL's
  bilinear filter (antialiased when shrinking), the longer side ``int(256 * long / short)``,
  then the central 224 x 224 (offsets rounded): the perception package's recipe
  (``RECIPES['torchvision']``), with Pillow's resize computed only inside the kept window
  (:mod:`object_boost.pil_window`: Pillow's pixels, tested against Pillow).
* ``caffe`` (``bvlc_reference_caffenet``): the crop squashed to 256 x 256 bilinearly as
  ``caffe.io.resize_image`` does (float values kept, no antialiasing), then the central
  227 x 227 (offset 14): the perception package's recipe (``RECIPES['caffe']``), which
  resizes with OpenCV where the central window lies between the outermost pixel centres
  (crops of at least 9 px per side) and with its numpy kernel of Caffe's border blend
  elsewhere.

Then channel order and ``(pixel * scale - mean) / std``, crop by crop into the batch
(``BatchWriter``); each crop's resize and write is one task, spread over one thread per core.

``test/test_object_boost_recipes.py`` checks both against the recipes written literally with
PIL and scikit-image (probabilities within 1e-4).
"""

from __future__ import annotations

import functools
from collections.abc import Sequence
from concurrent.futures import ThreadPoolExecutor

import numpy as np
import torch

from object_boost.pil_window import resize_pil_window
from semantic_perception.common.cores import available_cores
from semantic_perception.images import ImageError
from semantic_perception.network.preprocessing import (
    RECIPES,
    BatchWriter,
    InputSpec,
    check_rgb,
    for_each_parallel,
    run_inline_here,
)
from semantic_perception.network.threads import local_threads_supported, set_local_threads

#: Recipes :func:`recipe_batch` prepares; the classifier sends any other mode to the
#: perception package's ``preprocess``.
FAST_RECIPES = ('torchvision', 'caffe')
def caffe_crop(crop: np.ndarray, size: tuple[int, int] = (227, 227)) -> np.ndarray:
    """(h, w, 3) uint8 -> the (227, 227, 3) float32 (0-255) input of Caffe's recipe
    (the perception package's ``RECIPES['caffe']``)."""
    return RECIPES['caffe'].crops(crop, size)[0]


def prepare_crop(crop: np.ndarray, spec: InputSpec, recipe: str, index: int = 0
                 ) -> np.ndarray:
    """One RGB uint8 crop -> its input-sized (H, W, 3) image by ``recipe`` (uint8 for
    ``torchvision``, float32 0-255 for ``caffe``), before the value convention."""
    if recipe == 'caffe':
        return caffe_crop(crop, spec.size)
    crop = check_rgb(crop, index)
    new, top, left = RECIPES['torchvision'].window(crop.shape[0], crop.shape[1], spec.size)
    # Pillow's resize, only of the kept window (the same pixels: pil_window)
    return resize_pil_window(crop, new, top, left, spec.size)


def _check_recipe(recipe: str) -> None:
    if recipe not in FAST_RECIPES:
        raise ValueError(f'no crop path for recipe {recipe!r} (have '
                         f'{", ".join(FAST_RECIPES)})')


def recipe_batch(crops: Sequence[np.ndarray], spec: InputSpec, recipe: str,
                 first_index: int = 0) -> torch.Tensor:
    """RGB uint8 crops (h, w, 3), any sizes -> (N, 3, H, W) float32 channels-last network
    input prepared by ``recipe`` (one of :data:`FAST_RECIPES`) and ``spec``'s values; errors
    number the crops from ``first_index`` (where ``crops`` is a slice of a longer list).

    Each crop is resized and written into its slot of the batch in one task, the tasks spread
    over the preprocessing threads (Pillow, OpenCV and numpy release the GIL)."""
    _check_recipe(recipe)
    if not len(crops):
        raise ImageError('no crops to prepare')
    writer = BatchWriter(spec, len(crops))
    for_each_parallel(len(crops), lambda i: writer.write(
        i, prepare_crop(crops[i], spec, recipe, first_index + i)))
    return writer.batch


class SpreadOverCores:
    """Exact per-crop classification of many crops, data-parallel: one worker thread per
    core takes a contiguous share of the crops, prepares it and runs the network on it with
    one torch thread (:func:`classify_spread`).

    Why: with torch's OpenMP threads a batched AlexNet forward gained only 1.3-1.7x from the
    second core (``bench/object_boost.py``, "2 threads vs 1"): every layer ends in a barrier
    where one thread waits for the other, and the crop preparation in between ran on one core.
    Workers that never wait for each other keep both cores on the network, and one worker's
    preparation overlaps the other's network. At most as many workers as the caller's torch
    thread count; each sets its own thread count only
    (:func:`semantic_perception.network.threads.set_local_threads`). ``enabled = False``
    gives the former path (one batch, all torch threads), what the bench compares against.
    The probabilities are the per-crop network's either way (batch composition changes float
    rounding only).
    """

    enabled = True
    #: Fewest crops a worker gets: below it the hand-over costs more than it saves.
    MIN_CROPS = 8

    @staticmethod
    @functools.lru_cache(maxsize=1)
    def pool() -> ThreadPoolExecutor:
        # each worker prepares its own share: its preprocessing calls run inline
        return ThreadPoolExecutor(available_cores(), thread_name_prefix='crops',
                                  initializer=run_inline_here)


def classify_spread(model, crops: Sequence[np.ndarray], recipe: str, batch_size: int
                    ) -> np.ndarray:
    """(N, classes) float32 probabilities of RGB uint8 crops through ``model`` (the
    perception package's :class:`NetworkModel`), prepared by ``recipe`` and at most
    ``batch_size`` crops per forward pass, spread over the cores (:class:`SpreadOverCores`)
    when there are enough crops and the network runs on the CPU."""
    _check_recipe(recipe)
    n = len(crops)
    caller_threads = torch.get_num_threads()
    # no more workers than the caller lets torch use (``threads`` in the config, or a user's
    # torch.set_num_threads leaving cores to other work)
    workers = min(available_cores(), caller_threads, n // SpreadOverCores.MIN_CROPS)
    if not SpreadOverCores.enabled or workers <= 1 or str(model.device) != 'cpu':
        return np.concatenate([model.forward(recipe_batch(crops[i:i + batch_size], model.spec,
                                                          recipe, i))[0].numpy()
                               for i in range(0, n, batch_size)])
    local = local_threads_supported()

    def share(k: int) -> np.ndarray:
        # one torch thread in this worker: its own OpenMP and MKL counts only, where they can
        # be set alone (set_local_threads(1) then always succeeds); else torch's
        # set_num_threads, whose process default the caller restores below
        if local:
            set_local_threads(1)
        else:
            torch.set_num_threads(1)
        first, last = k * n // workers, (k + 1) * n // workers
        return np.concatenate([
            model.forward(recipe_batch(crops[i:min(i + batch_size, last)], model.spec,
                                       recipe, i))[0].numpy()
            for i in range(first, last, batch_size)])
    try:
        return np.concatenate(list(SpreadOverCores.pool().map(share, range(workers))))
    finally:
        if not local:
            # torch keeps the last count set anywhere as the default of threads that have
            # not used it yet: give them the caller's again
            torch.set_num_threads(caller_threads)
