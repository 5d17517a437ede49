"""Object proposals in the spirit of EdgeBoxes (Zitnick & Dollár, ECCV 2014), numpy + OpenCV.

EdgeBoxes is not in opencv-python-headless (it lives in opencv-contrib's ``ximgproc`` and needs a
structured-forest edge model), so this is a re-implementation of its idea on plain gradients:

1. **Edges**: colour Sobel gradients on a blurred copy of the image scaled to ``max_side``,
   thinned by non-maximum suppression along the gradient, normalised to the strongest edge and
   cut at ``edge_min``.
2. **Edge groups**: chains of 8-connected edge pixels grown greedily until their orientation has
   turned by pi/2 (as in EdgeBoxes), each with its magnitude sum m_i, mean position and mean
   orientation theta_i. Touching groups get
   the affinity a(i, j) = |cos(theta_i - theta_ij) cos(theta_j - theta_ij)|^gamma
   (theta_ij: the direction between their mean positions), high for groups on one smooth contour.
3. **Boxes**: a sliding-window grid (positions every ``step`` of the box size, sides in
   ratios of ``scale_ratio``, aspect ratios up to ``max_aspect_ratio``) is pre-scored on the
   integral image of the edge magnitudes; the best ``candidates`` are scored exactly:
       h_b = (sum_i w_b(i) m_i - sum of m in the central half-size box) / (2 (b_w + b_h))^kappa
   where w_b(i) = 0 for groups outside or straddling the box boundary and, for groups inside,
   1 minus the largest product of affinities along a chain of groups to a straddling group
   (three propagation steps). Contours wholly enclosed by the box raise its score; contours
   that cross its boundary do not. The best ``refine`` boxes are improved by local search
   (each side moved in and out while the score rises), as EdgeBoxes does.
4. **Non-maximum suppression** at IoU ``beta``; the best ``max_boxes`` are returned.

Differences from the original: Sobel instead of structured edges, a coarser refinement,
chains of at most three affinities. What is kept is the scoring idea: enclosed contours,
boundary-straddling penalty, inner-box subtraction, perimeter normalisation.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass, replace

import cv2
import numpy as np

from object_boost.proposal_kernels import chain_labels, enclosed_mass

_PROPAGATION_STEPS = 3
_MIN_AFFINITY = 0.05
_REFINE_ROUNDS = 2


class ProposalError(ValueError):
    """The image cannot be used for proposals (empty, wrong shape or type)."""


@dataclass(frozen=True)
class ProposalSettings:
    """Parameters of :func:`propose` (defaults follow EdgeBoxes where they apply)."""

    max_boxes: int = 100
    """Proposals returned per image."""
    max_side: int = 320
    """Longest side of the working image [px]; boxes are mapped back to the input."""
    step: float = 0.2
    """Sliding-window position step as a fraction of the box side (EdgeBoxes' alpha = 0.65
    corresponds to about 0.21)."""
    scale_ratio: float = 1.4
    """Ratio between successive box sides."""
    min_box_area: float = 0.005
    """Smallest box as a fraction of the image area."""
    max_aspect_ratio: float = 3.0
    beta: float = 0.75
    """NMS: a box overlapping a better one by more than this IoU is dropped."""
    edge_min: float = 0.1
    """Edges weaker than this fraction of the strongest are ignored."""
    kappa: float = 1.5
    """Perimeter normalisation exponent (EdgeBoxes: 1.5)."""
    gamma: float = 2.0
    """Affinity exponent (EdgeBoxes: 2)."""
    candidates: int = 4000
    """Boxes kept from the integral-image pre-score for exact scoring."""
    refine: int = 300
    """Best-scoring boxes improved by local search before non-maximum suppression."""
    max_groups: int = 1000
    """Edge groups kept per image, the strongest (summed magnitude) first. Scoring costs
    O(boxes x groups): a cluttered or noisy image (9,300 groups on 640x480 noise) would
    otherwise take seconds; clean scenes have far fewer (about 30 in the synthetic ones)."""

    def __post_init__(self):
        checks = [
            (self.max_boxes >= 1, 'max_boxes must be >= 1'),
            (self.max_side >= 32, 'max_side must be >= 32 px'),
            (0.0 < self.step <= 1.0, 'step must be in (0, 1]'),
            (self.scale_ratio > 1.0, 'scale_ratio must be > 1'),
            (0.0 < self.min_box_area < 1.0, 'min_box_area must be in (0, 1)'),
            (self.max_aspect_ratio >= 1.0, 'max_aspect_ratio must be >= 1'),
            (0.0 < self.beta <= 1.0, 'beta must be in (0, 1]'),
            (0.0 <= self.edge_min < 1.0, 'edge_min must be in [0, 1)'),
            (self.kappa >= 0.0, 'kappa must be >= 0'),
            (self.gamma > 0.0, 'gamma must be > 0'),
            (self.max_groups >= 1, 'max_groups must be >= 1'),
            (self.candidates >= self.refine >= self.max_boxes,
             'need candidates >= refine >= max_boxes'),
        ]
        for ok, problem in checks:
            if not ok:
                raise ValueError(f'proposal settings: {problem}')

    def with_max_boxes(self, max_boxes: int) -> ProposalSettings:
        """A copy returning ``max_boxes`` boxes (``refine`` and ``candidates`` raised to match
        if needed)."""
        return replace(self, max_boxes=max_boxes, refine=max(self.refine, max_boxes),
                       candidates=max(self.candidates, max_boxes))


@dataclass(frozen=True, eq=False)
class Proposals:
    """Boxes ``[x0, y0, x1, y1]`` in input-image pixels (x right, y down; x1, y1 exclusive),
    shape (N, 4) float64, best first, with their scores (N,)."""

    boxes: np.ndarray
    scores: np.ndarray

    def __len__(self) -> int:
        return int(self.boxes.shape[0])


def as_rgb(image: np.ndarray, what: str = 'image') -> np.ndarray:
    """Check an image array: (H, W, 3) RGB or (H, W) grey, uint8, non-empty. Returns (H, W, 3)."""
    image = np.asarray(image)
    if image.ndim == 2:
        image = np.repeat(image[:, :, None], 3, axis=2)
    if image.ndim != 3 or image.shape[2] != 3:
        raise ProposalError(f'{what}: expected (H, W, 3) RGB or (H, W) grey, got shape '
                            f'{image.shape}')
    if image.shape[0] == 0 or image.shape[1] == 0:
        raise ProposalError(f'{what}: zero-size image {image.shape[1]}x{image.shape[0]}')
    if image.dtype != np.uint8:
        raise ProposalError(f'{what}: expected uint8 pixels, got {image.dtype}')
    return image


# -- 1. edges ---------------------------------------------------------------------------------

def edge_map(rgb: np.ndarray, edge_min: float = 0.1) -> tuple[np.ndarray, np.ndarray]:
    """Thinned edge magnitudes (H, W) float32 in [0, 1] (0 = no edge) and edge orientations
    (H, W) float32 in [0, pi) (direction along the contour)."""
    img = cv2.GaussianBlur(rgb.astype(np.float32) / 255.0, (0, 0), 1.0)
    gx = cv2.Sobel(img, cv2.CV_32F, 1, 0, ksize=3)
    gy = cv2.Sobel(img, cv2.CV_32F, 0, 1, ksize=3)
    power = gx * gx + gy * gy
    best = np.argmax(power, axis=2)[:, :, None]  # the channel with the strongest gradient
    gx = np.take_along_axis(gx, best, axis=2)[:, :, 0]
    gy = np.take_along_axis(gy, best, axis=2)[:, :, 0]
    mag = np.sqrt(np.take_along_axis(power, best, axis=2)[:, :, 0])
    phi = np.arctan2(gy, gx)  # gradient direction
    # Non-maximum suppression along the gradient (4 directions).
    direction = (np.round(np.mod(phi, np.pi) / (np.pi / 4)).astype(np.int64)) % 4
    padded = np.pad(mag, 1)
    h, w = mag.shape
    keep = np.zeros_like(mag, dtype=bool)
    for d, (dy, dx) in enumerate(((0, 1), (1, 1), (1, 0), (1, -1))):
        a = padded[1 + dy:1 + dy + h, 1 + dx:1 + dx + w]
        b = padded[1 - dy:1 - dy + h, 1 - dx:1 - dx + w]
        keep |= (direction == d) & (mag >= a) & (mag >= b)
    top = float(mag.max())
    if top <= 1e-6:
        return np.zeros_like(mag), np.zeros_like(mag)
    mag = np.where(keep, mag / top, 0.0).astype(np.float32)
    mag[mag < edge_min] = 0.0
    theta = np.mod(phi + np.pi / 2, np.pi).astype(np.float32)
    return mag, theta


# -- 2. edge groups ---------------------------------------------------------------------------

@dataclass(frozen=True, eq=False)
class EdgeGroups:
    """Edge groups of one image (G groups); ``pairs``/``affinity`` are directed (i <- j),
    sorted by i."""

    labels: np.ndarray
    """(H, W) int32, group id + 1 per edge pixel, 0 elsewhere."""
    magnitude: np.ndarray
    """(G,) summed edge magnitude."""
    bbox: np.ndarray
    """(G, 4) int64 inclusive pixel bounds x0, y0, x1, y1."""
    pairs: np.ndarray
    """(P, 2) int64 (i, j)."""
    affinity: np.ndarray
    """(P,) float32."""

    def __len__(self) -> int:
        return int(self.magnitude.shape[0])


def _chain_labels(mag: np.ndarray, theta: np.ndarray) -> tuple[np.ndarray, int]:
    """Greedy contour chains (as in EdgeBoxes): from each unassigned edge pixel, walk to the
    8-neighbour whose orientation differs least, until the summed orientation change exceeds
    pi/2. Returns (labels (H, W) int32 with group id + 1, number of groups). Compiled
    (:func:`object_boost.proposal_kernels.chain_labels`)."""
    labels, groups = chain_labels(np.ascontiguousarray(mag, dtype=np.float32),
                                  np.ascontiguousarray(theta, dtype=np.float32))
    return labels, int(groups)


def edge_groups(mag: np.ndarray, theta: np.ndarray, gamma: float = 2.0,
                max_groups: int | None = None) -> EdgeGroups:
    """Group edge pixels into contour chains and link touching chains by affinity.

    ``max_groups``: keep only that many groups, the largest summed magnitude first (ties:
    the first found); the pixels of the others are no group (label 0).
    """
    h, w = mag.shape
    labels, g = _chain_labels(mag, theta)
    if max_groups is not None and g > max_groups:
        ys, xs = np.nonzero(labels)
        ids = labels[ys, xs].astype(np.int64) - 1
        total = np.bincount(ids, weights=mag[ys, xs].astype(np.float64), minlength=g)
        kept = np.sort(np.argsort(-total, kind='stable')[:max_groups])
        relabel = np.zeros(g + 1, dtype=np.int32)
        relabel[kept + 1] = np.arange(1, len(kept) + 1, dtype=np.int32)
        labels = relabel[labels]
        g = len(kept)
    if g == 0:
        empty = np.zeros((0, 2), np.int64)
        return EdgeGroups(labels, np.zeros(0), np.zeros((0, 4), np.int64), empty,
                          np.zeros(0, np.float32))
    ys, xs = np.nonzero(labels)
    ids = labels[ys, xs].astype(np.int64) - 1
    m = mag[ys, xs].astype(np.float64)
    magnitude = np.bincount(ids, weights=m, minlength=g)
    weight = np.maximum(magnitude, 1e-12)
    mean_x = np.bincount(ids, weights=m * xs, minlength=g) / weight
    mean_y = np.bincount(ids, weights=m * ys, minlength=g) / weight
    t2 = 2.0 * theta[ys, xs].astype(np.float64)
    mean_t = 0.5 * np.arctan2(np.bincount(ids, weights=m * np.sin(t2), minlength=g),
                              np.bincount(ids, weights=m * np.cos(t2), minlength=g))
    bbox = np.empty((g, 4), dtype=np.int64)
    bbox[:, 0] = np.full(g, w)
    bbox[:, 1] = np.full(g, h)
    bbox[:, 2] = -1
    bbox[:, 3] = -1
    np.minimum.at(bbox[:, 0], ids, xs)
    np.minimum.at(bbox[:, 1], ids, ys)
    np.maximum.at(bbox[:, 2], ids, xs)
    np.maximum.at(bbox[:, 3], ids, ys)

    # Touching groups (8-neighbourhood, each unordered pair once).
    found = []
    for dy, dx in ((0, 1), (1, 0), (1, 1), (1, -1)):
        a = labels[0:h - dy, max(0, -dx):w - max(0, dx)]
        b = labels[dy:h, max(0, dx):w - max(0, -dx)]
        sel = (a > 0) & (b > 0) & (a != b)
        if sel.any():
            lo = np.minimum(a[sel], b[sel]).astype(np.int64) - 1
            hi = np.maximum(a[sel], b[sel]).astype(np.int64) - 1
            found.append(lo * g + hi)
    if found:
        keys = np.unique(np.concatenate(found))
        i, j = keys // g, keys % g
        dxm, dym = mean_x[j] - mean_x[i], mean_y[j] - mean_y[i]
        t_ij = np.arctan2(dym, dxm)
        aff = np.abs(np.cos(mean_t[i] - t_ij) * np.cos(mean_t[j] - t_ij)) ** gamma
        aff[(dxm == 0) & (dym == 0)] = 1.0  # coincident centres: same contour
        strong = aff >= _MIN_AFFINITY
        i, j, aff = i[strong], j[strong], aff[strong]
        pairs = np.concatenate([np.stack([i, j], 1), np.stack([j, i], 1)])
        affinity = np.concatenate([aff, aff]).astype(np.float32)
        order = np.argsort(pairs[:, 0], kind='stable')
        pairs, affinity = pairs[order], affinity[order]
    else:
        pairs, affinity = np.zeros((0, 2), np.int64), np.zeros(0, np.float32)
    return EdgeGroups(labels, magnitude, bbox, pairs, affinity)


# -- 3. boxes ---------------------------------------------------------------------------------

def candidate_boxes(width: int, height: int, settings: ProposalSettings) -> np.ndarray:
    """The sliding-window grid: (B, 4) int64 ``x0, y0, x1, y1`` (x1, y1 exclusive).

    The same for every frame of one image size: built once per size and settings and shared
    (read-only; index or copy it to change it)."""
    return _grid(width, height, settings.min_box_area, settings.max_aspect_ratio,
                 settings.scale_ratio, settings.step)[0]


def _size_ranks(boxes: np.ndarray) -> np.ndarray:
    """(B,) rank of each box's (width, height) among the distinct sizes, ascending."""
    sizes = (boxes[:, 2] - boxes[:, 0]) * 100003 + (boxes[:, 3] - boxes[:, 1])
    rank = np.unique(sizes, return_inverse=True)[1].reshape(-1)
    # 16-bit keys sort by radix (O(B)) in numpy's stable sort
    return rank.astype(np.int16 if rank.size == 0 or rank.max() < 2 ** 15 else np.int64)


