"""Object priors p(c | place): the NYU-derived table, its file format, and per-place vectors.

The **prior table** (``object_priors_*.json``, written by ``object-boost priors build``) holds
ground-truth statistics, not probabilities: for each NYU scene type and each NYU object class
how often the class occurs (``presence``: in how many images; ``pixels``: how many pixels), the
number of images behind each scene, and the mapping NYU class -> ImageNet classes. A table may
instead hold ``probability`` rows (p(NYU class | scene), each row summing to 1) made elsewhere.

A **place** of ``config/places.yaml`` maps to a list of NYU scene types
(``config/object_boost.yaml``). Its object prior over the classifier's categories c is

    o(n | x) = pooled statistic of NYU class n over the place's scenes, normalised over n
    q(c | x) = sum over NYU classes n that map to c of o(n | x) / |M(n)|, renormalised over the
               mapped classes (M(n): the ImageNet classes of n; walls and floors map to none)
    p(c | x) = (1 - C * d) * q(c | x) + d

with d the default probability every class keeps (non-occurring and unmapped classes get
exactly d; C = number of categories), so p sums to 1 and no class is ever impossible (paper,
Sec. V-A). A place mapped to no scene (``[]``: NYU has nothing like it, e.g. a corridor or a
parking lot) gets the uniform prior 1 / C: boosting leaves its classifications unchanged.
"""

from __future__ import annotations

import json
import math
import os
import re
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np

from object_boost.nyu import STATISTICS, OccurrenceCounts
from semantic_perception.common.atomic import atomic_write_text
from semantic_perception.common.config import ConfigError

TABLE_FORMAT = 'object_boost/object_priors'
TABLE_VERSION = 1
TABLE_STATISTICS = (*STATISTICS, 'probability')
SHIPPED_TABLE = 'object_priors_nyu40.json'
#: Tolerance on the row sums of a ``probability`` table.
PROBABILITY_SUM_TOLERANCE = 1e-6
MODES = ('map', 'soft')
_WNID = re.compile(r'n\d{8}')


class PriorTableError(ValueError):
    """A prior table file is malformed or inconsistent; the message names the file."""


class MissingPriorError(KeyError):
    """A place has no object prior (not configured, or unknown to the table)."""

    def __str__(self) -> str:  # KeyError would print the repr of the message
        return str(self.args[0]) if self.args else 'missing object prior'


@dataclass(frozen=True)
class ClassMapping:
    """The ImageNet classes of one NYU class, per member NYU name.

    A 40-class NYU class groups several 894-level names (``otherprop`` holds cups, bottles,
    dogs, ...); each member name keeps its own ImageNet classes so that the class's occurrence
    is shared evenly among its *names* first and then among each name's ImageNet classes (a
    name with 118 ImageNet classes, like ``dog``, must not take 118 shares).
    """

    members: Mapping[str, tuple[str, ...]]
    """Member NYU name -> its ImageNet wnids (only names with at least one)."""

    @property
    def imagenet(self) -> tuple[str, ...]:
        """All ImageNet wnids of the class, sorted."""
        return tuple(sorted({w for ws in self.members.values() for w in ws}))

    def shares(self) -> dict[str, float]:
        """wnid -> fraction of the class's occurrence it receives (sums to 1)."""
        out: dict[str, float] = {}
        for wnids in self.members.values():
            for wnid in wnids:
                out[wnid] = out.get(wnid, 0.0) + 1.0 / (len(self.members) * len(wnids))
        return out


