"""Recursive Bayes filter over place classes: temporally coherent p(x_t | I_0:t).

The paper's eqs. (3)/(4) multiply each frame's likelihood into the previous posterior (and the
prior into every step), with no transition model. Two consequences: once a class's probability
underflows it can never come back, so the filter cannot follow the robot into another room;
and applying p(x) every frame raises it to the power t. This is a proper forward filter
(first-order Markov chain over classes), in log space:

  predict   p(x_t = j | I_0:t-1) = sum_i T_ij p(x_t-1 = i | I_0:t-1)
  update    p(x_t | I_0:t) ∝ L(I_t | x_t) p(x_t | I_0:t-1)

with the domain prior q entering through the initial belief p(x_0) = q and through the
transition: stay with probability ``s``, else move to another possible class j with
probability proportional to q_j, T_ij = (1 - s) q_j / (1 - q_i) for i != j. Classes with
q = 0 are impossible forever; every possible class keeps at least (1 - s) q_j (1 - b_j) after
each prediction, so the filter can always switch. The structured transition makes a step O(K);
a dense (K, K) matrix can be given instead.

Switching bound (uniform prior over n possible classes, c = (1 - s) / (n - 1)): if in the new
place every frame favours the new class over each other class by a likelihood ratio >= r > 1,
the MAP label is the new class after at most ``floor(log(s / c) / log r) + 1`` frames,
whatever the belief was (see :func:`switch_frames_bound`).
"""

from __future__ import annotations

import math

import numpy as np


class FilterError(ValueError):
    """Invalid prior, stay probability, transition matrix or likelihood."""


def _log(x: np.ndarray) -> np.ndarray:
    with np.errstate(divide='ignore'):
        return np.log(x)


