"""A debugging view: the camera image with the top place classes drawn on it."""

from __future__ import annotations

import cv2
import numpy as np

from semantic_perception.common.posterior import PlacePosterior

MAX_WIDTH = 640


def draw_overlay(rgb: np.ndarray, posterior: PlacePosterior, colours: dict[str, tuple] | None,
                 top_k: int = 3) -> np.ndarray:
    """A copy of ``rgb`` (scaled to at most 640 px wide) with one bar per top-k class:
    colour swatch, name, posterior probability and (in brackets) the frame's likelihood."""
    image = rgb
    if image.shape[1] > MAX_WIDTH:
        scale = MAX_WIDTH / image.shape[1]
        image = cv2.resize(image, (MAX_WIDTH, max(1, round(image.shape[0] * scale))),
                           interpolation=cv2.INTER_AREA)
    out = np.ascontiguousarray(image).copy()
    line = 22
    for row, (name, p) in enumerate(posterior.top(top_k)):
        y = 8 + row * line
        colour = tuple(int(c) for c in (colours or {}).get(name, (128, 128, 128)))
        cv2.rectangle(out, (6, y), (6 + int(120 * p), y + line - 6), colour, thickness=-1)
        cv2.rectangle(out, (6, y), (126, y + line - 6), (255, 255, 255), thickness=1)
        text = f'{name} {p:.2f}'
        if posterior.likelihood is not None:
            text += f' ({posterior.likelihood[posterior.labels.index(name)]:.2f})'
        cv2.putText(out, text, (132, y + line - 9), cv2.FONT_HERSHEY_SIMPLEX, 0.5, (0, 0, 0),
                    3, cv2.LINE_AA)
        cv2.putText(out, text, (132, y + line - 9), cv2.FONT_HERSHEY_SIMPLEX, 0.5,
                    (255, 255, 255), 1, cv2.LINE_AA)
    return out
