"""A simulated per-frame place classifier with the error structure of the paper's Table I.

This is NOT a CNN: the demo has no camera images. It produces, for each camera frame, a
likelihood vector over the domain's classes whose errors look like a real Places CNN's on a
robot:

* per-class top-1 accuracy (corridors are easy, lobbies hard — Table I's RGB column ranges
  from 100 % for the corridor to 49 % for the lobby);
* errors correlated in time: a misclassification starts an *episode* that lasts a few frames
  (the camera keeps looking at the same confusing view), modelled as a two-state Markov chain
  whose stationary error rate equals 1 − accuracy;
* confusions between similar classes (office ↔ conference room, corridor ↔ lobby, ...), the
  true class usually ranked second when wrong, and less confident outputs when wrong.

The true class of a frame is the place the camera *sees* (the majority label of the floor
visible in its field of view, :func:`viewed_place` in :mod:`world`), as a human labelling the
images would judge it, not the room the robot stands in.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field

import numpy as np


@dataclass(frozen=True)
class ClassifierConfig:
    accuracy: Mapping[str, float] = field(default_factory=lambda: {
        'corridor': 0.95, 'office': 0.88, 'kitchen': 0.72, 'conference_room': 0.65,
        'lobby': 0.55})
    """Per-class top-1 accuracy of the maximum-likelihood label (the episode rate is
    calibrated to give it)."""
    confusion: Mapping[str, Mapping[str, float]] = field(default_factory=lambda: {
        'office': {'conference_room': 0.5, 'corridor': 0.3, 'kitchen': 0.2},
        'corridor': {'lobby': 0.5, 'office': 0.4, 'conference_room': 0.1},
        'kitchen': {'office': 0.5, 'lobby': 0.3, 'conference_room': 0.2},
        'conference_room': {'office': 0.7, 'lobby': 0.2, 'kitchen': 0.1},
        'lobby': {'corridor': 0.6, 'office': 0.2, 'conference_room': 0.2},
    })
    """Where the errors of each true class go (rows need not be normalised)."""
    episode_frames: float = 4.0
    """Mean length of an error episode [frames]."""
    margin: tuple[float, float] = (2.0, 4.0)
    """Logit advantage of the reported class on a correct frame, uniform in this range."""
    error_margin: tuple[float, float] = (0.8, 2.5)
    """The same on a wrong frame: a CNN is usually less sure when it is wrong."""
    noise: float = 0.6
    """Standard deviation of the other classes' logits."""
    second_guess: float = 1.2
    """Logit bonus of the true class during an error (it is usually ranked second)."""
    rate_hz: float = 5.0


class SimulatedPlaceClassifier:
    """Emits likelihood vectors over ``classes`` for a stream of true labels."""

    def __init__(self, classes: tuple[str, ...], config: ClassifierConfig,
                 rng: np.random.Generator):
        self.classes = tuple(classes)
        self.config = config
        self.rng = rng
        k = len(self.classes)
        index = {c: i for i, c in enumerate(self.classes)}
        self._accuracy = np.array([config.accuracy.get(c, 0.8) for c in self.classes])
        self._confusion = np.zeros((k, k))
        for true, row in config.confusion.items():
            if true not in index:
                continue
            for other, weight in row.items():
                if other in index and other != true:
                    self._confusion[index[true], index[other]] = weight
        for i in range(k):  # a class without a confusion row confuses uniformly
            if self._confusion[i].sum() == 0:
                self._confusion[i] = 1.0
                self._confusion[i, i] = 0.0
            self._confusion[i] /= self._confusion[i].sum()
        self._error_class: int | None = None
        # The wrong class does not always win the argmax inside an error episode (its margin is
        # small and the true class gets a bonus), and noise makes a few correct frames wrong:
        # choose the episode rate so that the realised top-1 accuracy is the configured one.
        p_correct_wrong, p_error_wrong = self._argmax_error_rates()
        target = 1.0 - self._accuracy
        span = max(p_error_wrong - p_correct_wrong, 1e-6)
        self._episode_rate = np.clip((target - p_correct_wrong) / span, 0.0, 0.95)

    def _argmax_error_rates(self, samples: int = 20000) -> tuple[float, float]:
        """P(argmax != true) on a correct frame and inside an error episode (Monte Carlo with
        a fixed seed, independent of the classifier's stream)."""
        rng = np.random.default_rng(20160516)
        k = len(self.classes)
        if k < 2:
            return 0.0, 0.0
        cfg = self.config
        logits = rng.normal(0.0, cfg.noise, (samples, k))
        correct = logits.copy()
        correct[:, 0] += rng.uniform(*cfg.margin, samples)
        wrong = logits
        wrong[:, 1] += rng.uniform(*cfg.error_margin, samples)
        wrong[:, 0] += cfg.second_guess
        return (float(np.mean(np.argmax(correct, axis=1) != 0)),
                float(np.mean(np.argmax(wrong, axis=1) != 0)))

    def reset(self) -> None:
        self._error_class = None

    def _step_state(self, true: int) -> int:
        """Advance the error-episode chain; return the class the frame will favour."""
        e = self._episode_rate[true]
        leave = 1.0 / max(self.config.episode_frames, 1.0)
        # stationary fraction of frames in an episode: enter / (enter + leave) = e
        enter = min(1.0, e / max(1.0 - e, 1e-9) * leave)
        if self._error_class is not None and self.rng.random() < leave:
            self._error_class = None
        elif self._error_class is None and self.rng.random() < enter:
            self._error_class = int(self.rng.choice(len(self.classes),
                                                    p=self._confusion[true]))
        return true if self._error_class is None else self._error_class

    def observe(self, true_label: int) -> np.ndarray:
        """Likelihood (K,) float64 summing to 1 for a frame whose true class is
        ``true_label`` (an index into ``classes``)."""
        if self._error_class is not None and self._error_class == true_label:
            self._error_class = None
        shown = self._step_state(true_label)
        logits = self.rng.normal(0.0, self.config.noise, len(self.classes))
        margin = self.config.margin if shown == true_label else self.config.error_margin
        logits[shown] += self.rng.uniform(*margin)
        if shown != true_label:
            logits[true_label] += self.config.second_guess
        p = np.exp(logits - logits.max())
        return p / p.sum()
