"""One-vs-all random forests on ``fc7`` features: new place classes learned from a few images.

Training (paper Sec. III-B): a forest separates the new class (positives) from examples of the
known classes (negatives). With 80 positives against 26,000 negatives a plain bootstrap forest
spends its time on the negatives and takes ~50 s on two cores; here every tree is an sklearn
``DecisionTreeClassifier`` grown on a *balanced* sample -- a bootstrap of the positives plus
``negative_ratio`` x as many negatives drawn without replacement -- with balanced class weights
(Chen, Liaw & Breiman 2004, "balanced random forest"). The forest's output p(y | I) is then
calibrated to equal class priors, which is what eq. (2) combines with the CNN's probabilities.

Storage: ``<name>.forest.npz`` holds plain arrays only (node children, split features,
thresholds, leaf probabilities) plus a JSON metadata string, and is loaded with
``allow_pickle=False`` -- a classifier file can never execute code. Inference walks all trees
at once with vectorised numpy (about 0.1 ms per forest and frame).
"""

from __future__ import annotations

import io
import json
import math
import os
import re
import struct
import time
import zipfile
import zlib
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from types import MappingProxyType
from typing import Any

import numpy as np

from semantic_perception.common.atomic import atomic_write_bytes
from semantic_perception.common.cores import available_cores
from semantic_perception.common.labels import CLASS_NAME_PATTERN

FOREST_SUFFIX = '.forest.npz'
FORMAT = 'semantic_perception/one_vs_all_forest'
VERSION = 1
_ARRAYS = ('left', 'right', 'feature', 'threshold', 'value', 'roots')


class ForestError(ValueError):
    """A classifier file or its training data cannot be used; names the file or data."""


@dataclass(frozen=True)
class ForestParams:
    """Training hyper-parameters (sklearn names where they exist)."""

    n_trees: int = 100
    max_depth: int | None = None
    min_samples_leaf: int = 1
    max_features: str | float = 'sqrt'
    negative_ratio: float = 10.0
    """Negatives per tree = ratio x number of positives (all negatives if fewer)."""
    seed: int = 0
    threads: int = 0
    """Parallel tree builders (0 = all available cores)."""


@dataclass(frozen=True, eq=False)
class OneVsAllForest:
    """A trained one-vs-all forest as flat node arrays over all trees.

    Node ``i``: internal if ``left[i] != i`` (go left when ``x[feature[i]] <= threshold[i]``),
    else a leaf with p(class | x) = ``value[i]``. ``roots[t]`` is the root node of tree t.
    """

    name: str
    feature_dim: int
    left: np.ndarray
    right: np.ndarray
    feature: np.ndarray
    threshold: np.ndarray
    value: np.ndarray
    roots: np.ndarray
    depth: int
    metadata: Mapping[str, Any] = field(default_factory=dict)

    @property
    def n_trees(self) -> int:
        return int(self.roots.size)

    @property
    def n_nodes(self) -> int:
        return int(self.left.size)

    def predict_proba(self, features: np.ndarray) -> np.ndarray:
        """p(class | x) for features (D,) -> scalar array or (N, D) -> (N,).

        Features are compared in float32 as scikit-learn does. NaN or infinite features,
        or a wrong feature size, raise ForestError.
        """
        x = np.asarray(features, dtype=np.float32)
        single = x.ndim == 1
        x = x[None, :] if single else x
        if x.ndim != 2 or x.shape[1] != self.feature_dim:
            raise ForestError(f'classifier {self.name!r} expects {self.feature_dim}-d features, '
                              f'got shape {tuple(np.shape(features))}')
        if not np.all(np.isfinite(x)):
            raise ForestError(f'classifier {self.name!r}: features contain NaN or infinite '
                              'values')
        rows = np.arange(x.shape[0])[:, None]
        nodes = np.broadcast_to(self.roots, (x.shape[0], self.roots.size))
        for _ in range(self.depth):
            go_left = x[rows, self.feature[nodes]] <= self.threshold[nodes]
            nodes = np.where(go_left, self.left[nodes], self.right[nodes])
        p = self.value[nodes].mean(axis=1)
        return p[0] if single else p


