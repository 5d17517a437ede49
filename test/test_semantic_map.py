"""The SemanticMap snapshot, its files and its messages."""

from __future__ import annotations

import numpy as np
import pytest

from semantic_nav.map_files import (
    MapFileError,
    decode_pgm,
    encode_pgm,
    load_semantic_map,
    read_map_server,
    save_semantic_map,
    write_map_server,
)
from semantic_nav.semantic_map import (
    UNKNOWN,
    GridGeometry,
    MapLabels,
    OccupancyThresholds,
    SemanticMap,
    logit,
    sigmoid,
)

LABELS = MapLabels(('office', 'corridor', 'kitchen'), ('office', 'corridor', 'kitchen'),
                   np.array([[255, 127, 0], [178, 223, 138], [51, 160, 44]], np.uint8),
                   np.array([0.3, 0.4, 0.3]))


def small_map() -> SemanticMap:
    geometry = GridGeometry(0.5, -1.0, 2.0, width=4, height=3)
    occ = np.zeros((3, 4), np.float32)
    known = np.zeros((3, 4), bool)
    occ[0, :] = -2.0
    known[0, :] = True          # bottom row free
    occ[2, 3] = 3.5
    known[2, 3] = True          # one occupied cell
    layers = np.zeros((3, 3, 4), np.float32)
    layers[0, 0, 0] = 3.0       # strong office evidence
    layers[1, 0, 1] = 0.5       # weak corridor evidence: p = sigmoid(0.5 + logit(.4)) = 0.52
    layers[2, 0, 2] = 0.2       # kitchen: p = sigmoid(0.2 + logit(.3)) = 0.34 < 0.5
    return SemanticMap(geometry, LABELS, occ, known, layers, stamp_ns=42,
                       metadata={'source': 'test', 'counts': np.array([1, 2])})


def test_geometry_cells_and_world():
    g = GridGeometry(0.5, -1.0, 2.0, width=4, height=3)
    rows, cols = g.world_to_cell([-1.0, -0.01, 0.99], [2.0, 2.49, 3.49])
    np.testing.assert_array_equal(rows, [0, 0, 2])
    np.testing.assert_array_equal(cols, [0, 1, 3])
    x, y = g.cell_to_world(2, 3)
    assert (float(x), float(y)) == (0.75, 3.25)
    assert g.contains(np.array([0, 3]), np.array([3, 0])).tolist() == [True, False]
    with pytest.raises(ValueError):
        GridGeometry(0.0, 0, 0, 1, 1)


def test_layer_probability_and_label_map():
    smap = small_map()
    prob = smap.layer_probability()
    assert prob[0, 0, 0] == pytest.approx(sigmoid(3.0 + logit(0.3)))
    assert prob[1, 2, 2] == pytest.approx(0.4)  # untouched cell reads back as the prior
    labels = smap.label_map()
    assert labels[0, 0] == 0 and labels[0, 1] == 1
    assert labels[0, 2] == UNKNOWN  # kitchen only 0.34, corridor at its prior 0.4
    assert labels[1, 1] == UNKNOWN  # never observed
    assert smap.label_map(threshold=0.9)[0, 1] == UNKNOWN


def test_occupancy_state_and_image():
    smap = small_map()
    state = smap.occupancy_state()
    assert state[0].tolist() == [0, 0, 0, 0]
    assert state[2, 3] == 100 and state[1, 1] == -1
    img = smap.label_image()
    assert img[0, 0].tolist() == [255, 127, 0]
    assert img[0, 3].tolist() == [128, 128, 128]  # free, no label
    assert img[2, 3].tolist() == [0, 0, 0] and img[1, 1].tolist() == [255, 255, 255]


def test_impossible_classes_have_zero_probability():
    labels = MapLabels(('a', 'b'), ('a', 'b'), np.zeros((2, 3), np.uint8), np.array([1.0, 0.0]))
    smap = SemanticMap.empty(GridGeometry(1.0, 0, 0, 2, 2), labels)
    assert np.all(smap.layer_probability()[1] == 0)


def test_snapshot_is_read_only_and_validated():
    smap = small_map()
    with pytest.raises(ValueError):
        smap.layers[0, 0, 0] = 1.0
    with pytest.raises(ValueError, match='layers must be'):
        SemanticMap(smap.geometry, smap.labels, smap.occupancy, smap.occupancy_known,
                    smap.layers[:2])
    bad = smap.layers.copy()
    bad[0, 0, 0] = np.nan
    with pytest.raises(ValueError, match='NaN'):
        SemanticMap(smap.geometry, smap.labels, smap.occupancy, smap.occupancy_known, bad)