@functools.lru_cache(maxsize=8)
def _grid(width: int, height: int, min_box_area: float, max_aspect_ratio: float,
          scale_ratio: float, step: float) -> tuple[np.ndarray, np.ndarray]:
    """(boxes (B, 4) int64, their size ranks (B,)) of :func:`candidate_boxes`, read-only."""
    min_area = min_box_area * width * height
    smallest = max(4.0, math.sqrt(min_area / max_aspect_ratio))
    sides = []
    side = smallest
    while side < max(width, height) * scale_ratio:
        sides.append(int(round(side)))
        side *= scale_ratio
    widths = sorted({min(s, width) for s in sides} | {width})
    heights = sorted({min(s, height) for s in sides} | {height})
    out = []
    for bw in widths:
        for bh in heights:
            if bw * bh < min_area or max(bw / bh, bh / bw) > max_aspect_ratio:
                continue
            xs = _positions(width, bw, step)
            ys = _positions(height, bh, step)
            gx, gy = np.meshgrid(xs, ys)
            gx, gy = gx.ravel(), gy.ravel()
            out.append(np.stack([gx, gy, gx + bw, gy + bh], 1))
    boxes = np.concatenate(out).astype(np.int64) if out else np.zeros((0, 4), np.int64)
    rank = _size_ranks(boxes)
    boxes.flags.writeable = False
    rank.flags.writeable = False
    return boxes, rank


