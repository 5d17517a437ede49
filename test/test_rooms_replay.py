"""The room layer through the replay on a generated floor (another seed than the demo's), and
the room evaluation on a hand-made floor plan; the bench section's figures on a short drive."""

import sys
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest
import yaml

from semantic_nav.demo_world.world import generate, load_demo_world_config
from semantic_nav.geometry import Pose2D
from semantic_nav.ground_truth import FloorPlanTruth
from semantic_nav.replay.config import PlanRequest, load_replay_config
from semantic_nav.replay.pipeline import replay
from semantic_nav.rooms.evaluation import room_accuracy, true_room_classes
from semantic_nav.rooms.labels import PlaceObservations
from semantic_nav.rooms.layer import build_room_layer
from semantic_nav.semantic_map import GridGeometry, MapLabels, SemanticMap

pytestmark = pytest.mark.slow


def test_room_evaluation_on_a_hand_made_plan():
    g = GridGeometry(0.1, 0.0, 0.0, 20, 10)
    names = ('corridor', 'office')
    labels = MapLabels(names, names, np.zeros((2, 3), np.uint8), np.full(2, 0.5))
    smap = SemanticMap(g, labels, np.full((10, 20), -3.0, np.float32), np.ones((10, 20), bool),
                       np.zeros((2, 10, 20), np.float32))
    ids = np.zeros((10, 20), np.int32)
    ids[:, :10], ids[:, 11:] = 1, 2
    seg = SimpleNamespace(labels=ids, doors=(), rooms=tuple(
        SimpleNamespace(id=i, kind='room') for i in (1, 2)))
    obs = PlaceObservations([(0.5, 0.5)] * 4 + [(1.5, 0.5)] * 4,
                            [(0.9, 0.1)] * 4 + [(0.9, 0.1)] * 4)
    layer = build_room_layer(smap, seg, obs)
    truth = np.zeros((10, 20), np.int16)
    truth[:, 11:] = 1
    truth[:2, 11:] = 0                     # room 2 is 80 % office
    plan = FloorPlanTruth(g, truth, names, Pose2D())
    assert true_room_classes(layer, plan) == {1: (0, 1.0), 2: (1, pytest.approx(0.8))}
    acc = room_accuracy(layer, smap, plan)
    assert [(r.name, r.truth, r.correct) for r in acc.rooms] == [
        ('corridor_1', 'corridor', True), ('corridor_2', 'office', False)]
    assert acc.label_accuracy == 0.5
    # every free cell but the wall column is in a room: 190 of 200 cells, 100 + 18 right
    assert acc.area.coverage == pytest.approx(190 / 200)
    assert acc.area.accuracy == pytest.approx(118 / 190)


@pytest.fixture(scope='module')
def replayed(tmp_path_factory):
    """A 150 s drive of a floor with seed 11 (other room sizes and furniture)."""
    world = generate(tmp_path_factory.mktemp('world') / 'seed11',
                     load_demo_world_config(seed=11, duration=150.0), progress=False)
    out = tmp_path_factory.mktemp('replay') / 'out'
    return replay(world.bag, out, load_replay_config(plans=PlanRequest(goal='office')),
                  progress=False)


def test_replay_labels_the_rooms_it_drove_through(replayed):
    layer, acc = replayed.rooms, replayed.room_accuracy
    assert layer is not None and acc is not None
    visited = [r for r in layer.rooms if r.source == 'visits']
    assert len(visited) >= 5
    truth = {t.name: t for t in acc.rooms}
    right = [r for r in visited if truth[r.name].correct]
    assert len(right) >= 0.9 * len(visited), [(r.name, truth[r.name].truth) for r in visited]
    # rooms it never entered are labelled from their cells, or not at all, never guessed
    for r in layer.rooms:
        assert (r.label is None) == (r.source == 'none')
    files = {p.name for p in replayed.out.iterdir()}
    assert {'map.rooms.yaml', 'map.rooms.npz', 'map.rooms.png'} <= files
    summary = yaml.safe_load((replayed.out / 'replay.yaml').read_text())
    assert summary['rooms']['rooms'] == len(layer.rooms)
    assert summary['rooms']['label_accuracy'] == pytest.approx(acc.label_accuracy, abs=1e-6)
    report = (replayed.out / 'report.md').read_text()
    assert '## Rooms' in report and 'map.rooms.png' in report
    # the office goal is planned to an office room
    plans = [o.plan for o in replayed.plans if o.plan is not None]
    assert plans and all(p.goal_room.startswith('office_') for p in plans)


def test_bench_section_reports_the_figures_of_a_floor(tmp_path, monkeypatch):
    sys.path.insert(0, str(Path(__file__).parents[1] / 'bench'))
    import rooms_labels

    real = load_demo_world_config
    monkeypatch.setattr('semantic_nav.demo_world.world.load_demo_world_config',
                        lambda **kw: real(**{**kw, 'duration': 100.0}))
    row = rooms_labels.floor_figures(23, tmp_path)
    assert row['seed'] == 23 and 0 < row['correct'] <= row['rooms']
    assert 0 < row['room_area'] <= 1 and 0 < row['room_coverage'] <= 1
    assert 0 < row['cell_area'] <= 1
