"""The combined likelihood of the paper's eq. (2), mapped onto a domain's place classes.

The network gives p(x | I) over its n categories, each one-vs-all forest p(y_j | I). Eq. (2)
stacks them, L = (p(x_0|I) .. p(x_n|I), p(y_0|I) .. p(y_m|I)), and renormalises, which
assumes the y_j independent of the x and of each other. A domain class (``config/places.yaml``)
collects the entries of its network categories and/or its forest: its likelihood is their sum,
and the vector over the domain classes is renormalised again (mass on categories that belong
to no class of the domain is dropped -- they are impossible here, prior 0 in eq. (4)).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import numpy as np

from semantic_perception.common.labels import LabelSet


class LikelihoodError(ValueError):
    """The label set cannot be mapped onto the network's outputs."""


class NoEvidenceError(ValueError):
    """No source put any probability on any domain class for this frame."""


class CombinedLikelihood:
    """Eq. (2) restricted to the domain classes.

    Args:
        class_names: the K domain classes, in output order.
        network_names: the network's category names (C outputs).
        categories: class name -> its network category names.
        forests: class name -> the forest name that provides it.
        forest_names: the m forests whose outputs are passed to :meth:`__call__`, in order.
    """

    def __init__(self, class_names: Sequence[str], network_names: Sequence[str],
                 categories: Mapping[str, Sequence[str]], forests: Mapping[str, str],
                 forest_names: Sequence[str] = ()):
        self.class_names = tuple(class_names)
        self.network_names = tuple(network_names)
        self.forest_names = tuple(forest_names)
        index = {name: i for i, name in enumerate(self.network_names)}
        forest_index = {name: i for i, name in enumerate(self.forest_names)}
        c, m = len(self.network_names), len(self.forest_names)
        matrix = np.zeros((len(self.class_names), c + m), dtype=np.float64)
        for k, name in enumerate(self.class_names):
            for category in categories.get(name, ()):
                if category not in index:
                    raise LikelihoodError(f'class {name!r}: category {category!r} is not an '
                                          'output of the network')
                matrix[k, index[category]] = 1.0
            forest = forests.get(name)
            if forest is not None and forest in forest_index:
                matrix[k, c + forest_index[forest]] = 1.0
        self.matrix = matrix
        self.matrix.setflags(write=False)
        #: classes that no loaded source can observe (their likelihood is always 0)
        self.unobservable = tuple(n for n, row in zip(self.class_names, matrix) if not row.any())

    @classmethod
    def for_labels(cls, labels: LabelSet | Sequence, network_names: Sequence[str],
                   vocabulary: str | None, forest_names: Sequence[str] = ()
                   ) -> CombinedLikelihood:
        """Build from a label set (or a sequence of ``PlaceClass``) for the network's
        ``vocabulary`` (``places205``/``places365``; None: no network categories are used)."""
        classes = labels.classes if isinstance(labels, LabelSet) else tuple(labels)
        categories = {c.name: c.categories.get(vocabulary, ()) if vocabulary else ()
                      for c in classes}
        forests = {c.name: c.forest for c in classes if c.forest}
        return cls([c.name for c in classes], network_names, categories, forests, forest_names)

    def stacked(self, prob: np.ndarray, forest_probs: np.ndarray | None = None) -> np.ndarray:
        """The renormalised combined vector of eq. (2), shape (C + m,) or (N, C + m)."""
        prob = np.asarray(prob, dtype=np.float64)
        single = prob.ndim == 1
        prob = prob[None] if single else prob
        m = len(self.forest_names)
        if forest_probs is None:
            if m:
                raise ValueError(f'{m} forests configured but no forest outputs given')
            forest_probs = np.zeros((prob.shape[0], 0))
        forest_probs = np.asarray(forest_probs, dtype=np.float64).reshape(prob.shape[0], m)
        if prob.shape[1] != len(self.network_names):
            raise ValueError(f'expected {len(self.network_names)} network probabilities, got '
                             f'{prob.shape[1]}')
        stacked = np.concatenate([prob, forest_probs], axis=1)
        if not np.all(np.isfinite(stacked)) or np.any(stacked < 0):
            raise ValueError('network/forest probabilities must be finite and non-negative')
        total = stacked.sum(axis=1, keepdims=True)
        stacked = np.divide(stacked, total, out=np.zeros_like(stacked), where=total > 0)
        return stacked[0] if single else stacked

    def __call__(self, prob: np.ndarray, forest_probs: np.ndarray | None = None) -> np.ndarray:
        """The normalised likelihood over the K domain classes, (K,) or (N, K).

        Raises NoEvidenceError when every domain class gets zero (a single frame), or for a
        batch, when any row does.
        """
        stacked = self.stacked(prob, forest_probs)
        single = stacked.ndim == 1
        stacked = stacked[None] if single else stacked
        per_class = stacked @ self.matrix.T
        total = per_class.sum(axis=1, keepdims=True)
        if np.any(total <= 0):
            raise NoEvidenceError('no probability on any domain class '
                                  f'({", ".join(self.class_names)})')
        out = per_class / total
        return out[0] if single else out
