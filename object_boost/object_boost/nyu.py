"""NYU Depth V2 ground truth -> how often each object class occurs in each scene type.

Inputs (any one label source plus, for the first two, the scene table):

* the 40-class label PNGs of the test split (a folder or a ``.tgz``; file names end in the
  1-based image index, ``new_nyu_class40_0001.png``; 0 = unlabelled, 1..40 = class);
* the per-image pixel-count table derived from those PNGs
  (``derived_test654_class40_pixelcounts.tsv``: index, scene, split, ``unlabeled_0``, 40 counts);
* the full ``nyu_depth_v2_labeled.mat`` (MATLAB v7.3 = HDF5): ``labels`` (N, W, H) uint16 with
  values 0..894, ``names`` (cell of 894 strings), ``sceneTypes`` (cell of N strings). It carries
  its own scene types; every one of its images is used.

The statistic per (scene, class) is either ``presence`` -- the number of images of that scene in
which the class covers at least ``min_pixels`` pixels -- or ``pixels`` -- the summed pixel count.
Presence is the default: it counts objects rather than area, so walls and beds do not drown cups.
"""

from __future__ import annotations

import csv
import io
import os
import re
import tarfile
from collections.abc import Callable, Iterable, Iterator, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

STATISTICS = ('presence', 'pixels')
_TRAILING_INDEX = re.compile(r'(\d+)$')


class NyuDataError(ValueError):
    """An NYU input file is missing, malformed or inconsistent; the message names it."""


@dataclass(frozen=True)
class SceneImage:
    """One labelled image of the scene table."""

    index: int
    """1-based image index in ``nyu_depth_v2_labeled.mat``."""
    scene: str
    split: str


@dataclass(frozen=True, eq=False)
class OccurrenceCounts:
    """Object-class statistics per scene type.

    Attributes:
        level: vocabulary of ``classes`` (``nyu40``, ``nyu894``).
        classes: class names; label value ``i + 1`` is ``classes[i]``.
        scenes: scene type names, in table order.
        counts: (S, K) int64, the statistic of class k in scene s.
        images: (S,) int64, labelled images that contributed per scene.
        all_images: (S,) int64, images of that scene type in the whole labelled set (1449).
        statistic: ``presence`` or ``pixels``.
        min_pixels: pixels a class needs in an image to count as present.
    """

    level: str
    classes: tuple[str, ...]
    scenes: tuple[str, ...]
    counts: np.ndarray
    images: np.ndarray
    all_images: np.ndarray
    statistic: str
    min_pixels: int


def _read_tsv(path: str | os.PathLike, required: Sequence[str]) -> list[dict[str, str]]:
    path = Path(path)
    try:
        text = path.read_text(encoding='utf-8')
    except FileNotFoundError:
        raise NyuDataError(f'{path}: file not found') from None
    except (OSError, UnicodeDecodeError) as exc:
        raise NyuDataError(f'{path}: cannot read: {exc}') from exc
    rows = list(csv.DictReader(io.StringIO(text), delimiter='\t'))
    if not rows:
        raise NyuDataError(f'{path}: no rows')
    missing = [c for c in required if c not in rows[0]]
    if missing:
        raise NyuDataError(f'{path}: missing column(s) {", ".join(missing)}')
    return rows


def _int(value: str, path: Path | str, line: int, column: str) -> int:
    try:
        out = int(value)
    except (TypeError, ValueError):
        raise NyuDataError(f'{path}, line {line}: {column} is not an integer: {value!r}') from None
    if out < 0:
        raise NyuDataError(f'{path}, line {line}: {column} is negative ({out})')
    return out