def test_pgm_round_trip_and_ascii():
    img = np.arange(12, dtype=np.uint8).reshape(3, 4)
    assert np.array_equal(decode_pgm(encode_pgm(img, 'c'), 'x'), img)
    ascii_pgm = b'P2\n# c\n2 1\n255\n7 200\n'
    assert decode_pgm(ascii_pgm, 'x').tolist() == [[7, 200]]
    with pytest.raises(MapFileError, match='truncated'):
        decode_pgm(encode_pgm(img)[:-3], 'x')


def test_map_server_round_trip(tmp_path):
    smap = small_map()
    yaml_path, image_path = write_map_server(tmp_path / 'floor.yaml', smap.occupancy_state(),
                                             smap.geometry)
    text = yaml_path.read_text()
    for key in ('image: floor.pgm', 'resolution: 0.5', 'origin: [-1.0, 2.0, 0.0]',
                'negate: 0', 'occupied_thresh: 0.65', 'free_thresh: 0.196', 'mode: trinary'):
        assert key in text
    # PGM rows run top (max y) to bottom: the occupied cell (row 2 of 3) is the first row
    assert decode_pgm(image_path.read_bytes(), 'x')[0, 3] == 0
    back = read_map_server(yaml_path)
    assert back.geometry.same_grid(smap.geometry)
    np.testing.assert_array_equal(back.state, smap.occupancy_state())


def test_map_server_reader_semantics(tmp_path):
    """Values 0..255 read as map_server does (negate, thresholds, scale vs trinary)."""
    (tmp_path / 'm.pgm').write_bytes(encode_pgm(np.array([[0, 100, 205, 254]], np.uint8)))
    (tmp_path / 'm.yaml').write_text('image: m.pgm\nresolution: 0.1\norigin: [0, 0, 0]\n'
                                     'negate: 0\noccupied_thresh: 0.65\nfree_thresh: 0.25\n')
    assert read_map_server(tmp_path / 'm.yaml').state.tolist() == [[100, -1, 0, 0]]
    (tmp_path / 'n.yaml').write_text('image: m.pgm\nresolution: 0.1\norigin: [0, 0, 0]\n'
                                     'negate: 1\noccupied_thresh: 0.65\nfree_thresh: 0.196\n')
    assert read_map_server(tmp_path / 'n.yaml').state.tolist() == [[0, -1, 100, 100]]
    (tmp_path / 'r.yaml').write_text('image: m.pgm\nresolution: 0.1\norigin: [0, 0, 0.5]\n')
    with pytest.raises(MapFileError, match='rotated'):
        read_map_server(tmp_path / 'r.yaml')
    (tmp_path / 'bad.yaml').write_text('image: m.pgm\nresolution: -1\norigin: [0, 0, 0]\n')
    with pytest.raises(MapFileError, match='resolution'):
        read_map_server(tmp_path / 'bad.yaml')


def test_semantic_map_round_trip_is_exact_and_deterministic(tmp_path):
    smap = small_map()
    saved = save_semantic_map(smap, tmp_path / 'a' / 'office')
    assert saved.header.name == 'office.semantic.yaml'
    back = load_semantic_map(saved.header)
    assert back.geometry == smap.geometry and back.labels == smap.labels
    for name in ('occupancy', 'occupancy_known', 'layers'):
        np.testing.assert_array_equal(getattr(back, name), getattr(smap, name))
    assert back.stamp_ns == 42 and back.metadata == {'source': 'test', 'counts': [1, 2]}
    np.testing.assert_array_equal(back.label_map(), smap.label_map())
    again = save_semantic_map(smap, tmp_path / 'b' / 'office')
    for first, second in zip(saved.__dict__.values(), again.__dict__.values()):
        assert first.read_bytes() == second.read_bytes(), first.name
    assert load_semantic_map(tmp_path / 'a' / 'office').stamp_ns == 42  # base name works


def test_occupancy_only_map_loads_without_classes(tmp_path):
    smap = small_map()
    yaml_path, _ = write_map_server(tmp_path / 'plain.yaml', smap.occupancy_state(),
                                    smap.geometry)
    plain = load_semantic_map(yaml_path)
    assert len(plain.labels) == 0
    np.testing.assert_array_equal(plain.occupancy_state(), smap.occupancy_state())
    assert np.all(plain.label_map() == UNKNOWN)


