"""Replay evaluation: Table-I accuracy, map-area accuracy, report and figures."""

from __future__ import annotations

import numpy as np
import pytest

from semantic_nav.geometry import Pose2D
from semantic_nav.ground_truth import FloorPlanTruth, GroundTruth
from semantic_nav.replay.evaluation import (
    FrameLabels,
    accuracy_table,
    attach_truth,
    map_area_accuracy,
)
from semantic_nav.replay.plots import timeline
from semantic_nav.replay.report import Report
from semantic_nav.semantic_map import GridGeometry, MapLabels, SemanticMap


def test_accuracy_table_per_environment_and_weighted():
    frames = [FrameLabels(i, ml, mp) for i, (ml, mp) in enumerate(
        [('a', 'a'), ('b', 'a'), ('a', 'a'), ('b', 'b'), ('a', 'b'), ('b', 'a'), ('b', 'b')])]
    truth = GroundTruth(np.arange(6, dtype=np.int64), ('a', 'a', 'a', 'b', 'b', 'b'),
                        ('E1', 'E1', 'E1', 'E2', 'E2', 'E2'))
    table = accuracy_table(attach_truth(frames, truth, tolerance_ns=0))
    assert [r.environment for r in table.rows] == ['E1', 'E2']
    e1, e2 = table.rows
    assert (e1.frames, e1.ml, e1.map) == (3, pytest.approx(2 / 3), 1.0)
    assert (e2.frames, e2.ml, e2.map) == (3, pytest.approx(2 / 3), pytest.approx(2 / 3))
    assert table.total.frames == 6 and table.total.map == pytest.approx(5 / 6)
    assert table.unmatched == 1  # frame 6 has no ground truth within 0 ns


def test_map_area_accuracy_with_a_shifted_map_frame():
    # floor plan: left half class 0, right half class 1, in a 'world' frame
    plan_labels = np.zeros((4, 8), np.int16)
    plan_labels[:, 4:] = 1
    plan = FloorPlanTruth(GridGeometry(1.0, 0.0, 0.0, 8, 4, 'world'), plan_labels, ('a', 'b'),
                          Pose2D(2.0, 0.0, 0.0))
    # the map frame starts at world x = 2; map cells cover world x 2..6
    g = GridGeometry(1.0, 0.0, 0.0, 4, 4)
    labels = MapLabels(('b', 'a'), ('b', 'a'), np.zeros((2, 3), np.uint8), np.array([.5, .5]))
    occ = np.full((4, 4), -2.0, np.float32)
    layers = np.zeros((2, 4, 4), np.float32)
    layers[1, :, 0:2] = 3.0        # 'a' on map columns 0-1 = world x 2..4: correct
    layers[0, :, 2] = 3.0          # 'b' on map column 2 = world x 4..5: correct
    layers[1, :, 3] = 3.0          # 'a' on map column 3 = world x 5..6: wrong
    smap = SemanticMap(g, labels, occ, np.ones((4, 4), bool), layers)
    area = map_area_accuracy(smap, plan)
    assert area.accuracy == pytest.approx(12 / 16)
    assert area.coverage == 1.0
    a, b = area.classes
    assert (a.truth_m2, a.labelled_m2, a.correct_m2) == (8.0, 12.0, 8.0)
    assert b.recall == pytest.approx(0.5) and b.precision == 1.0


def test_report_renders_both_formats(tmp_path):
    report = Report('Replay')
    report.heading('Accuracy')
    report.note('The place classifier is simulated.')
    report.table(['env', 'ML'], [['office | S11', '94.4 %']])
    report.image('timeline.png', 'ML vs MAP')
    report.bullets(['one', 'two <b>'])
    md, page = report.write(tmp_path)
    text = md.read_text()
    assert '| office \\| S11 | 94.4 % |' in text and '![ML vs MAP](timeline.png)' in text
    assert '> **Note.** The place classifier is simulated.' in text
    html = page.read_text()
    assert '<img src="timeline.png"' in html and 'two &lt;b&gt;' in html


def test_timeline_png_is_deterministic(tmp_path):
    t = np.arange(50) * 0.2
    rows = [('MAP', np.r_[np.zeros(25, int), np.ones(25, int)]),
            ('ML', np.r_[np.zeros(20, int), np.ones(30, int)]), ('truth', np.full(50, -1))]
    colours = np.array([[255, 0, 0], [0, 0, 255]], np.uint8)
    timeline(tmp_path / 'a.png', t, rows, ['x', 'y'], colours, 'test')
    timeline(tmp_path / 'b.png', t, rows, ['x', 'y'], colours, 'test')
    data = (tmp_path / 'a.png').read_bytes()
    assert data[:8] == b'\x89PNG\r\n\x1a\n' and data == (tmp_path / 'b.png').read_bytes()