def read_scene_table(path: str | os.PathLike) -> dict[int, SceneImage]:
    """``nyuv2_labeled_1449_scene_types.tsv`` -> image index -> :class:`SceneImage`."""
    rows = _read_tsv(path, ('image_index_1based', 'scene_type', 'split'))
    out: dict[int, SceneImage] = {}
    for line, row in enumerate(rows, start=2):
        index = _int(row['image_index_1based'], path, line, 'image_index_1based')
        scene = row['scene_type'].strip()
        if not scene:
            raise NyuDataError(f'{path}, line {line}: empty scene_type')
        if index in out:
            raise NyuDataError(f'{path}, line {line}: image {index} listed twice')
        out[index] = SceneImage(index, scene, row['split'].strip())
    return out


def read_class40_names(path: str | os.PathLike) -> tuple[str, ...]:
    """``nyu40_names.tsv`` -> the 40 class names in label order (label 1 first)."""
    rows = _read_tsv(path, ('idx40', 'name40'))
    indexed = {}
    for line, row in enumerate(rows, start=2):
        indexed[_int(row['idx40'], path, line, 'idx40')] = row['name40'].strip()
    if sorted(indexed) != list(range(1, len(indexed) + 1)):
        raise NyuDataError(f'{path}: idx40 must be 1..{len(indexed)} exactly once')
    return tuple(indexed[i] for i in range(1, len(indexed) + 1))


def read_names_to_40(path: str | os.PathLike) -> tuple[tuple[str, ...], dict[str, str]]:
    """``nyu894_names_to_40.tsv`` -> (the 894 names in label order, name894 -> name40)."""
    rows = _read_tsv(path, ('idx894', 'name894', 'idx40', 'name40'))
    indexed: dict[int, str] = {}
    to40: dict[str, str] = {}
    for line, row in enumerate(rows, start=2):
        name = row['name894'].strip()
        indexed[_int(row['idx894'], path, line, 'idx894')] = name
        if name in to40:
            raise NyuDataError(f'{path}, line {line}: name {name!r} listed twice')
        to40[name] = row['name40'].strip()
    if sorted(indexed) != list(range(1, len(indexed) + 1)):
        raise NyuDataError(f'{path}: idx894 must be 1..{len(indexed)} exactly once')
    return tuple(indexed[i] for i in range(1, len(indexed) + 1)), to40


# -- per-image pixel counts -------------------------------------------------------------------

def pixel_counts_from_tsv(path: str | os.PathLike, num_classes: int
                          ) -> dict[int, np.ndarray]:
    """The derived pixel-count table -> image index -> (num_classes + 1,) counts
    (entry 0 = unlabelled)."""
    path = Path(path)
    rows = _read_tsv(path, ('image_index_1based', 'unlabeled_0'))
    columns = list(rows[0])
    count_columns = columns[columns.index('unlabeled_0'):]
    if len(count_columns) != num_classes + 1:
        raise NyuDataError(f'{path}: expected unlabeled_0 and {num_classes} class columns, '
                           f'got {len(count_columns)}')
    for k, name in enumerate(count_columns[1:], start=1):
        if not name.startswith(f'{k}_'):
            raise NyuDataError(f'{path}: column {name!r} should be class {k}')
    out: dict[int, np.ndarray] = {}
    for line, row in enumerate(rows, start=2):
        index = _int(row['image_index_1based'], path, line, 'image_index_1based')
        if index in out:
            raise NyuDataError(f'{path}, line {line}: image {index} listed twice')
        out[index] = np.array([_int(row[c], path, line, c) for c in count_columns],
                              dtype=np.int64)
    return out


def _png_members(path: Path) -> Iterator[tuple[str, bytes]]:
    if path.is_dir():
        for file in sorted(path.rglob('*.png')):
            yield str(file), file.read_bytes()
        return
    try:
        with tarfile.open(path, 'r:*') as archive:
            for member in archive:
                if member.isfile() and member.name.lower().endswith('.png'):
                    handle = archive.extractfile(member)
                    if handle is not None:
                        yield f'{path}:{member.name}', handle.read()
    except (tarfile.TarError, OSError, EOFError) as exc:
        raise NyuDataError(f'{path}: not a readable folder or tar archive ({exc})') from exc


