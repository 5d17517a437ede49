"""Top-1 / top-5 accuracy of object classification before and after place boosting.

Input: a folder of labelled object crops, ``ROOT/<place>/<label>/<image>``, where ``<place>``
is a place class of the domain and ``<label>`` is the object's ImageNet class, given as its
wnid (``n03063599``) or as its first name in ``synset_words.txt`` with ``_`` for spaces
(``coffee_mug``; names that two classes share, such as ``crane``, must be wnids).

The classifier's probabilities come either from running an :class:`ObjectClassifier` on the
crops or from a scores file (``.npz`` with ``files`` = crop paths relative to ROOT,
``probabilities`` (N, 1000), ``categories`` = the wnids in column order), so outputs of any
classifier can be evaluated without loading it here.
"""

from __future__ import annotations

import os
from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from object_boost.boost import boost, top_k
from object_boost.priors import PlacePriors
from semantic_perception.categories import CategoryList
from semantic_perception.common.atomic import atomic_write_bytes

IMAGE_SUFFIXES = ('.png', '.jpg', '.jpeg', '.bmp', '.ppm', '.tif', '.tiff')


class DatasetError(ValueError):
    """The crop folder or scores file is unusable; the message names the file."""


@dataclass(frozen=True)
class Crop:
    path: Path
    relative: str
    """Path relative to the dataset root, with ``/`` separators."""
    label: int
    """Index of the true class in the categories."""
    place: str


def label_index(name: str, categories: CategoryList) -> int:
    """Category index of a folder name: a wnid, or a class's unique first name."""
    if name in categories:
        return categories.index(name)
    wanted = name.replace('_', ' ').strip().lower()
    hits = [i for i, d in enumerate(categories.descriptions)
            if d.split(',')[0].strip().lower() == wanted]
    if len(hits) == 1:
        return hits[0]
    if hits:
        ids = ', '.join(categories.names[i] for i in hits)
        raise DatasetError(f'object label {name!r} is ambiguous ({ids}); name the folder by '
                           'its wnid')
    raise DatasetError(f'object label {name!r} is neither a wnid nor the first name of an '
                       f'ImageNet class of {categories.source}')


def find_crops(root: str | os.PathLike, categories: CategoryList,
               places: Iterable[str] | None = None) -> list[Crop]:
    """All crops under ``root`` (layout in the module docstring), sorted by path.

    ``places`` restricts which place folders are allowed (others are an error naming them).
    """
    root = Path(root)
    if not root.is_dir():
        raise DatasetError(f'{root}: not a folder')
    allowed = set(places) if places is not None else None
    out = []
    for place_dir in sorted(p for p in root.iterdir() if p.is_dir()):
        if allowed is not None and place_dir.name not in allowed:
            raise DatasetError(f'{place_dir}: {place_dir.name!r} is not a place of the domain '
                               f'({", ".join(sorted(allowed))})')
        for label_dir in sorted(p for p in place_dir.iterdir() if p.is_dir()):
            label = label_index(label_dir.name, categories)
            for file in sorted(label_dir.iterdir()):
                if file.is_file() and file.suffix.lower() in IMAGE_SUFFIXES:
                    out.append(Crop(file, file.relative_to(root).as_posix(), label,
                                    place_dir.name))
    if not out:
        raise DatasetError(f'{root}: no crops found (expected <place>/<label>/<image>)')
    return out


def read_image(path: str | os.PathLike) -> np.ndarray:
    """An image file as RGB uint8 (H, W, 3) (the perception package's reader: 16-bit and
    alpha images too); DatasetError if unreadable or empty."""
    from semantic_perception.images import ImageError, read_image_file

    try:
        return read_image_file(path)
    except ImageError as exc:
        raise DatasetError(str(exc)) from exc