# -- training ------------------------------------------------------------------------------
def _check_features(x: np.ndarray, what: str) -> np.ndarray:
    x = np.asarray(x, dtype=np.float32)
    if x.ndim != 2 or x.shape[0] == 0:
        raise ForestError(f'{what}: expected a non-empty (N, D) feature array, got shape '
                          f'{x.shape}')
    if not np.all(np.isfinite(x)):
        bad = int(np.flatnonzero(~np.all(np.isfinite(x), axis=1))[0])
        raise ForestError(f'{what}: row {bad} contains NaN or infinite values')
    return x


def _flatten_trees(trees: list, feature_dim: int) -> tuple[np.ndarray, ...]:
    lefts, rights, feats, thrs, vals, roots = [], [], [], [], [], []
    offset = 0
    for tree in trees:
        t = tree.tree_
        n = t.node_count
        idx = np.arange(n, dtype=np.int64)
        leaf = t.children_left < 0
        lefts.append(np.where(leaf, idx, t.children_left) + offset)
        rights.append(np.where(leaf, idx, t.children_right) + offset)
        feats.append(np.where(leaf, 0, t.feature))
        thrs.append(np.where(leaf, 0.0, t.threshold))
        counts = t.value[:, 0, :]
        positive = list(tree.classes_).index(1)
        vals.append(counts[:, positive] / counts.sum(axis=1))
        roots.append(offset)
        offset += n
    return (np.concatenate(lefts).astype(np.int32), np.concatenate(rights).astype(np.int32),
            np.concatenate(feats).astype(np.int32), np.concatenate(thrs).astype(np.float64),
            np.concatenate(vals).astype(np.float64), np.asarray(roots, dtype=np.int32))


def train_forest(name: str, positives: np.ndarray, negatives: np.ndarray,
                 params: ForestParams = ForestParams(), feature_source: str = '',
                 extra_metadata: Mapping[str, Any] | None = None) -> OneVsAllForest:
    """Train a one-vs-all forest for class ``name`` (see module docstring)."""
    from joblib import Parallel, delayed
    from sklearn.tree import DecisionTreeClassifier

    if not re.fullmatch(CLASS_NAME_PATTERN, name):
        raise ForestError(f'class name {name!r} must match {CLASS_NAME_PATTERN}')
    pos = _check_features(positives, 'positive examples')
    neg = _check_features(negatives, 'negative examples')
    if pos.shape[1] != neg.shape[1]:
        raise ForestError(f'positive features are {pos.shape[1]}-d but negative features are '
                          f'{neg.shape[1]}-d')
    if params.n_trees < 1:
        raise ForestError('n_trees must be >= 1')
    rng = np.random.default_rng(params.seed)
    n_neg = min(neg.shape[0], max(1, math.ceil(params.negative_ratio * pos.shape[0])))
    samples = []
    for _ in range(params.n_trees):
        p_idx = rng.integers(0, pos.shape[0], pos.shape[0])
        n_idx = rng.choice(neg.shape[0], n_neg, replace=False)
        samples.append((p_idx, n_idx, int(rng.integers(0, 2**31 - 1))))

    def grow(p_idx, n_idx, seed):
        x = np.concatenate([pos[p_idx], neg[n_idx]])
        y = np.concatenate([np.ones(len(p_idx), np.int8), np.zeros(len(n_idx), np.int8)])
        tree = DecisionTreeClassifier(max_features=params.max_features,
                                      max_depth=params.max_depth,
                                      min_samples_leaf=params.min_samples_leaf,
                                      class_weight='balanced', random_state=seed)
        return tree.fit(x, y)

    threads = params.threads or available_cores()
    start = time.perf_counter()
    # sklearn's tree builder releases the GIL: threads parallelise without copying data
    trees = Parallel(n_jobs=threads, prefer='threads')(
        delayed(grow)(*sample) for sample in samples)
    seconds = time.perf_counter() - start
    arrays = _flatten_trees(trees, pos.shape[1])
    metadata = {
        'name': name, 'feature_source': feature_source, 'feature_dim': int(pos.shape[1]),
        'positives': int(pos.shape[0]), 'negatives': int(neg.shape[0]),
        'training_seconds': round(seconds, 3),
        'params': {'n_trees': params.n_trees, 'max_depth': params.max_depth,
                   'min_samples_leaf': params.min_samples_leaf,
                   'max_features': params.max_features,
                   'negative_ratio': params.negative_ratio, 'seed': params.seed},
    }
    metadata.update(extra_metadata or {})
    return _make_forest(name, pos.shape[1], *arrays, metadata=metadata, source='<training>')


