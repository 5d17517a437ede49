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

    ``times_s`` (N,) frame times [s]; ``rows`` are (name, class index per frame; -1 = none);
    ``colours`` (K, 3) uint8 RGB. Each frame is drawn from its time to the next frame's, so
    gaps in the stream (more than 3 typical frame periods) stay white instead of stretching
    the labels around them.
    """
    plt = _pyplot()
    from matplotlib.patches import Patch

    times_s = np.asarray(times_s, dtype=np.float64)
    k = len(class_names)
    palette = np.asarray(colours, np.float64) / 255.0
    period = float(np.median(np.diff(times_s))) if len(times_s) > 1 else 1.0
    ends = np.r_[times_s[1:], times_s[-1:] + period] if len(times_s) else times_s
    ends = np.minimum(ends, times_s + 3.0 * period)
    fig, axes = plt.subplots(len(rows), 1, figsize=(11, 1.2 + 0.7 * len(rows)), sharex=True,
                             squeeze=False)
    for ax, (name, idx) in zip(axes[:, 0], rows):
        idx = np.asarray(idx, dtype=np.int64)
        for c in range(k):
            # runs of consecutive frames with class c, drawn as one bar each
            mask = idx == c
            if not mask.any():
                continue
            change = np.flatnonzero(np.diff(np.r_[0, mask.astype(np.int8), 0]))
            starts, stops = change[0::2], change[1::2] - 1
            spans = [(times_s[a], ends[b] - times_s[a]) for a, b in zip(starts, stops)]
            ax.broken_barh(spans, (0, 1), facecolors=palette[c], linewidth=0)
        ax.set_ylim(0, 1)
        ax.set_yticks([])
        ax.set_ylabel(name, rotation=0, ha='right', va='center')
    if len(times_s):
        axes[-1, 0].set_xlim(times_s[0], ends[-1])
    axes[-1, 0].set_xlabel('time since the first frame [s]')
    handles = [Patch(color=palette[i], label=class_names[i]) for i in range(k)]
    fig.legend(handles=handles, loc='upper center', ncol=min(k, 7), frameon=False,
               fontsize='small')
    if title:
        fig.text(0.5, 0.01, title, ha='center', va='bottom', fontsize='small')
    fig.tight_layout(rect=(0, 0.07, 1, 0.86))
    save_figure(fig, path)
