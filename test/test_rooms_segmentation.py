"""Room segmentation (semantic_nav.rooms): quality on generated floors, doors, kinds, stable
ids, degenerate input, configuration."""

from __future__ import annotations

import numpy as np
import pytest

from semantic_nav.rooms import RoomConfig, load_room_config, segment_rooms
from semantic_nav.rooms.floors import random_floor
from semantic_nav.rooms.seg_kernels import flood
from semantic_perception.common.config import ConfigError

RES = 0.05


def recall_precision(gt: np.ndarray, seg: np.ndarray) -> tuple[float, float]:
    """Mean per-room recall and per-segment precision (Bormann et al.'s metric), in [0, 1]."""
    n_gt, n_seg = int(gt.max()) + 1, int(seg.max()) + 1
    joint = np.bincount(gt.ravel().astype(np.int64) * n_seg + seg.ravel(),
                        minlength=n_gt * n_seg).reshape(n_gt, n_seg)
    inter = joint[1:, 1:]
    g, s = joint[1:, :].sum(1), joint[:, 1:].sum(0)
    return (float((inter.max(1)[g > 0] / g[g > 0]).mean()),
            float((inter.max(0)[s > 0] / s[s > 0]).mean()))


def two_rooms(door_width: float = 0.9, gap: float = 0.15) -> np.ndarray:
    """Two 4 m x 4 m rooms side by side, a wall between them with one door."""
    free = np.zeros((90, 180), bool)
    free[5:85, 5:85] = True
    free[5:85, 85 + int(gap / RES):175] = True
    d0 = 45 - int(door_width / RES) // 2
    free[d0:d0 + int(door_width / RES), 85:85 + int(gap / RES)] = True
    return free


@pytest.mark.parametrize('seed', range(6))
def test_generated_floors_match_ground_truth(seed):
    floor = random_floor(seed)
    seg = segment_rooms(floor.free, floor.resolution)
    recall, precision = recall_precision(floor.rooms, seg.labels)
    assert recall >= 0.96 and precision >= 0.95, (recall, precision)
    assert len(seg.rooms) == len(floor.kinds)


@pytest.mark.parametrize('seed', range(3))
def test_furnished_floors_stay_close(seed):
    floor = random_floor(seed, furniture=True)
    seg = segment_rooms(floor.free, floor.resolution)
    recall, precision = recall_precision(floor.rooms, seg.labels)
    assert recall >= 0.9 and precision >= 0.9, (recall, precision)


@pytest.mark.parametrize('seed', range(3))
def test_dotted_walls_of_a_laser_map(seed):
    """Walls seen by a laser are one cell thick and dotted: the gaps neither join rooms nor
    cut corridors into pieces."""
    import cv2

    floor = random_floor(seed)
    rng = np.random.default_rng(seed)
    grown = cv2.dilate(floor.free.astype(np.uint8), np.ones((3, 3), np.uint8)).astype(bool)
    inside = cv2.dilate(floor.free.astype(np.uint8), np.ones((9, 9), np.uint8)).astype(bool)
    free = grown & inside                        # walls thinned from 3 cells to 1
    rows, cols = np.nonzero(inside & ~free)
    pick = rng.random(len(rows)) < 0.2
    free[rows[pick], cols[pick]] = True          # and a fifth of their cells missing
    seg = segment_rooms(free, floor.resolution)
    recall, precision = recall_precision(floor.rooms, seg.labels * (floor.rooms > 0))
    assert recall >= 0.96 and precision >= 0.95, (recall, precision)
    assert len(seg.rooms) == len(floor.kinds)


@pytest.mark.parametrize('seed', [7, 11])
def test_demo_floor_rooms(seed):
    """The demo world's floor plan (semantic_nav.demo_world): every office, the kitchenette
    and the conference room is one room of its own; the corridor ring is one corridor."""
    from semantic_nav.demo_world.floor_plan import office_floor

    plan = office_floor(seed)
    free = ~plan.occupied
    g = plan.geometry
    ys = (np.arange(free.shape[0]) + 0.5) * g.resolution + g.origin_y
    xs = (np.arange(free.shape[1]) + 0.5) * g.resolution + g.origin_x
    y, x = np.meshgrid(ys, xs, indexing='ij')
    seg = segment_rooms(free, g.resolution)
    for room in plan.rooms:
        if room.label == 'lobby':
            continue
        cells = free & (x > room.x0) & (x < room.x1) & (y > room.y0) & (y < room.y1)
        if room.label == 'corridor':       # the ring: its rectangle minus the inner block
            cells &= ~((x > room.x0 + 2) & (x < room.x1 - 2) & (y > room.y0 + 2)
                       & (y < room.y1 - 2))
        ids, counts = np.unique(seg.labels[cells], return_counts=True)
        main = int(ids[np.argmax(counts)])
        assert counts.max() >= 0.9 * cells.sum(), room.name
        inside = (seg.labels == main) & cells
        assert inside.sum() >= 0.9 * (seg.labels == main).sum(), room.name
        if room.label == 'corridor':
            assert seg.room(main).kind == 'corridor'


