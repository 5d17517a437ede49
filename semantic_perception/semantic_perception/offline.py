"""Offline jobs on recorded images: batched classification with the filter, feature extraction.

Used by ``semantic-perception classify`` / ``learn`` and by the replay. The network runs in
batches; the Bayes filter then steps through the frames in their recorded order. Each input
path (folder or bag) is one sequence: the filter restarts from the prior at its start.
"""

from __future__ import annotations

import csv
import io
import os
from collections.abc import Callable, Iterable, Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from semantic_perception.categorizer import PlaceCategorizer
from semantic_perception.common.posterior import PlacePosterior
from semantic_perception.image_sources import Frame, iter_frames
from semantic_perception.network.model import NetworkModel

CSV_COLUMNS = ('index', 'source', 'stamp_ns', 'frame_id', 'ml_label', 'ml_probability',
               'map_label', 'map_probability', 'entropy', 'error')


@dataclass(frozen=True)
class FrameResult:
    """One classified frame (``posterior`` None when the frame could not be used)."""

    index: int
    frame: Frame
    posterior: PlacePosterior | None
    entropy: float | None
    features: np.ndarray | None

    def csv_row(self) -> list[str]:
        f, p = self.frame, self.posterior
        stamp = str(f.stamp_ns) if f.stamp_ns else ''
        if p is None:
            return [str(self.index), f.source, stamp, f.frame_id, '', '', '', '', '',
                    f.error or '']
        ml, ml_p = ('', '') if p.likelihood is None else \
            (p.ml_label, f'{float(p.likelihood.max()):.6f}')
        return [str(self.index), f.source, stamp, f.frame_id, ml, ml_p, p.map_label,
                f'{float(p.probabilities.max()):.6f}', f'{self.entropy:.6f}',
                '' if p.likelihood is not None else 'no evidence for any class']


def _batches(frames: Iterable[Frame], size: int) -> Iterator[list[Frame]]:
    batch: list[Frame] = []
    for frame in frames:
        batch.append(frame)
        if len(batch) == size:
            yield batch
            batch = []
    if batch:
        yield batch


def classify_frames(categorizer: PlaceCategorizer, frames: Iterable[Frame],
                    batch_size: int = 32, keep_features: bool = False,
                    start_index: int = 0) -> Iterator[FrameResult]:
    """Network in batches, then the filter frame by frame, in order."""
    index = start_index
    for batch in _batches(frames, batch_size):
        good = [f for f in batch if f.rgb is not None]
        pred = categorizer.predict([f.rgb for f in good], batch_size) if good else None
        row = 0
        for frame in batch:
            if frame.rgb is None:
                yield FrameResult(index, frame, None, None, None)
            else:
                prob, feats = pred.prob[row], pred.features[row]
                row += 1
                posterior = categorizer.step(prob, feats, frame.stamp_ns, frame.frame_id)
                yield FrameResult(index, frame, posterior, categorizer.entropy,
                                  feats if keep_features else None)
            index += 1


def classify_paths(categorizer: PlaceCategorizer, paths: Sequence[str | os.PathLike],
                   topic: str | None = None, batch_size: int = 32, keep_features: bool = False,
                   on_frame: Callable[[], None] | None = None) -> Iterator[FrameResult]:
    """:func:`classify_frames` over each path in turn, restarting the filter per path."""
    index = 0
    for path in paths:
        categorizer.reset()
        for result in classify_frames(categorizer, iter_frames([path], topic), batch_size,
                                      keep_features, index):
            index = result.index + 1
            if on_frame is not None:
                on_frame()
            yield result


def csv_text(results: Iterable[FrameResult]) -> str:
    """The CSV document (header + one row per frame)."""
    out = io.StringIO()
    writer = csv.writer(out, lineterminator='\n')
    writer.writerow(CSV_COLUMNS)
    for r in results:
        writer.writerow(r.csv_row())
    return out.getvalue()


def feature_source(model: NetworkModel) -> str:
    """Identifies the features a forest is trained on: file, layer, size and precision (fc7
    in bfloat16 differs slightly from float32, so a mismatch is worth a warning)."""
    return f'{model.file_format}:{Path(model.source).name}:{model.feature_name}:' \
        f'{model.feature_dim}:{model.precision}'


def extract_features(model: NetworkModel, paths: Sequence[str | os.PathLike], mode: str,
                     batch_size: int = 32, on_frame: Callable[[], None] | None = None
                     ) -> tuple[np.ndarray, list[str], list[str]]:
    """fc7 of every readable image under ``paths``: ``(features (N, D), sources, errors)``."""
    rows: list[np.ndarray] = []
    sources: list[str] = []
    errors: list[str] = []
    for batch in _batches(iter_frames(paths), batch_size):
        good = [f for f in batch if f.rgb is not None]
        errors.extend(f'{f.source}: {f.error}' for f in batch if f.rgb is None)
        if good:
            rows.append(model.predict([f.rgb for f in good], mode, batch_size).features)
            sources.extend(f.source for f in good)
        if on_frame is not None:
            for _ in batch:
                on_frame()
    features = np.concatenate(rows) if rows else np.zeros((0, model.feature_dim), np.float32)
    return features, sources, errors