def roc_auc(scores_pos: np.ndarray, scores_neg: np.ndarray) -> float:
    """Area under the ROC curve of scores for positives vs negatives (ties count half)."""
    from sklearn.metrics import roc_auc_score

    y = np.r_[np.ones(len(scores_pos)), np.zeros(len(scores_neg))]
    return float(roc_auc_score(y, np.r_[scores_pos, scores_neg]))


@dataclass(frozen=True)
class LearnResult:
    """Outcome of :func:`learn_class`: the final forest and the held-out evaluation."""

    forest: OneVsAllForest
    held_out_auc: float | None
    held_out_recall: float | None
    """Fraction of held-out positives with p > 0.5."""
    held_out_false_positive_rate: float | None
    """Fraction of held-out negatives with p > 0.5."""
    held_out_counts: tuple[int, int]
    evaluation_seconds: float
    training_seconds: float


def learn_class(name: str, positives: np.ndarray, negatives: np.ndarray,
                params: ForestParams = ForestParams(), held_out: float = 0.2,
                feature_source: str = '') -> LearnResult:
    """Evaluate on a stratified held-out split, then train the final forest on everything.

    ``held_out`` is the fraction of each class kept for testing (0 skips the evaluation).
    """
    pos = _check_features(positives, 'positive examples')
    neg = _check_features(negatives, 'negative examples')
    auc = recall = fpr = None
    counts = (0, 0)
    eval_seconds = 0.0
    if held_out > 0:
        if not 0 < held_out < 1:
            raise ForestError(f'held_out must be in (0, 1), got {held_out}')
        rng = np.random.default_rng(params.seed + 1)
        n_pos_test = max(1, round(held_out * len(pos)))
        n_neg_test = max(1, round(held_out * len(neg)))
        if n_pos_test >= len(pos) or n_neg_test >= len(neg):
            raise ForestError(f'too few examples for a held-out split ({len(pos)} positives, '
                              f'{len(neg)} negatives); use held_out=0')
        p_perm, n_perm = rng.permutation(len(pos)), rng.permutation(len(neg))
        start = time.perf_counter()
        trial = train_forest(name, pos[p_perm[n_pos_test:]], neg[n_perm[n_neg_test:]], params,
                             feature_source)
        sp = trial.predict_proba(pos[p_perm[:n_pos_test]])
        sn = trial.predict_proba(neg[n_perm[:n_neg_test]])
        eval_seconds = time.perf_counter() - start
        auc = roc_auc(sp, sn)
        recall, fpr = float(np.mean(sp > 0.5)), float(np.mean(sn > 0.5))
        counts = (n_pos_test, n_neg_test)
    extra = {'held_out_auc': auc, 'held_out_recall': recall,
             'held_out_false_positive_rate': fpr, 'held_out_counts': list(counts)}
    start = time.perf_counter()
    forest = train_forest(name, pos, neg, params, feature_source, extra)
    return LearnResult(forest, auc, recall, fpr, counts, eval_seconds,
                       time.perf_counter() - start)


