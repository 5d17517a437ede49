"""Place-boosted object classification, the paper's eq. (6).

    p(c | pi, x*) ∝ p(c | pi) · p(c | x*)

with p(c | pi) the classifier's distribution for image patch pi and p(c | x*) the object prior
of the MAP place x*. The soft variant replaces p(c | x*) by the prior marginalised over the
place posterior, sum_x p(c | x) p(x | I) (see :meth:`object_boost.priors.PlacePriors.prior`).
"""

from __future__ import annotations

import numpy as np


def boost(probabilities: np.ndarray, prior: np.ndarray) -> np.ndarray:
    """Re-weight classifier rows by an object prior and renormalise.

    Args:
        probabilities: (N, C) p(c | pi) per patch, rows summing to 1.
        prior: (C,) p(c | place), all entries > 0.

    Returns:
        (N, C) float64 p(c | pi, place), rows summing to 1.
    """
    p = np.asarray(probabilities, dtype=np.float64)
    q = np.asarray(prior, dtype=np.float64)
    if p.ndim != 2 or q.shape != (p.shape[1],):
        raise ValueError(f'probabilities {p.shape} and prior {q.shape} do not match')
    if np.any(q <= 0) or not np.all(np.isfinite(q)):
        raise ValueError('the object prior must be finite and > 0 everywhere')
    out = p * q
    total = out.sum(axis=1, keepdims=True)
    # A row is all zero only if p was; leave such a row unchanged rather than divide by 0.
    return np.divide(out, total, out=p.copy(), where=total > 0)


def top_k(probabilities: np.ndarray, k: int = 5) -> tuple[np.ndarray, np.ndarray]:
    """The ``k`` best classes per row: (indices (N, k) int64, values (N, k)), best first.

    Within the k, equal values keep the lower class index first. ``k`` is capped at the
    number of classes.
    """
    p = np.asarray(probabilities)
    k = min(int(k), p.shape[1])
    if k < 1:
        raise ValueError('k must be >= 1')
    if k < p.shape[1]:
        part = np.argpartition(-p, k - 1, axis=1)[:, :k]
    else:
        part = np.broadcast_to(np.arange(p.shape[1]), p.shape).copy()
    vals = np.take_along_axis(p, part, axis=1)
    order = np.lexsort((part, -vals), axis=1)
    idx = np.take_along_axis(part, order, axis=1)
    return idx.astype(np.int64), np.take_along_axis(p, idx, axis=1)