def test_two_rooms_are_split_at_the_door():
    seg = segment_rooms(two_rooms(), RES)
    assert [r.id for r in seg.rooms] == [1, 2]
    assert all(r.kind == 'room' for r in seg.rooms)
    assert seg.rooms[0].area_m2 == pytest.approx(16.0, rel=0.08)
    assert len(seg.doors) == 1
    door = seg.doors[0]
    assert door.rooms == (1, 2)
    assert door.width_m == pytest.approx(0.9, abs=0.15)
    # the cut lies in the doorway (columns 85..87), across it (rows 36..53)
    assert np.all((door.cells[:, 1] >= 83) & (door.cells[:, 1] <= 89))
    assert np.all((door.cells[:, 0] >= 35) & (door.cells[:, 0] <= 55))
    assert labels_touching(seg.labels, door) == {1, 2}
    assert door.endpoints.shape == (2, 2) and door.cells.dtype == np.int32


def test_a_gap_in_a_wall_is_not_a_door():
    free = two_rooms()
    free[15, 85:88] = True                      # a one-cell hole through the wall
    seg = segment_rooms(free, RES)
    assert len(seg.rooms) == 2
    assert len(seg.doors) == 1 and seg.doors[0].width_m == pytest.approx(0.9, abs=0.15)
    everything = segment_rooms(free, RES, RoomConfig(min_door_width=0.0))
    assert len(everything.doors) == 2           # the contact through the hole, unfiltered


def labels_touching(labels, door):
    return set(np.unique(labels[door.cells[:, 0], door.cells[:, 1]]).tolist())


def test_a_wide_opening_is_not_a_door():
    seg = segment_rooms(two_rooms(door_width=2.5), RES)
    assert len(seg.rooms) == 1 and seg.doors == ()


def test_an_opening_in_a_straight_wall_is_closed_along_the_wall():
    # a 4 m x 4 m room whose south wall (one row of cells) has a 1.8 m gap onto a 2 m wide
    # corridor: wider than any door, but the wall's two ends lie in line
    free = np.zeros((160, 300), bool)
    free[5:45, 5:295] = True                   # corridor, rows 5..44
    free[46:126, 100:180] = True               # room above it; wall at row 45
    free[45, 122:158] = True                   # the opening, 36 cells = 1.8 m
    seg = segment_rooms(free, RES)
    assert len(seg.rooms) == 2
    door = seg.doors[0]
    assert door.width_m == pytest.approx(1.8, abs=0.15)
    assert np.all(np.abs(door.cells[:, 0] - 45) <= 1)   # the cut runs along the wall line
    off = segment_rooms(free, RES, RoomConfig(max_opening_width=0.0))
    assert len(off.rooms) == 1                 # without the closing rule: one room


def test_a_corridor_is_split_off_a_hall_it_opens_onto():
    free = np.zeros((240, 500), bool)
    free[5:235, 5:205] = True                  # hall: 10 m x 11.5 m
    free[100:140, 205:495] = True              # corridor: 2 m x 14.5 m, no door
    seg = segment_rooms(free, RES)
    kinds = sorted(r.kind for r in seg.rooms)
    assert kinds == ['corridor', 'hall']
    hall = next(r for r in seg.rooms if r.kind == 'hall')
    assert hall.area_m2 == pytest.approx(115.0, rel=0.05)
    off = segment_rooms(free, RES, RoomConfig(hall_split_width=0.0))
    assert len(off.rooms) == 1


def test_corridor_is_kept_whole_and_called_a_corridor():
    floor = random_floor(1)
    seg = segment_rooms(floor.free, floor.resolution)
    corridor_id = next(k for k, v in floor.kinds.items() if v == 'corridor')
    cells = floor.rooms == corridor_id
    ids, counts = np.unique(seg.labels[cells], return_counts=True)
    main = ids[np.argmax(counts)]
    assert counts.max() / cells.sum() >= 0.97      # one segment holds the corridor
    assert seg.room(int(main)).kind == 'corridor'


