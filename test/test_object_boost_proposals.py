"""EdgeBoxes-style proposals on generated scenes whose objects are known."""

from __future__ import annotations

import numpy as np
import pytest
from object_boost_fakes import make_scene

from object_boost.proposals import (
    ProposalError,
    ProposalSettings,
    box_iou,
    candidate_boxes,
    edge_groups,
    edge_map,
    non_max_suppression,
    propose,
)


def test_proposals_find_the_objects_of_generated_scenes():
    found = total = 0
    for seed in range(6):
        image, objects = make_scene(seed)
        proposals = propose(image)
        assert 0 < len(proposals) <= 100
        for obj in objects:
            total += 1
            found += box_iou(obj, proposals.boxes).max() >= 0.7
    assert found / total >= 0.8, f'recall at IoU 0.7: {found}/{total}'


def test_boxes_are_in_the_image_sorted_and_not_duplicated():
    image, _ = make_scene(3, width=500, height=300)
    p = propose(image, ProposalSettings(max_boxes=40))
    assert len(p) == 40
    assert np.all(p.boxes[:, :2] >= 0) and np.all(p.boxes[:, 2] <= 500)
    assert np.all(p.boxes[:, 3] <= 300)
    assert np.all(p.boxes[:, 2] > p.boxes[:, 0]) and np.all(p.boxes[:, 3] > p.boxes[:, 1])
    assert np.all(np.diff(p.scores) <= 0)
    for i in range(len(p)):
        others = np.delete(p.boxes, i, axis=0)
        assert box_iou(p.boxes[i], others).max() <= 0.75 + 1e-9


def test_a_box_enclosing_a_contour_beats_one_cutting_through_it():
    image = np.full((120, 160, 3), 128, np.uint8)
    image[40:80, 50:110] = (20, 200, 30)
    p = propose(image, ProposalSettings(max_boxes=5))
    assert box_iou(np.array([50, 40, 110, 80.0]), p.boxes[:1])[0] >= 0.7


def test_flat_and_small_images():
    assert len(propose(np.full((50, 60, 3), 77, np.uint8))) == 0
    grey, _ = make_scene(1, width=200, height=150)
    assert len(propose(grey[:, :, 0])) > 0  # single-channel input is replicated
    assert len(propose(np.zeros((3, 2, 3), np.uint8))) == 0


@pytest.mark.parametrize('image, problem', [
    (np.zeros((0, 10, 3), np.uint8), 'zero-size image'),
    (np.zeros((10, 10, 4), np.uint8), 'expected'),
    (np.zeros((10, 10, 3), np.float32), 'uint8'),
])
def test_bad_images_are_refused(image, problem):
    with pytest.raises(ProposalError, match=problem):
        propose(image)


def test_settings_are_validated():
    with pytest.raises(ValueError, match='beta'):
        ProposalSettings(beta=0)
    with pytest.raises(ValueError, match='candidates >= refine >= max_boxes'):
        ProposalSettings(max_boxes=500)


def test_edge_groups_link_pieces_of_one_contour():
    image = np.full((60, 80, 3), 100, np.uint8)
    image[20:40, 20:60] = 220
    mag, theta = edge_map(image)
    groups = edge_groups(mag, theta)
    assert len(groups) >= 4  # a rectangle turns by pi/2 at each corner
    assert len(groups.pairs) and np.all(groups.affinity > 0) and np.all(groups.affinity <= 1)
    # every edge pixel belongs to exactly one group whose box contains it
    ys, xs = np.nonzero(mag)
    ids = groups.labels[ys, xs] - 1
    assert np.all(ids >= 0)
    b = groups.bbox[ids]
    assert np.all((b[:, 0] <= xs) & (xs <= b[:, 2]) & (b[:, 1] <= ys) & (ys <= b[:, 3]))


def test_candidate_grid_and_nms():
    s = ProposalSettings()
    boxes = candidate_boxes(100, 80, s)
    assert boxes.min() >= 0 and boxes[:, 2].max() <= 100 and boxes[:, 3].max() <= 80
    area = (boxes[:, 2] - boxes[:, 0]) * (boxes[:, 3] - boxes[:, 1])
    assert area.min() >= s.min_box_area * 100 * 80
    b = np.array([[0, 0, 10, 10], [1, 0, 11, 10], [20, 20, 30, 30]], float)
    assert non_max_suppression(b, np.array([0.9, 0.8, 0.7]), 0.5, 10).tolist() == [0, 2]
    assert non_max_suppression(b, np.array([0.9, 0.8, 0.7]), 0.5, 1).tolist() == [0]


def test_tiny_images_give_no_sub_pixel_boxes():
    from object_boost.proposals import MIN_BOX_PX, propose
    tiny = np.zeros((2, 2, 3), np.uint8)
    tiny[0, 0] = 255
    found = propose(tiny)
    assert len(found.boxes) == 0 or (
        np.all(found.boxes[:, 2] - found.boxes[:, 0] >= MIN_BOX_PX)
        and np.all(found.boxes[:, 3] - found.boxes[:, 1] >= MIN_BOX_PX))
    assert len(found.boxes) == 0  # a 2x2 image cannot hold a 4-px box


