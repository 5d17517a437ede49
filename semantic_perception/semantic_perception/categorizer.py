"""The place categorization pipeline: network -> fc7 -> forests -> eq. (2) -> Bayes filter.

One object per image stream; the node, the CLI and the replay all drive this class::

    cat = PlaceCategorizer(model, load_label_set(domain='office'), stay_probability=0.95)
    posterior = cat.process(rgb, stamp_ns, 'camera')      # PlacePosterior over labels.names

The published vector is over the domain's class names in their ``places.yaml`` order (what the
mapper is configured with). Forests found for classes that name them (``forest:``) are used;
forests no class names are ignored (reported through ``log``) unless ``append_unlisted`` is set,
which appends them as extra classes -- and so changes the label list.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass

import numpy as np

from semantic_perception.bayes_filter import PlaceFilter
from semantic_perception.common.labels import LabelSet, PlaceClass, load_label_set
from semantic_perception.common.posterior import PlacePosterior
from semantic_perception.forests import ForestDirectory, OneVsAllForest
from semantic_perception.likelihood import CombinedLikelihood, NoEvidenceError
from semantic_perception.network.errors import ModelFileError
from semantic_perception.network.model import NetworkModel, Prediction, load_network
from semantic_perception.perception_config import DomainConfig, NetworkConfig, PerceptionConfig


@dataclass(frozen=True)
class FrameTiming:
    """Wall time of the last frame's stages [ms]."""

    network_ms: float = 0.0
    forests_ms: float = 0.0
    filter_ms: float = 0.0


