"""From RGB uint8 images to a network input batch, by the recipe the weights expect.

Modes (``mode`` of :func:`preprocess`, ``preprocessing.mode`` in ``perception.yaml``):

* ``auto`` -- the reference recipe of the weight family (:attr:`InputSpec.reference`):
  ``places365_csail`` for the Places365 PyTorch release, ``torchvision`` for torchvision's
  ImageNet AlexNet, ``caffe`` for ``.caffemodel`` weights.
* Reference recipes (:data:`RECIPES`, each a :class:`Recipe`), reproduced to the pixel:

  - ``places365_csail`` -- CSAIL's ``run_placesCNN_basic.py``: the whole image resized to
    256x256 with PIL's bilinear filter (antialiased when shrinking), the central 224x224 crop.
  - ``torchvision`` -- torchvision's ImageNet evaluation transform: the shorter side resized to
    256 (PIL bilinear, the longer side truncated as ``transforms.Resize(256)`` does), the
    central crop.
  - ``caffe`` -- ``caffe.Classifier`` with ``center_only`` (Caffe's ``python/classify.py``):
    the whole image resized to 256x256 bilinearly as ``caffe.io.resize_image`` does (no
    antialiasing, the image's minimum beyond the border), float values kept, the central
    227x227 crop (offset truncated: 14).
  - ``caffe_10crop`` -- the same with Caffe's default oversampling (``caffe.io.oversample``):
    the four corner crops, the centre crop and their mirror images; predictions are averaged.

* The paper's geometry and the project's variants (OpenCV: area averaging when shrinking,
  bilinear when enlarging):

  - ``squeeze`` -- the whole image straight to the input size, aspect ratio ignored (what the
    paper did);
  - ``center_crop`` -- the shorter side to ``input / 0.875``, the central input-sized crop;
  - ``tiles`` -- a wide (or tall) image covered by n = ceil(long / short) evenly spaced square
    crops of side ``short``, each resized to the input size; the model averages their
    predictions (for the portrait Ladybug images the paper found squeezed).

Value convention (:class:`InputSpec`): ``x = (pixel * scale - mean) / std`` per channel, in the
network's channel order, pixel in 0-255 units. Caffe networks: BGR, scale 1, mean in 0-255
units (per channel or a mean image), std 1. torchvision networks: RGB, scale 1/255, ImageNet
mean and std.

The recipe primitives (:func:`resize_pil_bilinear`, :func:`resize_caffe_bilinear`,
:func:`center_crop_offset`, :func:`ten_crops`, :meth:`Recipe.crops`) are public: object_boost
builds its ImageNet inputs with them.
"""

from __future__ import annotations

import dataclasses
import functools
import math
import threading
from collections.abc import Callable, Sequence
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass

import cv2
import numpy as np
import torch

from semantic_perception.common.cores import available_cores
from semantic_perception.images import ImageError
from semantic_perception.perception_config import MODES

try:  # Pillow comes with matplotlib; without it the same algorithm runs in numpy (slower)
    from PIL import Image as _PILImage
except ImportError:  # pragma: no cover - Pillow is installed with the project
    _PILImage = None

CENTER_CROP_RATIO = 0.875

#: Per-channel BGR mean of the Places205 training set (0-255), used when a Caffe model comes
#: without a mean file.
PLACES205_BGR_MEAN = (105.487823486, 113.741088867, 116.060394287)
IMAGENET_RGB_MEAN = (0.485, 0.456, 0.406)
IMAGENET_RGB_STD = (0.229, 0.224, 0.225)

#: Resize kernels of the recipes: ``pil_bilinear`` (PIL ``Image.resize(BILINEAR)``, uint8
#: out), ``caffe_bilinear`` (``caffe.io.resize_image``, float out).
KERNELS = ('pil_bilinear', 'caffe_bilinear')