def _positions(total: int, side: int, step: float) -> np.ndarray:
    stride = max(1, int(round(step * side)))
    last = total - side
    pos = np.arange(0, last + 1, stride)
    if pos[-1] != last:
        pos = np.append(pos, last)
    return pos


def _box_sums(integral: np.ndarray, boxes: np.ndarray) -> np.ndarray:
    x0, y0, x1, y1 = boxes.T
    return integral[y1, x1] - integral[y0, x1] - integral[y1, x0] + integral[y0, x0]


def _inner_boxes(boxes: np.ndarray) -> np.ndarray:
    x0, y0, x1, y1 = boxes.T
    bw, bh = x1 - x0, y1 - y0
    ix0, iy0 = x0 + bw // 4, y0 + bh // 4
    return np.stack([ix0, iy0, ix0 + bw // 2, iy0 + bh // 2], 1)


def _perimeter_norm(boxes: np.ndarray, kappa: float) -> np.ndarray:
    bw = (boxes[:, 2] - boxes[:, 0]).astype(np.float64)
    bh = (boxes[:, 3] - boxes[:, 1]).astype(np.float64)
    return (2.0 * (bw + bh)) ** kappa


def prescore(boxes: np.ndarray, integral: np.ndarray, kappa: float) -> np.ndarray:
    """Integral-image score: edge mass outside the central half-size box, normalised."""
    inner = _box_sums(integral, _inner_boxes(boxes))
    return (_box_sums(integral, boxes) - inner) / _perimeter_norm(boxes, kappa)


def select_candidates(boxes: np.ndarray, scores: np.ndarray, count: int,
                      size_rank: np.ndarray | None = None) -> np.ndarray:
    """Indices of up to ``count`` boxes: the best of each box size first (so that every scale
    is represented), the rest filled by the best overall. ``size_rank``: the boxes' size
    ranks when known (the grid's, cached), else computed."""
    if size_rank is None:
        size_rank = _size_ranks(boxes)
    # by size, then by score, ties by index: one stable sort by score, then a stable (radix)
    # sort of that order by the small integer size rank -- np.lexsort((-scores, sizes))
    by_score = np.argsort(-scores, kind='stable')
    order = by_score[np.argsort(size_rank[by_score], kind='stable')]
    sorted_sizes = size_rank[order]
    starts = np.flatnonzero(np.r_[True, sorted_sizes[1:] != sorted_sizes[:-1]])
    n_sizes = len(starts)
    quota = max(1, count // (2 * n_sizes))
    rank = np.arange(len(order)) - np.repeat(starts, np.diff(np.r_[starts, len(order)]))
    chosen = order[rank < quota]
    rest = np.setdiff1d(by_score[:count], chosen)
    rest = rest[np.argsort(-scores[rest], kind='stable')]
    picked = np.concatenate([chosen, rest])[:count]
    return picked[scores[picked] > 0]


def score_boxes(boxes: np.ndarray, groups: EdgeGroups, integral: np.ndarray,
                kappa: float) -> np.ndarray:
    """The EdgeBoxes score h_b^in of each box (see the module docstring); compiled, each box
    visits only the groups that overlap it
    (:func:`object_boost.proposal_kernels.enclosed_mass`)."""
    if len(groups) == 0 or len(boxes) == 0:
        return np.zeros(len(boxes))
    pi = groups.pairs[:, 0]
    offsets = np.searchsorted(pi, np.arange(len(groups) + 1)).astype(np.int64)
    mass = enclosed_mass(np.ascontiguousarray(boxes, dtype=np.int64),
                         np.ascontiguousarray(groups.bbox, dtype=np.int64),
                         np.ascontiguousarray(groups.magnitude, dtype=np.float64), offsets,
                         np.ascontiguousarray(groups.pairs[:, 1], dtype=np.int64),
                         np.ascontiguousarray(groups.affinity, dtype=np.float32),
                         _PROPAGATION_STEPS)
    inner = _box_sums(integral, _inner_boxes(boxes))
    return (mass - inner) / _perimeter_norm(boxes, kappa)


def refine_boxes(boxes: np.ndarray, scores: np.ndarray, groups: EdgeGroups,
                 integral: np.ndarray, settings: ProposalSettings) -> tuple[np.ndarray,
                                                                           np.ndarray]:
    """Local search (EdgeBoxes' refinement): move each side of each box in and out by half the
    grid step, keep every move that raises the score, halve the step, repeat."""
    boxes, scores = boxes.copy(), scores.copy()
    height, width = integral.shape[0] - 1, integral.shape[1] - 1
    limits = np.array([width, height, width, height])
    fraction = settings.step / 2
    for _ in range(_REFINE_ROUNDS):
        for side in range(4):
            extent = boxes[:, 2 + side % 2] - boxes[:, side % 2]
            delta = np.maximum(1, np.round(fraction * extent)).astype(np.int64)
            for sign in (-1, 1):
                moved = boxes.copy()
                moved[:, side] = np.clip(moved[:, side] + sign * delta, 0, limits[side])
                valid = (moved[:, 2] - moved[:, 0] >= 2) & (moved[:, 3] - moved[:, 1] >= 2)
                if not valid.any():
                    continue
                new = np.full(len(boxes), -np.inf)
                new[valid] = score_boxes(moved[valid], groups, integral, settings.kappa)
                better = new > scores
                boxes[better], scores[better] = moved[better], new[better]
        fraction /= 2
    return boxes, scores


def box_iou(box: np.ndarray, boxes: np.ndarray) -> np.ndarray:
    """IoU of one box (4,) with boxes (N, 4), all ``x0, y0, x1, y1``."""
    ix = np.clip(np.minimum(box[2], boxes[:, 2]) - np.maximum(box[0], boxes[:, 0]), 0, None)
    iy = np.clip(np.minimum(box[3], boxes[:, 3]) - np.maximum(box[1], boxes[:, 1]), 0, None)
    inter = ix * iy
    area = (box[2] - box[0]) * (box[3] - box[1])
    areas = (boxes[:, 2] - boxes[:, 0]) * (boxes[:, 3] - boxes[:, 1])
    return inter / np.maximum(area + areas - inter, 1e-12)


def non_max_suppression(boxes: np.ndarray, scores: np.ndarray, iou: float,
                        limit: int) -> np.ndarray:
    """Greedy NMS: indices of up to ``limit`` boxes, best first."""
    order = np.argsort(-scores, kind='stable')
    keep: list[int] = []
    while order.size and len(keep) < limit:
        best = order[0]
        keep.append(int(best))
        rest = order[1:]
        order = rest[box_iou(boxes[best].astype(np.float64), boxes[rest].astype(np.float64))
                     <= iou]
    return np.array(keep, dtype=np.int64)


# -- all together -----------------------------------------------------------------------------

#: Smallest proposal side [px of the original image]: smaller boxes are dropped.
MIN_BOX_PX = 4.0


def propose(image: np.ndarray, settings: ProposalSettings | None = None) -> Proposals:
    """Object proposals for an RGB (or grey) uint8 image; at most ``settings.max_boxes``.

    An image without edges (a flat colour) gives no proposals.
    """
    settings = settings or ProposalSettings()
    rgb = as_rgb(image)
    height, width = rgb.shape[:2]
    scale = settings.max_side / max(height, width)
    work_w, work_h = max(1, int(round(width * scale))), max(1, int(round(height * scale)))
    interpolation = cv2.INTER_AREA if scale < 1 else cv2.INTER_LINEAR
    work = cv2.resize(rgb, (work_w, work_h), interpolation=interpolation)
    mag, theta = edge_map(work, settings.edge_min)
    empty = Proposals(np.zeros((0, 4)), np.zeros(0))
    if not mag.any():
        return empty
    groups = edge_groups(mag, theta, settings.gamma, settings.max_groups)
    integral = cv2.integral(mag.astype(np.float64))
    boxes, size_rank = _grid(work_w, work_h, settings.min_box_area, settings.max_aspect_ratio,
                             settings.scale_ratio, settings.step)
    if not len(boxes):
        return empty
    pre = prescore(boxes, integral, settings.kappa)
    boxes = boxes[select_candidates(boxes, pre, settings.candidates, size_rank)]
    scores = score_boxes(boxes, groups, integral, settings.kappa)
    best = np.argsort(-scores, kind='stable')[:settings.refine]
    boxes, scores = refine_boxes(boxes[best], scores[best], groups, integral, settings)
    positive = scores > 0
    boxes, scores = boxes[positive], scores[positive]
    keep = non_max_suppression(boxes, scores, settings.beta, settings.max_boxes)
    if not len(keep):
        return empty
    out = boxes[keep].astype(np.float64) / np.array([work_w / width, work_h / height] * 2)
    out = np.clip(out, 0, [width, height, width, height])
    # on images smaller than the working size a box can shrink below a pixel: such a box
    # holds nothing to classify
    big = ((out[:, 2] - out[:, 0]) >= MIN_BOX_PX) & ((out[:, 3] - out[:, 1]) >= MIN_BOX_PX)
    return Proposals(out[big], scores[keep][big])
