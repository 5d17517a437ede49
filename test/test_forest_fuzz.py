"""Malformed classifier and feature files: always a ForestError naming the file, never another
exception, never code execution; a directory scan skips the bad file and loads the rest.

The fuzz is derandomized (the same mutations every run, as test_node_fuzz.py).
"""

from __future__ import annotations

import io
import os
import zipfile
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from semantic_perception.forests import (
    ForestDirectory,
    ForestError,
    ForestParams,
    OneVsAllForest,
    forest_to_bytes,
    load_features,
    load_forest,
    save_features,
    save_forest,
    train_forest,
)

DIM = 16
MEMBERS = ('format', 'version', 'name', 'feature_dim', 'metadata', 'left', 'right', 'feature',
           'threshold', 'value', 'roots')


@pytest.fixture(scope='module')
def forest() -> OneVsAllForest:
    rng = np.random.default_rng(0)
    pos = rng.normal(1.0, 1.0, (30, DIM))
    neg = rng.normal(0.0, 1.0, (60, DIM))
    return train_forest('elevator', pos, neg, ForestParams(n_trees=4, seed=1))


def _arrays(forest) -> dict[str, np.ndarray]:
    with np.load(io.BytesIO(forest_to_bytes(forest))) as npz:
        return {k: npz[k] for k in npz.files}


def _npz(arrays: dict, compressed: bool = False) -> bytes:
    buffer = io.BytesIO()
    (np.savez_compressed if compressed else np.savez)(buffer, **arrays)
    return buffer.getvalue()


def _members(raw: bytes) -> dict[str, bytes]:
    with zipfile.ZipFile(io.BytesIO(raw)) as archive:
        return {info.filename: archive.read(info) for info in archive.infolist()}


def _zip(members: dict[str, bytes]) -> bytes:
    buffer = io.BytesIO()
    with zipfile.ZipFile(buffer, 'w') as archive:
        for name, data in members.items():
            archive.writestr(name, data)
    return buffer.getvalue()


def _load(tmp_path: Path, raw: bytes, name: str = 'elevator.forest.npz'):
    path = tmp_path / name
    path.write_bytes(raw)
    return path, load_forest(path)


def _expect_forest_error(tmp_path, raw, match):
    with pytest.raises(ForestError, match=match) as info:
        _load(tmp_path, raw)
    assert 'elevator.forest.npz' in str(info.value)  # names the file


# -- each kind of damage, by name ------------------------------------------------------------

def test_member_not_in_npy_format(tmp_path, forest):
    members = _members(_npz(_arrays(forest)))
    members['metadata.npy'] = b'{"not": "npy"}'  # the case that raised AttributeError
    _expect_forest_error(tmp_path, _zip(members), "member 'metadata' is not in .npy format")


def test_missing_and_extra_members(tmp_path, forest):
    arrays = _arrays(forest)
    del arrays['threshold']
    _expect_forest_error(tmp_path, _npz(arrays), r"missing members \['threshold'\]")
    arrays = _arrays(forest)
    arrays['extra'] = np.zeros(3)
    _expect_forest_error(tmp_path, _npz(arrays), r"unexpected \['extra'\]")


@pytest.mark.parametrize('member, value, match', [
    ('threshold', 'ints', 'threshold has dtype int64'),
    ('left', 'floats', 'left has dtype float64'),
    ('value', 'strings', 'value has dtype <U'),
    ('version', np.asarray(1.0), "version must be a scalar of kind 'i'"),
    ('metadata', np.asarray(b'{}'), "metadata must be a scalar of kind 'U'"),
    ('name', np.asarray(['elevator']), "name must be a scalar"),
])
def test_wrong_dtypes(tmp_path, forest, member, value, match):
    arrays = _arrays(forest)
    if isinstance(value, str):
        base = arrays[member]
        value = {'ints': base.astype(np.int64), 'floats': base.astype(np.float64),
                 'strings': base.astype(str)}[value]
    arrays[member] = value
    _expect_forest_error(tmp_path, _npz(arrays), match)


def test_shapes_that_disagree(tmp_path, forest):
    arrays = _arrays(forest)
    arrays['value'] = arrays['value'][:-1]
    _expect_forest_error(tmp_path, _npz(arrays), 'value has .* entries, left has')
    arrays = _arrays(forest)
    arrays['feature'] = arrays['feature'].reshape(1, -1)
    _expect_forest_error(tmp_path, _npz(arrays), 'feature must be 1-D')


def test_nan_thresholds_and_bad_probabilities(tmp_path, forest):
    arrays = _arrays(forest)
    arrays['threshold'] = arrays['threshold'].copy()
    arrays['threshold'][0] = np.nan
    _expect_forest_error(tmp_path, _npz(arrays), 'thresholds must be finite')
    arrays = _arrays(forest)
    arrays['value'] = arrays['value'] + 2.0
    _expect_forest_error(tmp_path, _npz(arrays), r'leaf probabilities must lie in \[0, 1\]')


