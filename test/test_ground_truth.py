"""Ground-truth directories: round trip, nearest-frame lookup, malformed files."""

from __future__ import annotations

import numpy as np
import pytest

from semantic_nav.geometry import Pose2D
from semantic_nav.ground_truth import (
    FloorPlanTruth,
    GroundTruthError,
    load_ground_truth,
    write_floor_plan,
    write_places,
    write_poses,
)
from semantic_nav.semantic_map import GridGeometry


def test_round_trip_and_lookup(tmp_path):
    write_places(tmp_path / 'places.csv', [300, 100, 200], ['b', 'a', 'a'], ['E2', 'E1', 'E1'])
    write_poses(tmp_path / 'poses.csv', [100, 200], np.array([[0, 0, 0], [1, 2, 0.5]]))
    labels = np.array([[0, 1, -1], [1, 1, 0]], np.int16)
    write_floor_plan(tmp_path, FloorPlanTruth(GridGeometry(0.5, 1.0, 2.0, 3, 2, 'world'),
                                              labels, ('a', 'b'), Pose2D(1.0, 2.0, 0.3)))
    truth = load_ground_truth(tmp_path)
    assert truth.stamps_ns.tolist() == [100, 200, 300] and truth.labels == ('a', 'a', 'b')
    assert truth.label_at(290, 20) == ('b', 'E2')
    assert truth.label_at(250, 20) is None
    np.testing.assert_array_equal(truth.floor_plan.labels, labels)
    assert truth.floor_plan.start_pose == Pose2D(1.0, 2.0, 0.3)
    assert truth.floor_plan.geometry.origin_x == 1.0
    assert truth.poses.shape == (2, 3)


def test_malformed_files(tmp_path):
    with pytest.raises(GroundTruthError, match='places.csv: cannot read'):
        load_ground_truth(tmp_path)
    (tmp_path / 'places.csv').write_text('time,label\n1,a\n')
    with pytest.raises(GroundTruthError, match='expected columns'):
        load_ground_truth(tmp_path)
    (tmp_path / 'places.csv').write_text('stamp_ns,label\nabc,a\n')
    with pytest.raises(GroundTruthError, match='bad stamp'):
        load_ground_truth(tmp_path)
