"""Planning with rooms: room goals, "the nearest kitchen" room, whole rooms at their price."""

import dataclasses
from types import SimpleNamespace

import numpy as np
import pytest

from semantic_nav.planning.astar import PlanningError
from semantic_nav.planning.config import load_cost_config, parse_cost_config
from semantic_nav.planning.examples import GOAL, START, office_floor_map
from semantic_nav.planning.planner import SemanticPlanner
from semantic_nav.rooms.labels import PlaceObservations
from semantic_nav.rooms.layer import build_room_layer
from semantic_nav.semantic_map import SemanticMap
from semantic_perception.common.config import ConfigError, ConfigNode

DOORS = slice(36, 45)


def _segmentation(smap: SemanticMap):
    """Hand-made rooms of the example floor: 1 the corridor ring, 2 the west office, 3 the
    east office, 4 the kitchen end of the north corridor; doors at the three openings."""
    free = smap.occupancy_state() == 0
    ids = np.zeros(free.shape, np.int32)
    ids[free] = 1
    ids[17:64, 17:60] = 2
    ids[17:64, 61:104] = 3
    ids[65:79, 45:75] = 4
    ids[~free] = 0
    rows = np.arange(36, 45)

    def door(i, rooms, col):
        cells = np.stack([rows, np.full(len(rows), col)], axis=1)
        return SimpleNamespace(id=i, rooms=rooms, cells=cells,
                               endpoints=np.array([[35.5, col], [44.5, col]]), width_m=0.9)

    ids[DOORS, 60] = 0          # the doorway between the offices belongs to neither
    return SimpleNamespace(labels=ids, resolution=0.1, rooms=tuple(
        SimpleNamespace(id=i, area_m2=0.0, centroid=(0.0, 0.0),
                        kind='corridor' if i == 1 else 'room') for i in (1, 2, 3, 4)),
        doors=(door(1, (1, 2), 16), door(2, (2, 3), 60), door(3, (1, 3), 104)))


def _observations(smap, seg):
    names = smap.labels.names
    points, probs = [], []
    for room_id, label in ((1, 'corridor'), (2, 'office'), (3, 'office'), (4, 'kitchen')):
        rows, cols = np.nonzero(seg.labels == room_id)
        pick = np.linspace(0, len(rows) - 1, 20).astype(int)
        x, y = smap.geometry.cell_to_world(rows[pick], cols[pick])
        p = np.full(len(names), 0.02)
        p[names.index(label)] = 0.9
        points += list(zip(x, y))
        probs += [p] * len(pick)
    return PlaceObservations(np.array(points), np.array(probs))


@pytest.fixture(scope='module')
def floor():
    smap = office_floor_map()
    seg = _segmentation(smap)
    return smap, build_room_layer(smap, seg, _observations(smap, seg))


@pytest.fixture(scope='module')
def config():
    return load_cost_config()


def test_the_rooms_are_named_by_their_labels(floor):
    _, rooms = floor
    assert [(r.name, r.label, r.source) for r in rooms.rooms] == [
        ('corridor_1', 'corridor', 'visits'), ('office_1', 'office', 'visits'),
        ('office_2', 'office', 'visits'), ('kitchen_1', 'kitchen', 'visits')]


def test_room_goal_ends_at_the_rooms_deepest_cell(floor, config):
    smap, rooms = floor
    plan = SemanticPlanner(smap, config, rooms=rooms).plan(START, 'office_2', profile='night')
    east = rooms.room('office_2')
    assert plan.goal_room == 'office_2' and plan.goal_label == 'office'
    assert plan.goal_cell == east.anchor_cell
    assert 'room office_2' in plan.summary()
    # without rooms the same name is a cell region, as before
    plain = SemanticPlanner(smap, config).plan(START, 'office_2', profile='night')
    assert plain.goal_room is None


def test_nearest_kitchen_is_the_kitchen_room(floor, config):
    smap, rooms = floor
    planner = SemanticPlanner(smap, config, rooms=rooms)
    plan = planner.plan(START, 'kitchen', profile='night')
    assert plan.goal_room == 'kitchen_1'
    assert plan.goal_cell == rooms.room('kitchen_1').anchor_cell
    with pytest.raises(PlanningError, match="no room of the map is labelled 'lobby'") as err:
        planner.plan(START, 'lobby', profile='night')
    assert err.value.kind == 'label_not_in_map'
    with pytest.raises(PlanningError, match='unknown goal'):
        planner.plan(START, 'pantry_3', profile='night')


