"""The prior table: file format and validation, the shipped table (reproducible, sensible)."""

from __future__ import annotations

import json

import numpy as np
import pytest

from object_boost.build import build_prior_table
from object_boost.classifier import imagenet_categories
from object_boost.config import load_object_boost_config
from object_boost.nyu import OccurrenceCounts
from object_boost.priors import (
    ClassMapping,
    PlaceSceneMap,
    PriorTableError,
    build_place_priors,
    format_prior_table,
    load_prior_table,
    parse_prior_table,
    save_prior_table,
    shipped_table_path,
    table_from_counts,
)
from semantic_perception.common.config import ConfigError
from semantic_perception.common.labels import load_label_set

W = ('n00000001', 'n00000002', 'n00000003')


def _table(statistic='presence'):
    counts = OccurrenceCounts('toy', ('chair', 'cup'), ('office', 'kitchen', 'cafe'),
                              np.array([[3, 1], [1, 4], [0, 0]]), np.array([4, 5, 0]),
                              np.array([8, 9, 2]), statistic, 1)
    mapping = {'chair': ClassMapping({'chair': (W[0],)}),
               'cup': ClassMapping({'cup': (W[1], W[2])})}
    return table_from_counts(counts, mapping, {'command': 'test'})


def test_round_trip_is_byte_identical(tmp_path):
    table = _table()
    path = save_prior_table(table, tmp_path / 'priors.json')
    loaded = load_prior_table(path)
    assert format_prior_table(loaded) == path.read_text(encoding='utf-8')
    assert loaded.scenes == ('office', 'kitchen', 'cafe')
    np.testing.assert_array_equal(loaded.values, [[3, 1], [1, 4], [0, 0]])
    assert loaded.mapping['cup'].members == {'cup': (W[1], W[2])}
    assert loaded.provenance == {'command': 'test'}


def _data(table=None):
    return json.loads(format_prior_table(table or _table()))


@pytest.mark.parametrize('edit, problem', [
    (lambda d: d.update(format='other'), 'not an object prior table'),
    (lambda d: d.update(version=7), 'unsupported version 7'),
    (lambda d: d.update(statistic='votes'), '"statistic" must be one of'),
    (lambda d: d.update(extra=1), 'unknown key'),
    (lambda d: d['scenes'][0].update(values=[3]), 'expected 2 values'),
    (lambda d: d['scenes'][0].update(values=[3, -1]), 'non-negative integer'),
    (lambda d: d['scenes'][0].update(values=[9, 1]), "class 'chair' present in 9 images"),
    (lambda d: d['scenes'][0].update(images=10), '10 labelled images but only 8'),
    (lambda d: d['scenes'][1].update(name='office'), "scene 'office' appears twice"),
    (lambda d: d['mapping'].update(sofa={'sofa': [W[0]]}), "'sofa' is not one of the classes"),
    (lambda d: d['mapping'].update(cup={'cup': ['mug']}), 'list of wnids'),
    (lambda d: d['mapping'].update(cup={'cup': [W[1], W[1]]}), 'duplicate wnids'),
])
def test_malformed_tables_are_refused_with_the_reason(edit, problem):
    data = _data()
    edit(data)
    with pytest.raises(PriorTableError, match=problem):
        parse_prior_table(data, 'bad.json')


def test_a_probability_table_must_sum_as_documented():
    data = _data()
    data['statistic'] = 'probability'
    data['scenes'][0]['values'] = [0.7, 0.3]
    data['scenes'][1]['values'] = [0.2, 0.8]
    data['scenes'][2]['values'] = [0.5, 0.5]
    table = parse_prior_table(data, 'ok.json')
    np.testing.assert_allclose(table.occurrence(['office']), [0.7, 0.3])
    # pooled by image count: (4 * [0.7, 0.3] + 5 * [0.2, 0.8]) / 9
    np.testing.assert_allclose(table.occurrence(['office', 'kitchen']),
                               (4 * np.array([0.7, 0.3]) + 5 * np.array([0.2, 0.8])) / 9)
    data['scenes'][1]['values'] = [0.2, 0.7]
    with pytest.raises(PriorTableError, match="scene 'kitchen': probabilities sum to 0.9"):
        parse_prior_table(data, 'bad.json')


def test_load_errors_name_the_file(tmp_path):
    with pytest.raises(PriorTableError, match='missing.json: file not found'):
        load_prior_table(tmp_path / 'missing.json')
    bad = tmp_path / 'bad.json'
    bad.write_text('{"format": ', encoding='utf-8')
    with pytest.raises(PriorTableError, match='bad.json: invalid JSON'):
        load_prior_table(bad)