def test_corrupt_semantic_files_are_detected(tmp_path):
    saved = save_semantic_map(small_map(), tmp_path / 'm')
    payload = saved.arrays.read_bytes()
    saved.arrays.write_bytes(payload[:-10])
    with pytest.raises(MapFileError, match='SHA-256 does not match'):
        load_semantic_map(saved.header)
    saved.arrays.write_bytes(payload)
    header = saved.header.read_text()
    saved.header.write_text(header.replace('width: 4', 'width: 5'))
    with pytest.raises(MapFileError, match='do not match the header'):
        load_semantic_map(saved.header)
    saved.header.write_text(header.replace('version: 1', 'version: 9'))
    with pytest.raises(MapFileError, match='unsupported version 9'):
        load_semantic_map(saved.header)
    with pytest.raises(MapFileError, match='file not found'):
        load_semantic_map(tmp_path / 'nothing.semantic.yaml')


def test_label_map_matches_the_probability_definition():
    rng = np.random.default_rng(3)
    labels = MapLabels(tuple('abcd'), tuple('abcd'), np.zeros((4, 3), np.uint8),
                       np.array([0.1, 0.3, 0.0, 0.6]))
    layers = rng.normal(0.0, 2.0, (4, 30, 40)).astype(np.float32)
    layers[:, :5] = 0.0  # unobserved rows
    smap = SemanticMap(GridGeometry(0.1, 0, 0, 40, 30), labels, np.zeros((30, 40), np.float32),
                       np.ones((30, 40), bool), layers)
    prob = smap.layer_probability()
    for threshold in (0.3, 0.5, 0.8):
        expected = np.argmax(prob, axis=0)
        expected[(prob.max(axis=0) < threshold) | ~smap.semantic_observed()] = UNKNOWN
        np.testing.assert_array_equal(smap.label_map(threshold), expected)
    assert not np.any(smap.label_map(0.01) == 2)  # the impossible class never wins


def _random_map(rng, k=6, h=120, w=170):
    prior = np.array([0.1, 0.25, 0.0, 0.25, 0.2, 0.2])
    labels = MapLabels(tuple(f'c{i}' for i in range(k)), tuple(f'c{i}' for i in range(k)),
                       np.zeros((k, 3), np.uint8), prior)
    layers = rng.normal(0.0, 2.5, (k, h, w)).astype(np.float32)
    layers[rng.random((k, h, w)) < 0.3] = 0.0          # layers without evidence here
    layers[:, :7] = 0.0                                 # cells never observed
    layers[1, 10:20] = layers[3, 10:20]                 # equal priors: exact ties
    occupancy = rng.normal(0.0, 2.0, (h, w)).astype(np.float32)
    occupancy[0, :5] = logit(0.25)                      # exactly on a threshold
    return SemanticMap(GridGeometry(0.05, 0, 0, w, h), labels, occupancy,
                       rng.random((h, w)) < 0.8, layers,
                       thresholds=OccupancyThresholds(occupied=0.65, free=0.25))


def test_compiled_reductions_equal_their_numpy_definitions():
    """occupancy_state, layer_percent and label_map (map_kernels) against the numpy
    definitions they replace, on random maps with unobserved cells, an impossible class, ties
    and values on a threshold."""
    rng = np.random.default_rng(11)
    for _ in range(3):
        smap = _random_map(rng)
        p = sigmoid(smap.occupancy)
        state = np.full(p.shape, -1, np.int8)
        state[p <= 0.25] = 0
        state[p >= 0.65] = 100
        state[~smap.occupancy_known] = -1
        np.testing.assert_array_equal(smap.occupancy_state(), state)
        percent = np.rint(smap.layer_probability() * 100.0).astype(np.int8)
        percent[smap.layers == 0] = -1
        np.testing.assert_array_equal(smap.layer_percent(), percent)
        possible = np.flatnonzero(smap.labels.prior > 0)
        for threshold in (0.2, 0.5, 0.9):
            log_odds = smap.layers[possible] + logit(
                smap.labels.prior[possible]).astype(np.float32)[:, None, None]
            best = np.argmax(log_odds, axis=0)
            confident = np.take_along_axis(log_odds, best[None], axis=0)[0] >= logit(threshold)
            expected = possible[best].astype(np.int16)
            expected[~(confident & smap.semantic_observed())] = UNKNOWN
            np.testing.assert_array_equal(smap.label_map(threshold), expected)
    # ties go to the first class, as np.argmax
    tie = smap.label_map(0.01)[10:20]
    assert not np.any(tie == 3) and np.any(tie == 1)
