"""NYU names -> ImageNet classes: the WordNet walk, the ScanNet synset choice, the exceptions."""

from __future__ import annotations

import pytest

from object_boost.build import BuildInputs, build_prior_table
from object_boost.classifier import imagenet_categories
from object_boost.wordnet import (
    MappingError,
    WordNetHierarchy,
    load_exceptions,
    map_names,
    read_is_a,
    read_scannet_synsets,
)
from semantic_perception.common.config import ConfigError

TOY = WordNetHierarchy({'n00000001': ['n00000002', 'n00000003'],
                        'n00000002': ['n00000004'], 'n00000003': ['n00000004', 'n00000005']})


def test_descendants_follow_the_dag_and_filter():
    assert TOY.descendants('n00000001') == {f'n0000000{i}' for i in range(1, 6)}
    assert TOY.descendants('n00000003', within={'n00000004', 'n00000009'}) == {'n00000004'}
    assert 'n00000005' in TOY and 'n00000009' not in TOY


def test_is_a_file_errors(tmp_path):
    bad = tmp_path / 'is_a.txt'
    bad.write_text('n00000001 n00000002\nn00000001\n', encoding='ascii')
    with pytest.raises(MappingError, match='line 2'):
        read_is_a(bad)


def test_scannet_synset_choice(tmp_path):
    header = 'id\traw_category\tcategory\tcount\tnyuClass\twnsynsetid\twnsynsetkey'
    rows = [
        # the row whose cleaned category is the NYU name wins even with a smaller count
        '1\tchairs\tchair\t10\tchair\tn03001627\tchair.n.01',
        '2\trecliner\trecliner\t99\tchair\tn03238762\tdress_rack.n.01',
        # no such row: the largest summed count wins
        '3\tmini fridge\tmini fridge\t5\trefridgerator\tn03273913\telectric_refrigerator.n.01',
        '4\tfridge\tfridge\t3\trefridgerator\tn04070727\trefrigerator.n.01',
        '5\tfridge2\tfridge2\t3\trefridgerator\tn04070727\trefrigerator.n.01',
        '6\tthing\tthing\t4\tthing\t\t',
    ]
    path = tmp_path / 'scannet.tsv'
    path.write_text('\r\n'.join([header, *rows]) + '\r\n', encoding='utf-8')
    synsets = read_scannet_synsets(path)
    assert synsets['chair'].wnid == 'n03001627'
    assert synsets['refridgerator'].wnid == 'n04070727' and synsets['refridgerator'].count == 6
    assert 'thing' not in synsets


def _exceptions(tmp_path, body):
    path = tmp_path / 'exceptions.yaml'
    path.write_text('version: 1\nexceptions:\n' + body, encoding='utf-8')
    return path


@pytest.fixture(scope='module')
def wordnet():
    inputs = BuildInputs()
    return read_is_a(inputs.wordnet), read_scannet_synsets(inputs.scannet)


@pytest.mark.parametrize('body, problem', [
    ('  sinc:\n    add: [n04553703]\n    reason: a typo of sink must fail\n',
     "'sinc' is not an NYU object name"),
    ('  sink:\n    add: [n04553703]\n', 'reason: required key is missing'),
    ('  sink:\n    add: [n04553703]\n    reason: short\n', 'needs a reason'),
    ('  sink:\n    add: [n99999999]\n    reason: not an ImageNet class at all\n',
     'not one of the ImageNet classes'),
    ('  sink:\n    synset: n99999999\n    reason: not in the WordNet hierarchy\n',
     'not in the WordNet hierarchy'),
    ('  sink:\n    reason: an entry that changes nothing\n', 'must set synset, add or remove'),
    ('  sink:\n    add: [n04553703]\n    colour: red\n    reason: unknown key here\n',
     'unknown key'),
])
def test_bad_exceptions_are_refused(tmp_path, wordnet, body, problem):
    hierarchy, _ = wordnet
    with pytest.raises(ConfigError, match=problem):
        load_exceptions(_exceptions(tmp_path, body), {'sink', 'chair'},
                        imagenet_categories().names, hierarchy)


def test_stale_and_redundant_exceptions_fail_the_mapping(tmp_path, wordnet):
    hierarchy, scannet = wordnet
    names = imagenet_categories().names
    stale = load_exceptions(_exceptions(
        tmp_path, '  sink:\n    remove: [n04553703]\n    reason: WordNet never mapped this\n'),
        {'sink'}, names, hierarchy)
    with pytest.raises(MappingError, match='stale exception'):
        map_names(['sink'], scannet, hierarchy, names, stale)
    redundant = load_exceptions(_exceptions(
        tmp_path, '  chair:\n    add: [n03376595]\n    reason: folding chair is already there\n'),
        {'chair'}, names, hierarchy)
    with pytest.raises(MappingError, match='already maps it to'):
        map_names(['chair'], scannet, hierarchy, names, redundant)


@pytest.fixture(scope='module')
def shipped_names():
    return build_prior_table().names


def _classes(mapping):
    cats = imagenet_categories()
    return {cats.descriptions[cats.index(w)].split(',')[0] for w in mapping.imagenet}


def test_shipped_mapping_follows_wordnet(shipped_names):
    assert _classes(shipped_names['chair']) == {'barber chair', 'folding chair', 'rocking chair',
                                                'throne'}
    assert _classes(shipped_names['refridgerator']) == {'refrigerator'}
    assert shipped_names['refridgerator'].synset_source == 'scannet'
    assert not shipped_names['wall'].imagenet and not shipped_names['counter'].imagenet


def test_shipped_exceptions_fix_what_wordnet_gets_wrong(shipped_names):
    assert _classes(shipped_names['sink']) == {'washbasin'}
    assert _classes(shipped_names['toilet']) == {'toilet seat'}
    assert 'car mirror' not in _classes(shipped_names['mirror'])
    assert _classes(shipped_names['person']) == {'groom', 'ballplayer'}
    assert shipped_names['pot'].synset_source == 'exception'
    assert 'sleeping bag' not in _classes(shipped_names['pot'])
    container = _classes(shipped_names['container'])
    assert 'bucket' in container and not container & {'ambulance', 'sports car', 'tank'}
    clothes = _classes(shipped_names['clothes'])
    assert {'jersey', 'sweatshirt', 'jean'} <= clothes and 'bulletproof vest' not in clothes
    every = set().union(*(m.imagenet for m in shipped_names.values()))
    assert len(every) > 300  # a third of ImageNet has an NYU counterpart
