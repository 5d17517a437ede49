"""One-vs-all forests: exact inference from the saved arrays, safe files, learning a class."""

from __future__ import annotations

import io
import os

import numpy as np
import pytest
from sklearn.ensemble import RandomForestClassifier

from semantic_perception.forests import (
    ForestDirectory,
    ForestError,
    ForestParams,
    _flatten_trees,
    _make_forest,
    forest_to_bytes,
    learn_class,
    load_features,
    load_forest,
    save_features,
    save_forest,
    train_forest,
)
from semantic_perception.network.synthetic import synthetic_fc7, synthetic_prototypes

DIM = 256


@pytest.fixture(scope='module')
def data():
    rng = np.random.default_rng(0)
    protos = synthetic_prototypes(rng, 6, DIM)
    neg = np.concatenate([synthetic_fc7(rng, 60, protos[k]) for k in range(5)])
    pos = synthetic_fc7(rng, 40, protos[5])
    return pos, neg


@pytest.fixture(scope='module')
def forest(data):
    pos, neg = data
    return train_forest('elevator', pos, neg, ForestParams(n_trees=20, seed=1))


def test_tree_arrays_reproduce_sklearn_exactly(data):
    pos, neg = data
    x = np.concatenate([pos, neg])
    y = np.r_[np.ones(len(pos)), np.zeros(len(neg))]
    rf = RandomForestClassifier(n_estimators=15, random_state=0).fit(x, y)
    arrays = _flatten_trees(rf.estimators_, DIM)
    forest = _make_forest('x', DIM, *arrays, metadata={}, source='<test>')
    probe = np.random.default_rng(3).uniform(0, 3, (200, DIM)).astype(np.float32)
    np.testing.assert_allclose(forest.predict_proba(probe), rf.predict_proba(probe)[:, 1],
                               rtol=0, atol=1e-12)
    assert forest.predict_proba(probe[0]).shape == ()


def test_learned_class_is_recognised(data):
    pos, neg = data
    result = learn_class('elevator', pos, neg, ForestParams(n_trees=30), held_out=0.25)
    assert result.held_out_auc > 0.99
    assert result.held_out_recall > 0.8 and result.held_out_false_positive_rate < 0.05
    rng = np.random.default_rng(9)
    protos = synthetic_prototypes(np.random.default_rng(0), 6, DIM)
    fresh_pos = synthetic_fc7(rng, 30, protos[5])
    fresh_neg = synthetic_fc7(rng, 30, protos[2])
    f = result.forest
    assert f.predict_proba(fresh_pos).mean() > 0.6 > 0.1 > f.predict_proba(fresh_neg).mean()
    assert f.metadata['held_out_auc'] == result.held_out_auc
    assert f.metadata['positives'] == 40 and f.metadata['negatives'] == 300


def test_training_is_reproducible(data):
    pos, neg = data
    a = train_forest('a', pos, neg, ForestParams(n_trees=5, seed=7, threads=2))
    b = train_forest('a', pos, neg, ForestParams(n_trees=5, seed=7, threads=1))
    assert np.array_equal(a.threshold, b.threshold) and np.array_equal(a.value, b.value)


def test_save_load_round_trip(tmp_path, forest, data):
    path = save_forest(forest, tmp_path)
    assert path.name == 'elevator.forest.npz'
    back = load_forest(path)
    x = np.concatenate(data)
    assert np.array_equal(back.predict_proba(x), forest.predict_proba(x))
    assert back.depth == forest.depth and back.metadata['feature_dim'] == DIM


def test_object_arrays_are_never_unpickled(tmp_path, forest):
    class Boom:
        def __reduce__(self):
            return os.system, ('touch pwned',)
    buf = io.BytesIO()
    arrays = dict(np.load(io.BytesIO(forest_to_bytes(forest))))
    arrays['metadata'] = np.array([Boom()], dtype=object)
    np.savez(buf, **arrays)
    path = tmp_path / 'elevator.forest.npz'
    path.write_bytes(buf.getvalue())
    os.chdir(tmp_path)
    with pytest.raises(ForestError, match='not a classifier file'):
        load_forest(path)
    assert not (tmp_path / 'pwned').exists()


