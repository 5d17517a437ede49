"""The room layer in map files: saved with the set, loaded back, checked."""

import numpy as np
import pytest
from test_rooms_planning import _observations, _segmentation

from semantic_nav.map_files import MapFileError, load_semantic_map, save_semantic_map
from semantic_nav.planning.examples import office_floor_map
from semantic_nav.rooms.files import load_room_layer, save_room_layer
from semantic_nav.rooms.layer import build_room_layer


@pytest.fixture(scope='module')
def floor():
    smap = office_floor_map()
    seg = _segmentation(smap)
    return smap, build_room_layer(smap, seg, _observations(smap, seg))


def test_round_trip(tmp_path, floor):
    smap, layer = floor
    save_semantic_map(smap, tmp_path / 'm')
    paths = save_room_layer(smap, layer, tmp_path / 'm')
    assert sorted(p.name for p in paths.values()) == ['m.rooms.npz', 'm.rooms.png',
                                                      'm.rooms.yaml']
    loaded_map = load_semantic_map(tmp_path / 'm')
    back = load_room_layer(tmp_path / 'm.semantic.yaml', loaded_map.geometry,
                           loaded_map.labels.names)
    assert np.array_equal(back.room_ids, layer.room_ids)
    assert [(r.id, r.name, r.label, r.kind, r.anchor_cell, r.doors) for r in back.rooms] == \
        [(r.id, r.name, r.label, r.kind, r.anchor_cell, r.doors) for r in layer.rooms]
    for a, b in zip(back.rooms, layer.rooms):
        assert a.confidence == pytest.approx(b.confidence, abs=1e-6)
        assert np.allclose(a.distribution, b.distribution, atol=1e-6)
        assert a.anchor == pytest.approx(b.anchor)
    for a, b in zip(back.doors, layer.doors):
        assert a.rooms == b.rooms and np.array_equal(a.cells, b.cells)
        assert a.endpoints[0] == pytest.approx(b.endpoints[0])
    # byte-identical on a second save of the same layer
    first = (tmp_path / 'm.rooms.yaml').read_bytes(), (tmp_path / 'm.rooms.npz').read_bytes()
    save_room_layer(smap, layer, tmp_path / 'm', png=False)
    assert first == ((tmp_path / 'm.rooms.yaml').read_bytes(),
                     (tmp_path / 'm.rooms.npz').read_bytes())


def test_a_set_without_rooms_has_none(tmp_path, floor):
    smap, _ = floor
    save_semantic_map(smap, tmp_path / 'm')
    assert load_room_layer(tmp_path / 'm') is None


def test_corrupt_or_mismatched_room_files_are_refused(tmp_path, floor):
    smap, layer = floor
    save_room_layer(smap, layer, tmp_path / 'm', png=False)
    npz = tmp_path / 'm.rooms.npz'
    data = bytearray(npz.read_bytes())
    data[-10] ^= 0xFF
    npz.write_bytes(bytes(data))
    with pytest.raises(MapFileError, match='SHA-256'):
        load_room_layer(tmp_path / 'm')
    save_room_layer(smap, layer, tmp_path / 'm', png=False)
    with pytest.raises(MapFileError, match='classes'):
        load_room_layer(tmp_path / 'm', class_names=('a', 'b'))
    small = smap.geometry.__class__(0.1, 0.0, 0.0, 10, 10)
    with pytest.raises(MapFileError, match='another grid'):
        load_room_layer(tmp_path / 'm', geometry=small)
    text = (tmp_path / 'm.rooms.yaml').read_text()
    (tmp_path / 'm.rooms.yaml').write_text(text.replace('label: office', 'label: garage', 1))
    with pytest.raises(MapFileError, match='garage'):
        load_room_layer(tmp_path / 'm')
    (tmp_path / 'm.rooms.yaml').write_text('format: something/else\nversion: 1\n')
    with pytest.raises(MapFileError, match='format'):
        load_room_layer(tmp_path / 'm')
