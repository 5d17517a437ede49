"""The object classifier interface, its checks, and the factory that loads real weights.

The detector talks to a classifier only through :class:`ObjectClassifier`: a ``categories``
list (the 1000 ImageNet ILSVRC-2012 synsets of ``synset_words.txt``, in output order) and a
batched ``predict(crops)`` returning one probability row per crop. Preprocessing (resize to the
network input, channel order, mean) is the classifier's business, because it depends on the
weights' convention.

:func:`load_classifier` builds the real one from a :class:`ClassifierSpec` with the perception
package's network definitions, weight loaders and preprocessing (``load_network``); without
weights it refuses with :class:`ClassifierUnavailable` -- it never substitutes a stand-in.
"""

from __future__ import annotations

import re
from collections.abc import Sequence
from dataclasses import dataclass
from functools import lru_cache
from importlib import resources
from pathlib import Path
from typing import Protocol, runtime_checkable

import numpy as np

from semantic_perception.categories import CategoryList, load_category_file, parse_category_text
from semantic_perception.perception_config import MODES as PREPROCESSING_MODES
from semantic_perception.perception_config import PRECISIONS

#: The class axis of every object prior: ILSVRC-2012, as AlexNet / CaffeNet order it.
IMAGENET_CLASSES = 1000
FORMATS = ('auto', 'torchvision', 'caffe')
DEVICES = ('cpu', 'cuda')
#: How boxes are classified: ``exact`` per-crop, or ``shared_trunk`` (one conv trunk a frame).
INFERENCE_MODES = ('exact', 'shared_trunk')
#: Long sides [px] of the shared trunk's image pyramid (see object_boost.shared_trunk).
DEFAULT_SIDES = (320, 640)
#: The reference recipe of each weight family (``preprocessing: auto``), applied per crop.
REFERENCE_RECIPES = {'torchvision': 'torchvision', 'caffe': 'caffe'}
#: Per-channel BGR mean (0-255) of ILSVRC-2012 training images, the mean BVLC's CaffeNet
#: subtracts (channel averages of Caffe's ``ilsvrc_2012_mean.npy``).
IMAGENET_BGR_MEAN = (104.00698793, 116.66876762, 122.67891434)
#: Tolerance on each probability row's sum.
ROW_SUM_TOLERANCE = 1e-3
_MEAN_VALUES = re.compile(r'^\s*[-+0-9.eE]+\s*,\s*[-+0-9.eE]+\s*,\s*[-+0-9.eE]+\s*$')


class ClassifierError(ValueError):
    """A classifier, its categories or its output are unusable; the message says why."""


class ClassifierUnavailable(RuntimeError):
    """No classifier can be built from the configuration (no weights, or no loader)."""


@runtime_checkable
class ObjectClassifier(Protocol):
    """What the detector needs from an object classifier."""

    categories: CategoryList
    """Output names: ImageNet wnids (``n01440764``, ...) in output order."""

    def predict(self, crops: Sequence[np.ndarray]) -> np.ndarray:
        """Class probabilities for RGB uint8 crops of shape (h, w, 3) (any size >= 1 px).

        Returns (len(crops), len(categories)) float, each row summing to 1.
        """
        ...


@lru_cache(maxsize=1)
def imagenet_categories() -> CategoryList:
    """The shipped ``synset_words.txt`` (1000 ImageNet synsets, AlexNet output order)."""
    ref = resources.files('object_boost') / 'data' / 'imagenet' / 'synset_words.txt'
    return parse_category_text(ref.read_text(encoding='utf-8'), '<shipped synset_words.txt>')


def check_categories(categories: CategoryList, expected: CategoryList | None = None) -> None:
    """Refuse a category list that is not the ImageNet-1000 synset list in output order.

    The object priors are defined over those synsets; a Places or 1001-class list would
    silently pair priors with the wrong outputs.
    """
    expected = expected or imagenet_categories()
    if len(categories) != len(expected):
        raise ClassifierError(
            f'classifier has {len(categories)} categories ({categories.source}); the object '
            f'priors need the {len(expected)} ImageNet classes of synset_words.txt (wrong '
            'weights or category file?)')
    if tuple(categories.names) != tuple(expected.names):
        diff = next(i for i, (a, b) in enumerate(zip(categories.names, expected.names))
                    if a != b)
        raise ClassifierError(
            f'classifier category {diff} is {categories.names[diff]!r} but synset_words.txt has '
            f'{expected.names[diff]!r} there; the categories must be the ImageNet synsets in '
            f'AlexNet output order ({categories.source})')