def _dense_score(boxes, groups, integral, kappa):
    """The former all-pairs numpy formulation of the score (reference for the kernel)."""
    from object_boost.proposals import _box_sums, _inner_boxes, _perimeter_norm
    gx0, gy0, gx1, gy1 = (groups.bbox[:, k][None, :] for k in range(4))
    x0, y0, x1, y1 = (boxes[:, k][:, None] for k in range(4))
    inside = (gx0 >= x0) & (gx1 < x1) & (gy0 >= y0) & (gy1 < y1)
    overlap = (gx1 >= x0) & (gx0 < x1) & (gy1 >= y0) & (gy0 < y1)
    reach = (overlap & ~inside).astype(np.float32)
    pi, pj = groups.pairs[:, 0], groups.pairs[:, 1]
    starts = np.flatnonzero(np.r_[True, pi[1:] != pi[:-1]])
    for _ in range(3):
        spread = np.maximum.reduceat(reach[:, pj] * groups.affinity, starts, axis=1)
        reach[:, pi[starts]] = np.maximum(reach[:, pi[starts]], spread)
        reach *= overlap
    mass = np.where(inside, 1.0 - reach, 0.0) @ groups.magnitude
    inner = _box_sums(integral, _inner_boxes(boxes))
    return (mass - inner) / _perimeter_norm(boxes, kappa)


def test_compiled_score_equals_the_dense_formula():
    import cv2

    from object_boost.proposals import score_boxes
    image, _ = make_scene(2, width=200, height=150)
    mag, theta = edge_map(image)
    groups = edge_groups(mag, theta)
    assert len(groups) > 5 and len(groups.pairs) > 5
    integral = cv2.integral(mag.astype(np.float64))
    boxes = candidate_boxes(200, 150, ProposalSettings())[::7]
    np.testing.assert_allclose(score_boxes(boxes, groups, integral, 1.5),
                               _dense_score(boxes, groups, integral, 1.5), rtol=1e-9,
                               atol=1e-12)


def test_noise_images_keep_the_strongest_groups_and_give_capped_proposals():
    rng = np.random.default_rng(0)
    noise = rng.integers(0, 256, (240, 320, 3), dtype=np.uint8)
    mag, theta = edge_map(noise)
    every = edge_groups(mag, theta)
    capped = edge_groups(mag, theta, max_groups=200)
    assert len(every) > 1000 and len(capped) == 200
    # the kept groups are the strongest ones, labels renumbered densely
    assert np.isclose(capped.magnitude.min(), np.sort(every.magnitude)[-200])
    assert capped.labels.max() == 200
    assert np.all(capped.pairs < 200)
    # noise of every size (seconds each before the cap; bench/object_boost.py times it)
    for shape in ((16, 16), (48, 64), (480, 640)):
        p = propose(rng.integers(0, 256, (*shape, 3), dtype=np.uint8))
        assert 0 < len(p) <= 100


def _select_literally(boxes, scores, count):
    """The candidate selection as first written: np.lexsort by size then score."""
    sizes = (boxes[:, 2] - boxes[:, 0]) * 100003 + (boxes[:, 3] - boxes[:, 1])
    order = np.lexsort((-scores, sizes))
    sorted_sizes = sizes[order]
    starts = np.flatnonzero(np.r_[True, sorted_sizes[1:] != sorted_sizes[:-1]])
    quota = max(1, count // (2 * len(starts)))
    rank = np.arange(len(order)) - np.repeat(starts, np.diff(np.r_[starts, len(order)]))
    chosen = order[rank < quota]
    rest = np.setdiff1d(np.argsort(-scores, kind='stable')[:count], chosen)
    rest = rest[np.argsort(-scores[rest], kind='stable')]
    picked = np.concatenate([chosen, rest])[:count]
    return picked[scores[picked] > 0]


@pytest.mark.parametrize('seed', range(4))
def test_candidate_selection_equals_the_lexsort_formula(seed):
    """The cached size ranks and the two stable sorts pick exactly the boxes of the lexsort
    form, in the same order -- also with tied scores and shuffled boxes."""
    from object_boost.proposals import _grid, select_candidates
    rng = np.random.default_rng(seed)
    s = ProposalSettings()
    boxes, rank = _grid(160, 120, s.min_box_area, s.max_aspect_ratio, s.scale_ratio, s.step)
    assert not boxes.flags.writeable and not candidate_boxes(160, 120, s).flags.writeable
    scores = np.round(rng.normal(size=len(boxes)), 1)      # many ties
    for count in (7, 300, len(boxes) + 5):
        expected = _select_literally(boxes, scores, count)
        np.testing.assert_array_equal(select_candidates(boxes, scores, count, rank), expected)
        np.testing.assert_array_equal(select_candidates(boxes, scores, count), expected)
    shuffled = boxes[rng.permutation(len(boxes))]
    np.testing.assert_array_equal(select_candidates(shuffled, scores, 300),
                                  _select_literally(shuffled, scores, 300))
