"""From RGB uint8 images to a network input batch.

Geometry (``mode``):
  * ``squeeze``     -- resize the whole image to the input size, ignoring its aspect ratio
    (the paper's choice, and what Caffe's deploy examples do);
  * ``center_crop`` -- resize so the shorter side is ``input / 0.875`` (256 for 224, 259 for
    227) keeping the aspect ratio, then take the central input-sized crop (torchvision's
    evaluation transform);
  * ``tiles``       -- cover a wide (or tall) image with n = ceil(long / short) evenly spaced
    square crops of side ``short`` that together span the whole image, resize each to the
    input size; the model averages their predictions (the fix for the squeezed portrait
    Ladybug images the paper reports). A square image gives one tile, equal to ``squeeze``.

Resizing uses OpenCV: area averaging when shrinking, bilinear when enlarging.

Value convention (:class:`InputSpec`): ``x = (pixel * scale - mean) / std`` per channel, in
the network's channel order. Caffe networks: BGR, scale 1, mean in 0-255 units (per channel or
a mean image), std 1. torchvision networks: RGB, scale 1/255, ImageNet mean and std.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import cv2
import numpy as np
import torch

from semantic_perception.images import ImageError
from semantic_perception.perception_config import MODES

CENTER_CROP_RATIO = 0.875

#: Per-channel BGR mean of the Places205 training set (0-255), used when a Caffe model comes
#: without a mean file.
PLACES205_BGR_MEAN = (105.487823486, 113.741088867, 116.060394287)
IMAGENET_RGB_MEAN = (0.485, 0.456, 0.406)
IMAGENET_RGB_STD = (0.229, 0.224, 0.225)


@dataclass(frozen=True, eq=False)
class InputSpec:
    """What a network expects: ``size`` (H, W) [px], ``channel_order`` 'RGB' or 'BGR', and
    ``x = (pixel * scale - mean) / std`` with ``mean`` (3,) or a (3, H, W) mean image and
    ``std`` (3,), both in the network's channel order."""

    size: tuple[int, int]
    channel_order: str
    scale: float
    mean: np.ndarray
    std: np.ndarray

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
        object.__setattr__(self, 'size', (h, w))
        object.__setattr__(self, 'mean', mean)
        object.__setattr__(self, 'std', std)

    @classmethod
    def caffe(cls, size: tuple[int, int] = (227, 227),
              mean: Sequence[float] | np.ndarray = PLACES205_BGR_MEAN) -> InputSpec:
        """BGR, 0-255, mean subtracted (Caffe's convention)."""
        return cls(size, 'BGR', 1.0, np.asarray(mean, np.float32), np.ones(3, np.float32))

    @classmethod
    def torchvision(cls, size: tuple[int, int] = (224, 224)) -> InputSpec:
        """RGB, 0-1, ImageNet mean and standard deviation (torchvision's convention)."""
        return cls(size, 'RGB', 1.0 / 255.0, np.asarray(IMAGENET_RGB_MEAN, np.float32),
                   np.asarray(IMAGENET_RGB_STD, np.float32))

    def describe(self) -> str:
        mean = 'mean image' if self.mean.ndim == 3 else \
            'mean ' + ', '.join(f'{v:.4g}' for v in self.mean)
        std = '' if np.all(self.std == 1) else ', std ' + ', '.join(f'{v:.4g}' for v in self.std)
        return (f'{self.size[1]}x{self.size[0]} {self.channel_order}, scale {self.scale:.4g}, '
                f'{mean}{std}')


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


def _check_rgb(image: np.ndarray, index: int) -> np.ndarray:
    if not isinstance(image, np.ndarray):
        raise ImageError(f'image {index}: expected a numpy array, got {type(image).__name__}')
    if image.ndim != 3 or image.shape[2] != 3 or image.dtype != np.uint8:
        raise ImageError(f'image {index}: expected an (H, W, 3) uint8 RGB array, got '
                         f'{image.shape} {image.dtype}')
    if image.shape[0] == 0 or image.shape[1] == 0:
        raise ImageError(f'image {index}: zero size {image.shape[1]}x{image.shape[0]}')
    return image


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
    """The input-sized (h, w, 3) uint8 crops of one RGB image for ``mode``."""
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
    raise ValueError(f'preprocessing mode must be one of {", ".join(MODES)}, got {mode!r}')


def preprocess(images: Sequence[np.ndarray], spec: InputSpec, mode: str = 'squeeze',
               dtype: torch.dtype = torch.float32) -> tuple[torch.Tensor, np.ndarray]:
    """RGB uint8 images -> network batch.

    Returns ``(batch, owner)``: ``batch`` (M, 3, H, W) in channels-last memory format, M >= N
    (``tiles`` gives several crops per image), and ``owner`` (M,) the index of the image each
    crop came from.
    """
    if mode not in MODES:
        raise ValueError(f'preprocessing mode must be one of {", ".join(MODES)}, got {mode!r}')
    if len(images) == 0:
        raise ImageError('no images to preprocess')
    crops: list[np.ndarray] = []
    owner: list[int] = []
    for i, image in enumerate(images):
        for crop in crops_for(_check_rgb(image, i), spec.size, mode):
            crops.append(crop)
            owner.append(i)
    batch = np.stack(crops)  # (M, H, W, 3) uint8
    if spec.channel_order == 'BGR':
        batch = batch[..., ::-1]
    x = torch.from_numpy(np.ascontiguousarray(batch)).to(torch.float32)
    # (pixel * scale - mean) / std as one multiply-add per value
    gain = torch.from_numpy(spec.scale / spec.std)
    if spec.mean.ndim == 1:
        offset = torch.from_numpy(spec.mean / spec.std)
    else:
        offset = torch.from_numpy(np.ascontiguousarray(
            (spec.mean / spec.std[:, None, None]).transpose(1, 2, 0)))
    x.mul_(gain).sub_(offset)
    # NHWC memory viewed as NCHW is exactly torch's channels-last layout
    x = x.permute(0, 3, 1, 2)
    if dtype != torch.float32:
        x = x.to(dtype)
    return x, np.asarray(owner, dtype=np.int64)