def test_hall_kind():
    free = np.zeros((260, 260), bool)
    free[5:255, 5:255] = True                    # 12.5 m x 12.5 m, no door: one hall
    seg = segment_rooms(free, RES)
    assert len(seg.rooms) == 1 and seg.rooms[0].kind == 'hall'


def test_ids_persist_when_a_far_part_of_the_map_changes():
    floor = random_floor(2)
    first = segment_rooms(floor.free, floor.resolution)
    changed = floor.free.copy()
    w = changed.shape[1]
    # the east end changes: a room there gets furniture and its door is walled up
    east = floor.rooms[:, int(w * 0.85):]
    far_room = np.bincount(east[east > 0]).argmax()
    rows, cols = np.nonzero(floor.rooms == far_room)
    changed[rows.min() + 10:rows.min() + 30, cols.min() + 10:cols.max() - 10] = False
    second = segment_rooms(changed, floor.resolution, previous=first)
    west = np.zeros(changed.shape, bool)
    west[:, :int(w * 0.5)] = True
    west &= first.labels > 0
    assert np.array_equal(first.labels[west], second.labels[west])
    assert second.next_id >= first.next_id


@pytest.mark.parametrize('seed', range(3))
def test_ids_persist_while_the_floor_is_explored(seed):
    """The map grows from west to east: a room keeps its id once it has been fully seen, and
    the corridor (seen in part from the start) keeps its id all along."""
    floor = random_floor(seed)
    w = floor.free.shape[1]
    corridor = next(k for k, v in floor.kinds.items() if v == 'corridor')
    seen: dict[int, int] = {}
    corridor_ids = []
    previous = None
    for frac in (0.3, 0.45, 0.6, 0.75, 0.9, 1.0):
        free = floor.free.copy()
        free[:, int(w * frac):] = False
        seg = segment_rooms(free, floor.resolution, previous=previous)
        for g in np.unique(floor.rooms[:, :int(w * frac)]):
            cells = floor.rooms == g
            if g == 0 or cells[:, int(w * frac):].any():
                continue                                  # not seen in full yet
            rid = int(np.bincount(seg.labels[cells]).argmax())
            assert seen.setdefault(int(g), rid) == rid, (frac, g)
        cells = (floor.rooms == corridor) & free
        corridor_ids.append(int(np.bincount(seg.labels[cells]).argmax()))
        previous = seg
    assert len(seen) == len(floor.kinds)                 # at the end all are seen
    assert len(set(corridor_ids)) == 1
    assert len(set(seen.values())) == len(seen)           # no id given to two rooms


def test_ids_persist_when_the_grid_grows():
    floor = random_floor(3)
    first = segment_rooms(floor.free, floor.resolution)
    grown = np.pad(floor.free, ((7, 3), (11, 40)))
    second = segment_rooms(grown, floor.resolution, previous=first, offset=(7, 11))
    assert np.array_equal(second.labels[7:-3, 11:-40], first.labels)


def test_a_previous_result_at_another_resolution_only_keeps_ids_unused():
    first = segment_rooms(two_rooms(), RES)
    coarse = two_rooms()[::2, ::2]
    second = segment_rooms(coarse, 2 * RES, previous=first)
    assert sorted(r.id for r in second.rooms) == [3, 4]


def test_a_new_room_gets_a_fresh_id():
    first = segment_rooms(two_rooms(), RES)
    free = two_rooms()
    free[40:50, 175:180] = True                # a door at the east wall into a new room
    free = np.pad(free, ((0, 0), (0, 90)))
    free[5:85, 180:265] = True
    second = segment_rooms(free, RES, previous=first)
    assert sorted(r.id for r in second.rooms) == [1, 2, 3]
    assert np.array_equal(second.labels[:, :170][first.labels[:, :170] > 0],
                          first.labels[:, :170][first.labels[:, :170] > 0])


@pytest.mark.parametrize('free, n_rooms', [
    (np.zeros((0, 0), bool), 0),                # empty grid
    (np.ones((1, 1), bool), 0),                 # one cell: smaller than a room
    (np.zeros((300, 400), bool), 0),            # all unknown
    (np.ones((400, 400), bool), 1),             # open hall / outdoors: one room
])
def test_degenerate_maps(free, n_rooms):
    seg = segment_rooms(free, RES)
    assert len(seg.rooms) == n_rooms
    assert seg.labels.shape == free.shape
    assert (seg.labels > 0).sum() == (free.sum() if n_rooms else 0)


