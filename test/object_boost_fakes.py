"""Generated stand-ins for the object-boost tests: a classifier with known confusions (and,
re-exported, the synthetic scenes of object_boost.synthetic). Nothing here is a real network;
it exists so that the pipeline around the classifier can be tested exactly.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import cv2
import numpy as np

from object_boost.classifier import imagenet_categories
from object_boost.synthetic import make_scene

__all__ = ['FakeClassifier', 'make_scene', 'office_priors', 'palette_colour']

# ImageNet wnids used by the tests (names as in synset_words.txt).
REFRIGERATOR = 'n04070727'
MICROWAVE = 'n03761084'
COFFEE_MUG = 'n03063599'
WASHBASIN = 'n04553703'
DISHWASHER = 'n03207941'
FOUR_POSTER = 'n03388549'
PILLOW = 'n03938244'
MOTOR_SCOOTER = 'n03791053'
TIGER = 'n02129604'
SPORTS_CAR = 'n04285008'
GOLDFISH = 'n01443537'
SNOWMOBILE = 'n04252077'

#: Kitchen objects, each confused by the classifier with an out-of-place class.
KITCHEN_CONFUSIONS = {
    REFRIGERATOR: (SPORTS_CAR, 0.30, 0.45),
    MICROWAVE: (TIGER, 0.30, 0.45),
    COFFEE_MUG: (MOTOR_SCOOTER, 0.30, 0.45),
    WASHBASIN: (GOLDFISH, 0.30, 0.45),
    DISHWASHER: (SNOWMOBILE, 0.30, 0.45),
}


def palette_colour(i: int) -> tuple[int, int, int]:
    """A distinct, saturated RGB colour per palette slot."""
    hue = (i * 47) % 180
    hsv = np.uint8([[[hue, 230, 120 + (i * 53) % 120]]])
    return tuple(int(v) for v in cv2.cvtColor(hsv, cv2.COLOR_HSV2RGB)[0, 0])


class FakeClassifier:
    """Reads the true class of a crop from the median colour of its central half (one
    palette colour per known class) and returns a fixed confusion row: ``p_true`` on the true
    class, ``p_confuser`` on its confuser, the rest spread evenly over the other classes. A
    crop whose colour is no palette colour (background) gets a uniform row.

    ``calls`` records the batch size of every ``predict`` call.
    """

    def __init__(self, confusions: Mapping[str, tuple[str, float, float]], categories=None,
                 rows: int | None = None):
        self.categories = categories or imagenet_categories()
        self.confusions = dict(confusions)
        self.palette = {wnid: palette_colour(i) for i, wnid in enumerate(self.confusions)}
        self._colours = np.array(list(self.palette.values()), dtype=np.float64).reshape(-1, 3)
        self._classes = list(self.palette)
        self._columns = rows if rows is not None else len(self.categories)
        self.calls: list[int] = []

    def row(self, wnid: str | None) -> np.ndarray:
        c = self._columns
        if wnid is None:
            return np.full(c, 1.0 / c)
        confuser, p_true, p_conf = self.confusions[wnid]
        out = np.full(c, (1.0 - p_true - p_conf) / (c - 2))
        out[self.categories.index(wnid)] = p_true
        out[self.categories.index(confuser)] = p_conf
        return out

    def true_class(self, crop: np.ndarray) -> str | None:
        if not self._classes:
            return None
        h, w = crop.shape[:2]
        centre = crop[h // 4:max(h // 4 + 1, 3 * h // 4), w // 4:max(w // 4 + 1, 3 * w // 4)]
        colour = np.median(centre.reshape(-1, 3), axis=0)
        dist = np.linalg.norm(self._colours - colour, axis=1)
        best = int(np.argmin(dist))
        return self._classes[best] if dist[best] < 25 else None

    def predict(self, crops: Sequence[np.ndarray]) -> np.ndarray:
        self.calls.append(len(crops))
        return np.stack([self.row(self.true_class(c)) for c in crops]) if crops else \
            np.zeros((0, self._columns))

    def crop(self, wnid: str, size: tuple[int, int] = (40, 32), seed: int = 0) -> np.ndarray:
        """A crop the classifier reads as ``wnid``: its colour with mild noise."""
        rng = np.random.default_rng(seed)
        h, w = size
        base = np.array(self.palette[wnid], dtype=np.float64)
        return np.clip(base + rng.normal(0, 4, (h, w, 3)), 0, 255).astype(np.uint8)


def office_priors(default: float | None = None):
    """Object priors of the office domain from the shipped table and config."""
    from object_boost.config import load_object_boost_config
    from object_boost.priors import build_place_priors, load_prior_table
    from semantic_perception.common.labels import load_label_set
    config = load_object_boost_config()
    return build_place_priors(load_prior_table(),
                              config.place_scenes(load_label_set(domain='office')),
                              imagenet_categories().names,
                              default or config.priors.default_probability)