def pixel_counts_from_pngs(path: str | os.PathLike, num_classes: int
                           ) -> dict[int, np.ndarray]:
    """Label PNGs (folder or ``.tgz``) -> image index -> (num_classes + 1,) pixel counts.

    The image index is the number at the end of each file name.
    """
    import cv2  # only this input needs OpenCV

    path = Path(path)
    if not path.exists():
        raise NyuDataError(f'{path}: not found')
    out: dict[int, np.ndarray] = {}
    for name, data in _png_members(path):
        stem = Path(name.rsplit(':', 1)[-1]).stem
        match = _TRAILING_INDEX.search(stem)
        if not match:
            raise NyuDataError(f'{name}: file name does not end in an image index')
        index = int(match.group(1))
        image = cv2.imdecode(np.frombuffer(data, np.uint8), cv2.IMREAD_UNCHANGED)
        if image is None or image.ndim != 2 or image.size == 0:
            raise NyuDataError(f'{name}: not a single-channel label PNG')
        if int(image.max()) > num_classes:
            raise NyuDataError(f'{name}: label value {int(image.max())} > {num_classes}')
        if index in out:
            raise NyuDataError(f'{name}: image {index} appears twice')
        out[index] = np.bincount(image.ravel(), minlength=num_classes + 1).astype(np.int64)
    if not out:
        raise NyuDataError(f'{path}: no PNG label images found')
    return out


# -- the full labelled dataset (MATLAB v7.3 / HDF5) -------------------------------------------

def _matlab_string(file, ref) -> str:
    obj = file[ref]
    if obj.attrs.get('MATLAB_empty', 0):
        return ''
    codes = np.asarray(obj[()]).ravel()
    return ''.join(chr(int(c)) for c in codes)


def _matlab_cellstr(file, key: str, path: Path) -> list[str]:
    if key not in file:
        raise NyuDataError(f'{path}: no {key!r} dataset (is this nyu_depth_v2_labeled.mat?)')
    refs = np.asarray(file[key][()])
    if refs.dtype != object or refs.ndim != 2 or 1 not in refs.shape:
        raise NyuDataError(f'{path}: {key!r} is not a MATLAB cell vector of strings '
                           f'(dtype {refs.dtype}, shape {refs.shape})')
    try:
        return [_matlab_string(file, ref) for ref in refs.ravel()]
    except (KeyError, ValueError, TypeError) as exc:
        raise NyuDataError(f'{path}: cannot read the strings of {key!r}: {exc}') from exc


@dataclass(frozen=True)
class LabelledDataset:
    """What :func:`read_labelled_mat` extracts from ``nyu_depth_v2_labeled.mat``."""

    names: tuple[str, ...]
    scenes: tuple[str, ...]
    """Scene type of image i (0-based position = index - 1)."""
    pixel_counts: dict[int, np.ndarray]
    """1-based image index -> (len(names) + 1,) pixel counts."""


