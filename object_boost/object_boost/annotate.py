"""Draw detections on an image (for the node's annotated image and ``detect --annotate``)."""

from __future__ import annotations

import cv2
import numpy as np

from object_boost.detector import Detections

_CHANGED = (255, 64, 64)    # boosting changed the top-1 class
_SAME = (64, 220, 64)
_TEXT_BG = (0, 0, 0)


def annotate(image: np.ndarray, detections: Detections, boxes: int = 10) -> np.ndarray:
    """A copy of RGB ``image`` with the ``boxes`` most confident detections (by boosted top-1
    probability): the box, the boosted top-1 label and, where boosting changed it, the
    classifier's own top-1 below it. Red boxes changed their label, green ones did not."""
    out = np.ascontiguousarray(image.copy())
    if not len(detections) or boxes <= 0:
        return out
    top = detections.top(1)
    order = np.argsort(-top.after_p[:, 0], kind='stable')[:boxes]
    height, width = out.shape[:2]
    scale = max(0.35, min(1.0, width / 1000))
    thickness = max(1, int(round(2 * scale)))
    for i in order[::-1]:  # most confident drawn last (on top)
        x0, y0, x1, y1 = (int(round(v)) for v in detections.boxes[i])
        after, before = int(top.after[i, 0]), int(top.before[i, 0])
        changed = detections.boosted and after != before
        colour = _CHANGED if changed else _SAME
        cv2.rectangle(out, (x0, y0), (max(x0, x1 - 1), max(y0, y1 - 1)), colour, thickness)
        lines = [f'{detections.label(after)} {top.after_p[i, 0]:.2f}']
        if changed:
            lines.append(f'was {detections.label(before)} {top.before_p[i, 0]:.2f}')
        y = max(0, y0)
        for text in lines:
            (tw, th), base = cv2.getTextSize(text, cv2.FONT_HERSHEY_SIMPLEX, 0.5 * scale, 1)
            top_y = min(max(0, y), max(0, height - th - base - 2))
            cv2.rectangle(out, (x0, top_y), (x0 + tw + 4, top_y + th + base + 2), _TEXT_BG,
                          -1)
            cv2.putText(out, text, (x0 + 2, top_y + th + 1), cv2.FONT_HERSHEY_SIMPLEX,
                        0.5 * scale, colour, 1, cv2.LINE_AA)
            y = top_y + th + base + 2
    return out
