"""Pillow's bilinear resize of a whole crop, computed only inside the window that is kept.

torchvision's recipe resizes each crop's shorter side to 256 with Pillow and keeps the central
224 x 224: for a 4:3 crop 43 % of the resized pixels are thrown away, for a long thin box most
of them. :func:`resize_pil_window` computes exactly the kept pixels: Pillow's taps and 22-bit
fixed-point weights per axis (``semantic_perception.network.preprocessing.pil_taps``, a
transcription of Pillow's ``precompute_coeffs``), its pass order, and each pass rounded to 8
bits as Pillow rounds it, run only for the kept columns and the rows the second pass reads.
Every kept pixel is therefore the pixel Pillow gives, not an approximation of it
(``test/test_object_boost_pil_window.py`` compares with Pillow itself).

Why not Pillow's own ``resize(box=...)``: it places the taps from the box's float
coordinates, whose rounding differs from the whole image's in the last bits, and decides its
pass order from the box, so its pixels can differ from the whole-image resize by 1.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from semantic_perception.network.preprocessing import pil_vertical_first

_BITS = 22


@njit(cache=True, nogil=True, boundscheck=False)
def _horizontal(src, rows, first, count, weight):
    """Rows ``rows`` (R,) of src (H, W, 3) uint8 resampled along the width -> (R, n, 3)
    uint8: output column o reads the ``count[o]`` source columns from ``first[o]`` with
    weights ``weight[o, :count[o]]`` (22-bit fixed point)."""
    n = first.shape[0]
    out = np.empty((rows.shape[0], n, 3), np.uint8)
    half = np.int32(1 << (_BITS - 1))
    for r in range(rows.shape[0]):
        line = src[rows[r]]
        for o in range(n):
            a0 = a1 = a2 = half
            x = first[o]
            for k in range(count[o]):
                w = weight[o, k]
                a0 += np.int32(line[x + k, 0]) * w
                a1 += np.int32(line[x + k, 1]) * w
                a2 += np.int32(line[x + k, 2]) * w
            a0 >>= _BITS
            a1 >>= _BITS
            a2 >>= _BITS
            out[r, o, 0] = 0 if a0 < 0 else (255 if a0 > 255 else a0)
            out[r, o, 1] = 0 if a1 < 0 else (255 if a1 > 255 else a1)
            out[r, o, 2] = 0 if a2 < 0 else (255 if a2 > 255 else a2)
    return out


@njit(cache=True, nogil=True, boundscheck=False)
def _vertical(src, first, count, weight):
    """src (H, W, C) uint8 resampled along the height -> (n, W, C) uint8: output row o reads
    the ``count[o]`` source rows from ``first[o]`` with weights ``weight[o, :count[o]]``."""
    n = first.shape[0]
    flat = src.reshape(src.shape[0], src.shape[1] * src.shape[2])
    width = flat.shape[1]
    out = np.empty((n, width), np.uint8)
    acc = np.empty(width, np.int32)
    half = np.int32(1 << (_BITS - 1))
    for o in range(n):
        acc[:] = half
        for k in range(count[o]):
            w = weight[o, k]
            line = flat[first[o] + k]
            for j in range(width):            # contiguous: vectorised
                acc[j] += np.int32(line[j]) * w
        for j in range(width):
            v = acc[j] >> _BITS
            out[o, j] = 0 if v < 0 else (255 if v > 255 else v)
    return out.reshape(n, src.shape[1], src.shape[2])


@njit(cache=True, nogil=True)
def _taps(in_size, out_size, lo, n):
    """Pillow's bilinear taps of outputs lo..lo+n-1 of one axis as (first source index (n,),
    tap count (n,), 22-bit weights (n, K)): each output reads contiguous source pixels.

    The double-precision steps of ``pil_taps`` (Pillow's ``precompute_coeffs`` and
    ``normalize_coeffs_8bpc``) in the same order, compiled: that transcription's Python loop
    cost more per crop than the resize itself."""
    scale = in_size / out_size
    filterscale = max(scale, 1.0)
    support = filterscale
    ksize = int(math.ceil(support)) * 2 + 1
    ss = 1.0 / filterscale
    first = np.zeros(n, np.intp)
    count = np.zeros(n, np.intp)
    weight = np.zeros((n, ksize), np.int32)
    taps = np.empty(ksize)
    for i in range(n):
        center = (lo + i + 0.5) * scale
        xmin = max(int(center - support + 0.5), 0)
        xmax = min(int(center + support + 0.5), in_size) - xmin
        total = 0.0
        for x in range(xmax):
            t = abs((x + xmin - center + 0.5) * ss)
            w = 1.0 - t if t < 1.0 else 0.0
            taps[x] = w
            total += w
        for x in range(xmax):
            w = taps[x] / total if total != 0.0 else taps[x]
            weight[i, x] = int(0.5 + w * (1 << _BITS))
        first[i] = xmin
        count[i] = xmax
    return first, count, weight


def resize_pil_window(image: np.ndarray, size: tuple[int, int], top: int, left: int,
                      window: tuple[int, int]) -> np.ndarray:
    """``np.asarray(PIL.Image.fromarray(image).resize((size[1], size[0]), BILINEAR))
    [top:top + window[0], left:left + window[1]]``, the same pixels, computing only those.

    ``image`` (H, W, C) uint8; ``size`` (h, w) the whole resized image; the window must lie
    inside it (ValueError otherwise)."""
    in_h, in_w = image.shape[:2]
    h, w = size
    wh, ww = window
    if not (0 <= top and top + wh <= h and 0 <= left and left + ww <= w and wh > 0 and ww > 0):
        raise ValueError(f'window {window} at ({top}, {left}) is not inside {size}')
    image = np.ascontiguousarray(image)
    if image.ndim != 3 or image.shape[2] != 3 or image.dtype != np.uint8:
        raise ValueError(f'expected an (H, W, 3) uint8 image, got {image.shape} {image.dtype}')
    # Pillow skips the pass of an axis whose size does not change (an identity there)
    h_taps = _taps(in_w, w, left, ww) if w != in_w else None
    v_taps = _taps(in_h, h, top, wh) if h != in_h else None
    if pil_vertical_first(in_h, in_w, h, w):       # (then the height shrinks: v_taps)
        # vertical pass over the source columns the horizontal pass will read
        if h_taps is None:
            return _vertical(np.ascontiguousarray(image[:, left:left + ww]), *v_taps)
        lo = int(h_taps[0][0])
        hi = int(h_taps[0][-1] + h_taps[1][-1])
        tmp = _vertical(np.ascontiguousarray(image[:, lo:hi]), *v_taps)
        return _horizontal(tmp, np.arange(wh, dtype=np.intp), h_taps[0] - lo, *h_taps[1:])
    # horizontal pass over the source rows the vertical pass will read
    if v_taps is None:
        rows = np.arange(top, top + wh, dtype=np.intp)
        return _horizontal(image, rows, *h_taps) if h_taps is not None else \
            np.ascontiguousarray(image[top:top + wh, left:left + ww])
    lo = int(v_taps[0][0])
    hi = int(v_taps[0][-1] + v_taps[1][-1])
    tmp = _horizontal(image, np.arange(lo, hi, dtype=np.intp), *h_taps) \
        if h_taps is not None else np.ascontiguousarray(image[lo:hi, left:left + ww])
    return _vertical(tmp, v_taps[0] - lo, *v_taps[1:])