def save_scores(path: str | os.PathLike, files: Sequence[str], probabilities: np.ndarray,
                categories: CategoryList) -> None:
    """Write a scores file (see the module docstring) atomically."""
    import io

    p = np.asarray(probabilities, dtype=np.float32)
    if p.shape != (len(files), len(categories)):
        raise ValueError(f'{len(files)} files but probabilities of shape {p.shape}')
    buffer = io.BytesIO()
    np.savez(buffer, files=np.array(list(files), dtype=str), probabilities=p,
             categories=np.array(categories.names, dtype=str))
    atomic_write_bytes(Path(path), buffer.getvalue())


def load_scores(path: str | os.PathLike, crops: Sequence[Crop],
                categories: CategoryList) -> np.ndarray:
    """The probability rows of ``crops`` from a scores file, (len(crops), C) float64."""
    from object_boost.classifier import ClassifierError, check_probabilities

    path = Path(path)
    try:
        with np.load(path, allow_pickle=False) as data:
            files = [str(f) for f in data['files']]
            probabilities = np.asarray(data['probabilities'], dtype=np.float64)
            names = [str(c) for c in data['categories']]
    except FileNotFoundError:
        raise DatasetError(f'{path}: file not found') from None
    except (OSError, ValueError, KeyError) as exc:
        raise DatasetError(f'{path}: not a scores file (.npz with files, probabilities, '
                           f'categories): {exc}') from exc
    if tuple(names) != tuple(categories.names):
        raise DatasetError(f'{path}: its categories are not the classifier categories '
                           f'({len(names)} vs {len(categories)} or a different order)')
    try:
        probabilities = check_probabilities(probabilities, len(files), len(categories),
                                            str(path))
    except ClassifierError as exc:
        raise DatasetError(str(exc)) from None
    row = {f: i for i, f in enumerate(files)}
    missing = [c.relative for c in crops if c.relative not in row]
    if missing:
        raise DatasetError(f'{path}: no scores for {len(missing)} crop(s), e.g. {missing[0]}')
    return probabilities[[row[c.relative] for c in crops]]


@dataclass(frozen=True)
class Accuracy:
    count: int
    top1_before: float
    topk_before: float
    top1_after: float
    topk_after: float


@dataclass(frozen=True)
class Evaluation:
    k: int
    overall: Accuracy
    per_place: dict[str, Accuracy]
    per_label: dict[int, Accuracy]


def _accuracy(labels: np.ndarray, before: np.ndarray, after: np.ndarray,
              k: int) -> Accuracy:
    bi, _ = top_k(before, k)
    ai, _ = top_k(after, k)
    hit_b = bi == labels[:, None]
    hit_a = ai == labels[:, None]
    return Accuracy(len(labels), float(hit_b[:, 0].mean()), float(hit_b.any(1).mean()),
                    float(hit_a[:, 0].mean()), float(hit_a.any(1).mean()))


def evaluate(crops: Sequence[Crop], probabilities: np.ndarray, priors: PlacePriors,
             k: int = 5) -> Evaluation:
    """Accuracy of ``probabilities`` (N, C) for ``crops`` before and after boosting each crop
    with the prior of its place (the place label is ground truth, so x* is that place)."""
    if len(crops) == 0:
        raise DatasetError('no crops to evaluate')
    p = np.asarray(probabilities, dtype=np.float64)
    labels = np.array([c.label for c in crops], dtype=np.int64)
    places = [c.place for c in crops]
    after = np.empty_like(p)
    for place in sorted(set(places)):
        sel = np.array([q == place for q in places])
        after[sel] = boost(p[sel], priors.row(place))
    per_place = {}
    for place in sorted(set(places)):
        sel = np.array([q == place for q in places])
        per_place[place] = _accuracy(labels[sel], p[sel], after[sel], k)
    per_label = {int(lab): _accuracy(labels[labels == lab], p[labels == lab],
                                     after[labels == lab], k)
                 for lab in sorted(set(labels.tolist()))}
    return Evaluation(k, _accuracy(labels, p, after, k), per_place, per_label)