@dataclass(frozen=True, eq=False)
class ObjectPriorTable:
    """Per-scene object statistics plus the NYU -> ImageNet mapping (see module docstring)."""

    level: str
    statistic: str
    min_pixels: int
    classes: tuple[str, ...]
    scenes: tuple[str, ...]
    values: np.ndarray
    """(S, K): int64 counts, or float64 probabilities for ``statistic == 'probability'``."""
    images: np.ndarray
    all_images: np.ndarray
    mapping: Mapping[str, ClassMapping]
    provenance: Mapping[str, Any] = field(default_factory=dict)
    source: str = '<memory>'

    def scene_index(self, scene: str) -> int:
        try:
            return self.scenes.index(scene)
        except ValueError:
            raise MissingPriorError(f'{self.source}: unknown NYU scene type {scene!r} '
                                    f'(known: {", ".join(self.scenes)})') from None

    def occurrence(self, scenes: Sequence[str]) -> np.ndarray:
        """o(n | scenes): the pooled statistic normalised over the NYU classes, shape (K,)."""
        rows = [self.scene_index(s) for s in scenes]
        if self.statistic == 'probability':
            weights = self.images[rows].astype(np.float64)
            if weights.sum() == 0:
                weights = np.ones(len(rows))
            pooled = weights @ self.values[rows]
        else:
            pooled = self.values[rows].sum(axis=0).astype(np.float64)
        total = pooled.sum()
        if total <= 0:
            raise MissingPriorError(f'{self.source}: NYU scene type(s) {", ".join(scenes)} have '
                                    'no labelled images in this table')
        return pooled / total

    def imagenet_distribution(self, scenes: Sequence[str], categories: Sequence[str]
                              ) -> np.ndarray:
        """q(c | scenes) over ``categories`` (sums to 1), before the default floor."""
        column = {wnid: i for i, wnid in enumerate(categories)}
        o = self.occurrence(scenes)
        q = np.zeros(len(categories))
        for k, name in enumerate(self.classes):
            mapped = self.mapping.get(name)
            if mapped is None or o[k] == 0:
                continue
            for wnid, share in mapped.shares().items():
                q[column[wnid]] += o[k] * share
        total = q.sum()
        if total <= 0:
            raise MissingPriorError(f'{self.source}: no object class of scene(s) '
                                    f'{", ".join(scenes)} maps to an ImageNet class')
        return q / total

    def missing_categories(self, categories: Sequence[str]) -> list[str]:
        """Mapped ImageNet classes that are not in ``categories``, sorted."""
        have = set(categories)
        return sorted({w for m in self.mapping.values() for w in m.imagenet} - have)


def table_from_counts(counts: OccurrenceCounts, mapping: Mapping[str, ClassMapping],
                      provenance: Mapping[str, Any]) -> ObjectPriorTable:
    """Wrap freshly accumulated counts and a mapping as a table (validated like a loaded one)."""
    table = ObjectPriorTable(counts.level, counts.statistic, counts.min_pixels, counts.classes,
                             counts.scenes, counts.counts.astype(np.int64), counts.images,
                             counts.all_images,
                             {k: v for k, v in mapping.items() if v.members}, dict(provenance))
    return parse_prior_table(json.loads(format_prior_table(table)), '<built>')


# -- file format ------------------------------------------------------------------------------

def _dump(value: Any) -> str:
    return json.dumps(value, ensure_ascii=False, separators=(', ', ': '))


def format_prior_table(table: ObjectPriorTable) -> str:
    """The table as JSON text: fixed key order, one scene and one mapping entry per line, so
    identical inputs give byte-identical files and diffs stay readable."""
    integer = table.statistic != 'probability'
    lines = ['{',
             f' "format": {_dump(TABLE_FORMAT)},',
             f' "version": {TABLE_VERSION},',
             f' "level": {_dump(table.level)},',
             f' "statistic": {_dump(table.statistic)},',
             f' "min_pixels": {int(table.min_pixels)},',
             f' "classes": {_dump(list(table.classes))},',
             ' "scenes": [']
    for s, name in enumerate(table.scenes):
        row = [int(v) for v in table.values[s]] if integer else \
            [repr_float(v) for v in table.values[s]]
        entry = {'name': name, 'images': int(table.images[s]),
                 'all_images': int(table.all_images[s]), 'values': row}
        lines.append(f'  {_dump(entry)}' + (',' if s < len(table.scenes) - 1 else ''))
    lines.append(' ],')
    lines.append(' "mapping": {')
    names = [n for n in table.classes if n in table.mapping]
    for i, name in enumerate(names):
        entry = {n: list(w) for n, w in sorted(table.mapping[name].members.items())}
        lines.append(f'  {_dump(name)}: {_dump(entry)}' + (',' if i < len(names) - 1 else ''))
    lines.append(' },')
    provenance = json.dumps(dict(table.provenance), ensure_ascii=False, indent=2)
    lines.append(' "provenance": ' + provenance.replace('\n', '\n '))
    lines.append('}')
    return '\n'.join(lines) + '\n'


