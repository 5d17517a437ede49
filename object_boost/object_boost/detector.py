"""The object-boost pipeline: proposals -> crops -> batched classifier -> eq. (6) boost.

:class:`ObjectBooster` is what the node and the ``object-boost detect`` CLI run; it has no ROS
dependency. Boxes may come from :func:`object_boost.proposals.propose` or from any external
detector.
"""

from __future__ import annotations

import math
import time
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from object_boost.boost import boost, top_k
from object_boost.classifier import (
    ClassifierError,
    ObjectClassifier,
    check_categories,
    check_probabilities,
    classify_crops,
)
from object_boost.config import DetectionSettings
from object_boost.priors import MODES, PlacePriors
from object_boost.proposals import (
    ProposalError,
    ProposalSettings,
    as_rgb,
    non_max_suppression,
    propose,
)
from semantic_perception.categories import CategoryList
from semantic_perception.common.posterior import PlacePosterior


@dataclass(frozen=True)
class TopK:
    """Best classes per box: indices into the categories (N, k) and probabilities (N, k)."""

    before: np.ndarray
    before_p: np.ndarray
    after: np.ndarray
    after_p: np.ndarray


@dataclass(frozen=True, eq=False)
class Detections:
    """Classified (and possibly boosted) boxes of one image.

    Attributes:
        boxes: (N, 4) float64 ``x0, y0, x1, y1`` in image pixels (x1, y1 exclusive).
        proposal_scores: (N,) proposal score (NaN for boxes given from outside).
        before: (N, C) p(c | pi), the classifier's output.
        after: (N, C) p(c | pi, place) -- equal to ``before`` when not boosted.
        categories: the C classes (ImageNet wnids and descriptions).
        place: the place the prior came from (``kitchen``; ``soft:kitchen`` for the
            marginalised prior, named after its MAP place), None when not boosted.
        discarded: boxes not classified: given boxes with no area inside the image, boxes
            merged into a near-identical better one, boxes beyond the cap.
    """

    boxes: np.ndarray
    proposal_scores: np.ndarray
    before: np.ndarray
    after: np.ndarray
    categories: CategoryList
    place: str | None = None
    discarded: int = 0

    def __len__(self) -> int:
        return int(self.boxes.shape[0])

    @property
    def boosted(self) -> bool:
        return self.place is not None

    def top(self, k: int = 5) -> TopK:
        if not len(self):
            empty = np.zeros((0, k), np.int64)
            return TopK(empty, np.zeros((0, k)), empty, np.zeros((0, k)))
        bi, bp = top_k(self.before, k)
        ai, ap = top_k(self.after, k)
        return TopK(bi, bp, ai, ap)

    def label(self, index: int) -> str:
        """Short name of category ``index`` (first synonym of its description)."""
        return self.categories.descriptions[index].split(',')[0]


def check_boxes(boxes: np.ndarray | Sequence[Sequence[float]], width: int,
                height: int) -> tuple[np.ndarray, np.ndarray]:
    """Boxes from outside: (N, 4) finite ``x0, y0, x1, y1`` [px], clipped to the image.

    Returns ``(clipped boxes (M, 4), indices (M,) of the given boxes kept)``: a box with less
    than 1 px of width or height inside the image (zero area, inverted, wholly outside)
    holds nothing to classify and is left out. Malformed arrays (wrong shape, NaN or inf)
    are a ProposalError.
    """
    b = np.asarray(boxes, dtype=np.float64)
    if b.size == 0:
        return np.zeros((0, 4)), np.zeros(0, np.int64)
    if b.ndim != 2 or b.shape[1] != 4:
        raise ProposalError(f'boxes must have shape (N, 4) [x0, y0, x1, y1], got {b.shape}')
    if not np.all(np.isfinite(b)):
        raise ProposalError('boxes contain NaN or inf')
    clipped = np.clip(b, 0, [width, height, width, height])
    kept = np.flatnonzero((clipped[:, 2] - clipped[:, 0] >= 1) &
                          (clipped[:, 3] - clipped[:, 1] >= 1))
    return clipped[kept], kept


def select_boxes(boxes: np.ndarray, scores: np.ndarray, dedup_iou: float,
                 limit: int) -> np.ndarray:
    """Indices of the boxes to classify, best first: near-identical boxes merged (a box with
    IoU > ``dedup_iou`` with a better one is dropped) and at most ``limit`` kept. Better =
    higher score; boxes without a score (NaN, from outside) rank after scored ones in their
    given order. Cost O(limit x N), so 10,000 given boxes stay cheap."""
    if not len(boxes):
        return np.zeros(0, np.int64)
    key = np.where(np.isnan(scores), -np.inf, scores)
    if dedup_iou >= 1.0:
        return np.argsort(-key, kind='stable')[:limit].astype(np.int64)
    return non_max_suppression(boxes, key, dedup_iou, limit)


def crop_boxes(image: np.ndarray, boxes: np.ndarray, context: float = 0.0
               ) -> list[np.ndarray]:
    """RGB crops of ``boxes`` (in pixels), each widened by ``context`` × its size per side
    and clipped to the image. Every crop has at least 1 × 1 pixel."""
    height, width = image.shape[:2]
    crops = []
    for x0, y0, x1, y1 in np.asarray(boxes, dtype=np.float64):
        mx, my = context * (x1 - x0), context * (y1 - y0)
        a = min(max(0, math.floor(x0 - mx)), width - 1)
        b = min(max(0, math.floor(y0 - my)), height - 1)
        c = max(min(width, math.ceil(x1 + mx)), a + 1)
        d = max(min(height, math.ceil(y1 + my)), b + 1)
        crops.append(np.ascontiguousarray(image[b:d, a:c]))
    return crops


