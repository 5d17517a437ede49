"""Room labels: visits first, cells as the fallback, unlabelled without evidence."""

from types import SimpleNamespace

import numpy as np
import pytest

from semantic_nav.rooms.labels import (
    SOURCE_CELLS,
    SOURCE_NONE,
    SOURCE_VISITS,
    PlaceObservations,
    RoomLabelConfig,
    label_rooms,
    room_depth,
    room_names,
)
from semantic_nav.rooms.layer import build_room_layer
from semantic_nav.semantic_map import UNKNOWN, GridGeometry, MapLabels, SemanticMap

RES = 0.1
NAMES = ('corridor', 'office', 'kitchen')


def _grid(h=40, w=90):
    return GridGeometry(RES, 0.0, 0.0, w, h)


def _rooms(h=40, w=90):
    """Three 4 m x 3 m rooms side by side (ids 1, 2, 3), one-cell walls between them."""
    ids = np.zeros((h, w), np.int32)
    ids[5:35, 0:29] = 1
    ids[5:35, 30:59] = 2
    ids[5:35, 60:89] = 3
    return ids


def _obs(points, probs):
    return PlaceObservations(np.asarray(points, float), np.asarray(probs, float))


def test_visits_label_rooms_with_their_own_posteriors():
    ids = _rooms()
    # room 1 (x 0..2.9 m): office frames deep inside; room 2: kitchen frames
    obs = _obs([(1.5, 2.0)] * 5 + [(4.5, 2.0)] * 5,
               [(0.1, 0.8, 0.1)] * 5 + [(0.2, 0.1, 0.7)] * 5)
    labels = label_rooms(ids, [1, 2, 3], 3, _grid(), None, obs)
    one, two, three = labels
    assert (one.label, one.source, one.visits) == (1, SOURCE_VISITS, 5)
    assert one.confidence == pytest.approx(0.8)
    assert two.label == 2 and two.confidence == pytest.approx(0.7)
    assert np.allclose(two.distribution, (0.2, 0.1, 0.7))
    assert (three.label, three.source, three.confidence) == (UNKNOWN, SOURCE_NONE, 0.0)
    assert not three.distribution.any()
    assert room_names(labels, NAMES) == {1: 'office_1', 2: 'kitchen_1', 3: 'room_3'}


def test_frames_near_the_door_weigh_less_than_frames_inside():
    ids = _rooms()
    # ten frames that still say "corridor" right at the room's border (the filter lags after
    # the door), four frames deep inside that say "office"
    border = [(0.05 + 0.01 * i, 2.0) for i in range(10)]
    obs = _obs(border + [(1.5, 2.0)] * 4, [(0.9, 0.05, 0.05)] * 10 + [(0.1, 0.8, 0.1)] * 4)
    (one,) = label_rooms(ids, [1], 3, _grid(), None, obs)
    assert one.label == 1
    # an unweighted mean would have said corridor
    assert np.mean([0.9] * 10 + [0.1] * 4) > np.mean([0.05] * 10 + [0.8] * 4)


def test_too_few_visits_fall_back_to_the_cell_layer():
    ids = _rooms()
    cells = np.full(ids.shape, UNKNOWN, np.int16)
    cells[5:35, 30:50] = 2            # two thirds of room 2 labelled kitchen by the cells
    cells[5:35, 50:59] = 1
    obs = _obs([(4.5, 2.0)], [(0.9, 0.05, 0.05)])     # one frame: weight 1 < 3
    labels = label_rooms(ids, [1, 2], 3, _grid(), cells, obs)
    assert labels[0].source == SOURCE_NONE
    assert labels[1].source == SOURCE_CELLS and labels[1].label == 2
    assert labels[1].confidence == pytest.approx(20 / 29)
    # a room whose cells are almost all unlabelled stays unlabelled
    sparse = np.full(ids.shape, UNKNOWN, np.int16)
    sparse[5:8, 30:33] = 2
    assert label_rooms(ids, [2], 3, _grid(), sparse, None)[0].source == SOURCE_NONE


def test_observations_outside_rooms_and_bad_shapes():
    ids = _rooms()
    obs = _obs([(2.95, 2.0), (-5.0, 1.0), (np.nan, 0.0)], [(1, 0, 0)] * 3)
    labels = label_rooms(ids, [1, 2, 3], 3, _grid(), None, obs)
    assert all(lab.visits == 0 for lab in labels)
    with pytest.raises(ValueError, match='classes'):
        label_rooms(ids, [1], 2, _grid(), None, obs)
    with pytest.raises(ValueError, match='positions'):
        PlaceObservations(np.zeros((2, 2)), np.zeros((3, 3)))
    with pytest.raises(ValueError):
        RoomLabelConfig(door_margin=0)


def test_room_depth_is_the_distance_to_the_border():
    ids = _rooms()
    depth = room_depth(ids, RES)
    assert depth[0, 0] == 0.0
    assert depth[5, 10] == pytest.approx(RES)         # first row of room 1
    assert depth[20, 14] == pytest.approx(15 * RES)   # middle of room 1
    assert room_depth(np.zeros((3, 3), np.int32), RES).max() == 0.0