def test_door_target_ends_inside_the_room_next_to_its_door(floor, config):
    smap, rooms = floor
    door_config = dataclasses.replace(config, room_target='door')
    plan = SemanticPlanner(smap, door_config, rooms=rooms).plan(START, 'office_1',
                                                                profile='night')
    row, col = plan.goal_cell
    assert rooms.room_ids[row, col] == 2 and col == 17 and 36 <= row <= 44
    assert plan.length < SemanticPlanner(smap, config, rooms=rooms).plan(
        START, 'office_1', profile='night').length


def _half_labelled(smap: SemanticMap) -> SemanticMap:
    """The floor with the office evidence wiped from a band across both offices."""
    layers = smap.layers.copy()
    layers[:, 30:50, 17:104] = 0.0
    return dataclasses.replace(smap, layers=layers)


def test_by_room_profiles_cost_the_whole_office_at_the_office_price(floor, config):
    smap, rooms = floor
    wiped = _half_labelled(smap)
    day = config.profile('working_hours')
    assert day.by_room      # the shipped day profile costs by room

    def with_day(**changes):
        return dataclasses.replace(config, profiles={
            **config.profiles, 'working_hours': dataclasses.replace(day, **changes)})

    cells_config, rooms_config = with_day(by_room=False), with_day(by_room=True)
    by_cell = SemanticPlanner(wiped, cells_config, rooms=rooms)
    cells = by_cell.cost_grid('working_hours').place_factors()
    assert cells[40, 40] == day.unlabelled
    by_room = SemanticPlanner(wiped, rooms_config, rooms=rooms)
    factors = by_room.cost_grid('working_hours').place_factors()
    assert factors[40, 40] == day.factor('office')
    assert factors[5, 5] == day.factor('corridor')
    # the unlabelled band tempts the cell-costed plan through the offices, not the room one
    through = by_cell.plan(START, GOAL, profile='working_hours')
    around = by_room.plan(START, GOAL, profile='working_hours')
    in_office = np.isin(rooms.room_ids[tuple(through.cells.T)], (2, 3))
    assert in_office.any()
    assert not np.isin(rooms.room_ids[tuple(around.cells.T)], (2, 3)).any()
    assert around.length > through.length
    # without a room layer by_room changes nothing
    assert np.array_equal(SemanticPlanner(wiped, rooms_config).cost_grid(
        'working_hours').factors, SemanticPlanner(wiped, cells_config).cost_grid(
        'working_hours').factors)


def test_config_keys_for_rooms_are_checked():
    text = {'version': 1, 'domain': 'office', 'goals': {'room_target': 'door'},
            'profiles': {'day': {'labels': {'office': 5}, 'by_room': True}},
            'schedule': {'time_zone': 'UTC', 'default': 'day'}}
    cfg = parse_cost_config(ConfigNode(text, 'costs.yaml'))
    assert cfg.room_target == 'door' and cfg.profile('day').by_room
    bad = {**text, 'goals': {'room_target': 'middle'}}
    with pytest.raises(ConfigError, match='room_target'):
        parse_cost_config(ConfigNode(bad, 'costs.yaml'))
    bad = {**text, 'profiles': {'day': {'by_room': 'yes please'}}}
    with pytest.raises(ConfigError, match='by_room'):
        parse_cost_config(ConfigNode(bad, 'costs.yaml'))


def test_room_layer_on_another_grid_is_refused(floor, config):
    smap, rooms = floor
    small = SemanticMap.empty(dataclasses.replace(smap.geometry, width=10), smap.labels)
    with pytest.raises(PlanningError, match='grid'):
        SemanticPlanner(small, config, rooms=rooms)


def test_cli_plans_by_the_saved_rooms_and_lists_them(tmp_path, capsys, floor):
    from semantic_nav.cli import main as cli_main
    from semantic_nav.map_files import save_semantic_map
    from semantic_nav.rooms.files import save_room_layer

    smap, rooms = floor
    base = tmp_path / 'office'
    save_semantic_map(smap, base)
    save_room_layer(smap, rooms, base, png=False)
    assert cli_main(['plan', str(base), '--start', f'{START[0]},{START[1]}', '--goal',
                     'office_2', '--profile', 'night']) == 0
    assert 'goal office_2 -> room office_2' in capsys.readouterr().out
    png = tmp_path / 'rooms.png'
    assert cli_main(['rooms', str(base), '--png', str(png)]) == 0
    out = capsys.readouterr().out
    assert '4 rooms, 3 doors (saved with the map)' in out and 'kitchen_1' in out
    assert png.read_bytes()[:8] == b'\x89PNG\r\n\x1a\n'
    # segmented now: the example floor without its saved layer, labelled from its cells
    assert cli_main(['rooms', str(base), '--segment']) == 0
    out = capsys.readouterr().out
    assert 'segmented now, labelled from the cells' in out and ' cells ' in out
