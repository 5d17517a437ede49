"""Shared-trunk classification of many boxes (Fast R-CNN style) with the perception package's
AlexNets, without a second copy of the network code.

Exact mode runs the whole network once per box crop. Here the convolutional trunk (conv1 ..
conv5 + ReLU, ~90 % of AlexNet's arithmetic) runs once per frame on the whole image at a few
scales, and each box's region is read off the conv5 map:

1. **Window**: the part of the box (widened by the detector's context) that the per-crop
   recipe would show the network: torchvision's short side 256 / central 224 keeps a
   central square of 224/256 of the short side; Caffe's 256x256 squash /
   central 227 keeps the central 227/256 of each side; ``squeeze`` keeps all of it.
2. **Scale**: each window goes to the pyramid level whose scale brings it closest to the
   network input size (in log size), as SPPnet / Fast R-CNN's multi-scale testing assign
   RoIs.
3. **RoI sampling**: the conv5 map of that level is sampled bilinearly at the 13x13 positions
   where the per-crop network's conv5 cells would lie for that window (receptive-field
   centres 16 k + c0 px, c0 = 17 for CaffeNet, 15 for torchvision's padded conv1); zero
   beyond the map (what a ReLU map holds). Fast R-CNN max-pools the RoI into 6x6 bins
   instead; sampling the per-crop grid lets the network's own pool5 (3x3, stride 2) make the
   6x6 input of fc6, as in exact mode.
4. **Head**: pool5 -> fc6 -> fc7 -> fc8 -> softmax, batched over the boxes.

The result approximates exact per-crop classification (the trunk sees the box's context and
one resampling instead of the crop's own resize); ``bench/object_boost.py`` measures how well
(top-1 / top-5 agreement). Shapes: image (H, W, 3) uint8 RGB, boxes (N, 4) ``x0, y0, x1, y1``
[px], output (N, classes) float32 probabilities.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import cv2
import numpy as np
import torch
import torch.nn.functional as F
from torch import nn

#: conv5 stride of AlexNet [px], and the conv5 grid of the per-crop input (13 x 13).
STRIDE = 16
GRID = 13
#: Default pyramid: long image side [px] of each level.
DEFAULT_SIDES = (320, 640)


class TrunkError(ValueError):
    """The network cannot be split into a convolutional trunk and a fully connected head."""


@dataclass(frozen=True)
class SplitNetwork:
    """A network cut at pool5: ``trunk`` (image -> conv5 after ReLU), ``pool`` (the
    network's pool5), ``head`` (pooled (N, C, 6, 6) -> probabilities (N, classes)).
    ``first_centre``: input pixel of conv5 cell 0's receptive-field centre."""

    trunk: nn.Module
    pool: nn.Module
    head: nn.Module
    first_centre: float


class _Seq(nn.Module):
    def __init__(self, modules: Sequence[nn.Module], relu_last: bool = False):
        super().__init__()
        self.body = nn.ModuleList(modules)
        self.relu_last = relu_last

    def forward(self, x):
        for module in self.body:
            x = module(x)
        return torch.relu(x) if self.relu_last else x


def _first_centre(convs_and_pools: Sequence[nn.Module]) -> float:
    """Receptive-field centre of output cell 0 in input pixels (index coordinates)."""
    centre, jump = 0.0, 1.0
    for m in convs_and_pools:
        k = m.kernel_size if isinstance(m.kernel_size, int) else m.kernel_size[0]
        s = m.stride if isinstance(m.stride, int) else m.stride[0]
        p = m.padding if isinstance(m.padding, int) else m.padding[0]
        centre += ((k - 1) / 2 - p) * jump
        jump *= s
    return centre


def split_network(network: nn.Module) -> SplitNetwork:
    """Cut a perception-package AlexNet (``TorchvisionAlexNet`` or a ``CaffeChainNet``) at
    pool5. TrunkError for anything else."""
    from semantic_perception.network.architectures import CaffeChainNet, TorchvisionAlexNet

    if isinstance(network, TorchvisionAlexNet):
        f, c = network.features, network.classifier
        trunk = _Seq([f[i] for i in range(12)], relu_last=True)
        geometry = [f[0], f[2], f[3], f[5], f[6], f[8], f[10]]
        head = _Seq([nn.Flatten(1), c[1], nn.ReLU(), c[4], nn.ReLU(), c[6], nn.Softmax(1)])
        if STRIDE != math.prod(m.stride if isinstance(m.stride, int) else m.stride[0]
                               for m in geometry):
            raise TrunkError('unexpected AlexNet strides')
        return SplitNetwork(trunk, f[12], head, _first_centre(geometry))
    if isinstance(network, CaffeChainNet):
        body = list(network.body)
        first_fc = next((i for i, m in enumerate(body) if isinstance(m, (nn.Flatten,
                                                                         nn.Linear))), None)
        pools = [i for i, m in enumerate(body[:first_fc]) if isinstance(m, nn.MaxPool2d)]
        if first_fc is None or not pools:
            raise TrunkError('the Caffe network has no max-pooling before its first fully '
                             'connected layer')
        p = pools[-1]
        geometry = [m for m in body[:p] if isinstance(m, (nn.Conv2d, nn.MaxPool2d))]
        stride = math.prod(m.stride if isinstance(m.stride, int) else m.stride[0]
                           for m in geometry)
        if stride != STRIDE:
            raise TrunkError(f'conv5 stride is {stride}, expected {STRIDE} (AlexNet)')
        # ReLU commutes with max-pooling: it is applied to the conv5 map before resampling;
        # the one the chain moved after pool5 stays in the head (idempotent)
        head = _Seq(list(body[p + 1:]))
        return SplitNetwork(_Seq(body[:p], relu_last=True), body[p], head,
                            _first_centre(geometry))
    raise TrunkError(f'shared-trunk mode supports the AlexNets of semantic_perception, not '
                     f'{type(network).__name__}')


def recipe_window(boxes: np.ndarray, recipe: str, size: tuple[int, int]) -> np.ndarray:
    """The part of each crop box (N, 4) [px] that the per-crop ``recipe`` shows the network
    (the central crop after its resize): (N, 4) float64 ``x0, y0, x1, y1``."""
    b = np.asarray(boxes, dtype=np.float64)
    w, h = b[:, 2] - b[:, 0], b[:, 3] - b[:, 1]
    if recipe == 'torchvision':
        short = np.minimum(w, h)
        scale = 256.0 / short                     # short side to 256, central 224 x 224
        vw, vh = np.minimum(w, size[1] / scale), np.minimum(h, size[0] / scale)
    elif recipe == 'caffe':
        vw, vh = w * size[1] / 256.0, h * size[0] / 256.0
    else:                                         # squeeze: the whole crop
        vw, vh = w, h
    cx, cy = (b[:, 0] + b[:, 2]) / 2, (b[:, 1] + b[:, 3]) / 2
    return np.stack([cx - vw / 2, cy - vh / 2, cx + vw / 2, cy + vh / 2], axis=1)


def level_sizes(height: int, width: int, sides: Sequence[int]) -> list[tuple[int, int]]:
    """(h, w) of each pyramid level: long side ``side`` [px], aspect ratio kept, >= 1 px."""
    out = []
    for side in sides:
        scale = side / max(height, width)
        out.append((max(1, round(height * scale)), max(1, round(width * scale))))
    return out


def assign_levels(windows: np.ndarray, image_hw: tuple[int, int],
                  levels: Sequence[tuple[int, int]], net_side: int) -> np.ndarray:
    """Index of the level whose scale brings each window's geometric-mean side closest to
    ``net_side`` (in log scale). (N,) int64."""
    side = np.sqrt(np.maximum(windows[:, 2] - windows[:, 0], 1e-6) *
                   np.maximum(windows[:, 3] - windows[:, 1], 1e-6))
    scales = np.array([lw / image_hw[1] for _, lw in levels])
    err = np.abs(np.log(side[:, None] * scales[None, :] / net_side))
    return np.argmin(err, axis=1).astype(np.int64)


def sampling_grid(windows: np.ndarray, scale_xy: tuple[float, float],
                  feature_hw: tuple[int, int], input_hw: tuple[int, int],
                  first_centre: float) -> torch.Tensor:
    """``grid_sample`` grid (N, 13, 13, 2) (align_corners=True) that reads, for each window
    [image px], the conv5 cells the per-crop network would compute for it."""
    k = np.arange(GRID, dtype=np.float64)
    fh, fw = feature_hw
    out = np.empty((len(windows), GRID, GRID, 2), dtype=np.float32)
    for axis, (lo, hi, n_in, n_feat, sc) in enumerate((
            (windows[:, 0], windows[:, 2], input_hw[1], fw, scale_xy[0]),
            (windows[:, 1], windows[:, 3], input_hw[0], fh, scale_xy[1]))):
        centre = STRIDE * k + first_centre                         # crop-input px (index)
        image = lo[:, None] + (centre[None, :] + 0.5) * ((hi - lo)[:, None] / n_in) - 0.5
        level = (image + 0.5) * sc - 0.5                           # level px
        cell = (level - first_centre) / STRIDE                     # conv5 cell coordinate
        norm = 2.0 * cell / max(n_feat - 1, 1) - 1.0 if n_feat > 1 else np.zeros_like(cell)
        if axis == 0:
            out[:, :, :, 0] = norm[:, None, :]
        else:
            out[:, :, :, 1] = norm[:, :, None]
    return torch.from_numpy(out)


class SharedTrunk:
    """Classify boxes of one image from a shared conv5 map (see the module docstring).

    Args:
        model: a ``semantic_perception.network.NetworkModel`` (its network, input spec,
            device and precision are used as loaded).
        recipe: the per-crop recipe whose view each box mimics (``torchvision``, ``caffe``,
            ``squeeze``).
        sides: long side [px] of each pyramid level (the trunk's cost grows with their
            squared sum).
        batch_size: boxes per pass through the fully connected head.
    """

    def __init__(self, model, recipe: str, sides: Sequence[int] = DEFAULT_SIDES,
                 batch_size: int = 128):
        if not sides or any(int(s) < 32 for s in sides):
            raise ValueError(f'pyramid sides must be >= 32 px, got {list(sides)}')
        self.model = model
        self.split = split_network(model.network)
        self.recipe = recipe
        self.sides = tuple(int(s) for s in sides)
        self.batch_size = int(batch_size)

    def _level_input(self, image: np.ndarray, hw: tuple[int, int]) -> torch.Tensor:
        """The whole image at one level as a (1, 3, h, w) channels-last network input: OpenCV
        area / bilinear resize, the spec's channel order and values (a mean image is
        replaced by its per-channel mean: it has no meaning on a whole frame)."""
        spec = self.model.spec
        h, w = hw
        shrink = h <= image.shape[0] and w <= image.shape[1]
        resized = image if (h, w) == image.shape[:2] else cv2.resize(
            image, (w, h), interpolation=cv2.INTER_AREA if shrink else cv2.INTER_LINEAR)
        if spec.channel_order == 'BGR':
            resized = resized[..., ::-1]
        mean = spec.mean if spec.mean.ndim == 1 else spec.mean.reshape(3, -1).mean(axis=1)
        x = torch.from_numpy(np.ascontiguousarray(resized)).to(torch.float32)
        x.mul_(torch.from_numpy(spec.scale / spec.std)).sub_(torch.from_numpy(mean / spec.std))
        return x.permute(2, 0, 1)[None].to(self.model.dtype)

    @staticmethod
    def crop_boxes(boxes: np.ndarray, height: int, width: int, context: float) -> np.ndarray:
        """The boxes widened by ``context`` and clipped to the image, as the detector crops
        (``object_boost.detector.crop_boxes``)."""
        b = np.asarray(boxes, dtype=np.float64)
        mx = context * (b[:, 2] - b[:, 0])
        my = context * (b[:, 3] - b[:, 1])
        out = np.stack([np.floor(b[:, 0] - mx), np.floor(b[:, 1] - my),
                        np.ceil(b[:, 2] + mx), np.ceil(b[:, 3] + my)], axis=1)
        out = np.clip(out, 0, [width, height, width, height])
        out[:, :2] = np.minimum(out[:, :2], [width - 1, height - 1])
        out[:, 2] = np.maximum(out[:, 2], out[:, 0] + 1)
        out[:, 3] = np.maximum(out[:, 3], out[:, 1] + 1)
        return out

    def predict_boxes(self, image: np.ndarray, boxes: np.ndarray,
                      context: float = 0.0) -> np.ndarray:
        """(N, classes) float32 probabilities of the boxes (N, 4) [px] of an (H, W, 3) uint8
        RGB image, each widened by ``context`` of its size per side first."""
        boxes = np.asarray(boxes, dtype=np.float64).reshape(-1, 4)
        height, width = image.shape[:2]
        spec = self.model.spec
        if not len(boxes):
            return np.zeros((0, self.model.num_classes), np.float32)
        windows = recipe_window(self.crop_boxes(boxes, height, width, context), self.recipe,
                                spec.size)
        levels = level_sizes(height, width, self.sides)
        chosen = assign_levels(windows, (height, width), levels, float(np.sqrt(
            spec.size[0] * spec.size[1])))
        pooled = [None] * len(boxes)
        net = self.split
        with torch.inference_mode():
            for index, hw in enumerate(levels):
                members = np.flatnonzero(chosen == index)
                if not len(members):
                    continue
                x = self._level_input(image, hw).to(self.model.device).contiguous(
                    memory_format=torch.channels_last)
                conv5 = net.trunk(x)                                  # (1, C, fh, fw)
                fh, fw = conv5.shape[2:]
                grid = sampling_grid(windows[members], (hw[1] / width, hw[0] / height),
                                     (fh, fw), spec.size, net.first_centre)
                grid = grid.to(device=conv5.device, dtype=conv5.dtype)
                # all boxes' grids stacked into one (1, M*13, 13, 2) grid over the single
                # map: no M-fold copy of the map (expand() made grid_sample copy it)
                stacked_grid = grid.reshape(1, len(members) * GRID, GRID, 2)
                sampled = F.grid_sample(conv5, stacked_grid, mode='bilinear',
                                        padding_mode='zeros', align_corners=True)
                sampled = sampled.reshape(conv5.shape[1], len(members), GRID, GRID)
                p5 = net.pool(sampled.permute(1, 0, 2, 3))
                for j, m in enumerate(members):
                    pooled[m] = p5[j]
            stacked = torch.stack(pooled)
            probs = [net.head(stacked[s:s + self.batch_size]).float()
                     for s in range(0, len(stacked), self.batch_size)]
        return torch.cat(probs).cpu().numpy()