def test_names_count_rooms_of_a_label_in_id_order():
    ids = _rooms()
    obs = _obs([(1.5, 2.0)] * 4 + [(4.5, 2.0)] * 4 + [(7.5, 2.0)] * 4, [(0, 1, 0)] * 12)
    labels = label_rooms(ids, [3, 1, 2], 3, _grid(), None, obs)
    assert room_names(labels, NAMES) == {1: 'office_1', 2: 'office_2', 3: 'office_3'}


def _map(h=40, w=90):
    labels = MapLabels(NAMES, NAMES, np.zeros((3, 3), np.uint8), np.full(3, 1 / 3))
    occ = np.full((h, w), -3.0, np.float32)
    return SemanticMap(_grid(h, w), labels, occ, np.ones((h, w), bool),
                       np.zeros((3, h, w), np.float32))


def test_room_layer_joins_segmentation_labels_and_doors():
    ids = _rooms()
    seg = SimpleNamespace(
        labels=ids, resolution=RES,
        rooms=tuple(SimpleNamespace(id=i, area_m2=8.7, centroid=(20.0, 15.0), kind='room')
                    for i in (1, 2, 3)),
        doors=(SimpleNamespace(id=1, rooms=(1, 2), cells=np.array([[18, 29], [19, 29]]),
                               endpoints=np.array([[17.5, 29.0], [19.5, 29.0]]),
                               width_m=0.2),))
    obs = _obs([(1.5, 2.0)] * 4 + [(4.5, 2.0)] * 4, [(0, 1, 0)] * 4 + [(0, 0, 1)] * 4)
    layer = build_room_layer(_map(), seg, obs)
    assert [r.name for r in layer.rooms] == ['office_1', 'kitchen_1', 'room_3']
    office = layer.room('office_1')
    assert office.label == 'office' and office.doors == (1,) and office.kind == 'room'
    assert office.area_m2 == pytest.approx(29 * 30 * RES ** 2)
    assert ids[office.anchor_cell] == 1 and layer.room_at(*office.anchor) is office
    assert layer.room_at(-1.0, 0.0) is None and layer.room_at(0.05, 0.05) is None
    grid = layer.class_grid()
    assert grid[20, 10] == 1 and grid[20, 40] == 2 and grid[20, 70] == UNKNOWN
    assert grid[0, 0] == UNKNOWN
    door = layer.doors[0]
    assert door.endpoints[0] == pytest.approx((2.95, 1.8)) and door.rooms == (1, 2)
    assert door.midpoint == pytest.approx((2.95, 1.9))
    assert ids[layer.door_cell(door, 2)] == 2
    assert abs(layer.door_cell(door, 2)[1] - 29) == 1
    with pytest.raises(ValueError, match='segmentation'):
        build_room_layer(_map(10, 10), seg, obs)


def test_label_config_is_the_labels_section_of_rooms_yaml(tmp_path):
    from semantic_nav.rooms import load_room_config
    from semantic_nav.rooms.labels import DEFAULT_LABEL_CONFIG, load_label_config
    from semantic_perception.common.config import ConfigError

    assert load_label_config() == DEFAULT_LABEL_CONFIG        # the shipped file
    path = tmp_path / 'rooms.yaml'
    path.write_text('version: 1\nlabels:\n  door_margin: 1.0\n')
    assert load_label_config(path).door_margin == 1.0
    assert load_room_config(path).max_door_width > 0          # the section is known
    path.write_text('version: 1\nlabels:\n  door_margn: 1.0\n')
    with pytest.raises(ConfigError, match='door_margn'):
        load_label_config(path)
    with pytest.raises(ConfigError, match='door_margn'):
        load_room_config(path)                                 # a typo fails everywhere
    path.write_text('version: 1\nlabels:\n  min_labelled_fraction: 1.5\n')
    with pytest.raises(ConfigError, match='min_labelled_fraction'):
        load_label_config(path)
    path.write_text('version: 1\n')
    assert load_label_config(path) == DEFAULT_LABEL_CONFIG


@pytest.mark.parametrize('shape, known', [((0, 0), False), ((1, 1), True), ((30, 40), False)])
def test_degenerate_maps_give_an_empty_room_layer(shape, known):
    """An empty map, a map of one cell, a map that is all unknown: no rooms, no crash."""
    from semantic_nav.rooms.layer import room_layer_from_map
    from semantic_nav.rooms.observations import PlaceObservations

    h, w = shape
    labels = MapLabels(NAMES, NAMES, np.zeros((3, 3), np.uint8), np.full(3, 1 / 3))
    smap = SemanticMap(GridGeometry(RES, 0.0, 0.0, w, h), labels,
                       np.full((h, w), -3.0, np.float32), np.full((h, w), known),
                       np.zeros((3, h, w), np.float32))
    obs = PlaceObservations([(0.05, 0.05)], [(0.2, 0.7, 0.1)])
    layer = room_layer_from_map(smap, obs)
    assert layer.rooms == () and layer.doors == ()
    assert layer.class_grid().shape == (h, w) and not (layer.class_grid() >= 0).any()
    assert layer.room_at(0.05, 0.05) is None
