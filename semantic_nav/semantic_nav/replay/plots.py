"""Replay figures (matplotlib, Agg backend), written deterministically and atomically."""

from __future__ import annotations

import io
import os
from collections.abc import Sequence

import numpy as np

from semantic_perception.common.atomic import atomic_write_bytes


def _pyplot():
    import matplotlib

    matplotlib.use('Agg', force=True)
    import matplotlib.pyplot as plt

    return plt


def save_figure(fig, path: str | os.PathLike, dpi: int = 110) -> None:
    """PNG without a time/software stamp, so the same figure gives the same bytes."""
    buffer = io.BytesIO()
    fig.savefig(buffer, format='png', dpi=dpi, metadata={'Software': None})
    atomic_write_bytes(path, buffer.getvalue())
    _pyplot().close(fig)


def timeline(path: str | os.PathLike, times_s: np.ndarray,
             rows: Sequence[tuple[str, Sequence[int]]], class_names: Sequence[str],
             colours: np.ndarray, title: str = '') -> None:
    """The paper's Fig. 4: one colour strip per row (e.g. MAP, ML, ground truth) over time.

    ``rows`` are (name, class index per frame; -1 = none); ``colours`` (K, 3) uint8 RGB.
    """
    plt = _pyplot()
    from matplotlib.patches import Patch

    times_s = np.asarray(times_s, dtype=np.float64)
    k = len(class_names)
    palette = np.vstack([np.asarray(colours, np.float64) / 255.0, [[1.0, 1.0, 1.0]]])
    fig, axes = plt.subplots(len(rows), 1, figsize=(11, 0.9 + 0.7 * len(rows)), sharex=True,
                             squeeze=False)
    if len(times_s) > 1:
        edges = np.r_[times_s, times_s[-1] + np.median(np.diff(times_s))]
    else:
        edges = np.r_[times_s, times_s + 1.0] if len(times_s) else np.array([0.0, 1.0])
    for ax, (name, idx) in zip(axes[:, 0], rows):
        idx = np.asarray(idx, dtype=np.int64)
        img = palette[np.where(idx < 0, k, idx)][None, :, :]
        ax.imshow(img, aspect='auto', interpolation='nearest',
                  extent=(edges[0], edges[-1], 0, 1))
        ax.set_yticks([])
        ax.set_ylabel(name, rotation=0, ha='right', va='center')
    axes[-1, 0].set_xlabel('time [s]')
    handles = [Patch(color=palette[i], label=class_names[i]) for i in range(k)]
    fig.legend(handles=handles, loc='upper center', ncol=min(k, 7), frameon=False,
               fontsize='small')
    if title:
        fig.suptitle(title, y=0.02, fontsize='small')
    fig.tight_layout(rect=(0, 0.04, 1, 0.88))
    save_figure(fig, path)