def repr_float(value: float) -> float:
    """Round to 12 significant digits so platform-dependent last bits do not change files."""
    return float(f'{float(value):.12g}')


def save_prior_table(table: ObjectPriorTable, path: str | os.PathLike) -> Path:
    """Write ``table`` atomically; returns the path."""
    path = Path(path)
    atomic_write_text(path, format_prior_table(table))
    return path


def _fail(source: str, problem: str) -> PriorTableError:
    return PriorTableError(f'{source}: {problem}')


def _nonneg_int(value: Any, source: str, what: str) -> int:
    if isinstance(value, bool) or not isinstance(value, int) or value < 0:
        raise _fail(source, f'{what} must be a non-negative integer, got {value!r}')
    return value


def parse_prior_table(data: Any, source: str) -> ObjectPriorTable:
    """Validate the decoded JSON of a prior table (see :func:`format_prior_table`)."""
    if not isinstance(data, dict):
        raise _fail(source, 'expected a JSON object')
    if data.get('format') != TABLE_FORMAT:
        raise _fail(source, f'not an object prior table (format {data.get("format")!r}, '
                    f'expected {TABLE_FORMAT!r})')
    if data.get('version') != TABLE_VERSION:
        raise _fail(source, f'unsupported version {data.get("version")!r} '
                    f'(this release reads {TABLE_VERSION})')
    unknown = set(data) - {'format', 'version', 'level', 'statistic', 'min_pixels', 'classes',
                           'scenes', 'mapping', 'provenance'}
    if unknown:
        raise _fail(source, f'unknown key(s) {", ".join(sorted(unknown))}')
    level = data.get('level')
    if not isinstance(level, str) or not level:
        raise _fail(source, '"level" must be a non-empty string')
    statistic = data.get('statistic')
    if statistic not in TABLE_STATISTICS:
        raise _fail(source, f'"statistic" must be one of {", ".join(TABLE_STATISTICS)}, '
                    f'got {statistic!r}')
    min_pixels = _nonneg_int(data.get('min_pixels', 1), source, '"min_pixels"')
    classes = data.get('classes')
    if not isinstance(classes, list) or not classes or \
            not all(isinstance(c, str) and c for c in classes):
        raise _fail(source, '"classes" must be a non-empty list of names')
    if len(set(classes)) != len(classes):
        raise _fail(source, '"classes" has duplicates')
    scenes_raw = data.get('scenes')
    if not isinstance(scenes_raw, list) or not scenes_raw:
        raise _fail(source, '"scenes" must be a non-empty list')
    names, values, images, all_images = [], [], [], []
    for i, entry in enumerate(scenes_raw):
        where = f'scenes[{i}]'
        if not isinstance(entry, dict) or set(entry) != {'name', 'images', 'all_images',
                                                         'values'}:
            raise _fail(source, f'{where} must have exactly name, images, all_images, values')
        name = entry['name']
        if not isinstance(name, str) or not name:
            raise _fail(source, f'{where}.name must be a non-empty string')
        where = f'scene {name!r}'
        if name in names:
            raise _fail(source, f'{where} appears twice')
        n_img = _nonneg_int(entry['images'], source, f'{where}: images')
        n_all = _nonneg_int(entry['all_images'], source, f'{where}: all_images')
        if n_img > n_all:
            raise _fail(source, f'{where}: {n_img} labelled images but only {n_all} in all')
        row = entry['values']
        if not isinstance(row, list) or len(row) != len(classes):
            raise _fail(source, f'{where}: expected {len(classes)} values, one per class')
        if statistic == 'probability':
            if not all(isinstance(v, (int, float)) and not isinstance(v, bool)
                       and math.isfinite(v) and v >= 0 for v in row):
                raise _fail(source, f'{where}: probabilities must be finite and >= 0')
            total = math.fsum(row)
            if abs(total - 1.0) > PROBABILITY_SUM_TOLERANCE:
                raise _fail(source, f'{where}: probabilities sum to {total:.9g}, not 1 (each '
                            'row of a "probability" table is p(class | scene))')
        else:
            for v in row:
                _nonneg_int(v, source, f'{where}: values')
            if statistic == 'presence' and row and max(row) > n_img:
                k = int(np.argmax(row))
                raise _fail(source, f'{where}: class {classes[k]!r} present in {row[k]} images '
                            f'but the scene has only {n_img} (presence counts images)')
        names.append(name)
        values.append(row)
        images.append(n_img)
        all_images.append(n_all)
    mapping_raw = data.get('mapping', {})
    if not isinstance(mapping_raw, dict):
        raise _fail(source, '"mapping" must be an object')
    mapping: dict[str, ClassMapping] = {}
    for name, entry in mapping_raw.items():
        if name not in classes:
            raise _fail(source, f'mapping: {name!r} is not one of the classes')
        if not isinstance(entry, dict) or not entry:
            raise _fail(source, f'mapping {name!r}: expected {{"<NYU name>": [wnids], ...}}')
        members = {}
        for member, wnids in entry.items():
            if not isinstance(wnids, list) or not wnids or \
                    not all(isinstance(w, str) and _WNID.fullmatch(w) for w in wnids):
                raise _fail(source, f'mapping {name!r}.{member!r}: expected a non-empty list '
                            'of wnids (nXXXXXXXX)')
            if len(set(wnids)) != len(wnids):
                raise _fail(source, f'mapping {name!r}.{member!r}: duplicate wnids')
            members[member] = tuple(wnids)
        mapping[name] = ClassMapping(members)
    provenance = data.get('provenance', {})
    if not isinstance(provenance, dict):
        raise _fail(source, '"provenance" must be an object')
    dtype = np.float64 if statistic == 'probability' else np.int64
    return ObjectPriorTable(level, statistic, min_pixels, tuple(classes), tuple(names),
                            np.array(values, dtype=dtype).reshape(len(names), len(classes)),
                            np.array(images, dtype=np.int64), np.array(all_images, np.int64),
                            mapping, provenance, source)


