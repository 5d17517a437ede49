"""The shipped label sets and the validation of places YAML files."""

from __future__ import annotations

import numpy as np
import pytest

from semantic_perception.categories import shipped_categories
from semantic_perception.common.config import ConfigError
from semantic_perception.common.labels import list_domains, load_label_set

PAPER_CAMPUS = ['corridor', 'classroom', 'office', 'parking_lot', 'restaurant', 'food_court',
                'kitchen', 'kitchenette', 'lobby', 'supermarket', 'clothing_store',
                'botanical_garden', 'coffee_shop']


def test_campus_domain_is_the_papers_thirteen_classes():
    labels = load_label_set(domain='campus')
    assert list(labels.names) == PAPER_CAMPUS
    np.testing.assert_allclose(labels.prior, np.full(13, 1 / 13))
    # the paper's class names are Places205 categories one to one
    for cls in labels.classes:
        assert cls.categories['places205'] == (cls.name,)


def test_office_domain_is_the_default():
    labels = load_label_set()
    assert labels.domain == 'office'
    assert set(labels.names) == {'office', 'corridor', 'kitchen', 'conference_room', 'lobby'}
    assert labels['kitchen'].categories['places205'] == ('kitchen', 'kitchenette')
    assert set(list_domains()) >= {'office', 'campus'}


@pytest.mark.parametrize('vocabulary', ['places205', 'places365'])
def test_every_category_name_is_in_the_real_category_list(vocabulary):
    real = shipped_categories(vocabulary)
    for domain in list_domains():
        labels = load_label_set(domain=domain)
        for cls in labels.classes:
            for name in cls.categories.get(vocabulary, ()):
                assert name in real, f'{domain}.{cls.name}: {name}'


def test_real_category_indices_match_model_facts():
    p365 = shipped_categories('places365')
    assert len(p365) == 365
    for name, idx in [('classroom', 92), ('clothing_store', 96), ('corridor', 106),
                      ('food_court', 148), ('kitchen', 203), ('lecture_room', 210),
                      ('lobby', 217), ('office', 244), ('parking_garage/indoor', 255),
                      ('restaurant', 284), ('supermarket', 321)]:
        assert p365.index(name) == idx
    p205 = shipped_categories('places205')
    assert len(p205) == 205
    assert p205.index('kitchen') == 108 and p205.index('office') == 129


def test_colours_and_prior_arrays():
    labels = load_label_set(domain='office')
    assert labels.colours.shape == (5, 3) and labels.colours.dtype == np.uint8
    assert labels.prior.sum() == pytest.approx(1.0)
    with pytest.raises(ValueError):
        labels.prior[0] = 1.0  # read-only


BASE = '''version: 1
default_domain: d
domains:
  d:
    classes:
      office:
        colour: [255, 127, 0]
        categories: {places205: [office]}
      corridor:
        colour: [178, 223, 138]
        prior: 2
        categories: {places205: [corridor]}
'''


def test_prior_weights_are_normalised(tmp_path):
    path = tmp_path / 'p.yaml'
    path.write_text(BASE)
    np.testing.assert_allclose(load_label_set(path).prior, [1 / 3, 2 / 3])


@pytest.mark.parametrize('old, new, key, problem', [
    ('colour: [255, 127, 0]', 'colour: [202, 178, 2014]', 'domains.d.classes.office.colour',
     'expected [R, G, B] with integers 0-255'),
    ('prior: 2', 'prior: -1', 'domains.d.classes.corridor.prior', 'out of range'),
    ('places205: [office]', 'places205: [offfice]',
     'domains.d.classes.office.categories.places205', "'offfice' is not a places205 category"),
    ('      office:\n', '      Office:\n', 'domains.d.classes.Office', 'must match'),
    ('      office:\n', '      unknown:\n', 'domains.d.classes.unknown', 'reserved'),
    ('default_domain: d', 'default_domain: x', 'default_domain', "domain 'x' is not defined"),
    ('version: 1', 'version: 2', 'version', 'unsupported version 2'),
    ('categories: {places205: [corridor]}', 'categories: {places205: [office]}',
     'domains.d.classes.corridor.categories.places205', 'claimed by both'),
    ('prior: 2', 'priour: 2', 'domains.d.classes.corridor.priour', 'unknown key'),
    ('categories: {places205: [corridor]}', 'display_name: c',
     'domains.d.classes.corridor', 'neither network categories nor a forest'),
    ('      corridor:\n', '      office:\n', '', "duplicate key 'office'"),
])
def test_bad_places_file_names_file_key_and_problem(tmp_path, old, new, key, problem):
    assert old in BASE
    path = tmp_path / 'bad.yaml'
    path.write_text(BASE.replace(old, new, 1))
    with pytest.raises(ConfigError) as info:
        load_label_set(path)
    message = str(info.value)
    assert message.startswith(str(path)), message
    assert key in message and problem in message, message


def test_all_classes_impossible_is_an_error(tmp_path):
    path = tmp_path / 'zero.yaml'
    path.write_text(BASE.replace('prior: 2', 'prior: 0').replace(
        'colour: [255, 127, 0]', 'colour: [255, 127, 0]\n        prior: 0'))
    with pytest.raises(ConfigError, match='at least one must be possible'):
        load_label_set(path)


def test_forest_class_and_unknown_vocabulary(tmp_path):
    text = BASE + '''      door:
        colour: [10, 20, 30]
        forest: door
        categories: {my_net: [whatever]}
'''
    path = tmp_path / 'f.yaml'
    path.write_text(text)
    labels = load_label_set(path)
    assert labels['door'].forest == 'door'
    assert labels.category_map('places205') == {'office': ('office',), 'corridor': ('corridor',)}