def _rewrite(tmp_path, forest, **changes):
    arrays = dict(np.load(io.BytesIO(forest_to_bytes(forest))))
    arrays.update(changes)
    path = tmp_path / f'{str(arrays["name"])}.forest.npz'
    buf = io.BytesIO()
    np.savez(buf, **arrays)
    path.write_bytes(buf.getvalue())
    return path


def test_corrupt_forest_files_are_named(tmp_path, forest):
    path = save_forest(forest, tmp_path)
    data = path.read_bytes()
    path.write_bytes(data[:len(data) // 2])
    with pytest.raises(ForestError, match='elevator.forest.npz: not a classifier file'):
        load_forest(path)
    left = forest.left.copy()
    internal = np.flatnonzero(left != np.arange(left.size))[1]
    left[internal] = internal  # a node pointing at itself as only one child
    with pytest.raises(ForestError, match='only one self-reference'):
        load_forest(_rewrite(tmp_path, forest, left=left))
    left = forest.left.copy()
    left[internal] = 0  # a cycle back to the root
    with pytest.raises(ForestError, match='out of order'):
        load_forest(_rewrite(tmp_path, forest, left=left))
    feature = forest.feature.copy()
    feature[internal] = DIM + 5
    with pytest.raises(ForestError, match='split feature index'):
        load_forest(_rewrite(tmp_path, forest, feature=feature))
    with pytest.raises(ForestError, match='version 9'):
        load_forest(_rewrite(tmp_path, forest, version=np.asarray(9)))
    renamed = save_forest(forest, tmp_path)
    other = renamed.with_name('lift.forest.npz')
    renamed.rename(other)
    with pytest.raises(ForestError, match='must be named elevator.forest.npz'):
        load_forest(other)


def test_wrong_feature_size_and_nan(forest):
    with pytest.raises(ForestError, match=f'expects {DIM}-d features'):
        forest.predict_proba(np.zeros(4096, np.float32))
    bad = np.zeros(DIM, np.float32)
    bad[3] = np.nan
    with pytest.raises(ForestError, match='NaN'):
        forest.predict_proba(bad)
    with pytest.raises(ForestError, match='row 0 contains NaN'):
        train_forest('x', bad[None], np.zeros((3, DIM)), ForestParams(n_trees=2))
    with pytest.raises(ForestError, match='must match'):
        train_forest('Bad Name', np.zeros((3, DIM)), np.ones((3, DIM)))


def test_directory_picks_up_changes(tmp_path, forest, data):
    directory = ForestDirectory(tmp_path, expected_dim=DIM)
    assert not directory.scan().changed
    save_forest(forest, tmp_path)
    scan = directory.scan()
    assert scan.added == ('elevator',) and set(directory.forests) == {'elevator'}
    assert not directory.scan().changed
    pos, neg = data
    retrained = train_forest('elevator', pos, neg, ForestParams(n_trees=3, seed=5))
    path = save_forest(retrained, tmp_path)
    os.utime(path, ns=(path.stat().st_atime_ns, path.stat().st_mtime_ns + 10**9))
    assert directory.scan().updated == ('elevator',)
    assert directory.forests['elevator'].n_trees == 3
    # a broken update keeps the working version and is reported once
    path.write_bytes(b'garbage')
    scan = directory.scan()
    assert scan.errors and not scan.changed and directory.forests['elevator'].n_trees == 3
    assert not directory.scan().errors
    wrong_dim = train_forest('wide', np.ones((4, 8)), np.zeros((4, 8)), ForestParams(n_trees=2))
    save_forest(wrong_dim, tmp_path)
    assert any('8-d features' in e for e in directory.scan().errors)
    path.unlink()
    assert directory.scan().removed == ('elevator',)


def test_feature_files(tmp_path):
    feats = np.random.default_rng(0).random((4, DIM), dtype=np.float32)
    save_features(tmp_path / 'f.npz', feats, ['a', 'b', 'c', 'd'], 'caffe:x:fc7:256')
    back, source = load_features(tmp_path / 'f.npz')
    assert np.array_equal(back, feats) and source == 'caffe:x:fc7:256'
    np.savez(tmp_path / 'g.npz', other=feats)
    with pytest.raises(ForestError, match='no "features" array'):
        load_features(tmp_path / 'g.npz')