def shipped_table_path() -> Path:
    """The table shipped in the package (built from the data in ``object_boost/data``)."""
    return Path(str(resources.files('object_boost') / 'data' / SHIPPED_TABLE))


def load_prior_table(path: str | os.PathLike | None = None) -> ObjectPriorTable:
    """Load and validate a prior table (default: the shipped NYU 40-class table)."""
    path = Path(path) if path is not None else shipped_table_path()
    try:
        text = path.read_text(encoding='utf-8')
    except FileNotFoundError:
        raise PriorTableError(f'{path}: file not found') from None
    except (OSError, UnicodeDecodeError) as exc:
        raise PriorTableError(f'{path}: cannot read: {exc}') from exc
    try:
        data = json.loads(text)
    except json.JSONDecodeError as exc:
        raise PriorTableError(f'{path}: invalid JSON at line {exc.lineno}: {exc.msg}') from exc
    return parse_prior_table(data, str(path))


# -- priors per place -------------------------------------------------------------------------

@dataclass(frozen=True)
class PlaceSceneMap:
    """Place class -> NYU scene types, for one domain of ``config/places.yaml``."""

    domain: str
    scenes: Mapping[str, tuple[str, ...]]
    """Place name -> NYU scene types (empty tuple: neutral, uniform prior)."""
    source: str = '<memory>'
    key: str = ''
    """Key path of this mapping in its config file (for error messages)."""


