"""Synthetic scenes with known objects, for testing and benchmarking the proposals.

Not a data set: flat-coloured shapes on a shaded, noisy background. Proposal recall on these
says that the code finds enclosed contours; it says nothing about recall on real photos.
"""

from __future__ import annotations

from collections.abc import Sequence

import cv2
import numpy as np


def make_scene(seed: int = 0, width: int = 640, height: int = 480, count: int = 4,
               colours: Sequence[tuple[int, int, int]] | None = None
               ) -> tuple[np.ndarray, np.ndarray]:
    """A synthetic RGB scene: a shaded, noisy background with ``count`` filled rectangles and
    ellipses that do not touch. Returns (image (H, W, 3) uint8, boxes (count, 4))."""
    rng = np.random.default_rng(seed)
    xx = np.mgrid[0:height, 0:width][1]
    img = rng.uniform(60, 190, 3)[None, None, :] + (xx / width * 30)[..., None]
    img = img + rng.normal(0, 6, (height, width, 3))
    boxes: list[np.ndarray] = []
    for i in range(count):
        for _ in range(1000):
            bw = int(rng.integers(width // 10, width // 3))
            bh = int(rng.integers(height // 8, height * 3 // 8))
            x0, y0 = int(rng.integers(0, width - bw)), int(rng.integers(0, height - bh))
            box = np.array([x0, y0, x0 + bw, y0 + bh])
            if all(box[2] + 10 < o[0] or o[2] + 10 < box[0] or box[3] + 10 < o[1]
                   or o[3] + 10 < box[1] for o in boxes):
                break
        else:
            raise RuntimeError('scene too crowded')
        colour = list(colours[i]) if colours is not None else rng.uniform(0, 255, 3).tolist()
        if i % 2:
            cv2.rectangle(img, (x0, y0), (x0 + bw - 1, y0 + bh - 1), colour, -1)
        else:
            cv2.ellipse(img, ((x0 + bw / 2, y0 + bh / 2), (float(bw), float(bh)), 0), colour,
                        -1)
        boxes.append(box)
    return np.clip(img, 0, 255).astype(np.uint8), np.array(boxes, dtype=np.float64)