def read_labelled_mat(path: str | os.PathLike,
                      progress: Callable[[int, int], None] | None = None) -> LabelledDataset:
    """Read ``labels``, ``names`` and ``sceneTypes`` of the NYU labelled dataset file.

    Label images are read one at a time (the real file holds 1449 × 640 × 480 uint16 labels,
    about 0.9 GB). ``progress(done, total)`` is called after each image.
    """
    import h5py

    path = Path(path)
    if not path.is_file():
        raise NyuDataError(f'{path}: file not found')
    try:
        file = h5py.File(path, 'r')
    except OSError as exc:
        raise NyuDataError(f'{path}: not an HDF5 (MATLAB v7.3) file: {exc}') from exc
    with file:
        names = _matlab_cellstr(file, 'names', path)
        scenes = _matlab_cellstr(file, 'sceneTypes', path)
        if 'labels' not in file:
            raise NyuDataError(f'{path}: no "labels" dataset')
        labels = file['labels']
        if labels.ndim != 3 or labels.dtype.kind not in 'ui':
            raise NyuDataError(f'{path}: "labels" must be (N, W, H) integers, got '
                               f'{labels.dtype} {labels.shape}')
        total = labels.shape[0]
        if len(scenes) != total:
            raise NyuDataError(f'{path}: {total} label images but {len(scenes)} sceneTypes')
        if len(set(names)) != len(names):
            raise NyuDataError(f'{path}: "names" has duplicates')
        counts: dict[int, np.ndarray] = {}
        for i in range(total):
            image = np.asarray(labels[i])
            top = int(image.max()) if image.size else 0
            if image.size and int(image.min()) < 0:
                raise NyuDataError(f'{path}: image {i + 1} has negative labels')
            if top > len(names):
                raise NyuDataError(f'{path}: image {i + 1} has label {top} but there are only '
                                   f'{len(names)} names')
            counts[i + 1] = np.bincount(image.ravel().astype(np.int64),
                                        minlength=len(names) + 1)
            if progress is not None:
                progress(i + 1, total)
    return LabelledDataset(tuple(names), tuple(scenes), counts)


# -- accumulation -----------------------------------------------------------------------------

def accumulate(pixel_counts: Mapping[int, np.ndarray], scene_of: Mapping[int, str],
               classes: Sequence[str], scenes: Iterable[str], level: str,
               statistic: str = 'presence', min_pixels: int = 1,
               all_images: Mapping[str, int] | None = None) -> OccurrenceCounts:
    """Sum per-image pixel counts into per-scene statistics.

    Args:
        pixel_counts: image index -> (K + 1,) pixel counts, entry 0 = unlabelled.
        scene_of: image index -> scene type; every image of ``pixel_counts`` needs one.
        classes: the K class names (label value i + 1 = classes[i]).
        scenes: the scene types to report, in order (scenes without images get zero rows).
        statistic: ``presence`` (images with >= ``min_pixels`` pixels of the class) or ``pixels``.
        all_images: scene -> image count of the whole labelled set (default: the images used).
    """
    if statistic not in STATISTICS:
        raise ValueError(f'statistic must be one of {", ".join(STATISTICS)}, got {statistic!r}')
    if min_pixels < 1:
        raise ValueError(f'min_pixels must be >= 1, got {min_pixels}')
    scenes = tuple(scenes)
    row = {s: i for i, s in enumerate(scenes)}
    k = len(classes)
    counts = np.zeros((len(scenes), k), dtype=np.int64)
    images = np.zeros(len(scenes), dtype=np.int64)
    for index in sorted(pixel_counts):
        pc = np.asarray(pixel_counts[index])
        if pc.shape != (k + 1,):
            raise NyuDataError(f'image {index}: {pc.shape[0]} counts, expected {k + 1}')
        scene = scene_of.get(index)
        if scene is None:
            raise NyuDataError(f'image {index} has labels but no scene type')
        if scene not in row:
            raise NyuDataError(f'image {index}: scene type {scene!r} is not in the scene list')
        s = row[scene]
        images[s] += 1
        if statistic == 'presence':
            counts[s] += pc[1:] >= min_pixels
        else:
            counts[s] += pc[1:]
    if all_images is None:
        total = images.copy()
    else:
        total = np.array([int(all_images.get(s, 0)) for s in scenes], dtype=np.int64)
    return OccurrenceCounts(level, tuple(classes), scenes, counts, images, total, statistic,
                            int(min_pixels))


def scene_totals(scene_table: Mapping[int, SceneImage]) -> dict[str, int]:
    """Scene type -> number of images in the scene table."""
    totals: dict[str, int] = {}
    for item in scene_table.values():
        totals[item.scene] = totals.get(item.scene, 0) + 1
    return totals


def scene_order(totals: Mapping[str, int]) -> tuple[str, ...]:
    """Scene types by decreasing image count, ties alphabetical (a stable, readable order)."""
    return tuple(sorted(totals, key=lambda s: (-totals[s], s)))