# -- files ---------------------------------------------------------------------------------
def _make_forest(name, feature_dim, left, right, feature, threshold, value, roots, metadata,
                 source) -> OneVsAllForest:
    """Validate node arrays (as read from a file) and compute the depth."""
    def bad(problem: str) -> ForestError:
        return ForestError(f'{source}: {problem}')

    m = left.shape[0] if left.ndim == 1 else -1
    for arr_name, arr in zip(_ARRAYS, (left, right, feature, threshold, value, roots)):
        if arr.ndim != 1:
            raise bad(f'{arr_name} must be 1-D, got shape {arr.shape}')
        if arr_name != 'roots' and arr.shape[0] != m:
            raise bad(f'{arr_name} has {arr.shape[0]} entries, left has {m}')
    if m == 0 or roots.size == 0:
        raise bad('the forest has no trees')
    if not (isinstance(feature_dim, int) and feature_dim > 0):
        raise bad(f'feature_dim must be a positive integer, got {feature_dim!r}')
    ends = np.r_[roots[1:], m]
    if roots[0] != 0 or np.any(np.diff(roots) <= 0) or roots[-1] >= m:
        raise bad('tree roots must start at 0 and increase within the node arrays')
    idx = np.arange(m)
    tree_end = np.repeat(ends, np.diff(np.r_[roots, m]))
    internal = left != idx
    leaf_ok = (right == idx) | internal
    if not np.all(leaf_ok):
        raise bad('a leaf node has only one self-reference')
    # children lie after their parent and inside its own tree: every walk ends in a leaf
    for arr_name, child in (('left', left), ('right', right)):
        c = child[internal]
        if np.any(c <= idx[internal]) or np.any(c >= tree_end[internal]):
            raise bad(f'{arr_name} child index out of order or outside its tree')
    if np.any((feature[internal] < 0) | (feature[internal] >= feature_dim)):
        raise bad(f'split feature index outside 0..{feature_dim - 1}')
    if not np.all(np.isfinite(threshold)):
        raise bad('thresholds must be finite')
    if not np.all(np.isfinite(value)) or np.any((value < 0) | (value > 1)):
        raise bad('leaf probabilities must lie in [0, 1]')
    depth = np.zeros(m, dtype=np.int64)
    for i in np.flatnonzero(internal):  # parents precede children
        d = depth[i] + 1
        depth[left[i]] = max(depth[left[i]], d)
        depth[right[i]] = max(depth[right[i]], d)
    arrays = [np.ascontiguousarray(a) for a in (left, right, feature, threshold, value, roots)]
    for a in arrays:
        a.setflags(write=False)
    return OneVsAllForest(name, feature_dim, *arrays, depth=int(depth.max()),
                          metadata=MappingProxyType(dict(metadata)))


def forest_to_bytes(forest: OneVsAllForest) -> bytes:
    buffer = io.BytesIO()
    np.savez_compressed(
        buffer, format=np.asarray(FORMAT), version=np.asarray(VERSION, dtype=np.int64),
        name=np.asarray(forest.name), feature_dim=np.asarray(forest.feature_dim, np.int64),
        left=forest.left, right=forest.right, feature=forest.feature,
        threshold=forest.threshold, value=forest.value, roots=forest.roots,
        metadata=np.asarray(json.dumps(dict(forest.metadata), sort_keys=True)))
    return buffer.getvalue()


def save_forest(forest: OneVsAllForest, directory: str | os.PathLike) -> Path:
    """Write ``<directory>/<name>.forest.npz`` atomically; returns the path."""
    path = Path(directory) / f'{forest.name}{FOREST_SUFFIX}'
    atomic_write_bytes(path, forest_to_bytes(forest))
    return path


#: Largest member a classifier or feature file may declare [bytes] (uncompressed): far above
#: any real forest (100 trees of a few thousand nodes) or feature file (30,000 x 4096 float32),
#: low enough that a forged size cannot make the loader allocate without bound.
MAX_MEMBER_BYTES = 1 << 31


def read_npz_arrays(path: Path, raw: bytes | None = None,
                    what: str = 'classifier file') -> dict[str, np.ndarray]:
    """The members of an ``.npz`` file as arrays, or ForestError naming ``path`` and the
    problem: not a zip archive, truncated, a CRC mismatch, a member that is not in ``.npy``
    format, an object (pickled) array, a member larger than :data:`MAX_MEMBER_BYTES`.

    Nothing is unpickled (``allow_pickle=False``): a file can never run code.
    """
    try:
        source = io.BytesIO(raw) if raw is not None else path.open('rb')
    except OSError as exc:
        raise ForestError(f'{path}: cannot read: {exc.strerror or exc}') from None
    arrays: dict[str, np.ndarray] = {}
    with source:
        try:
            with zipfile.ZipFile(source) as archive:
                infos = archive.infolist()
                for info in infos:
                    if info.file_size > MAX_MEMBER_BYTES:
                        raise ForestError(f'{path}: member {info.filename!r} declares '
                                          f'{info.file_size} bytes (at most '
                                          f'{MAX_MEMBER_BYTES})')
            source.seek(0)
            with np.load(source, allow_pickle=False) as npz:
                for key in npz.files:
                    value = npz[key]
                    if not isinstance(value, np.ndarray):
                        raise ForestError(f'{path}: member {key!r} is not in .npy format')
                    arrays[key] = value
        except ForestError:
            raise
        except (ValueError, OSError, EOFError, zipfile.BadZipFile, zlib.error, KeyError,
                NotImplementedError, RuntimeError, TypeError, OverflowError, MemoryError,
                struct.error) as exc:
            # everything the zip, deflate and .npy readers raise on damaged bytes
            detail = str(exc).splitlines()[0][:200] if str(exc) else type(exc).__name__
            raise ForestError(f'{path}: not a {what} (truncated or corrupt: '
                              f'{detail})') from None
    return arrays