def check_crops(crops: Sequence[np.ndarray]) -> None:
    """Every crop must be a non-empty (h, w, 3) uint8 array."""
    for i, crop in enumerate(crops):
        crop = np.asarray(crop)
        if crop.ndim != 3 or crop.shape[2] != 3 or crop.dtype != np.uint8:
            raise ClassifierError(f'crop {i}: expected (h, w, 3) uint8 RGB, got '
                                  f'{crop.dtype} {crop.shape}')
        if crop.shape[0] == 0 or crop.shape[1] == 0:
            raise ClassifierError(f'crop {i}: zero-size crop {crop.shape[1]}x{crop.shape[0]}')


def check_probabilities(probabilities: np.ndarray, rows: int, columns: int,
                        what: str = 'classifier output') -> np.ndarray:
    """Validate (rows, columns) probabilities; returns them as float64."""
    p = np.asarray(probabilities, dtype=np.float64)
    if p.shape != (rows, columns):
        raise ClassifierError(f'{what}: expected shape ({rows}, {columns}), got {p.shape}')
    if not np.all(np.isfinite(p)):
        raise ClassifierError(f'{what}: contains NaN or inf')
    if np.any(p < 0):
        raise ClassifierError(f'{what}: contains negative probabilities')
    sums = p.sum(axis=1)
    bad = np.flatnonzero(np.abs(sums - 1.0) > ROW_SUM_TOLERANCE)
    if bad.size:
        raise ClassifierError(f'{what}: row {int(bad[0])} sums to {sums[bad[0]]:.6g}, not 1 '
                              '(softmax output expected)')
    return p


def classify_crops(classifier: ObjectClassifier, crops: Sequence[np.ndarray],
                   batch_size: int = 100) -> np.ndarray:
    """Run ``classifier`` on ``crops`` in batches; returns checked (N, C) float64."""
    if batch_size < 1:
        raise ValueError(f'batch_size must be >= 1, got {batch_size}')
    check_crops(crops)
    columns = len(classifier.categories)
    if not crops:
        return np.zeros((0, columns))
    parts = []
    for start in range(0, len(crops), batch_size):
        batch = list(crops[start:start + batch_size])
        parts.append(check_probabilities(classifier.predict(batch), len(batch), columns))
    return np.concatenate(parts)