def test_big_maps_are_segmented_on_coarser_cells():
    floor = random_floor(3)
    fine = segment_rooms(floor.free, floor.resolution)
    coarse = segment_rooms(floor.free, floor.resolution,
                           RoomConfig(max_work_cells=floor.free.size // 3))   # 2x coarser
    assert len(coarse.rooms) == len(fine.rooms)
    recall, precision = recall_precision(floor.rooms, coarse.labels)
    assert recall >= 0.96 and precision >= 0.95
    assert np.array_equal(coarse.labels > 0, fine.labels > 0)   # every free cell is kept


def test_a_huge_mostly_unknown_grid_costs_only_its_free_part():
    floor = random_floor(0)
    grid = np.zeros((4000, 4000), bool)          # 16 M cells, the floor in one corner
    h, w = floor.free.shape
    grid[3000:3000 + h, 100:100 + w] = floor.free
    seg = segment_rooms(grid, floor.resolution)
    alone = segment_rooms(floor.free, floor.resolution)
    assert np.array_equal(seg.labels[3000:3000 + h, 100:100 + w], alone.labels)
    assert [d.cells.tolist() for d in seg.doors] == \
        [(d.cells + [3000, 100]).tolist() for d in alone.doors]


def test_random_maps_keep_the_invariants():
    """Seeded random maps of every shape (noise, rectangles, grids of walls, single rows and
    columns) at several resolutions: no error, labels only on free cells, ids unique and
    matching the rooms, doors between existing rooms, and the same map again with itself as
    ``previous`` gives the same labels."""
    rng = np.random.default_rng(1)
    for i in range(40):
        h, w = (int(v) for v in rng.integers(1, 200, 2))
        kind = i % 5
        if kind == 0:
            free = rng.random((h, w)) < rng.random()
        elif kind == 1:
            free = np.zeros((h, w), bool)
            for _ in range(int(rng.integers(1, 20))):
                r, c = int(rng.integers(0, h)), int(rng.integers(0, w))
                free[r:r + int(rng.integers(1, 100)), c:c + int(rng.integers(1, 100))] = True
        elif kind == 2:
            free = rng.random((h, w)) > 0.05
        elif kind == 3:
            free = np.ones((1, w), bool) if i % 2 else np.ones((h, 1), bool)
        else:
            free = np.ones((h, w), bool)
            free[::7, :] = False
            free[:, ::9] = False
        resolution = float(rng.choice([0.01, 0.05, 0.1, 0.5]))
        seg = segment_rooms(free, resolution)
        assert seg.labels.shape == free.shape and not (seg.labels[~free] > 0).any()
        ids = [r.id for r in seg.rooms]
        assert len(set(ids)) == len(ids)
        assert set(np.unique(seg.labels[seg.labels > 0]).tolist()) == set(ids)
        assert all(a < b and a in ids and b in ids for a, b in (d.rooms for d in seg.doors))
        again = segment_rooms(free, resolution, previous=seg)
        assert np.array_equal(again.labels, seg.labels)


def test_refuses_bad_input():
    with pytest.raises(ValueError, match='max_cells'):
        segment_rooms(np.zeros((100, 101), bool), RES, RoomConfig(max_cells=10_000))
    with pytest.raises(ValueError, match='2-D'):
        segment_rooms(np.zeros(10, bool), RES)
    for bad in (0.0, -1.0, float('nan'), float('inf')):
        with pytest.raises(ValueError, match='resolution'):
            segment_rooms(np.ones((5, 5), bool), bad)


def test_flood_takes_the_widest_path():
    # one row of cells: the border falls on the lowest cell, which goes to the seed that
    # reached its neighbour first (the right one, at level 5, before the left at level 2)
    level = np.array([[9, 8, 7, 2, 1, 5, 6]], np.int32)
    seeds = np.array([[1, 0, 0, 0, 0, 0, 2]], np.int32)
    assert flood(level, seeds).tolist() == [[1, 1, 1, 1, 2, 2, 2]]
    walls = np.array([[3, -1, 3]], np.int32)
    assert flood(walls, np.array([[1, 0, 0]], np.int32)).tolist() == [[1, 0, 0]]


def test_shipped_config_and_errors(tmp_path):
    assert load_room_config() == RoomConfig()
    bad = tmp_path / 'rooms.yaml'
    bad.write_text('version: 1\nsegmentation:\n  max_door_width: -1\n')
    with pytest.raises(ConfigError, match='segmentation.max_door_width'):
        load_room_config(bad)
    bad.write_text('version: 1\nsegmentation:\n  max_door_widht: 1.0\n')
    with pytest.raises(ConfigError, match='max_door_widht'):
        load_room_config(bad)
