"""Door stretches and per-label counts (semantic_nav.rooms): the joining distance that
``DOOR_JOIN`` documents, and label_counts / label_moments against ``np.bincount``."""

from __future__ import annotations

import numpy as np
import pytest

from semantic_nav.rooms.seg_kernels import label_counts, label_moments
from semantic_nav.rooms.segmentation import DOOR_JOIN, _stretches


@pytest.mark.parametrize('offset', [(0, 1), (1, 1), (DOOR_JOIN, 0), (DOOR_JOIN, DOOR_JOIN),
                                    (-DOOR_JOIN, 2), (DOOR_JOIN + 1, 0), (2, DOOR_JOIN + 1),
                                    (-DOOR_JOIN - 1, DOOR_JOIN + 1)])
def test_cells_at_most_door_join_apart_are_one_stretch(offset):
    pts = np.array([[10, 10], [10 + offset[0], 10 + offset[1]]], np.int32)
    pts = np.unique(pts, axis=0)
    joined = max(abs(offset[0]), abs(offset[1])) <= DOOR_JOIN    # Chebyshev distance
    parts = _stretches(pts)
    assert len(parts) == (1 if joined else 2)
    assert sum(len(p) for p in parts) == 2


def test_stretches_chain_and_come_in_first_cell_order():
    # 0 -> 3 -> 6 chain (each step DOOR_JOIN), the cell at 6 + DOOR_JOIN + 1 is on its own
    step = DOOR_JOIN
    cols = [0, step, 2 * step, 3 * step + 1]
    pts = np.array([[5, c] for c in cols], np.int32)
    parts = _stretches(pts)
    assert [p.tolist() for p in parts] == [[[5, 0], [5, step], [5, 2 * step]],
                                           [[5, 3 * step + 1]]]


def test_label_counts_and_moments():
    rng = np.random.default_rng(3)
    labels = rng.integers(0, 7, (23, 31)).astype(np.int32)
    n = 9                                     # labels 7 and 8 absent
    counts = label_counts(labels, n)
    assert counts.dtype == np.int64 and np.array_equal(counts, np.bincount(labels.ravel(),
                                                                           minlength=n))
    area, srow, scol = label_moments(labels, n)
    r, c = np.indices(labels.shape)
    assert np.array_equal(area[1:], counts[1:]) and area[0] == 0    # 0 is background
    assert np.array_equal(srow, np.bincount(labels.ravel(), r.ravel(), n) * (np.arange(n) > 0))
    assert np.array_equal(scol, np.bincount(labels.ravel(), c.ravel(), n) * (np.arange(n) > 0))
