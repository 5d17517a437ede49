"""Shared-trunk classification of many boxes (Fast R-CNN style) with the perception package's
AlexNets, without a second copy of the network code.

Exact mode runs the whole network once per box crop. Here the convolutional trunk (conv1 ..
conv5 + ReLU, ~90 % of AlexNet's arithmetic per crop) runs once per frame on a few regions of
the image at a few scales, and each box's region is read off the conv5 map:

1. **View**: where each pixel of the per-crop network input lies in the image
   (:func:`recipe_maps`): the box widened by the detector's context, then the recipe's resize
   and central crop to the pixel (torchvision's short side 256 / central 224, Caffe's
   256 x 256 squash / central 227, ``squeeze``'s whole crop), as an affine map per axis.
2. **Level**: each box goes to the pyramid level (scale ``side / long image side`` of one of
   ``sides``) nearest to its own recipe scale, shrinking counted :data:`SHRINK_PENALTY` times
   worse than enlarging (in log scale): on the bench a level at half the box's scale loses
   far more agreement than one at twice it.
3. **Regions**: a level is not computed over the whole image but over the connected regions
   of its boxes' views (:func:`view_regions`, an 8 px raster), each as its own network input:
   the zero padding the trunk sees at a region's border is what the per-crop network sees
   around its crop, and the pixels no box of the level needs cost nothing.
4. **RoI sampling**: the conv5 map of a region is sampled bilinearly at the 13x13 positions
   where the per-crop network's conv5 cells would lie for that view (receptive-field centres
   16 k + c0 px of the input, c0 = 17 for CaffeNet, 15 for torchvision's padded conv1); zero
   beyond the map (what a ReLU map holds). Fast R-CNN max-pools the RoI into 6x6 bins
   instead; sampling the per-crop grid lets the network's own pool5 (3x3, stride 2) make the
   6x6 input of fc6, as in exact mode.
5. **Head**: pool5 -> fc6 -> fc7 -> fc8 -> softmax, batched over the boxes; on CPU builds with
   MKL the fully connected weights are also kept pre-packed for the batch size (float32
   still; the head is as costly as the trunk here and packing makes it ~1.3x faster).

The result approximates exact per-crop classification: the trunk sees the box's surroundings
within its region (the crop sees zeros there), at a level scale rather than the box's own,
resampled once. ``bench/object_boost.py`` measures how well (top-1 / top-5 agreement) and
docs/object_boost.md says where the agreement is lost. Shapes: image (H, W, 3) uint8 RGB,
boxes (N, 4) ``x0, y0, x1, y1`` [px], output (N, classes) float32 probabilities.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, replace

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


def recipe_maps(crops: np.ndarray, recipe: str, size: tuple[int, int]) -> np.ndarray:
    """Where the per-crop network input of each crop box lies in the image.

    ``crops``: (N, 4) integer crop boxes ``x0, y0, x1, y1`` [image px, x1/y1 exclusive];
    ``size``: the network input (h, w) [px]. The recipe's resize and central crop are
    reproduced to the pixel (:data:`semantic_perception.network.preprocessing.RECIPES`;
    any other mode is taken as ``squeeze``: the whole crop to the input size). Returns (N, 4)
    float64 ``a_x, b_x, a_y, b_y``: input pixel (u, v) (index coordinates) has its centre at
    image pixel ``(a_x u + b_x, a_y v + b_y)``; 1 / a is the crop's scale on the way in.
    """
    from semantic_perception.network.preprocessing import RECIPES

    out = np.empty((len(crops), 4), dtype=np.float64)
    spec = RECIPES.get(recipe)
    for i, (x0, y0, x1, y1) in enumerate(np.asarray(crops, dtype=np.float64)):
        w, h = x1 - x0, y1 - y0
        if spec is not None and not spec.ten_crop:
            (new_h, new_w), top, left = spec.window(int(h), int(w), size)
        else:
            new_h, new_w, top, left = size[0], size[1], 0, 0
        # resize of w px to new_w px: output pixel j is centred on input (j + 0.5) w / new_w - 0.5
        ax, ay = w / new_w, h / new_h
        out[i] = (ax, x0 + (left + 0.5) * ax - 0.5, ay, y0 + (top + 0.5) * ay - 0.5)
    return out


def views_of(maps: np.ndarray, size: tuple[int, int], height: int, width: int
             ) -> np.ndarray:
    """(N, 4) float64 image rectangles [px, edge coordinates: pixel i spans [i, i + 1)] the
    network inputs of ``maps`` cover, clipped to the image (a view never reaches beyond its
    crop, which lies inside the image)."""
    # index coordinates (pixel i centred on i) to edge coordinates (pixel i spans [i, i+1))
    x0 = maps[:, 1] - maps[:, 0] / 2 + 0.5
    y0 = maps[:, 3] - maps[:, 2] / 2 + 0.5
    views = np.stack([x0, y0, x0 + maps[:, 0] * size[1], y0 + maps[:, 2] * size[0]], axis=1)
    return np.clip(views, 0, [width, height, width, height])


def choose_levels(box_scales: np.ndarray, level_scales: Sequence[float],
                  shrink_penalty: float = 1.0) -> np.ndarray:
    """Index (N,) int64 of the level for each box: the level scale nearest to the box's own
    recipe scale (N,) in log scale, a level that shrinks the box counted ``shrink_penalty``
    times its log ratio (1 = plain nearest in log scale)."""
    ratio = np.log(np.asarray(level_scales, dtype=np.float64)[None, :] /
                   np.asarray(box_scales, dtype=np.float64)[:, None])
    cost = np.where(ratio < 0, -shrink_penalty * ratio, ratio)
    return np.argmin(cost, axis=1).astype(np.int64)


def view_regions(views: np.ndarray, height: int, width: int, cell: int = 8
                 ) -> tuple[np.ndarray, np.ndarray]:
    """Connected regions of the union of ``views`` (N, 4) [image px]: (R, 4) float64 region
    rectangles (the bounding box of the views of each connected component; connectivity on
    a ``cell`` px raster, so views less than a cell apart join) and (N,) int64 the region of
    each view."""
    gh, gw = max(1, math.ceil(height / cell)), max(1, math.ceil(width / cell))
    lo = np.floor(views[:, :2] / cell).astype(np.int64)
    hi = np.maximum(np.ceil(views[:, 2:] / cell).astype(np.int64), lo + 1)
    lo = np.minimum(lo, [gw - 1, gh - 1])
    mask = np.zeros((gh, gw), np.uint8)
    for (a, b), (c, d) in zip(lo, hi):
        mask[b:d, a:c] = 1
    count, labels = cv2.connectedComponents(mask, connectivity=4)
    region = (labels[lo[:, 1], lo[:, 0]] - 1).astype(np.int64)
    rects = np.empty((count - 1, 4), dtype=np.float64)
    # the views' own bounding box, not the raster's: no context beyond them is computed
    rects[:, :2], rects[:, 2:] = np.inf, -np.inf
    np.minimum.at(rects[:, 0], region, views[:, 0])
    np.minimum.at(rects[:, 1], region, views[:, 1])
    np.maximum.at(rects[:, 2], region, views[:, 2])
    np.maximum.at(rects[:, 3], region, views[:, 3])
    return rects, region


class _PackedLinear(nn.Module):
    """``linear`` with its weight also kept in MKL's packed layout for ``batch`` rows: the
    same float32 product, faster; other row counts take the plain weight."""

    def __init__(self, linear: nn.Linear, batch: int):
        super().__init__()
        self.linear = linear
        self.batch = int(batch)
        self.packed = torch.ops.mkl._mkl_reorder_linear_weight(linear.weight.detach(),
                                                               self.batch)

    def forward(self, x):
        return torch.ops.mkl._mkl_linear(x, self.packed, self.linear.weight,
                                         self.linear.bias, self.batch)


def packed_head(head: nn.Module, batch: int, device, dtype) -> nn.Module | None:
    """A copy of ``head`` (a :class:`_Seq`) whose Linear layers use MKL-packed weights for
    ``batch`` rows, or None where that does not apply (not a float32 CPU network, no MKL).
    The network's own modules are shared, not changed; the packed weights are extra memory
    (about 270 MB for AlexNet's fc6-fc8)."""
    if torch.device(device).type != 'cpu' or dtype != torch.float32 or \
            not torch.backends.mkl.is_available() or \
            not hasattr(torch.ops.mkl, '_mkl_reorder_linear_weight'):
        return None
    try:
        body = [_PackedLinear(m, batch) if isinstance(m, nn.Linear) and m.bias is not None
                else m for m in head.body]
    except RuntimeError:                      # an MKL build without the packed GEMM
        return None
    return _Seq(body, head.relu_last)


def _region_affine(spec) -> tuple[torch.Tensor, torch.Tensor]:
    """``(gain, offset)`` (3,) float32 CPU tensors, the trunk input ``pixel * gain - offset``
    of ``spec`` (a ``semantic_perception.network.InputSpec``) in its channel order: the
    per-crop :func:`~semantic_perception.network.preprocessing.input_affine`, except that a
    mean image (3, H, W) is replaced by its per-channel mean (a region is not input-sized)."""
    from semantic_perception.network.preprocessing import input_affine

    if spec.mean.ndim != 1:
        # averaged before the division by std, as the trunk always did: bit for bit the same
        # offset (the (H, W, 3) offset image's average can differ in the last bits), and the
        # offset image the region would not use is never built
        spec = replace(spec, mean=spec.mean.reshape(3, -1).mean(axis=1))
    gain, offset = input_affine(spec)
    return torch.from_numpy(gain), torch.from_numpy(offset)


@dataclass(frozen=True)
class Region:
    """One trunk input: image rectangle ``rect`` [px, x0 y0 x1 y1] at ``scale`` (level px
    per image px), and the indices of the boxes read off it."""

    scale: float
    rect: np.ndarray
    members: np.ndarray


class SharedTrunk:
    """Classify boxes of one image from shared conv5 maps (see the module docstring).

    Args:
        model: a ``semantic_perception.network.NetworkModel`` (its network, input spec,
            device and precision are used as loaded).
        recipe: the per-crop recipe whose view each box mimics (``torchvision``, ``caffe``,
            ``squeeze``).
        sides: long side [px] of each pyramid level. The trunk's cost is at most that of the
            whole image at every level (it grows with their squared sum), usually far less:
            only the regions boxes need are computed.
        batch_size: boxes per pass through the fully connected head.
        regions: compute each level only over its boxes' regions (False: the whole image
            at every level with a box, as the first version did).
        shrink_penalty: how much worse a level that shrinks a box counts than one that
            enlarges it by the same ratio (1 = nearest in log scale, the first version).
        pack_head: keep MKL-packed fully connected weights (CPU float32 only).
    """

    #: Default ``shrink_penalty``: a level at 1/r of a box's scale loses about as much
    #: agreement on the bench as one at r^1.6 (measured for r = 2: top-5 74.5 % vs 84.5 %
    #: torchvision, 84.5 % vs 86 % CaffeNet; see docs/object_boost.md).
    SHRINK_PENALTY = 1.6
    #: Smallest trunk input side [px]: a region is zero-padded up to it so that conv5 has
    #: at least 5 cells a side.
    MIN_INPUT = 96

    def __init__(self, model, recipe: str, sides: Sequence[int] = DEFAULT_SIDES,
                 batch_size: int = 128, regions: bool = True,
                 shrink_penalty: float = SHRINK_PENALTY, pack_head: bool = True):
        if not sides or any(int(s) < 32 for s in sides):
            raise ValueError(f'pyramid sides must be >= 32 px, got {list(sides)}')
        if shrink_penalty < 1.0:
            raise ValueError(f'shrink_penalty must be >= 1, got {shrink_penalty}')
        self.model = model
        self.split = split_network(model.network)
        self.recipe = recipe
        self.sides = tuple(sorted(int(s) for s in sides))
        self.batch_size = int(batch_size)
        self.regions = bool(regions)
        self.shrink_penalty = float(shrink_penalty)
        self.head = (packed_head(self.split.head, self.batch_size, model.device, model.dtype)
                     if pack_head else None) or self.split.head
        self._gain, self._offset = _region_affine(model.spec)
        #: What the last :meth:`predict_boxes` computed: trunk inputs and their pixels.
        self.last_regions: list[Region] = []
        self.last_pixels = 0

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

    def plan(self, maps: np.ndarray, height: int, width: int) -> list[Region]:
        """The trunk inputs for boxes whose network inputs are ``maps`` (N, 4)
        (:func:`recipe_maps`): a level per box (:func:`choose_levels`), then per level the
        regions of its boxes' views (or the whole image with ``regions=False``)."""
        spec = self.model.spec
        scales = [side / max(height, width) for side in self.sides]
        box_scales = 1.0 / np.sqrt(maps[:, 0] * maps[:, 2])
        level = choose_levels(box_scales, scales, self.shrink_penalty)
        views = views_of(maps, spec.size, height, width)
        out = []
        for index in np.unique(level):
            members = np.flatnonzero(level == index)
            if self.regions:
                rects, region = view_regions(views[members], height, width)
            else:
                rects = np.array([[0.0, 0.0, width, height]])
                region = np.zeros(len(members), np.int64)
            for r, rect in enumerate(rects):
                out.append(Region(scales[index], rect, members[region == r]))
        return out

    def _region_input(self, image: np.ndarray, region: Region
                      ) -> tuple[torch.Tensor, tuple[int, int, float, float]]:
        """The region as a (1, 3, h, w) channels-last network input (the recipe's kind of
        resize: OpenCV area when shrinking for the antialiased PIL recipes, bilinear
        otherwise and always for Caffe's; the spec's channel order and values, a mean image
        replaced by its per-channel mean), zero-padded to :attr:`MIN_INPUT` at the
        right/bottom; and (x0, y0, ex, ey): its image origin [px] and actual scales."""
        spec = self.model.spec
        height, width = image.shape[:2]
        x0, y0 = int(math.floor(region.rect[0])), int(math.floor(region.rect[1]))
        x1 = min(width, max(x0 + 1, int(math.ceil(region.rect[2]))))
        y1 = min(height, max(y0 + 1, int(math.ceil(region.rect[3]))))
        w, h = max(1, round((x1 - x0) * region.scale)), max(1, round((y1 - y0) * region.scale))
        part = image[y0:y1, x0:x1]
        if (h, w) != part.shape[:2]:
            shrink = w < part.shape[1] and h < part.shape[0]
            area = shrink and self.recipe != 'caffe'
            part = cv2.resize(part, (w, h), interpolation=cv2.INTER_AREA if area
                              else cv2.INTER_LINEAR)
        if spec.channel_order == 'BGR':
            part = part[..., ::-1]
        x = torch.from_numpy(np.ascontiguousarray(part)).to(torch.float32)
        x.mul_(self._gain).sub_(self._offset)
        x = x.permute(2, 0, 1)[None]
        if h < self.MIN_INPUT or w < self.MIN_INPUT:
            x = F.pad(x, (0, max(0, self.MIN_INPUT - w), 0, max(0, self.MIN_INPUT - h)))
        x = x.to(device=self.model.device, dtype=self.model.dtype).contiguous(
            memory_format=torch.channels_last)
        return x, (x0, y0, w / (x1 - x0), h / (y1 - y0))

    def _grid(self, maps: np.ndarray, origin: tuple[int, int, float, float],
              feature_hw: tuple[int, int]) -> torch.Tensor:
        """``grid_sample`` grid (1, M*13, 13, 2) (align_corners=True) that reads, for each
        box's map (M, 4), the conv5 cells the per-crop network would compute for it from a
        region's conv5 map of ``feature_hw`` cells."""
        x0, y0, ex, ey = origin
        c0 = self.split.first_centre
        centre = STRIDE * np.arange(GRID, dtype=np.float64) + c0   # input px of conv5 cells
        fh, fw = feature_hw

        def axis(a, b, start, e, n):
            image = a[:, None] * centre[None, :] + b[:, None]        # (M, 13) image px
            level = e * (image - start + 0.5) - 0.5                 # region input px
            cell = (level - c0) / STRIDE
            return 2.0 * cell / max(n - 1, 1) - 1.0

        gx = axis(maps[:, 0], maps[:, 1], x0, ex, fw)
        gy = axis(maps[:, 2], maps[:, 3], y0, ey, fh)
        grid = np.empty((len(maps), GRID, GRID, 2), dtype=np.float32)
        grid[..., 0] = gx[:, None, :]
        grid[..., 1] = gy[:, :, None]
        return torch.from_numpy(grid).reshape(1, len(maps) * GRID, GRID, 2)

    def predict_boxes(self, image: np.ndarray, boxes: np.ndarray,
                      context: float = 0.0) -> np.ndarray:
        """(N, classes) float32 probabilities of the boxes (N, 4) [px] of an (H, W, 3) uint8
        RGB image, each widened by ``context`` of its size per side first."""
        boxes = np.asarray(boxes, dtype=np.float64).reshape(-1, 4)
        height, width = image.shape[:2]
        self.last_regions, self.last_pixels = [], 0
        if not len(boxes):
            return np.zeros((0, self.model.num_classes), np.float32)
        maps = recipe_maps(self.crop_boxes(boxes, height, width, context), self.recipe,
                           self.model.spec.size)
        regions = self.plan(maps, height, width)
        net = self.split
        pooled = None
        with torch.inference_mode():
            for region in regions:
                x, origin = self._region_input(image, region)
                conv5 = net.trunk(x)                                  # (1, C, fh, fw)
                grid = self._grid(maps[region.members], origin, conv5.shape[2:]).to(
                    device=conv5.device, dtype=conv5.dtype)
                # all boxes' grids stacked into one (1, M*13, 13, 2) grid over the single
                # map: no M-fold copy of the map (expand() made grid_sample copy it)
                sampled = F.grid_sample(conv5, grid, mode='bilinear', padding_mode='zeros',
                                        align_corners=True)
                sampled = sampled.reshape(conv5.shape[1], len(region.members), GRID, GRID)
                p5 = net.pool(sampled.permute(1, 0, 2, 3))
                if pooled is None:
                    pooled = p5.new_empty((len(boxes),) + tuple(p5.shape[1:]))
                pooled[torch.from_numpy(region.members).to(p5.device)] = p5
                self.last_pixels += x.shape[2] * x.shape[3]
            probs = [self.head(pooled[s:s + self.batch_size]).float()
                     for s in range(0, len(pooled), self.batch_size)]
        self.last_regions = regions
        return torch.cat(probs).cpu().numpy()
