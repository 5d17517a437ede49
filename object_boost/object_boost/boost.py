"""Place-boosted object classification, the paper's eq. (6).

    p(c | pi, x*) ∝ p(c | pi) · p(c | x*)

with p(c | pi) the classifier's distribution for image patch pi and p(c | x*) the object prior
of the MAP place x*. The soft variant replaces p(c | x*) by the prior marginalised over the
place posterior, sum_x p(c | x) p(x | I) (see :meth:`object_boost.priors.PlacePriors.prior`).
"""

from __future__ import annotations

import threading

import numpy as np

#: Up to this k, top_k uses repeated argmax instead of sorting.
_ARGMAX_K = 16
_local = threading.local()


def _scratch(shape: tuple[int, ...]) -> np.ndarray:
    """A per-thread float64 work array of ``shape``, reused between calls: a fresh 800 kB
    array per call costs more in page faults (glibc returns freed blocks of that size to the
    OS) than the top-k search itself."""
    size = int(np.prod(shape))
    buf = getattr(_local, 'buffer', None)
    if buf is None or buf.size < size:
        buf = _local.buffer = np.empty(size, dtype=np.float64)
    return buf[:size].reshape(shape)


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
    empty = total[:, 0] <= 0
    if empty.any():  # only an all-zero row of p; leave it as it was rather than divide by 0
        total[empty] = 1.0
    out /= total
    return out


def top_k(probabilities: np.ndarray, k: int = 5) -> tuple[np.ndarray, np.ndarray]:
    """The ``k`` best classes per row: (indices (N, k) int64, values (N, k)), best first.

    Equal values are ordered by class index, also at the k-th place. ``k`` is capped at the
    number of classes.
    """
    p = np.asarray(probabilities)
    if p.ndim != 2:
        raise ValueError(f'expected (N, C) probabilities, got shape {p.shape}')
    k = min(int(k), p.shape[1])
    if k < 1:
        raise ValueError('k must be >= 1')
    if k <= _ARGMAX_K:
        # k passes of a vectorised argmax beat a partition of every row for small k
        # (argmax returns the first maximum, hence the index order of ties).
        work = _scratch(p.shape)
        np.copyto(work, p)
        rows = np.arange(p.shape[0])
        idx = np.empty((p.shape[0], k), dtype=np.int64)
        for j in range(k):
            best = work.argmax(axis=1)
            idx[:, j] = best
            work[rows, best] = -np.inf
    else:
        idx = np.argsort(-p, axis=1, kind='stable')[:, :k]
    return idx, np.take_along_axis(p, idx, axis=1)