class PlaceCategorizer:
    """Network + one-vs-all forests + Bayes filter over a domain's place classes."""

    def __init__(self, model: NetworkModel, labels: LabelSet, *,
                 stay_probability: float = 0.95, mode: str = 'auto',
                 vocabulary: str | None = None,
                 forests: Mapping[str, OneVsAllForest] | None = None,
                 append_unlisted: bool = False, appended_prior: float = 1.0,
                 log: Callable[[str], None] | None = None):
        self.model = model
        self.label_set = labels
        self.mode = mode
        self.stay_probability = stay_probability
        self.vocabulary = vocabulary if vocabulary is not None else model.vocabulary
        self.append_unlisted = append_unlisted
        self.appended_prior = appended_prior
        self._log = log or (lambda message: None)
        if self.vocabulary is not None and self.vocabulary not in labels.vocabularies():
            self._log(f'no class of domain {labels.domain!r} lists {self.vocabulary} '
                      'categories; only forests can observe its classes')
        self.timing = FrameTiming()
        self._classes: tuple[PlaceClass, ...] = ()
        self._forests: dict[str, OneVsAllForest] = {}
        self._ignored: set[str] = set()
        self.filter: PlaceFilter | None = None
        self.set_forests(forests or {})

    # -- configuration -----------------------------------------------------------------------
    @property
    def labels(self) -> tuple[str, ...]:
        """Class names of every published vector, in order."""
        return tuple(c.name for c in self._classes)

    @property
    def source(self) -> str:
        """What produces the likelihood, for ``PlacePosterior.source``: the network's vocabulary
        and kind (``places365_alexnet``, ``places205_caffenet``), ``+forests`` when forests add
        classes."""
        kind = 'caffenet' if self.model.file_format == 'caffe' else 'alexnet'
        name = f'{self.vocabulary or "network"}_{kind}'
        return name + '+forests' if self._forests else name

    @property
    def forests(self) -> dict[str, OneVsAllForest]:
        """The forests in use (name -> forest)."""
        return dict(self._forests)

    def set_forests(self, forests: Mapping[str, OneVsAllForest]) -> None:
        """Use these forests from now on (e.g. after the classifier directory changed).

        The filter keeps its belief unless the label list changes (``append_unlisted``).
        """
        for forest in forests.values():
            if forest.feature_dim != self.model.feature_dim:
                raise ValueError(f'classifier {forest.name!r} expects {forest.feature_dim}-d '
                                 f'features; the network gives {self.model.feature_dim}-d')
        listed = {c.forest for c in self.label_set.classes if c.forest}
        classes = list(self.label_set.classes)
        for name in sorted(set(forests) - listed):
            if self.append_unlisted:
                classes.append(PlaceClass(name=name, display_name=name.replace('_', ' '),
                                          colour=self.label_set.unknown_colour,
                                          prior=self.appended_prior, forest=name))
            elif name not in self._ignored:
                self._log(f'classifier {name!r} is ignored: no class of domain '
                          f'{self.label_set.domain!r} names it (add "forest: {name}" to a '
                          'class in places.yaml, or set append_unlisted)')
                self._ignored.add(name)
        used = [n for n in sorted(forests) if n in listed or self.append_unlisted]
        self._forests = {n: forests[n] for n in used}
        self._forest_order = tuple(used)
        self.likelihood_model = CombinedLikelihood.for_labels(
            classes, self.model.names, self.vocabulary, self._forest_order)
        for name in self.likelihood_model.unobservable:
            self._log(f'class {name!r} has no {self.vocabulary or "network"} categories and no '
                      'loaded classifier: its likelihood is 0 until one is added')
        new_classes = tuple(classes)
        if new_classes != self._classes or self.filter is None:
            if self._classes and [c.name for c in new_classes] != list(self.labels):
                self._log(f'label list changed to {", ".join(c.name for c in new_classes)}; '
                          'the filter restarts from the prior')
            self._classes = new_classes
            prior = np.array([c.prior for c in new_classes], dtype=np.float64)
            self.filter = PlaceFilter(prior, self.stay_probability, labels=self.labels)

    def reset(self) -> None:
        """Restart the filter from the domain prior."""
        self.filter.reset()

    # -- per-frame computation ---------------------------------------------------------------
    def forest_outputs(self, features: np.ndarray) -> np.ndarray:
        """p(y_j | I) of every forest in use, (N, m) for features (N, D)."""
        features = np.atleast_2d(features)
        out = np.zeros((features.shape[0], len(self._forest_order)), dtype=np.float64)
        for j, name in enumerate(self._forest_order):
            out[:, j] = self._forests[name].predict_proba(features)
        return out

    def predict(self, images: Sequence[np.ndarray], batch_size: int = 32) -> Prediction:
        """Network outputs for RGB images (batched)."""
        return self.model.predict(images, self.mode, batch_size)

    def likelihood(self, prob: np.ndarray, features: np.ndarray) -> np.ndarray:
        """Eq. (2) over :attr:`labels` for one frame (prob (C,), features (D,)) -> (K,)."""
        return self.likelihood_model(prob, self.forest_outputs(features)[0])

    def step(self, prob: np.ndarray, features: np.ndarray, stamp_ns: int,
             frame_id: str) -> PlacePosterior:
        """Filter one frame whose network outputs are known (e.g. from a batch)."""
        start = time.perf_counter()
        forest_p = self.forest_outputs(features)[0]
        mid = time.perf_counter()
        try:
            lik = self.likelihood_model(prob, forest_p)
        except NoEvidenceError:
            lik = None
        self.filter.update(lik if lik is not None else np.zeros(len(self._classes)))
        end = time.perf_counter()
        self.timing = FrameTiming(self.timing.network_ms, (mid - start) * 1e3,
                                  (end - mid) * 1e3)
        return PlacePosterior(int(stamp_ns), frame_id, self.labels, self.filter.posterior, lik,
                              self.label_set.domain, self.source)

    def warm_up(self, height: int = 480, width: int = 640) -> float:
        """One synthetic (height, width) RGB frame through the network, the forests and the
        likelihood, the filter untouched; returns the seconds it took. Why: the network's own
        kernels are created when the model loads (:class:`NetworkModel`'s probe pass), but a
        camera frame's first trip also prepares an image of the camera's size (the recipe's
        resize and its thread pool), queries the forests and evaluates the likelihood for the
        first time; a node pays that at start-up instead of on its first camera frame."""
        start = time.perf_counter()
        yy, xx = np.mgrid[0:height, 0:width]
        frame = np.stack([(xx * 255 // max(width - 1, 1)), (yy * 255 // max(height - 1, 1)),
                          ((xx + yy) % 256)], axis=-1).astype(np.uint8)
        out = self.model.predict([frame], self.mode, 1)
        try:
            self.likelihood_model(out.prob[0], self.forest_outputs(out.features)[0])
        except NoEvidenceError:
            pass           # a synthetic frame may favour no class of the domain
        return time.perf_counter() - start

    def process(self, rgb: np.ndarray, stamp_ns: int, frame_id: str = '') -> PlacePosterior:
        """Classify one (H, W, 3) uint8 RGB image and update the filter."""
        start = time.perf_counter()
        out = self.model.predict([rgb], self.mode, 1)
        network_ms = (time.perf_counter() - start) * 1e3
        self.timing = FrameTiming(network_ms)
        return self.step(out.prob[0], out.features[0], stamp_ns, frame_id)

    @property
    def entropy(self) -> float:
        """Entropy of the current posterior [nats]."""
        return self.filter.entropy


def load_model(cfg: NetworkConfig) -> NetworkModel:
    """The network named by a ``network:`` configuration section."""
    if not cfg.weights:
        raise ModelFileError('network.weights', 'no weight file given (set the "weights" '
                             'parameter / --weights to a .caffemodel or .pth.tar)')
    return load_network(
        cfg.weights, prototxt=cfg.prototxt or None,
        mean=cfg.mean if cfg.mean else cfg.mean_values, mean_mode=cfg.mean_mode,
        categories=cfg.categories or None, architecture=cfg.architecture, device=cfg.device,
        precision=cfg.precision, threads=cfg.threads or None, vocabulary=cfg.vocabulary)


def load_domain(cfg: DomainConfig) -> LabelSet:
    """The label set named by a ``domain:`` configuration section."""
    return load_label_set(cfg.places_config or None, cfg.domain or None)


def build_categorizer(cfg: PerceptionConfig, model: NetworkModel | None = None,
                      log: Callable[[str], None] | None = None,
                      on_classifier_error: Callable[[str], None] | None = None
                      ) -> tuple[PlaceCategorizer, ForestDirectory | None]:
    """A categorizer (and its classifier directory, already scanned) from the configuration.

    Classifier files that fail to load are skipped and reported once each through
    ``on_classifier_error`` (default: ``log``); the other forests load.
    """
    log = log or (lambda message: None)
    on_classifier_error = on_classifier_error or log
    model = model if model is not None else load_model(cfg.network)
    labels = load_domain(cfg.domain)
    directory = None
    forests: dict[str, OneVsAllForest] = {}
    if cfg.classifiers.directory:
        directory = ForestDirectory(cfg.classifiers.directory, model.feature_dim)
        for problem in directory.scan().errors:
            on_classifier_error(problem)
        forests = directory.forests
    categorizer = PlaceCategorizer(
        model, labels, stay_probability=cfg.stay_probability, mode=cfg.mode,
        forests=forests, append_unlisted=cfg.classifiers.append_unlisted,
        appended_prior=cfg.classifiers.appended_prior, log=log)
    return categorizer, directory