def load_forest(path: str | os.PathLike) -> OneVsAllForest:
    """Read and validate a forest file (arrays only: ``allow_pickle=False``).

    Every problem -- unreadable, not a zip, truncated, a member not in ``.npy`` format or
    missing or extra, a wrong dtype or shape, arrays whose lengths disagree, NaN thresholds,
    indices that would not end in a leaf -- raises ForestError naming the file.
    """
    path = Path(path)
    data = read_npz_arrays(path)
    expected = {'format', 'version', 'name', 'feature_dim', 'metadata', *_ARRAYS}
    if set(data) != expected:
        missing = sorted(expected - set(data))
        extra = sorted(set(data) - expected)
        raise ForestError(f'{path}: not a one-vs-all forest file (missing members '
                          f'{missing}, unexpected {extra})')
    for key, kind in (('format', 'U'), ('version', 'i'), ('name', 'U'), ('feature_dim', 'i'),
                      ('metadata', 'U')):
        if data[key].ndim != 0 or data[key].dtype.kind != kind:
            raise ForestError(f'{path}: {key} must be a scalar of kind {kind!r}, got '
                              f'{data[key].dtype} {data[key].shape}')
    if str(data['format']) != FORMAT:
        raise ForestError(f'{path}: format {str(data["format"])!r} is not {FORMAT!r}')
    if int(data['version']) != VERSION:
        raise ForestError(f'{path}: version {int(data["version"])} is not supported '
                          f'(this release reads {VERSION})')
    name = str(data['name'])
    if not re.fullmatch(CLASS_NAME_PATTERN, name):
        raise ForestError(f'{path}: class name {name!r} must match {CLASS_NAME_PATTERN}')
    if not path.name.endswith(FOREST_SUFFIX) or path.name[:-len(FOREST_SUFFIX)] != name:
        raise ForestError(f'{path}: holds class {name!r}; the file must be named '
                          f'{name}{FOREST_SUFFIX}')
    kinds = {'left': 'i', 'right': 'i', 'feature': 'i', 'roots': 'i', 'threshold': 'f',
             'value': 'f'}
    for key, kind in kinds.items():
        if data[key].dtype.kind != kind or data[key].dtype.itemsize > 8:
            raise ForestError(f'{path}: {key} has dtype {data[key].dtype} (expected '
                              f'{"integers" if kind == "i" else "floats"})')
    try:
        metadata = json.loads(str(data['metadata']))
    except (json.JSONDecodeError, RecursionError) as exc:
        raise ForestError(f'{path}: metadata is not JSON ({exc})') from None
    if not isinstance(metadata, dict):
        raise ForestError(f'{path}: metadata must be a JSON object')
    return _make_forest(name, int(data['feature_dim']), data['left'].astype(np.int64),
                        data['right'].astype(np.int64), data['feature'].astype(np.int64),
                        data['threshold'].astype(np.float64), data['value'].astype(np.float64),
                        data['roots'].astype(np.int64), metadata, str(path))


@dataclass(frozen=True)
class DirectoryScan:
    """What changed in a classifier directory since the last scan."""

    added: tuple[str, ...] = ()
    updated: tuple[str, ...] = ()
    removed: tuple[str, ...] = ()
    errors: tuple[str, ...] = ()

    @property
    def changed(self) -> bool:
        return bool(self.added or self.updated or self.removed)