class ObjectBooster:
    """Detect, classify and boost objects in RGB images.

    Args:
        classifier: an :class:`ObjectClassifier` over the ImageNet-1000 synsets.
        priors: object priors of the domain's places (same category order as the classifier).
        proposals: proposal settings.
        detections: top-k and crop context.
        batch_size: crops per ``classifier.predict`` call.
        mode: ``map`` (eq. 6) or ``soft``.
    """

    def __init__(self, classifier: ObjectClassifier, priors: PlacePriors,
                 proposals: ProposalSettings | None = None,
                 detections: DetectionSettings | None = None, batch_size: int = 100,
                 mode: str = 'map'):
        check_categories(classifier.categories)
        if tuple(classifier.categories.names) != tuple(priors.categories):
            raise ClassifierError('the object priors and the classifier disagree on the '
                                  'category order')
        if mode not in MODES:
            raise ValueError(f'mode must be one of {", ".join(MODES)}, got {mode!r}')
        self.classifier = classifier
        self.priors = priors
        self.proposals = proposals or ProposalSettings()
        self.detections = detections or DetectionSettings()
        self.batch_size = int(batch_size)
        self.mode = mode

    @property
    def categories(self) -> CategoryList:
        return self.classifier.categories

    def warm_up(self, height: int = 480, width: int = 640
                ) -> tuple[float, np.ndarray, Detections]:
        """Detect objects in one synthetic (height, width) scene, unboosted; returns (seconds,
        the scene (H, W, 3) uint8 RGB, its detections). Why: a process's first frame loads
        the compiled proposal and crop kernels (holding Python's interpreter lock meanwhile,
        which stalls every other thread of the process) and creates the network backend's
        kernels; a node pays that at start-up instead of on its first camera frame. Nothing
        is kept."""
        from object_boost.synthetic import make_scene

        start = time.perf_counter()
        image, _ = make_scene(seed=0, width=width, height=height)
        found = self.detect(image)
        return time.perf_counter() - start, image, found

    def classify(self, image: np.ndarray, boxes: np.ndarray | None = None
                 ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(boxes (N, 4), proposal scores (N,), p(c | pi) (N, C)) for an RGB uint8 image;
        proposals are generated unless ``boxes`` are given. See :meth:`classify_counted`."""
        return self.classify_counted(image, boxes)[:3]

    def classify_counted(self, image: np.ndarray, boxes: np.ndarray | None = None
                         ) -> tuple[np.ndarray, np.ndarray, np.ndarray, int]:
        """As :meth:`classify`, plus the number of boxes not classified (degenerate,
        merged as duplicates, beyond ``proposals.max_boxes``: :func:`select_boxes`)."""
        rgb = as_rgb(image)
        height, width = rgb.shape[:2]
        if boxes is None:
            found = propose(rgb, self.proposals)
            boxes, scores = found.boxes, found.scores
            given = len(boxes)
        else:
            checked, _ = check_boxes(boxes, width, height)
            given = int(np.shape(boxes)[0]) if np.size(boxes) else 0
            boxes = checked
            scores = np.full(len(boxes), np.nan)
        keep = select_boxes(boxes, scores, self.detections.dedup_iou, self.proposals.max_boxes)
        boxes, scores = boxes[keep], scores[keep]
        columns = len(self.categories)
        if not len(boxes):
            probs = np.zeros((0, columns))
        elif hasattr(self.classifier, 'predict_boxes'):      # shared trunk: whole image once
            probs = check_probabilities(
                self.classifier.predict_boxes(rgb, boxes, self.detections.context),
                len(boxes), columns)
        else:
            crops = crop_boxes(rgb, boxes, self.detections.context)
            probs = classify_crops(self.classifier, crops, self.batch_size)
        return boxes, scores, probs, given - len(boxes)

    def prior_for(self, place: str | None = None, posterior: PlacePosterior | None = None,
                  mode: str | None = None) -> tuple[np.ndarray, str] | None:
        """The object prior for a known place, or for a place posterior; None for neither."""
        if place is not None and posterior is not None:
            raise ValueError('give a place or a posterior, not both')
        if place is not None:
            return self.priors.row(place), place
        if posterior is not None:
            return self.priors.prior(posterior.labels, posterior.probabilities,
                                     mode or self.mode)
        return None

    def detect(self, image: np.ndarray, place: str | None = None,
               posterior: PlacePosterior | None = None, boxes: np.ndarray | None = None,
               mode: str | None = None) -> Detections:
        """Classify the objects in ``image`` and boost them by ``place`` or ``posterior``.

        The prior is computed before the image is processed, so a missing prior fails fast.
        Without either, the result is unboosted (``after`` equals ``before``).
        """
        prior = self.prior_for(place, posterior, mode)
        found, scores, before, discarded = self.classify_counted(image, boxes)
        if prior is None:
            return Detections(found, scores, before, before, self.categories, None, discarded)
        after = boost(before, prior[0]) if len(before) else before
        return Detections(found, scores, before, after, self.categories, prior[1], discarded)
