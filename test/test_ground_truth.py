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


def test_optional_environment_and_blank_lines(tmp_path):
    (tmp_path / 'places.csv').write_text('label,stamp_ns\n\na,20\nb,10\n')
    truth = load_ground_truth(tmp_path)
    assert truth.stamps_ns.tolist() == [10, 20] and truth.environments == ('b', 'a')
    (tmp_path / 'places.csv').write_text('stamp_ns,label,environment\n10,a,\n20,b,E\n30,c\n')
    assert load_ground_truth(tmp_path).environments == ('a', 'E', 'c')  # empty or short: label


@pytest.mark.parametrize('name, text, problem', [
    ('places.csv', 'stamp_ns,label\n10\n', 'line 2 has 1 fields'),
    ('places.csv', b'stamp_ns,label\n10,\xff\xfe\n', 'not UTF-8 text'),
    ('places.csv', 'stamp_ns,label\n99999999999999999999,a\n', 'bad stamp'),
    ('places.csv', '', 'expected columns'),
    ('places.csv', 'stamp_ns,label,label\n10,a,b\n', r"column\(s\) \['label'\] more than once"),
    ('poses.csv', 'stamp_ns,x,y,theta\n10,1.0,oops,0\n', 'poses.csv: bad y'),
    ('poses.csv', 'stamp_ns,x,y,theta\n10,1.0,2.0\n', 'poses.csv: line 2 has 3 fields'),
])
def test_bad_rows_name_the_file_and_problem(tmp_path, name, text, problem):
    (tmp_path / 'places.csv').write_text('stamp_ns,label\n10,a\n')
    data = text if isinstance(text, bytes) else text.encode()
    (tmp_path / name).write_bytes(data)
    with pytest.raises(GroundTruthError, match=problem):
        load_ground_truth(tmp_path)


def test_poses_read_as_numbers(tmp_path):
    (tmp_path / 'places.csv').write_text('stamp_ns,label\n10,a\n')
    (tmp_path / 'poses.csv').write_text('theta,stamp_ns,x,y\n0.5,10,1.25,-2\n')
    truth = load_ground_truth(tmp_path)
    assert truth.pose_stamps_ns.tolist() == [10]
    assert truth.poses.tolist() == [[1.25, -2.0, 0.5]]
    (tmp_path / 'poses.csv').write_text('stamp_ns,x,y,theta\n')
    assert load_ground_truth(tmp_path).poses.shape == (0, 3)


def test_byte_order_mark_is_skipped(tmp_path):
    """Spreadsheet exports often begin with a UTF-8 byte-order mark: the first column's name
    must still read as stamp_ns."""
    (tmp_path / 'places.csv').write_bytes(b'\xef\xbb\xbfstamp_ns,label\n10,a\n')
    (tmp_path / 'poses.csv').write_bytes(b'\xef\xbb\xbfstamp_ns,x,y,theta\n10,1,2,0\n')
    truth = load_ground_truth(tmp_path)
    assert truth.labels == ('a',) and truth.poses.tolist() == [[1.0, 2.0, 0.0]]
