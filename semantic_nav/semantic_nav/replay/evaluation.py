"""Accuracy of a replay against ground truth: per-frame (the paper's Table I) and map area.

Per frame: the maximum-likelihood label (argmax of the per-frame likelihood) and the
maximum-a-posteriori label (argmax of the Bayes filter's posterior) against the true place,
per environment and frame-weighted over all frames.

Map area: the label map against a labelled floor plan — the paper notes that the fraction of
correctly classified images is not the fraction of correctly labelled map area, and reports
only the former.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from semantic_nav.geometry import Pose2D
from semantic_nav.ground_truth import FloorPlanTruth, GroundTruth
from semantic_nav.semantic_map import OCCUPANCY_FREE, UNKNOWN, SemanticMap


@dataclass(frozen=True)
class FrameLabels:
    """What the stack said about one camera frame."""

    stamp_ns: int
    ml: str | None
    """None when the source gave no per-frame likelihood."""
    map: str
    truth: str | None = None
    environment: str | None = None


@dataclass(frozen=True)
class AccuracyRow:
    environment: str
    frames: int
    ml: float
    map: float


@dataclass(frozen=True)
class AccuracyTable:
    rows: tuple[AccuracyRow, ...]
    total: AccuracyRow
    """Frame-weighted over all environments."""
    unmatched: int
    """Frames without a ground-truth label within the tolerance (left out)."""


def attach_truth(frames: Sequence[FrameLabels], truth: GroundTruth,
                 tolerance_ns: int = 50_000_000) -> list[FrameLabels]:
    """``frames`` with the true label/environment of the nearest ground-truth frame."""
    out = []
    for f in frames:
        hit = truth.label_at(f.stamp_ns, tolerance_ns)
        out.append(FrameLabels(f.stamp_ns, f.ml, f.map, *(hit if hit else (None, None))))
    return out


def accuracy_table(frames: Sequence[FrameLabels]) -> AccuracyTable:
    """Top-1 accuracy of ML and MAP labels per environment (first-seen order) and overall."""
    labelled = [f for f in frames if f.truth is not None]
    order: list[str] = []
    for f in labelled:
        env = f.environment or f.truth
        if env not in order:
            order.append(env)
    rows = []
    for env in order:
        sel = [f for f in labelled if (f.environment or f.truth) == env]
        rows.append(AccuracyRow(env, len(sel), _acc(sel, 'ml'), _acc(sel, 'map')))
    total = AccuracyRow('weighted average', len(labelled), _acc(labelled, 'ml'),
                        _acc(labelled, 'map'))
    return AccuracyTable(tuple(rows), total, len(frames) - len(labelled))


def _acc(frames: Sequence[FrameLabels], which: str) -> float:
    """Share of frames whose label equals the truth (NaN when no frame has that label)."""
    known = [f for f in frames if getattr(f, which) is not None]
    if not known:
        return float('nan')
    return sum(getattr(f, which) == f.truth for f in known) / len(known)


@dataclass(frozen=True)
class ClassArea:
    name: str
    truth_m2: float
    """True area of the class in the part of the floor the map observed as free [m²]."""
    labelled_m2: float
    """Map area given this label [m²] (where the floor plan has a label)."""
    correct_m2: float

    @property
    def precision(self) -> float:
        return self.correct_m2 / self.labelled_m2 if self.labelled_m2 else float('nan')

    @property
    def recall(self) -> float:
        return self.correct_m2 / self.truth_m2 if self.truth_m2 else float('nan')


@dataclass(frozen=True)
class AreaAccuracy:
    accuracy: float
    """Correct labelled area / labelled area (cells with a map label and a true label)."""
    coverage: float
    """Labelled area / observed free area that has a true label."""
    classes: tuple[ClassArea, ...]
    observed_m2: float


def map_area_accuracy(smap: SemanticMap, plan: FloorPlanTruth,
                      world_from_map: Pose2D | None = None,
                      label_grid: np.ndarray | None = None) -> AreaAccuracy:
    """Compare ``smap.label_map()`` (or ``label_grid``, (H, W) class indices of the map's
    classes with -1 for none, e.g. the room layer's) with the floor plan on the map's free
    cells.

    ``world_from_map`` places the map frame in the floor plan's frame; by default the robot's
    start pose (the mapper anchors its ``map`` frame at the first pose).
    """
    world_from_map = world_from_map or plan.start_pose
    g = smap.geometry
    rows, cols = np.nonzero(smap.occupancy_state() == OCCUPANCY_FREE)
    x, y = g.cell_to_world(rows, cols)
    world = world_from_map.transform_points(np.c_[x, y]) if len(rows) else np.zeros((0, 2))
    trow, tcol = plan.geometry.world_to_cell(world[:, 0], world[:, 1])
    inside = plan.geometry.contains(trow, tcol)
    true = np.full(len(rows), -1, np.int64)
    true[inside] = plan.labels[trow[inside], tcol[inside]]
    # map class index -> floor-plan class index by name (-1 if the plan lacks the class)
    to_plan = np.array([plan.classes.index(n) if n in plan.classes else -1
                        for n in smap.labels.names] + [-2], dtype=np.int64)
    grid = smap.label_map() if label_grid is None else np.asarray(label_grid)
    labels = grid[rows, cols].astype(np.int64)
    predicted = np.where(labels == UNKNOWN, -2, to_plan[labels])
    has_truth = true >= 0
    has_label = predicted != -2
    cell = g.resolution ** 2
    both = has_truth & has_label
    correct = both & (predicted == true)
    classes = []
    for k, name in enumerate(plan.classes):
        classes.append(ClassArea(name, float(np.count_nonzero(has_truth & (true == k)) * cell),
                                 float(np.count_nonzero(both & (predicted == k)) * cell),
                                 float(np.count_nonzero(correct & (true == k)) * cell)))
    n_both, n_truth = np.count_nonzero(both), np.count_nonzero(has_truth)
    return AreaAccuracy(accuracy=np.count_nonzero(correct) / n_both if n_both else float('nan'),
                        coverage=n_both / n_truth if n_truth else float('nan'),
                        classes=tuple(classes), observed_m2=float(n_truth * cell))