@dataclass(frozen=True)
class ClassifierSpec:
    """How to build the object classifier (``classifier`` section of object_boost.yaml,
    ``--weights/--format/--prototxt/--categories/--mean/--device`` on the CLI).

    Attributes:
        weights: ``alexnet-owt-*.pth`` (torchvision layout) or
            ``bvlc_reference_caffenet.caffemodel``; None = not configured.
        format: ``auto`` (from the file name), ``torchvision`` or ``caffe``.
        prototxt: Caffe deploy ``.prototxt`` when the ``.caffemodel`` needs one.
        categories: category file (default: the shipped ``synset_words.txt``).
        mean: ``''`` = the weights' convention (torchvision: ImageNet mean/std; Caffe: the
            BVLC per-channel BGR mean), ``'B,G,R'`` values (0-255), or a ``.binaryproto`` file.
        device: ``cpu`` or ``cuda``.
        batch_size: crops per forward pass.
        precision: ``float32`` (exact, the default), ``bfloat16`` (faster on CPUs with AMX /
            AVX-512-BF16; outputs deviate, see docs/object_boost.md) or ``auto`` (bfloat16
            where the CPU computes it natively, else float32).
        inference: ``exact`` (every box crop through the whole network, the default) or
            ``shared_trunk`` (conv trunk once per frame, each box read off conv5:
            :mod:`object_boost.shared_trunk`; faster, approximate).
        preprocessing: ``auto`` (the weights' reference recipe applied to each crop:
            ``torchvision`` for ``alexnet-owt``, ``caffe`` for ``.caffemodel``) or any mode
            of the perception package (``squeeze``: the R-CNN warp, the former default).
        trunk_sides: long side [px] of each image-pyramid level of ``shared_trunk``.
    """

    weights: Path | None = None
    format: str = 'auto'
    prototxt: Path | None = None
    categories: Path | None = None
    mean: str = ''
    device: str = 'cpu'
    batch_size: int = 100
    precision: str = 'float32'
    inference: str = 'exact'
    preprocessing: str = 'auto'
    trunk_sides: tuple[int, ...] = DEFAULT_SIDES

    def __post_init__(self):
        # paths given as strings (the Python API) work as the Path the YAML loader gives
        # ('' is no file, as the YAML loader reads an empty value)
        for name in ('weights', 'prototxt', 'categories'):
            value = getattr(self, name)
            if isinstance(value, str) and not value.strip():
                object.__setattr__(self, name, None)
            elif value is not None and not isinstance(value, Path):
                object.__setattr__(self, name, Path(value))
        if self.inference not in INFERENCE_MODES:
            raise ValueError(f'classifier inference must be one of '
                             f'{", ".join(INFERENCE_MODES)}, got {self.inference!r}')
        if self.preprocessing not in PREPROCESSING_MODES:
            raise ValueError(f'classifier preprocessing must be one of '
                             f'{", ".join(PREPROCESSING_MODES)}, got {self.preprocessing!r}')
        sides = tuple(int(v) for v in self.trunk_sides)
        if not sides or len(sides) > 6 or any(v < 32 or v > 4096 for v in sides):
            raise ValueError('classifier trunk_sides must be 1 to 6 sides in [32, 4096] px, '
                             f'got {list(self.trunk_sides)}')
        object.__setattr__(self, 'trunk_sides', sides)
        if self.format not in FORMATS:
            raise ValueError(f'classifier format must be one of {", ".join(FORMATS)}, '
                             f'got {self.format!r}')
        if self.device not in DEVICES:
            raise ValueError(f'classifier device must be one of {", ".join(DEVICES)}, '
                             f'got {self.device!r}')
        if self.batch_size < 1:
            raise ValueError(f'classifier batch_size must be >= 1, got {self.batch_size}')
        if self.precision not in PRECISIONS:
            raise ValueError(f'classifier precision must be one of {", ".join(PRECISIONS)}, '
                             f'got {self.precision!r}')
        if self.mean and not _MEAN_VALUES.match(self.mean) and \
                not self.mean.endswith('.binaryproto'):
            raise ValueError(f'classifier mean must be empty, "B,G,R" or a .binaryproto file, '
                             f'got {self.mean!r}')

    def resolved_format(self) -> str:
        """``torchvision`` or ``caffe``: ``format``, or what the perception loader makes of the
        file (extension, else content)."""
        if self.format != 'auto':
            return self.format
        from semantic_perception.network.errors import ModelFileError
        from semantic_perception.network.model import guess_format

        try:
            kind = guess_format(Path(self.weights))
        except ModelFileError as exc:
            raise ClassifierError(str(exc)) from exc
        return 'caffe' if kind == 'caffe' else 'torchvision'


NO_WEIGHTS_MESSAGE = (
    'no object classifier weights configured: give an ImageNet AlexNet file with --weights '
    '(CLI) or the weights parameter (node): torchvision\'s alexnet-owt-*.pth or BVLC\'s '
    'bvlc_reference_caffenet.caffemodel (with --prototxt). No weights ship with this project.')


def load_classifier(spec: ClassifierSpec) -> ObjectClassifier:
    """Build the ImageNet AlexNet classifier described by ``spec``.

    Raises ClassifierUnavailable when no weights are configured or they cannot be loaded in
    this build, ClassifierError when the files are unusable (missing, wrong class count).
    """
    if spec.weights is None or not str(spec.weights):
        raise ClassifierUnavailable(NO_WEIGHTS_MESSAGE)
    if not spec.weights.is_file():
        raise ClassifierError(f'{spec.weights}: weights file not found')
    fmt = spec.resolved_format()
    if fmt == 'torchvision' and spec.mean:
        raise ClassifierError(f'{spec.weights}: a mean ({spec.mean!r}) applies to Caffe weights '
                              'only; torchvision checkpoints use the ImageNet mean/std')
    if fmt == 'caffe' and spec.prototxt is not None and not spec.prototxt.is_file():
        raise ClassifierError(f'{spec.prototxt}: prototxt file not found')
    if spec.mean.endswith('.binaryproto') and not Path(spec.mean).is_file():
        raise ClassifierError(f'{spec.mean}: mean file not found')
    categories = load_category_file(spec.categories) if spec.categories is not None \
        else imagenet_categories()
    check_categories(categories)
    classifier = _build_alexnet(spec, fmt, categories)
    check_categories(classifier.categories)
    return classifier