class ForestDirectory:
    """The forests in a directory (``*.forest.npz``), reloaded when files change.

    A file that fails to load is reported in :attr:`DirectoryScan.errors`; a previously loaded
    version of it stays in use. ``expected_dim`` rejects forests of another feature size.
    """

    def __init__(self, directory: str | os.PathLike, expected_dim: int | None = None):
        self.directory = Path(directory)
        self.expected_dim = expected_dim
        self.forests: dict[str, OneVsAllForest] = {}
        self._stamps: dict[str, tuple[int, int]] = {}
        self._failed: dict[str, tuple[int, int]] = {}

    def scan(self) -> DirectoryScan:
        if not self.directory.is_dir():
            removed = tuple(sorted(self.forests))
            self.forests.clear()
            self._stamps.clear()
            return DirectoryScan(removed=removed, errors=(
                f'{self.directory}: classifier directory does not exist',))
        added, updated, errors = [], [], []
        present = {}
        try:
            paths = sorted(self.directory.glob(f'*{FOREST_SUFFIX}'))
        except OSError as exc:  # unreadable directory: keep what is loaded, say why
            return DirectoryScan(errors=(f'{self.directory}: cannot list the classifier '
                                         f'directory: {exc.strerror or exc}',))
        for path in paths:
            name = path.name[:-len(FOREST_SUFFIX)]
            try:
                st = path.stat()
            except OSError:
                continue
            stamp = (st.st_mtime_ns, st.st_size)
            present[name] = stamp
            if self._stamps.get(name) == stamp or self._failed.get(name) == stamp:
                continue
            try:
                forest = load_forest(path)
                if self.expected_dim is not None and forest.feature_dim != self.expected_dim:
                    raise ForestError(f'{path}: trained on {forest.feature_dim}-d features; '
                                      f'the network gives {self.expected_dim}-d')
            except ForestError as exc:
                errors.append(str(exc))
                self._failed[name] = stamp
                continue
            except Exception as exc:  # a loader bug must not hide the other forests
                errors.append(f'{path}: cannot load ({type(exc).__name__}: {exc})')
                self._failed[name] = stamp
                continue
            (updated if name in self.forests else added).append(name)
            self.forests[name] = forest
            self._stamps[name] = stamp
            self._failed.pop(name, None)
        removed = [n for n in self.forests if n not in present]
        for name in removed:
            del self.forests[name]
            del self._stamps[name]
        return DirectoryScan(tuple(added), tuple(updated), tuple(removed), tuple(errors))


# -- feature files -------------------------------------------------------------------------
FEATURES_FORMAT = 'semantic_perception/features'


def save_features(path: str | os.PathLike, features: np.ndarray, sources: list[str],
                  feature_source: str = '') -> None:
    """Write fc7 features (N, D) with the image each row came from (``.npz``, arrays only)."""
    features = np.asarray(features, dtype=np.float32)
    if features.ndim != 2 or features.shape[0] != len(sources):
        raise ForestError(f'features {features.shape} do not match {len(sources)} sources')
    buffer = io.BytesIO()
    np.savez_compressed(buffer, format=np.asarray(FEATURES_FORMAT), features=features,
                        sources=np.asarray(sources, dtype=str),
                        feature_source=np.asarray(feature_source))
    atomic_write_bytes(path, buffer.getvalue())


def load_features(path: str | os.PathLike) -> tuple[np.ndarray, str]:
    """Read a feature file written by :func:`save_features` (or any ``.npz`` with a 2-D
    ``features`` array): returns ``(features (N, D) float32, feature_source)``.

    ForestError naming the file for every problem (see :func:`read_npz_arrays`; no
    ``features`` member, not a non-empty 2-D float array, NaN or infinite values, a
    ``feature_source`` that is not a string).
    """
    path = Path(path)
    data = read_npz_arrays(path, what='feature file')
    if 'features' not in data:
        raise ForestError(f'{path}: no "features" array (members: {sorted(data)})')
    raw = data['features']
    if raw.dtype.kind != 'f':
        raise ForestError(f'{path}: features have dtype {raw.dtype} (expected floats)')
    if raw.ndim != 2 or raw.shape[0] == 0 or raw.shape[1] == 0:
        raise ForestError(f'{path}: features must be a non-empty (N, D) array, got '
                          f'{raw.shape}')
    features = np.asarray(raw, dtype=np.float32)
    if not np.all(np.isfinite(features)):
        raise ForestError(f'{path}: features contain NaN or infinite values')
    source = data.get('feature_source')
    if source is not None and (source.ndim != 0 or source.dtype.kind != 'U'):
        raise ForestError(f'{path}: feature_source must be a string, got {source.dtype} '
                          f'{source.shape}')
    return features, str(source) if source is not None else ''