@dataclass(frozen=True, eq=False)
class PlacePriors:
    """p(c | x) for every place x of a domain over the classifier's categories.

    Attributes:
        labels: place names, row order of ``matrix``.
        scenes: NYU scene types pooled for each place (empty = neutral).
        categories: category ids (ImageNet wnids), column order of ``matrix``.
        matrix: (X, C) float64, every row a distribution with all entries >= ``default``.
        default: the default probability d of non-occurring and unmapped classes.
    """

    labels: tuple[str, ...]
    scenes: tuple[tuple[str, ...], ...]
    categories: tuple[str, ...]
    matrix: np.ndarray
    default: float
    domain: str = ''

    def index(self, place: str) -> int:
        try:
            return self.labels.index(place)
        except ValueError:
            raise MissingPriorError(
                f'no object prior for place {place!r} in domain {self.domain!r} (configured: '
                f'{", ".join(self.labels)}); map it to NYU scene types in '
                'config/object_boost.yaml (places.<domain>.<place>, [] = neutral)') from None

    def row(self, place: str) -> np.ndarray:
        """p(c | place), shape (C,)."""
        return self.matrix[self.index(place)]

    def prior(self, labels: Sequence[str], probabilities: Sequence[float] | np.ndarray,
              mode: str = 'map') -> tuple[np.ndarray, str]:
        """The object prior for a place posterior p(x | I) over ``labels``.

        ``map`` (paper eq. 6): p(c | x*) with x* the most probable place. ``soft``:
        sum_x p(c | x) p(x | I), which degrades gracefully when the place is uncertain.
        Returns (prior (C,), description: the MAP place, or ``soft:<MAP place>``).
        Raises MissingPriorError if a label has no prior.
        """
        if mode not in MODES:
            raise ValueError(f'mode must be one of {", ".join(MODES)}, got {mode!r}')
        p = np.asarray(probabilities, dtype=np.float64)
        if p.shape != (len(labels),):
            raise ValueError(f'{len(labels)} labels but probabilities of shape {p.shape}')
        rows = [self.index(name) for name in labels]
        best = int(np.argmax(p))
        if mode == 'map':
            return self.matrix[rows[best]], labels[best]
        prior = p @ self.matrix[rows]
        return prior / prior.sum(), f'soft:{labels[best]}'


def build_place_priors(table: ObjectPriorTable, places: PlaceSceneMap,
                       categories: Sequence[str], default: float) -> PlacePriors:
    """Compute p(c | x) for every place of ``places`` (formula in the module docstring).

    Raises ConfigError naming the config key for unknown scene types or places without any
    labelled data, PriorTableError if the categories lack classes the table maps to.
    """
    categories = tuple(categories)
    c = len(categories)
    if not 0.0 < default < 1.0 / c:
        raise ValueError(f'default probability must be in (0, 1/{c}) = (0, {1.0 / c:.3g}), '
                         f'got {default!r}')
    missing = table.missing_categories(categories)
    if missing:
        raise PriorTableError(
            f'{table.source}: maps objects to {len(missing)} ImageNet class(es) the classifier '
            f'does not have (e.g. {", ".join(missing[:3])}); the classifier categories must '
            'be the ImageNet-1000 synsets (synset_words.txt)')
    rows = []
    for place, scenes in places.scenes.items():
        if not scenes:
            rows.append(np.full(c, 1.0 / c))
            continue
        key = f'{places.key}.{place}' if places.key else place
        for scene in scenes:
            if scene not in table.scenes:
                raise ConfigError(places.source, key, f'unknown NYU scene type {scene!r} '
                                  f'(the table {table.source} knows: {", ".join(table.scenes)})')
        try:
            q = table.imagenet_distribution(scenes, categories)
        except MissingPriorError as exc:
            raise ConfigError(places.source, key, f'{exc}; add another scene type or map the '
                              'place to [] (neutral)') from None
        rows.append((1.0 - c * default) * q + default)
    matrix = np.array(rows, dtype=np.float64).reshape(len(rows), c)
    matrix.setflags(write=False)
    return PlacePriors(tuple(places.scenes), tuple(tuple(s) for s in places.scenes.values()),
                       categories, matrix, float(default), places.domain)