@dataclass(frozen=True, eq=False)
class InputSpec:
    """What a network expects: ``size`` (H, W) [px], ``channel_order`` 'RGB' or 'BGR', and
    ``x = (pixel * scale - mean) / std`` with ``mean`` (3,) or a (3, H, W) mean image and
    ``std`` (3,), both in the network's channel order. ``reference`` names the mode the
    weights were evaluated with, what ``mode='auto'`` uses: :func:`load_network` sets the
    family's recipe of :data:`RECIPES`; a spec built by hand defaults to ``squeeze``."""

    size: tuple[int, int]
    channel_order: str
    scale: float
    mean: np.ndarray
    std: np.ndarray
    reference: str = 'squeeze'

    def __post_init__(self):
        if self.channel_order not in ('RGB', 'BGR'):
            raise ValueError(f"channel_order must be 'RGB' or 'BGR', got {self.channel_order!r}")
        h, w = (int(v) for v in self.size)
        if h < 1 or w < 1:
            raise ValueError(f'input size must be positive, got {self.size}')
        mean = np.asarray(self.mean, dtype=np.float32)
        std = np.asarray(self.std, dtype=np.float32).reshape(-1)
        if mean.shape not in ((3,), (3, h, w)):
            raise ValueError(f'mean must have shape (3,) or (3, {h}, {w}), got {mean.shape}')
        if std.shape != (3,) or not np.all(std > 0):
            raise ValueError(f'std must be 3 positive values, got {std}')
        if not (np.all(np.isfinite(mean)) and math.isfinite(self.scale) and self.scale > 0):
            raise ValueError('mean and scale must be finite (scale > 0)')
        if self.reference == 'auto' or self.reference not in MODES:
            raise ValueError(f'reference must be one of {", ".join(MODES[1:])}, got '
                             f'{self.reference!r}')
        object.__setattr__(self, 'size', (h, w))
        object.__setattr__(self, 'mean', mean)
        object.__setattr__(self, 'std', std)

    @classmethod
    def caffe(cls, size: tuple[int, int] = (227, 227),
              mean: Sequence[float] | np.ndarray = PLACES205_BGR_MEAN,
              reference: str = 'caffe') -> InputSpec:
        """BGR, 0-255, mean subtracted (Caffe's convention)."""
        return cls(size, 'BGR', 1.0, np.asarray(mean, np.float32), np.ones(3, np.float32),
                   reference)

    @classmethod
    def torchvision(cls, size: tuple[int, int] = (224, 224),
                    reference: str = 'places365_csail') -> InputSpec:
        """RGB, 0-1, ImageNet mean and standard deviation (torchvision's convention)."""
        return cls(size, 'RGB', 1.0 / 255.0, np.asarray(IMAGENET_RGB_MEAN, np.float32),
                   np.asarray(IMAGENET_RGB_STD, np.float32), reference)

    def with_reference(self, reference: str) -> InputSpec:
        return dataclasses.replace(self, reference=reference)

    def resolve(self, mode: str) -> str:
        """The concrete mode for ``mode`` (``auto`` -> :attr:`reference`)."""
        if mode not in MODES:
            raise ValueError(f'preprocessing mode must be one of {", ".join(MODES)}, got '
                             f'{mode!r}')
        return self.reference if mode == 'auto' else mode

    def describe(self) -> str:
        mean = 'mean image' if self.mean.ndim == 3 else \
            'mean ' + ', '.join(f'{v:.4g}' for v in self.mean)
        std = '' if np.all(self.std == 1) else ', std ' + ', '.join(f'{v:.4g}' for v in self.std)
        return (f'{self.size[1]}x{self.size[0]} {self.channel_order}, scale {self.scale:.4g}, '
                f'{mean}{std}, reference preprocessing {self.reference}')