def test_place_mapping_errors_name_the_config_key():
    table = _table()
    cats = W
    bad_scene = PlaceSceneMap('d', {'office': ('offfice',)}, 'cfg.yaml', 'places.d')
    with pytest.raises(ConfigError, match=r"cfg.yaml: places.d.office: unknown NYU scene "
                                          r"type 'offfice'"):
        build_place_priors(table, bad_scene, cats, 0.01)
    empty = PlaceSceneMap('d', {'cafe': ('cafe',)}, 'cfg.yaml', 'places.d')
    with pytest.raises(ConfigError, match='places.d.cafe: .*no labelled images'):
        build_place_priors(table, empty, cats, 0.01)
    # pooled with a scene that has images it is fine
    ok = PlaceSceneMap('d', {'cafe': ('cafe', 'kitchen')}, 'cfg.yaml', 'places.d')
    np.testing.assert_allclose(build_place_priors(table, ok, cats, 0.01).row('cafe'),
                               build_place_priors(table, PlaceSceneMap(
                                   'd', {'k': ('kitchen',)}), cats, 0.01).row('k'))
    with pytest.raises(PriorTableError, match='classifier does not have'):
        build_place_priors(table, ok, W[:2], 0.01)
    with pytest.raises(ValueError, match='default probability'):
        build_place_priors(table, ok, cats, 0.5)


# -- the shipped table ------------------------------------------------------------------------

def test_shipped_table_is_reproduced_byte_for_byte_from_the_shipped_data():
    built = format_prior_table(build_prior_table().table)
    assert built == shipped_table_path().read_text(encoding='utf-8')


@pytest.fixture(scope='module')
def shipped():
    return load_prior_table()


def _top_nyu(table, scene, n):
    s = table.scene_index(scene)
    skip = {'wall', 'floor', 'ceiling', 'otherprop', 'otherfurniture', 'otherstructure'}
    order = [table.classes[k] for k in np.argsort(-table.values[s], kind='stable')]
    return [c for c in order if c not in skip][:n]


def test_shipped_table_covers_the_test_split_with_provenance(shipped):
    assert shipped.level == 'nyu40' and shipped.statistic == 'presence'
    assert int(shipped.images.sum()) == 654
    assert int(shipped.all_images.sum()) == 1449
    assert shipped.provenance['command'].startswith('object-boost priors build')
    assert set(shipped.provenance['inputs']) >= {'labels', 'scene_table', 'scannet', 'wordnet',
                                                 'synsets', 'exceptions'}
    assert all(len(r['sha256']) == 64 for r in shipped.provenance['inputs'].values())


def test_top_objects_per_scene_are_sensible(shipped):
    assert _top_nyu(shipped, 'kitchen', 8)[:3] == ['cabinet', 'counter', 'sink']
    assert 'refridgerator' in _top_nyu(shipped, 'kitchen', 8)
    assert _top_nyu(shipped, 'bedroom', 3) == ['bed', 'picture', 'pillow']
    assert {'toilet', 'towel', 'sink', 'bathtub'} <= set(_top_nyu(shipped, 'bathroom', 8))
    assert _top_nyu(shipped, 'living_room', 1) == ['sofa']


def test_shipped_place_priors_favour_objects_of_the_place(shipped):
    cats = imagenet_categories()
    config = load_object_boost_config()
    priors = build_place_priors(shipped, config.place_scenes(load_label_set(domain='office')),
                                cats.names, 1e-4)
    kitchen = priors.row('kitchen')
    name = {d.split(',')[0]: i for i, d in enumerate(cats.descriptions)}
    for obj in ('refrigerator', 'washbasin', 'dishwasher', 'coffee mug', 'microwave'):
        assert kitchen[name[obj]] > 5 * 1e-4, obj
    for obj in ('motor scooter', 'tiger', 'goldfish', 'snowmobile'):
        assert kitchen[name[obj]] == pytest.approx(1e-4), obj
    assert kitchen[name['refrigerator']] > 10 * priors.row('office')[name['refrigerator']]
    assert priors.row('lobby')[name['studio couch']] > kitchen[name['studio couch']]
    np.testing.assert_allclose(priors.matrix.sum(axis=1), 1.0)
    np.testing.assert_allclose(priors.row('corridor'), 1e-3)  # neutral
