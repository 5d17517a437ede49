"""Category file parsing (Places205 / Places365 / synset / plain layouts)."""

from __future__ import annotations

import pytest

from semantic_perception.categories import (
    CategoryFileError,
    load_category_file,
    parse_category_text,
)


def test_places205_layout_with_crlf(tmp_path):
    path = tmp_path / 'categoryIndex_places205.csv'
    path.write_bytes(b'/a/abbey 0\r\n/k/kitchen 2\r\n/a/airport_terminal 1\r\n')
    cats = load_category_file(path)
    assert cats.names == ('abbey', 'airport_terminal', 'kitchen')
    assert cats.index('kitchen') == 2


def test_three_level_places365_names_keep_their_suffix():
    cats = parse_category_text('/a/apartment_building/outdoor 0\n/p/parking_garage/indoor 1\n')
    assert cats.names == ('apartment_building/outdoor', 'parking_garage/indoor')


def test_synset_and_plain_layouts():
    syn = parse_category_text('n01440764 tench, Tinca tinca\nn01443537 goldfish\n')
    assert syn.names == ('n01440764', 'n01443537')
    assert syn.descriptions[0] == 'tench, Tinca tinca'
    plain = parse_category_text('# comment\nkitchen\n\noffice\n')
    assert plain.names == ('kitchen', 'office')


@pytest.mark.parametrize('text, problem', [
    ('', 'no categories'),
    ('/a/abbey 0\n/b/bar 2\n', 'indices must be 0..1'),
    ('/a/abbey 0\n/a/abbey 1\n', "'abbey' appears twice"),
    ('/a/abbey 0\nfoo bar baz\n', 'line 2: expected "/x/name index"'),
    ('kitchen\ntwo words\n', 'line 2: expected one name per line'),
])
def test_bad_category_files(text, problem):
    with pytest.raises(CategoryFileError, match=problem):
        parse_category_text(text, 'cats.txt')


def test_unreadable_file(tmp_path):
    with pytest.raises(CategoryFileError, match='cannot read'):
        load_category_file(tmp_path / 'missing.txt')
    bad = tmp_path / 'latin1.txt'
    bad.write_bytes(b'caf\xe9\n')
    with pytest.raises(CategoryFileError, match='not UTF-8'):
        load_category_file(bad)