def mean_image_to_input(mean: np.ndarray, size: tuple[int, int]) -> np.ndarray:
    """A (3, H', W') mean image (Caffe's 256x256 file) matched to the input size: the central
    crop when larger (what Caffe's test-phase crop subtracts), a bilinear resize otherwise."""
    mean = np.asarray(mean, dtype=np.float32)
    if mean.ndim != 3 or mean.shape[0] not in (1, 3):
        raise ValueError(f'mean image must be (C, H, W) with C = 1 or 3, got {mean.shape}')
    if mean.shape[0] == 1:
        mean = np.repeat(mean, 3, axis=0)
    h, w = size
    mh, mw = mean.shape[1:]
    if mh >= h and mw >= w:
        top, left = (mh - h) // 2, (mw - w) // 2
        return np.ascontiguousarray(mean[:, top:top + h, left:left + w])
    hwc = cv2.resize(np.ascontiguousarray(mean.transpose(1, 2, 0)), (w, h),
                     interpolation=cv2.INTER_LINEAR)
    return np.ascontiguousarray(hwc.transpose(2, 0, 1))


def check_rgb(image: np.ndarray, index: int) -> np.ndarray:
    if not isinstance(image, np.ndarray):
        raise ImageError(f'image {index}: expected a numpy array, got {type(image).__name__}')
    if image.ndim != 3 or image.shape[2] != 3 or image.dtype != np.uint8:
        raise ImageError(f'image {index}: expected an (H, W, 3) uint8 RGB array, got '
                         f'{image.shape} {image.dtype}')
    if image.shape[0] == 0 or image.shape[1] == 0:
        raise ImageError(f'image {index}: zero size {image.shape[1]}x{image.shape[0]}')
    return image


# ---------------------------------------------------------------------------------------------
# Resize kernels of the reference recipes

#: PIL's fixed-point precision for 8-bit resampling (``PRECISION_BITS`` in libImaging).
_PIL_BITS = 22


@functools.lru_cache(maxsize=64)
def pil_taps(in_size: int, out_size: int) -> tuple[np.ndarray, np.ndarray]:
    """PIL's bilinear resampling taps for one axis: ``index`` and integer ``weight`` (out, k).

    The same double-precision steps as Pillow's ``precompute_coeffs`` and
    ``normalize_coeffs_8bpc`` (triangle filter stretched by the scale when shrinking, each
    row normalised, then rounded to 22-bit fixed point), so results match Pillow exactly.
    """
    scale = float(in_size) / out_size
    filterscale = max(scale, 1.0)
    support = 1.0 * filterscale
    ksize = int(math.ceil(support)) * 2 + 1
    index = np.zeros((out_size, ksize), np.intp)
    weight = np.zeros((out_size, ksize), np.int32)
    ss = 1.0 / filterscale
    for xx in range(out_size):
        center = (xx + 0.5) * scale
        xmin = max(int(center - support + 0.5), 0)
        xmax = min(int(center + support + 0.5), in_size) - xmin
        taps = []
        total = 0.0
        for x in range(xmax):
            t = abs((x + xmin - center + 0.5) * ss)
            w = 1.0 - t if t < 1.0 else 0.0
            taps.append(w)
            total += w
        if total != 0.0:
            taps = [w / total for w in taps]
        index[xx, :] = xmin
        index[xx, :xmax] = np.arange(xmin, xmin + xmax)
        # Pillow rounds half away from zero; the weights are never negative here
        weight[xx, :xmax] = [int(0.5 + w * (1 << _PIL_BITS)) for w in taps]
    return index, weight


def _pil_pass(image: np.ndarray, size: int, axis: int) -> np.ndarray:
    index, weight = pil_taps(image.shape[axis], size)
    acc = np.full(image.shape[:axis] + (size,) + image.shape[axis + 1:],
                  1 << (_PIL_BITS - 1), np.int32)
    shape = [1] * image.ndim
    shape[axis] = size
    for k in range(index.shape[1]):
        taps = np.take(image, index[:, k], axis=axis).astype(np.int32)
        acc += taps * weight[:, k].reshape(shape)
    return np.clip(acc >> _PIL_BITS, 0, 255).astype(np.uint8)