class AlexNetClassifier:
    """The perception package's network (:func:`semantic_perception.network.load_network`)
    as an :class:`ObjectClassifier`, exact: each crop is prepared by ``recipe`` (a
    preprocessing mode of the perception package; by default the weights' reference recipe,
    applied to the crop as if it were the whole image) and batched ``batch_size`` at a time."""

    def __init__(self, model, categories: CategoryList, batch_size: int,
                 recipe: str = 'squeeze'):
        self.model = model
        self.categories = categories
        self.batch_size = batch_size
        self.recipe = recipe

    def predict(self, crops: Sequence[np.ndarray]) -> np.ndarray:
        from object_boost.crop_recipes import FAST_RECIPES, classify_spread
        if self.recipe not in FAST_RECIPES or not len(crops):
            return self.model.predict(list(crops), mode=self.recipe,
                                      batch_size=self.batch_size).prob
        return classify_spread(self.model, crops, self.recipe, self.batch_size)

    def describe(self) -> str:
        return f'{self.model.describe()}; exact per-crop, recipe {self.recipe}'


class SharedTrunkClassifier(AlexNetClassifier):
    """:class:`AlexNetClassifier` that also classifies boxes of a whole image from one
    shared conv trunk (:class:`object_boost.shared_trunk.SharedTrunk`, which ``options``
    are passed to: ``regions``, ``shrink_penalty``, ``pack_head``); ``predict`` on crops
    stays exact."""

    def __init__(self, model, categories: CategoryList, batch_size: int, recipe: str,
                 sides: Sequence[int] = DEFAULT_SIDES, **options):
        super().__init__(model, categories, batch_size, recipe)
        from object_boost.shared_trunk import SharedTrunk
        self.trunk = SharedTrunk(model, recipe, sides, batch_size=max(batch_size, 1),
                                 **options)

    def predict_boxes(self, image: np.ndarray, boxes: np.ndarray,
                      context: float = 0.0) -> np.ndarray:
        """(N, classes) probabilities of ``boxes`` (N, 4) [px] of an RGB uint8 image, each
        widened by ``context`` of its size per side (as the detector crops)."""
        return self.trunk.predict_boxes(image, boxes, context)

    def describe(self) -> str:
        return (f'{self.model.describe()}; shared trunk at long sides '
                f'{", ".join(map(str, self.trunk.sides))} px'
                f'{" (box regions)" if self.trunk.regions else ""}, recipe view {self.recipe}')


def _mean(spec: ClassifierSpec, fmt: str):
    if fmt != 'caffe':
        return None                       # torchvision: ImageNet mean/std, fixed by the layout
    if not spec.mean:
        return IMAGENET_BGR_MEAN          # not the loader's Places205 default
    if spec.mean.endswith('.binaryproto'):
        return spec.mean
    return tuple(float(v) for v in spec.mean.split(','))


def _build_alexnet(spec: ClassifierSpec, fmt: str, categories: CategoryList
                   ) -> ObjectClassifier:
    """Load ``spec.weights`` with the perception package's loaders (no second copy of the
    network code) and wrap it; file problems and a wrong class count are ClassifierError."""
    from semantic_perception.network import ModelFileError, load_network

    try:
        model = load_network(spec.weights, prototxt=spec.prototxt, mean=_mean(spec, fmt),
                             architecture='caffe' if fmt == 'caffe' else 'torchvision_alexnet',
                             device=spec.device, precision=spec.precision, vocabulary=None)
    except ModelFileError as exc:
        raise ClassifierError(str(exc)) from exc
    except ValueError as exc:                       # device / mean problems
        raise ClassifierError(f'{spec.weights}: {exc}') from exc
    if model.num_classes != len(categories):
        raise ClassifierError(
            f'{spec.weights}: the network has {model.num_classes} outputs; the object priors '
            f'need the {len(categories)} ImageNet classes of {categories.source} (Places '
            'weights given instead of ImageNet ones?)')
    recipe = REFERENCE_RECIPES[fmt] if spec.preprocessing == 'auto' else spec.preprocessing
    if spec.inference == 'shared_trunk':
        from object_boost.shared_trunk import TrunkError
        try:
            return SharedTrunkClassifier(model, categories, spec.batch_size, recipe,
                                         spec.trunk_sides)
        except TrunkError as exc:
            raise ClassifierError(f'{spec.weights}: {exc}') from exc
    return AlexNetClassifier(model, categories, spec.batch_size, recipe)
