"""Build the object prior table from NYU Depth V2 ground truth (``object-boost priors build``).

Default inputs are the copies shipped in ``object_boost/data/`` (each with its SOURCE.md), so
``object-boost priors build --check`` reproduces the shipped ``object_priors_nyu40.json`` byte
for byte. With ``mat=`` (the full ``nyu_depth_v2_labeled.mat``) the table is built at the
894-name level from all 1449 labelled images instead.
"""

from __future__ import annotations

import hashlib
import os
from collections.abc import Callable
from dataclasses import dataclass, field, replace
from importlib import resources
from pathlib import Path

from object_boost.nyu import (
    NyuDataError,
    accumulate,
    pixel_counts_from_pngs,
    pixel_counts_from_tsv,
    read_class40_names,
    read_labelled_mat,
    read_names_to_40,
    read_scene_table,
    scene_order,
    scene_totals,
)
from object_boost.priors import ClassMapping, ObjectPriorTable, table_from_counts
from object_boost.wordnet import (
    NameMapping,
    group_mapping,
    load_exceptions,
    map_names,
    read_is_a,
    read_scannet_synsets,
)


def data_file(relative: str) -> Path:
    """A file of the package's ``data/`` folder."""
    return Path(str(resources.files('object_boost') / 'data' / relative))


def _default(relative: str):
    return field(default_factory=lambda: data_file(relative))


@dataclass(frozen=True)
class BuildInputs:
    """Every input of a table build; defaults are the shipped copies."""

    scene_table: Path = _default('nyuv2/nyuv2_labeled_1449_scene_types.tsv')
    pixel_counts: Path | None = _default('nyuv2/derived_test654_class40_pixelcounts.tsv')
    """Per-image 40-class pixel counts (used unless ``labels40`` or ``mat`` is given)."""
    labels40: Path | None = None
    """Folder or ``.tgz`` of 40-class label PNGs (instead of ``pixel_counts``)."""
    mat: Path | None = None
    """``nyu_depth_v2_labeled.mat``: 894-name level, all its images, its own scene types."""
    class40_names: Path = _default('nyuv2/nyu40_names.tsv')
    names_to_40: Path = _default('nyuv2/nyu894_names_to_40.tsv')
    scannet: Path = _default('scannet/scannetv2-labels.combined.tsv')
    wordnet: Path = _default('imagenet/wordnet.is_a.txt')
    synsets: Path = _default('imagenet/synset_words.txt')
    exceptions: Path = _default('nyu_imagenet_exceptions.yaml')
    statistic: str = 'presence'
    min_pixels: int = 1

    def with_paths(self, **paths: str | os.PathLike | None) -> BuildInputs:
        """A copy with the given paths replaced (None values are ignored)."""
        return replace(self, **{k: Path(v) for k, v in paths.items() if v is not None})


@dataclass(frozen=True)
class BuildResult:
    table: ObjectPriorTable
    names: dict[str, NameMapping]
    """The per-name WordNet mapping behind ``table.mapping`` (for review output)."""


def _sha256(path: Path) -> str:
    digest = hashlib.sha256()
    with open(path, 'rb') as handle:
        for block in iter(lambda: handle.read(1 << 20), b''):
            digest.update(block)
    return digest.hexdigest()


def _input_record(path: Path) -> dict[str, str]:
    # Base names only: the table must not depend on where the files were.
    if not path.exists():
        raise NyuDataError(f'{path}: not found')
    if path.is_dir():
        return {'file': path.name + '/', 'sha256': 'folder'}
    return {'file': path.name, 'sha256': _sha256(path)}


def build_prior_table(inputs: BuildInputs | None = None,
                      progress: Callable[[int, int], None] | None = None) -> BuildResult:
    """Build the table (see the module docstring); errors name the offending file."""
    from semantic_perception.categories import load_category_file

    inputs = inputs or BuildInputs()
    imagenet = load_category_file(inputs.synsets)
    hierarchy = read_is_a(inputs.wordnet)
    scannet = read_scannet_synsets(inputs.scannet)
    names894, to40 = read_names_to_40(inputs.names_to_40)
    used: dict[str, Path] = {}
    options: list[str] = []

    if inputs.mat is not None:
        dataset = read_labelled_mat(inputs.mat, progress)
        classes = dataset.names
        scene_of = {i + 1: s for i, s in enumerate(dataset.scenes)}
        totals: dict[str, int] = {}
        for s in dataset.scenes:
            totals[s] = totals.get(s, 0) + 1
        counts = accumulate(dataset.pixel_counts, scene_of, classes, scene_order(totals),
                            'nyu894', inputs.statistic, inputs.min_pixels, totals)
        used['labels'] = inputs.mat
        options.append(f'--mat {inputs.mat.name}')
        vocabulary = set(names894) | set(classes)
    else:
        classes = read_class40_names(inputs.class40_names)
        table_rows = read_scene_table(inputs.scene_table)
        if inputs.labels40 is not None:
            pixel_counts = pixel_counts_from_pngs(inputs.labels40, len(classes))
            used['labels'] = inputs.labels40
            options.append(f'--labels40 {inputs.labels40.name}')
        elif inputs.pixel_counts is not None:
            pixel_counts = pixel_counts_from_tsv(inputs.pixel_counts, len(classes))
            used['labels'] = inputs.pixel_counts
            options.append(f'--pixel-counts {inputs.pixel_counts.name}')
        else:
            raise NyuDataError('no label source: give pixel counts, label PNGs or the .mat')
        used['scene_table'] = inputs.scene_table
        options.append(f'--scene-table {inputs.scene_table.name}')
        used['class40_names'] = inputs.class40_names
        scene_of = {i: item.scene for i, item in table_rows.items()}
        totals = scene_totals(table_rows)
        counts = accumulate(pixel_counts, scene_of, classes, scene_order(totals), 'nyu40',
                            inputs.statistic, inputs.min_pixels, totals)
        vocabulary = set(names894)

    exceptions = load_exceptions(inputs.exceptions, vocabulary, imagenet.names, hierarchy)
    if inputs.mat is not None:
        names = map_names(classes, scannet, hierarchy, imagenet.names, exceptions)
        mapping = {n: ClassMapping({n: m.imagenet}) for n, m in names.items() if m.imagenet}
    else:
        names = map_names(names894, scannet, hierarchy, imagenet.names, exceptions)
        grouped = group_mapping(names, to40, classes)
        mapping = {k: ClassMapping(members) for k, members in grouped.items() if members}

    used.update(names_to_40=inputs.names_to_40, scannet=inputs.scannet,
                wordnet=inputs.wordnet, synsets=inputs.synsets, exceptions=inputs.exceptions)
    options.append(f'--statistic {inputs.statistic} --min-pixels {inputs.min_pixels}')
    provenance = {
        'command': 'object-boost priors build ' + ' '.join(options),
        'generator': 'object_boost.build.build_prior_table',
        'images_used': int(counts.images.sum()),
        'inputs': {key: _input_record(path) for key, path in used.items()},
        'p(c|place)': 'object_boost.priors: the statistic pooled over the place\'s NYU scene '
                      'types and normalised, shared evenly among each class\'s member names '
                      'and then among each name\'s ImageNet classes, mixed with the '
                      'configured default probability',
    }
    return BuildResult(table_from_counts(counts, mapping, provenance), names)