def resize_pil_bilinear(image: np.ndarray, size: tuple[int, int]) -> np.ndarray:
    """(H, W, 3) uint8 -> (h, w, 3) uint8: PIL ``Image.resize((w, h), BILINEAR)``.

    This is what torchvision's ``Resize`` does to PIL images, and therefore what CSAIL's
    Places365 demo feeds the network. Runs Pillow itself (4x faster than the numpy
    transcription :func:`resize_pil_bilinear_numpy`, which gives the same pixels and is used
    when Pillow is missing).
    """
    if _PILImage is None or image.ndim != 3 or image.shape[2] != 3:
        return resize_pil_bilinear_numpy(image, size)
    if image.shape[0] == size[0] and image.shape[1] == size[1]:
        return image
    pil = _PILImage.fromarray(np.ascontiguousarray(image))  # (H, W, 3) uint8: RGB
    return np.asarray(pil.resize((size[1], size[0]), _PILImage.BILINEAR))


def pil_vertical_first(in_h: int, in_w: int, h: int, w: int) -> bool:
    """Whether Pillow resizes (in_h, in_w) -> (h, w) vertically first. Current Pillow (13
    here) runs the vertical pass first when the height loses more than twice as many rows as
    the width loses columns; older releases always ran the horizontal pass first (the two
    orders differ by at most 1 in a few pixels: each pass rounds to 8 bits)."""
    return (in_h - h) > 0 and (in_h - h) > (in_w - w) * 2


def resize_pil_bilinear_numpy(image: np.ndarray, size: tuple[int, int]) -> np.ndarray:
    """(H, W, C) uint8 -> (h, w, C) uint8, Pillow's bilinear resampling in numpy: a triangle
    filter whose support grows with the shrink factor (so it averages, antialiased), 22-bit
    fixed-point weights, one pass per axis with its result rounded to 8 bits."""
    h, w = size
    in_h, in_w = image.shape[:2]
    if pil_vertical_first(in_h, in_w, h, w):
        order = ((h, 0), (w, 1))
    else:
        order = ((w, 1), (h, 0))
    out = image
    for target, axis in order:
        if target != out.shape[axis]:
            out = _pil_pass(out, target, axis)
    return out


