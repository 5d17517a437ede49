"""Typed configuration: the checked YAML view, strict loading and config lookup."""

from __future__ import annotations

import os
import subprocess
import sys

import pytest

from semantic_perception.common.config import (
    CONFIG_DIR_ENV,
    ConfigError,
    ConfigNode,
    config_search_dirs,
    find_config,
    load_config_file,
    parse_yaml,
    source_tree_config_dir,
)


def node(text: str) -> ConfigNode:
    return ConfigNode(parse_yaml(text, 'test.yaml'), 'test.yaml').require_mapping()


def test_duplicate_keys_are_refused():
    with pytest.raises(ConfigError, match=r"test.yaml: invalid YAML at line 3.*duplicate key 'a'"):
        parse_yaml('a: 1\nb: 2\na: 3\n', 'test.yaml')


def test_syntax_error_names_file_and_position():
    with pytest.raises(ConfigError, match=r'bad.yaml: invalid YAML at line 2'):
        parse_yaml('a: [1, 2\nb: 3\n', 'bad.yaml')


def test_python_tags_are_not_executed():
    with pytest.raises(ConfigError, match='invalid YAML'):
        parse_yaml('a: !!python/object/apply:os.system ["true"]\n', 'evil.yaml')


@pytest.mark.parametrize('text, call, message', [
    ('x: 1.5', lambda n: n.get_int('x'), "x: expected an integer, got 1.5"),
    ('x: "a"', lambda n: n.get_float('x'), "x: expected a number, got string 'a'"),
    ('x: true', lambda n: n.get_float('x'), 'x: expected a number, got boolean True'),
    ('x: .nan', lambda n: n.get_float('x'), 'x: expected a finite number'),
    ('x: -1', lambda n: n.get_float('x', min=0.0), r'x: -1 is out of range \[0, inf\]'),
    ('x: 0', lambda n: n.get_float('x', min=0.0, min_inclusive=False), r'out of range \(0, inf\]'),
    ('x: 7', lambda n: n.get_int('x', max=5), r'x: 7 is out of range \[-inf, 5\]'),
    ('x: 1', lambda n: n.get_bool('x'), 'x: expected true or false, got integer 1'),
    ('x: c', lambda n: n.get_str('x', choices=['a', 'b']), "x: 'c' is not one of: a, b"),
    ('y: 1', lambda n: n.get_str('x'), 'x: required key is missing'),
    ('x: [a, a]', lambda n: n.get_str_list('x'), 'x: duplicate entries: a'),
    ('x: [1, 2]', lambda n: n.get_float_list('x', length=3), 'x: expected 3 numbers, got 2'),
    ('x: {a: 1}', lambda n: n.mapping('x').reject_unknown(['b']), r'x.a: unknown key'),
    ('x: [1, {a: 2}]', lambda n: n.child('x').elements()[1].get_str('a'), r'x\[1\].a'),
])
def test_accessors_report_key_and_problem(text, call, message):
    with pytest.raises(ConfigError, match=message) as info:
        call(node(text))
    assert str(info.value).startswith('test.yaml: ')


def test_accessors_return_plain_values_and_defaults():
    n = node('a: 2\nb: 0.5\nc: [1, 2.5]\nd: true\ne: null\n')
    assert n.get_int('a') == 2 and n.get_float('a') == 2.0 and isinstance(n.get_float('a'), float)
    assert n.get_float('b', max=1.0) == 0.5
    assert n.get_float_list('c') == [1.0, 2.5]
    assert n.get_bool('d') is True
    assert n.get_float('e', 3.0) == 3.0  # null means "use the default"
    assert n.get_str('missing', 'dflt') == 'dflt'


def test_load_config_file_errors(tmp_path):
    with pytest.raises(ConfigError, match='file not found'):
        load_config_file(tmp_path / 'nope.yaml')
    empty = tmp_path / 'empty.yaml'
    empty.write_text('')
    with pytest.raises(ConfigError, match='empty.yaml: file is empty'):
        load_config_file(empty)
    binary = tmp_path / 'bin.yaml'
    binary.write_bytes(b'a: \xff\xfe\n')
    with pytest.raises(ConfigError, match='bin.yaml: not UTF-8'):
        load_config_file(binary)
    listy = tmp_path / 'list.yaml'
    listy.write_text('- 1\n- 2\n')
    with pytest.raises(ConfigError, match='expected a mapping at top level, got list'):
        load_config_file(listy)


def test_find_config_prefers_env_dir(tmp_path, monkeypatch):
    (tmp_path / 'places.yaml').write_text('version: 1\n')
    monkeypatch.setenv(CONFIG_DIR_ENV, str(tmp_path))
    assert find_config('places.yaml') == tmp_path / 'places.yaml'
    assert config_search_dirs()[0] == tmp_path


def test_find_config_uses_source_tree(monkeypatch, repo_root):
    monkeypatch.delenv(CONFIG_DIR_ENV, raising=False)
    assert source_tree_config_dir() == repo_root / 'config'
    assert find_config('places.yaml') == repo_root / 'config' / 'places.yaml'


def test_find_config_missing_lists_searched_dirs(monkeypatch):
    with pytest.raises(FileNotFoundError, match='no-such.yaml.*searched'):
        find_config('no-such.yaml')


def test_find_config_from_an_ament_prefix(tmp_path, repo_root):
    """Outside a source tree, the file is found in share/<pkg>/config of an ament prefix."""
    prefix = tmp_path / 'install'
    (prefix / 'share' / 'ament_index' / 'resource_index' / 'packages').mkdir(parents=True)
    (prefix / 'share' / 'ament_index' / 'resource_index' / 'packages' / 'semantic_nav').touch()
    config = prefix / 'share' / 'semantic_nav' / 'config'
    config.mkdir(parents=True)
    (config / 'costs.yaml').write_text('x: 1\n')
    code = ('import semantic_perception.common.config as c\n'
            'c.source_tree_config_dir = lambda: None\n'
            "print(c.find_config('costs.yaml'))\n")
    env = dict(os.environ, AMENT_PREFIX_PATH=str(prefix))
    env.pop(CONFIG_DIR_ENV, None)
    out = subprocess.run([sys.executable, '-c', code], env=env, capture_output=True, text=True,
                         check=True).stdout.strip()
    assert out == str(config / 'costs.yaml')