class PlaceFilter:
    """Forward filter over K classes (see module docstring).

    Args:
        prior: domain prior (K,), non-negative, normalised here; 0 = impossible.
        stay_probability: s in [0, 1): probability of staying in the same class per frame.
        transition: optional dense (K, K) row-stochastic matrix replacing the structured one
            (entries into impossible classes must be 0).
        labels: optional class names for :attr:`map_label`.
    """

    def __init__(self, prior: np.ndarray, stay_probability: float = 0.95,
                 transition: np.ndarray | None = None, labels=None):
        q = np.asarray(prior, dtype=np.float64).reshape(-1)
        if q.size == 0 or not np.all(np.isfinite(q)) or np.any(q < 0) or q.sum() <= 0:
            raise FilterError('prior must be finite, non-negative and not all zero')
        if not 0.0 <= stay_probability < 1.0:
            raise FilterError(f'stay probability must be in [0, 1), got {stay_probability}')
        self.prior = q / q.sum()
        self.possible = self.prior > 0
        self.stay = float(stay_probability)
        self.labels = tuple(labels) if labels is not None else None
        if self.labels is not None and len(self.labels) != q.size:
            raise FilterError(f'{len(self.labels)} labels for {q.size} classes')
        self._log_prior = _log(self.prior)
        self._single = int(self.possible.sum()) == 1
        if transition is not None:
            t = np.asarray(transition, dtype=np.float64)
            if t.shape != (q.size, q.size) or not np.all(np.isfinite(t)) or np.any(t < 0):
                raise FilterError(f'transition must be a finite non-negative ({q.size}, '
                                  f'{q.size}) matrix')
            if not np.allclose(t.sum(axis=1), 1.0, atol=1e-9):
                raise FilterError('transition rows must sum to 1')
            if np.any(t[:, ~self.possible] > 0):
                raise FilterError('transition leads into a class with prior 0')
            self.transition = t
        else:
            self.transition = None
            # 1 / (1 - q_i) of the structured transition (unused when one class is possible)
            with np.errstate(divide='ignore'):
                self._inv_rest = np.where(self.possible & (self.prior < 1),
                                          1.0 / (1.0 - self.prior), 0.0)
        self.reset()

    def reset(self) -> None:
        """Back to the prior (e.g. after the robot was carried elsewhere or a bag restarted)."""
        self.log_posterior = self._log_prior.copy()
        self.frames = 0

    @staticmethod
    def structured_transition(prior: np.ndarray, stay_probability: float) -> np.ndarray:
        """The dense matrix of the default transition (for inspection and tests)."""
        q = np.asarray(prior, dtype=np.float64)
        q = q / q.sum()
        k = q.size
        t = np.zeros((k, k))
        for i in range(k):
            if q[i] == 0:
                t[i] = q  # never used: an impossible class has no mass
                continue
            rest = 1.0 - q[i]
            if rest <= 0:
                t[i, i] = 1.0
                continue
            t[i] = (1.0 - stay_probability) * q / rest
            t[i, i] = stay_probability
        return t

    def predict(self) -> np.ndarray:
        """Apply the transition to the belief; returns the predicted log belief (K,)."""
        lp = self.log_posterior
        if self._single:
            return lp
        top = np.max(lp)
        w = np.exp(lp - top)  # impossible classes: exp(-inf) = 0
        if self.transition is not None:
            pred = w @ self.transition
        else:
            s, q = self.stay, self.prior
            scaled = w * self._inv_rest
            pred = s * w + (1.0 - s) * q * (scaled.sum() - scaled)
        return _log(pred) + top

    def update(self, likelihood: np.ndarray) -> bool:
        """One filter step with the frame's likelihood (K,), up to scale.

        Returns False (and only predicts) when the likelihood is zero on every possible class.
        """
        lik = np.asarray(likelihood, dtype=np.float64).reshape(-1)
        if lik.shape != self.prior.shape:
            raise FilterError(f'likelihood has {lik.size} entries, the filter {self.prior.size}')
        if not np.all(np.isfinite(lik)) or np.any(lik < 0):
            raise FilterError('likelihood must be finite and non-negative')
        predicted = self.predict()
        self.frames += 1
        log_post = predicted + _log(lik)
        top = np.max(log_post)
        if not np.isfinite(top):
            self.log_posterior = predicted - np.max(predicted)
            self.log_posterior -= math.log(np.exp(self.log_posterior).sum())
            return False
        log_post -= top
        log_post -= math.log(np.exp(log_post).sum())
        self.log_posterior = log_post
        return True

    @property
    def posterior(self) -> np.ndarray:
        """p(x_t | I_0:t), shape (K,), sums to 1."""
        p = np.exp(self.log_posterior)
        return p / p.sum()

    @property
    def map_index(self) -> int:
        return int(np.argmax(self.log_posterior))

    @property
    def map_label(self) -> str | int:
        """The most probable class (its name when labels were given, else its index)."""
        return self.labels[self.map_index] if self.labels is not None else self.map_index

    @property
    def entropy(self) -> float:
        """Entropy of the posterior [nats]; 0 = certain, log(n possible) = uniform."""
        p = self.posterior
        nz = p > 0
        return float(-(p[nz] * np.log(p[nz])).sum())


def switch_frames_bound(stay_probability: float, likelihood_ratio: float,
                        n_possible: int) -> int:
    """Frames after which the MAP class is certainly the new place (uniform prior over
    ``n_possible`` classes, each frame favouring the new class by ``likelihood_ratio`` over
    every other class). See the module docstring for the argument."""
    if likelihood_ratio <= 1 or n_possible < 2:
        raise ValueError('needs likelihood_ratio > 1 and at least two possible classes')
    s = stay_probability
    c = (1.0 - s) / (n_possible - 1)
    if s <= c:  # a transition-dominated chain: one frame suffices
        return 1
    return math.floor(math.log(s / c) / math.log(likelihood_ratio)) + 1


def single_frame_odds_bound(stay_probability: float, likelihood_ratio: float,
                            n_possible: int, settled_mass: float) -> float:
    """Upper bound on p(B)/p(A) after one frame favouring B by ``likelihood_ratio`` when the
    belief held ``settled_mass`` on A before it (uniform prior). Below 1, an isolated
    misclassification cannot change the MAP label."""
    s = stay_probability
    c = (1.0 - s) / (n_possible - 1)
    a = settled_mass
    return likelihood_ratio * (c + (s - c) * (1.0 - a)) / (c + (s - c) * a)