def _linear_taps(in_size: int, out_size: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Two-tap linear interpolation at pixel centres, ``(o + 0.5) * in / out - 0.5``, with
    taps beyond the border given weight 0 (they take the constant value, see caller)."""
    coord = (np.arange(out_size, dtype=np.float64) + 0.5) * (in_size / out_size) - 0.5
    lo = np.floor(coord)
    frac = coord - lo
    lo = lo.astype(np.intp)
    hi = lo + 1
    w_lo = np.where((lo >= 0) & (lo < in_size), 1.0 - frac, 0.0)
    w_hi = np.where((hi >= 0) & (hi < in_size), frac, 0.0)
    return np.clip(lo, 0, in_size - 1), np.clip(hi, 0, in_size - 1), \
        np.stack([w_lo, w_hi]).astype(np.float32)


def _linear_pass(image: np.ndarray, size: int, axis: int) -> np.ndarray:
    lo, hi, w = _linear_taps(image.shape[axis], size)
    shape = [1] * image.ndim
    shape[axis] = size
    return np.take(image, lo, axis=axis) * w[0].reshape(shape) + \
        np.take(image, hi, axis=axis) * w[1].reshape(shape)


def resize_caffe_bilinear(image: np.ndarray, size: tuple[int, int]) -> np.ndarray:
    """(H, W, C) uint8 or float -> (h, w, C) float32 in the input's units, as Caffe's
    ``caffe.io.resize_image(im, (h, w))`` (interp_order 1).

    Caffe scales the image to [0, 1] by its minimum and maximum and calls scikit-image's
    ``resize(order=1)`` in its constant mode, without antialiasing (the scikit-image of
    Caffe's time had none): linear interpolation between pixel centres, and beyond the
    outermost centres a blend with 0 -- the image's minimum once scaled back. Only enlarging
    reaches beyond the centres.
    """
    x = np.asarray(image, dtype=np.float32)
    floor = float(x.min())
    out = x - floor
    if size[1] != x.shape[1]:
        out = _linear_pass(out, size[1], axis=1)
    if size[0] != x.shape[0]:
        out = _linear_pass(out, size[0], axis=0)
    return (out + floor).astype(np.float32, copy=False)


# ---------------------------------------------------------------------------------------------
# Crops


def center_crop_offset(full: int, crop: int, rounding: str = 'round') -> int:
    """Offset of a centred crop: ``round`` as torchvision (``int(round((full - crop) / 2))``,
    Python's round), ``truncate`` as Caffe (``int(full / 2 - crop / 2)``)."""
    if crop > full:
        raise ValueError(f'crop {crop} is larger than the image side {full}')
    if rounding == 'round':
        return int(round((full - crop) / 2.0))
    if rounding == 'truncate':
        return int(full / 2.0 - crop / 2.0)
    raise ValueError(f"rounding must be 'round' or 'truncate', got {rounding!r}")


def ten_crops(image: np.ndarray, size: tuple[int, int]) -> list[np.ndarray]:
    """Caffe's ``caffe.io.oversample`` of one (H, W, C) image: the crops at the four corners
    (top-left, top-right, bottom-left, bottom-right), the centre crop (offsets truncated),
    then the same five mirrored left-right."""
    h, w = size
    H, W = image.shape[:2]
    if h > H or w > W:
        raise ValueError(f'crop {w}x{h} is larger than the image {W}x{H}')
    boxes = [(0, 0), (0, W - w), (H - h, 0), (H - h, W - w),
             (center_crop_offset(H, h, 'truncate'), center_crop_offset(W, w, 'truncate'))]
    crops = [image[t:t + h, s:s + w] for t, s in boxes]
    return crops + [c[:, ::-1] for c in crops]


def _between_centres(in_size: int, out_size: int, first: int, count: int) -> bool:
    """Whether output samples ``first .. first + count - 1`` of a bilinear resize from
    ``in_size`` to ``out_size`` (pixel centres at ``(j + 0.5) * in / out - 0.5``) all lie
    between the input's outermost pixel centres 0 and ``in_size - 1``."""
    scale = in_size / out_size
    return (first + 0.5) * scale - 0.5 >= 0.0 and \
        (first + count - 0.5) * scale - 0.5 <= in_size - 1


@dataclass(frozen=True)
class Recipe:
    """A published preprocessing recipe (geometry and resize kernel; the value convention is
    the network's :class:`InputSpec`).

    ``resize``: ``square`` (whole image to ``side`` x ``side``, aspect ratio ignored) or
    ``short_side`` (shorter side to ``side``, the longer one ``int(side * long / short)`` as
    torchvision). ``kernel``: one of :data:`KERNELS`. Then the central crop of the network's
    input size (offset by ``crop_rounding``), or ``ten_crop``. ``source`` says where the
    recipe comes from. The side grows to the crop size when a network's input is larger.
    """

    name: str
    resize: str
    side: int
    kernel: str
    crop_rounding: str
    ten_crop: bool = False
    source: str = ''

    def __post_init__(self):
        if self.resize not in ('square', 'short_side'):
            raise ValueError(f"resize must be 'square' or 'short_side', got {self.resize!r}")
        if self.kernel not in KERNELS:
            raise ValueError(f'kernel must be one of {", ".join(KERNELS)}, got {self.kernel!r}')
        if self.side < 1:
            raise ValueError(f'side must be positive, got {self.side}')
        center_crop_offset(2, 1, self.crop_rounding)  # validates the rounding name

    def resized_size(self, height: int, width: int, crop: tuple[int, int]) -> tuple[int, int]:
        """(h, w) [px] of the resized image before cropping."""
        side = max(self.side, crop[0], crop[1])
        if self.resize == 'square':
            return side, side
        if height <= width:
            return side, max(crop[1], int(side * width / height))
        return max(crop[0], int(side * height / width)), side

    def window(self, height: int, width: int, crop: tuple[int, int]
               ) -> tuple[tuple[int, int], int, int]:
        """((h, w) the image is resized to, top, left of the central ``crop`` in it) for an
        image of ``height`` × ``width``."""
        new = self.resized_size(height, width, crop)
        return (new, center_crop_offset(new[0], crop[0], self.crop_rounding),
                center_crop_offset(new[1], crop[1], self.crop_rounding))

    def crops(self, image: np.ndarray, size: tuple[int, int]) -> list[np.ndarray]:
        """The (h, w, 3) crops of one (H, W, 3) uint8 RGB image for an input of ``size``
        (h, w): uint8 for the PIL kernel, float32 in 0-255 units for Caffe's."""
        new, top, left = self.window(image.shape[0], image.shape[1], size)
        if self.kernel == 'pil_bilinear':
            resized = resize_pil_bilinear(image, new)
        elif not self.ten_crop and _between_centres(image.shape[0], new[0], top, size[0]) and \
                _between_centres(image.shape[1], new[1], left, size[1]):
            # the kept window samples only between the outermost pixel centres, where
            # OpenCV's float bilinear resize is Caffe's (no border blend there), and far
            # cheaper than the numpy kernel
            resized = cv2.resize(np.asarray(image, dtype=np.float32), (new[1], new[0]),
                                 interpolation=cv2.INTER_LINEAR)
        else:
            resized = resize_caffe_bilinear(image, new)
        if self.ten_crop:
            return ten_crops(resized, size)
        return [resized[top:top + size[0], left:left + size[1]]]


_CAFFE_SOURCE = ('Caffe python/classify.py (images_dim 256,256; per-channel mean of the mean '
                 'file; raw_scale 255; channel_swap 2,1,0) with caffe.Classifier and '
                 'caffe.io.resize_image / oversample')

#: The reference recipes by name (see the module docstring and docs/perception.md).
RECIPES: dict[str, Recipe] = {r.name: r for r in (
    Recipe('places365_csail', 'square', 256, 'pil_bilinear', 'round',
           source='CSAILVision/places365 run_placesCNN_basic.py: PIL RGB, '
                  'transforms.Resize((256, 256)), CenterCrop(224), ToTensor, Normalize '
                  '(ImageNet mean/std)'),
    Recipe('torchvision', 'short_side', 256, 'pil_bilinear', 'round',
           source='torchvision ImageNet evaluation: Resize(256), CenterCrop(224), ToTensor, '
                  'Normalize (ImageNet mean/std)'),
    Recipe('caffe', 'square', 256, 'caffe_bilinear', 'truncate', source=_CAFFE_SOURCE +
           ' (center_only)'),
    Recipe('caffe_10crop', 'square', 256, 'caffe_bilinear', 'truncate', ten_crop=True,
           source=_CAFFE_SOURCE + ' (default oversample: 10 crops, predictions averaged)'),
)}


# ---------------------------------------------------------------------------------------------
# The paper's geometry and the project's variants (OpenCV kernels)


def _resize(image: np.ndarray, size: tuple[int, int]) -> np.ndarray:
    h, w = size
    if image.shape[0] == h and image.shape[1] == w:
        return image
    shrink = image.shape[0] >= h and image.shape[1] >= w
    return cv2.resize(image, (w, h), interpolation=cv2.INTER_AREA if shrink
                      else cv2.INTER_LINEAR)


#: Most tiles per image: covers aspect ratios up to 8:1 (panoramic strips), and bounds the
#: memory one message can claim (a 1x3000 image would otherwise become 3000 tiles).
MAX_TILES = 8


def tile_boxes(height: int, width: int) -> list[tuple[int, int, int, int]]:
    """(top, left, h, w) of the square tiles that cover an image (see module docstring).

    ImageError for an aspect ratio that would need more than :data:`MAX_TILES` tiles.
    """
    short, long = min(height, width), max(height, width)
    if short < 1:
        raise ImageError(f'cannot tile a {width}x{height} image')
    n = max(1, math.ceil(long / short - 1e-9))
    if n > MAX_TILES:
        raise ImageError(f'a {width}x{height} image would need {n} tiles (at most '
                         f'{MAX_TILES}); use squeeze or center_crop for such aspect ratios')
    offsets = [round(i * (long - short) / (n - 1)) for i in range(n)] if n > 1 else [0]
    if width >= height:
        return [(0, off, short, short) for off in offsets]
    return [(off, 0, short, short) for off in offsets]


def crops_for(image: np.ndarray, size: tuple[int, int], mode: str) -> list[np.ndarray]:
    """The input-sized (h, w, 3) crops of one RGB image for a concrete ``mode`` (not
    ``auto``): uint8, or float32 in 0-255 units for the Caffe recipes."""
    recipe = RECIPES.get(mode)
    if recipe is not None:
        return recipe.crops(image, size)
    if mode == 'squeeze':
        return [_resize(image, size)]
    if mode == 'center_crop':
        h, w = size
        target = max(h, w) / CENTER_CROP_RATIO
        scale = target / min(image.shape[0], image.shape[1])
        new_h = max(h, round(image.shape[0] * scale))
        new_w = max(w, round(image.shape[1] * scale))
        resized = _resize(image, (new_h, new_w))
        top, left = (new_h - h) // 2, (new_w - w) // 2
        return [resized[top:top + h, left:left + w]]
    if mode == 'tiles':
        return [_resize(image[t:t + th, s:s + tw], size)
                for t, s, th, tw in tile_boxes(image.shape[0], image.shape[1])]
    raise ValueError(f'preprocessing mode must be one of {", ".join(MODES[1:])}, got '
                     f'{mode!r}')


def input_affine(spec: InputSpec) -> tuple[np.ndarray, np.ndarray]:
    """``(gain, offset)`` float32 with ``x = pixel * gain - offset`` the network input of
    ``spec`` in its channel order: gain (3,) = scale / std, offset (3,) = mean / std, or
    (H, W, 3) for a mean image (HWC, as the crops)."""
    gain = (spec.scale / spec.std).astype(np.float32)
    if spec.mean.ndim == 1:
        offset = (spec.mean / spec.std).astype(np.float32)
    else:
        offset = np.ascontiguousarray(
            (spec.mean / spec.std[:, None, None]).transpose(1, 2, 0).astype(np.float32))
    return gain, offset


class BatchWriter:
    """A (count, 3, H, W) float32 network batch in channels-last memory, filled crop by crop:
    ``write(i, crop)`` stores ``(pixel * scale - mean) / std`` of one input-sized RGB crop
    (h, w, 3) (uint8, or float32 in 0-255 units) in the network's channel order; ``batch``
    is the tensor.

    Each crop goes straight into its slot while it is still in the cache: channel swap,
    conversion to float and both operations in one pass, with the same float32 arithmetic (one
    multiply, one subtraction per value) as the array-wide form it replaces -- the same bits,
    without the four 60 MB temporaries a 100-crop batch used to cost. Different slots may be
    written from different threads (numpy and OpenCV release the GIL)."""

    def __init__(self, spec: InputSpec, count: int):
        if count < 1:
            raise ImageError('no crops to normalise')
        h, w = self.size = spec.size
        gain, offset = input_affine(spec)
        # rows of w * 3 values: long inner loops (per-pixel (3,) broadcasting runs 3-element
        # ones, several times slower)
        self._gain = np.tile(gain, w)
        self._offset = np.tile(offset, w) if offset.ndim == 1 else offset.reshape(h, w * 3)
        self._bgr = spec.channel_order == 'BGR'
        self._nhwc = torch.empty((count, h, w, 3), dtype=torch.float32)
        self._rows = self._nhwc.numpy().reshape(count, h, w * 3)

    def write(self, index: int, crop: np.ndarray) -> None:
        h, w = self.size
        if crop.shape != (h, w, 3):
            raise ImageError(f'crop {index} has shape {crop.shape}, expected ({h}, {w}, 3)')
        if crop.dtype not in (np.uint8, np.float32):
            crop = crop.astype(np.float32)   # the float32 arithmetic of the others
        # OpenCV swaps the channels contiguously (a reversed numpy view would not reshape)
        src = cv2.cvtColor(crop, cv2.COLOR_RGB2BGR) if self._bgr else crop
        src = src.reshape(h, w * 3)          # a view where each row's pixels are contiguous
        row = self._rows[index]
        np.multiply(src, self._gain, out=row, casting='unsafe')
        np.subtract(row, self._offset, out=row)

    @property
    def batch(self) -> torch.Tensor:
        # NHWC memory viewed as NCHW is exactly torch's channels-last layout
        return self._nhwc.permute(0, 3, 1, 2)


#: Fewest crops worth spreading over threads (below it the hand-over costs more).
PARALLEL_MIN_ITEMS = 8


_on_pool = threading.local()


def run_inline_here() -> None:
    """Mark the calling thread as one whose :func:`for_each_parallel` calls run inline: the
    preprocessing threads themselves (no nested waiting), and worker threads that already
    divide the work among the cores (a ``ThreadPoolExecutor`` ``initializer``)."""
    _on_pool.active = True


@functools.lru_cache(maxsize=1)
def _pool() -> ThreadPoolExecutor:
    return ThreadPoolExecutor(available_cores(), thread_name_prefix='preprocess',
                              initializer=run_inline_here)


def for_each_parallel(count: int, task: Callable[[int], None]) -> None:
    """``task(i)`` for i in range(count), on the process's preprocessing threads in
    contiguous chunks when ``count >= PARALLEL_MIN_ITEMS``, else inline. As many threads as
    available cores, but no more than torch may use (``torch.get_num_threads()``: a user who
    keeps cores free for other work keeps them free here too); inline when called from one of
    those threads (no nested waiting). For work that releases the GIL (OpenCV, Pillow,
    numpy). An exception is raised once every chunk has ended: the one of the lowest chunk
    that failed, i.e. of the lowest failing index."""
    pool = _pool()
    workers = min(pool._max_workers, torch.get_num_threads())
    if count < PARALLEL_MIN_ITEMS or workers <= 1 or getattr(_on_pool, 'active', False):
        for i in range(count):
            task(i)
        return

    def chunk(k: int) -> None:
        for i in range(k * count // workers, (k + 1) * count // workers):
            task(i)
    futures = [pool.submit(chunk, k) for k in range(workers)]
    errors = [f.exception() for f in futures]
    first = next((e for e in errors if e is not None), None)
    if first is not None:
        raise first


def normalised_batch(crops: Sequence[np.ndarray], spec: InputSpec) -> torch.Tensor:
    """Input-sized RGB crops (h, w, 3) (uint8, or float32 in 0-255 units) -> the (M, 3, H, W)
    float32 network batch in channels-last memory (:class:`BatchWriter`), many crops spread
    over threads."""
    writer = BatchWriter(spec, len(crops))
    for_each_parallel(len(crops), lambda i: writer.write(i, crops[i]))
    return writer.batch


def preprocess(images: Sequence[np.ndarray], spec: InputSpec, mode: str = 'auto',
               dtype: torch.dtype = torch.float32) -> tuple[torch.Tensor, np.ndarray]:
    """RGB uint8 images -> network batch.

    Returns ``(batch, owner)``: ``batch`` (M, 3, H, W) in channels-last memory format, M >= N
    (``tiles`` and ``caffe_10crop`` give several crops per image), and ``owner`` (M,) the
    index of the image each crop came from. ``auto`` uses ``spec.reference``.
    """
    mode = spec.resolve(mode)
    if len(images) == 0:
        raise ImageError('no images to preprocess')
    per_image: list[list[np.ndarray]] = [[] for _ in images]

    def prepare(i: int) -> None:
        per_image[i] = crops_for(check_rgb(images[i], i), spec.size, mode)
    for_each_parallel(len(images), prepare)   # the resizes, one image per task
    crops = [crop for group in per_image for crop in group]
    owner = [i for i, group in enumerate(per_image) for _ in group]
    x = normalised_batch(crops, spec)
    if dtype != torch.float32:
        x = x.to(dtype)
    return x, np.asarray(owner, dtype=np.int64)
