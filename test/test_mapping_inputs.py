"""Mapper inputs: the scan record, mapping.yaml validation and the CARMEN reader."""

from __future__ import annotations

import gzip
import math

import numpy as np
import pytest
from mapping_helpers import DATA

from semantic_nav.mapping.carmen import CarmenError, read_carmen_log
from semantic_nav.mapping.config import load_mapping_config
from semantic_nav.mapping.scan import LaserScan2D, ScanError, beam_lengths
from semantic_perception.common.config import ConfigError

CARMEN = DATA / 'carmen'


@pytest.mark.parametrize('kwargs, problem', [
    ({'angle_increment': 0.0}, 'angle_increment is 0'),
    ({'ranges': np.zeros((2, 2))}, 'non-empty vector'),
    ({'ranges': np.zeros(0)}, 'non-empty vector'),
    ({'range_max': 0.05}, 'must exceed range_min'),
    ({'range_min': -1.0}, 'range_min is negative'),
    ({'angle_min': math.nan}, 'angle_min is nan'),
    ({'angle_increment': 0.1, 'ranges': np.ones(100)}, 'more than a full turn'),
    ({'stamp_ns': -5}, 'stamp_ns'),
])
def test_malformed_scans_are_refused(kwargs, problem):
    args = {'stamp_ns': 1, 'frame_id': 'laser', 'angle_min': 0.0, 'angle_increment': 0.01,
            'range_min': 0.1, 'range_max': 10.0, 'ranges': np.ones(10)}
    args.update(kwargs)
    with pytest.raises(ScanError, match=problem):
        LaserScan2D(**args)


def test_scan_is_immutable_and_beam_lengths_follow_the_conventions():
    ranges = np.array([1.0, np.nan, np.inf, -np.inf, 0.01, 12.0, 35.0], np.float32)
    scan = LaserScan2D(1, 'laser', 0.0, 0.1, 0.1, 30.0, ranges)
    with pytest.raises(ValueError):
        scan.ranges[0] = 2.0
    occupancy = load_mapping_config().occupancy
    lengths, summary = beam_lengths(scan, occupancy)
    assert lengths.tolist() == pytest.approx([1.0, 0.0, -occupancy.no_return_range, 0.0, 0.0,
                                              12.0, -occupancy.no_return_range])
    assert (summary.returns, summary.no_return, summary.ignored) == (2, 2, 3)


def test_shipped_mapping_config_and_its_errors(tmp_path):
    cfg = load_mapping_config()
    assert cfg.occupancy.prob_hit == 0.7 and cfg.occupancy.log_max == pytest.approx(
        math.log(0.971 / 0.029))
    assert cfg.semantic.hfov == pytest.approx(math.radians(60))
    assert cfg.semantic.max_range == 5.0 and cfg.grid.resolution == 0.05
    for text, key in [('grid: {resolution: 0}', 'grid.resolution'),
                      ('occupancy: {prob_hit: 0.3}', 'occupancy.prob_hit'),
                      ('semantic: {hfov_deg: -1}', 'semantic.hfov_deg'),
                      ('semantic: {camera_yaw: 3}', 'semantic.camera_yaw'),
                      ('rerender: {tile_size: 30}', 'rerender.tile_size'),
                      ('loop_closure: {window: [9, 9, 10]}', 'loop_closure.window'),
                      ('pose_graph: {robust_kernel: tukey}', 'pose_graph.robust_kernel'),
                      ('gird: {}', 'gird'),
                      ('version: 2', 'version')]:
        path = tmp_path / 'mapping.yaml'
        path.write_text(text + '\n')
        with pytest.raises(ConfigError) as info:
            load_mapping_config(path)
        assert info.value.key == key, text
        assert str(path) in str(info.value)


def test_carmen_raw_log():
    log = read_carmen_log(CARMEN / 'mit-csail.clf.gz')
    assert len(log.scans) == 1988 and not log.synthetic_stamps
    first = log.scans[0]
    assert first.scan.size == 361
    assert first.scan.angle_min == pytest.approx(-math.pi / 2)
    assert first.scan.angle_increment == pytest.approx(math.radians(0.5))
    assert first.scan.range_max == 50.0            # PARAM robot_front_laser_max
    assert (first.robot_pose.x, first.robot_pose.y) == pytest.approx((576.536523, 0.106594))
    assert first.scan.stamp_ns == 1134864629_895182000
    # 81.91 m is "no return"
    lengths, summary = beam_lengths(first.scan, load_mapping_config().occupancy)
    assert summary.no_return == int(np.count_nonzero(first.scan.ranges >= 81.9))


def test_carmen_corrected_log_with_unusable_stamps():
    log = read_carmen_log(CARMEN / 'csail-corrected.log.gz')
    assert len(log.scans) == 406 and log.synthetic_stamps and log.odometry == []
    stamps = [s.scan.stamp_ns for s in log.scans]
    assert stamps == sorted(set(stamps))
    intel = read_carmen_log(CARMEN / 'intel-corrected.log.gz')
    assert len(intel.scans) == 910 and intel.scans[0].scan.size == 180
    assert intel.scans[0].scan.angle_increment == pytest.approx(math.pi / 179)


def test_carmen_robotlaser1_and_odom(tmp_path):
    ranges = ' '.join(['2.0'] * 5)
    text = ('ODOM 0.0 0.0 0.0 0 0 0 10.0 host 10.0\n'
            f'ROBOTLASER1 0 -0.5 1.0 0.25 20.0 0.01 0 5 {ranges} 0 '
            '1.0955336 2.0295520 0.3 1.0 2.0 0.3 0 0 0 0 0 10.5 host 10.5\n'
            'ODOM 0.5 0.0 0.0 0 0 0 11.0 host 11.0\n')
    path = tmp_path / 'log.clf.gz'
    path.write_bytes(gzip.compress(text.encode()))
    log = read_carmen_log(path)
    scan = log.scans[0]
    assert scan.scan.angle_min == -0.5 and scan.scan.angle_increment == 0.25
    assert scan.scan.range_max == 20.0 and scan.scan.stamp_ns == 10_500_000_000
    assert (scan.laser_mount.x, scan.laser_mount.y) == pytest.approx((0.1, 0.0), abs=1e-6)
    assert [o.stamp_ns for o in log.odometry] == [10_000_000_000, 11_000_000_000]


@pytest.mark.parametrize('line, problem', [
    ('FLASER 3 1 2\n', 'needs 11 fields'),
    ('FLASER 2 1 x 0 0 0 0 0 0 1 h 1\n', 'not a number'),
    ('ODOM 1 2\n', 'ODOM needs 7 fields'),
    ('PARAM a b\n', 'no FLASER or ROBOTLASER1'),
])
def test_bad_carmen_lines_name_the_line(tmp_path, line, problem):
    path = tmp_path / 'bad.log'
    path.write_text('# header\n' + line)
    with pytest.raises(CarmenError, match=problem) as info:
        read_carmen_log(path)
    if 'FLASER' in line or 'ODOM' in line:
        assert info.value.line == 2