def test_not_a_zip_truncated_and_empty(tmp_path, forest):
    raw = forest_to_bytes(forest)
    _expect_forest_error(tmp_path, b'this is not a zip archive', 'not a classifier file')
    _expect_forest_error(tmp_path, raw[:len(raw) // 3], 'not a classifier file')
    _expect_forest_error(tmp_path, b'', 'not a classifier file')
    _expect_forest_error(tmp_path, b'PK\x03\x04' + raw[4:40], 'not a classifier file')


def test_metadata_that_is_not_a_json_object(tmp_path, forest):
    arrays = _arrays(forest)
    arrays['metadata'] = np.asarray('[' * 100000)  # would overflow the JSON parser's stack
    _expect_forest_error(tmp_path, _npz(arrays), 'metadata is not JSON')
    arrays['metadata'] = np.asarray('[1, 2]')
    _expect_forest_error(tmp_path, _npz(arrays), 'metadata must be a JSON object')


def test_pickled_member_never_runs(tmp_path, forest):
    class Boom:
        def __reduce__(self):
            return os.system, (f'touch {tmp_path / "pwned"}',)
    arrays = _arrays(forest)
    arrays['metadata'] = np.array([Boom()], dtype=object)
    _expect_forest_error(tmp_path, _npz(arrays), 'not a classifier file')
    assert not (tmp_path / 'pwned').exists()


# -- the fuzz --------------------------------------------------------------------------------

def _mutate(raw: bytes, data) -> bytes:
    kind = data.draw(st.sampled_from(['truncate', 'flip', 'swap', 'replace', 'drop']))
    if kind == 'truncate':
        return raw[:data.draw(st.integers(0, len(raw) - 1))]
    if kind == 'flip':
        out = bytearray(raw)
        for _ in range(data.draw(st.integers(1, 8))):
            i = data.draw(st.integers(0, len(out) - 1))
            out[i] ^= data.draw(st.integers(1, 255))
        return bytes(out)
    members = _members(raw)
    names = list(members)
    if kind == 'swap':  # two members exchange their contents (same names, wrong arrays)
        a, b = data.draw(st.permutations(names))[:2]
        members[a], members[b] = members[b], members[a]
    elif kind == 'replace':  # a member with garbage or a truncated .npy
        name = data.draw(st.sampled_from(names))
        body = members[name]
        members[name] = data.draw(st.one_of(st.binary(max_size=64),
                                            st.just(body[:len(body) // 2])))
    else:
        del members[data.draw(st.sampled_from(names))]
    return _zip(members)


@pytest.fixture(scope='module')
def originals(forest):
    return [forest_to_bytes(forest), _npz(_arrays(forest))]  # deflated and stored


@settings(max_examples=400, deadline=None, derandomize=True, database=None,
          suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(data=st.data())
def test_fuzzed_forest_files_raise_only_forest_error(tmp_path, originals, data):
    raw = _mutate(data.draw(st.sampled_from(originals)), data)
    path = tmp_path / 'elevator.forest.npz'
    path.write_bytes(raw)
    try:
        loaded = load_forest(path)
    except ForestError as exc:
        assert str(path) in str(exc)
        return
    # a mutation that still makes a valid forest (e.g. two equal-length members swapped)
    # must behave like one: every walk ends in a leaf, probabilities in [0, 1]
    p = loaded.predict_proba(np.random.default_rng(0).normal(size=(5, loaded.feature_dim)))
    assert p.shape == (5,) and np.all((p >= 0) & (p <= 1))


@settings(max_examples=150, deadline=None, derandomize=True, database=None,
          suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(data=st.data())
def test_fuzzed_feature_files_raise_only_forest_error(tmp_path, data):
    path = tmp_path / 'f.npz'
    feats = np.arange(12, dtype=np.float32).reshape(3, 4)
    save_features(path, feats, ['a', 'b', 'c'], 'caffe:x:fc7:4')
    path.write_bytes(_mutate(path.read_bytes(), data))
    try:
        back, _ = load_features(path)
    except ForestError as exc:
        assert str(path) in str(exc)
        return
    assert back.ndim == 2 and np.all(np.isfinite(back))


def test_scan_skips_a_bad_file_and_loads_the_rest(tmp_path, forest):
    save_forest(forest, tmp_path)
    members = _members(_npz(_arrays(forest)))
    members['metadata.npy'] = b'garbage'
    (tmp_path / 'broken.forest.npz').write_bytes(_zip(members))
    (tmp_path / 'cut.forest.npz').write_bytes(forest_to_bytes(forest)[:100])
    directory = ForestDirectory(tmp_path, expected_dim=DIM)
    scan = directory.scan()
    assert set(directory.forests) == {'elevator'} and scan.added == ('elevator',)
    assert len(scan.errors) == 2  # one report per bad file
    assert any('broken.forest.npz' in e and 'not in .npy format' in e for e in scan.errors)
    assert any('cut.forest.npz' in e for e in scan.errors)
    assert directory.scan().errors == ()  # not reported again until the file changes


def test_scan_of_an_unlistable_directory_reports_and_keeps_the_forests(tmp_path, forest,
                                                                       monkeypatch):
    save_forest(forest, tmp_path)
    directory = ForestDirectory(tmp_path, expected_dim=DIM)
    directory.scan()

    def refuse(self, pattern):
        raise PermissionError(13, 'Permission denied')
    monkeypatch.setattr(Path, 'glob', refuse)
    scan = directory.scan()
    assert scan.errors and 'cannot list the classifier directory' in scan.errors[0]
    assert set(directory.forests) == {'elevator'} and not scan.changed
