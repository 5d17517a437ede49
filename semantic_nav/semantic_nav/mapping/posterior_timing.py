"""Posterior timing: which processed scan a place posterior is integrated with.

A posterior goes with the processed scan nearest to it in time within
``association.posterior_tolerance``, decided only once no nearer scan can still come (the
newest processed scan is at least as far past the posterior as the best one is from it), or
at the end of data. Processed scans are kept for ``association.history``.
"""

from __future__ import annotations

import bisect
from collections import deque
from dataclasses import dataclass

import numpy as np

from semantic_nav.geometry import Pose2D
from semantic_nav.mapping.config import MappingConfig
from semantic_perception.common.posterior import PlacePosterior

NS = 1_000_000_000


@dataclass
class ScanRecord:
    """A processed scan, kept for a while for posterior association."""

    stamp_ns: int
    keyframe: int
    rel: np.ndarray
    """Sensor pose in the keyframe frame (3,)."""
    odom_sensor: Pose2D
    """Sensor pose in the odometry frame (for movement gating)."""
    angle0: float
    increment: float
    lengths: np.ndarray
    store_index: int | None = None


class PosteriorTiming:
    """The recent processed scans and the posteriors waiting for a decision."""

    def __init__(self, config: MappingConfig):
        self.config = config
        self.recent: deque[ScanRecord] = deque()
        self.pending: list[PlacePosterior] = []

    def add_scan(self, record: ScanRecord) -> None:
        """A processed scan (stamps ascending); scans older than the history are dropped."""
        self.recent.append(record)
        horizon = record.stamp_ns - int(self.config.association.history * NS)
        while self.recent and self.recent[0].stamp_ns < horizon:
            self.recent.popleft()

    @property
    def oldest_scan_ns(self) -> int | None:
        return self.recent[0].stamp_ns if self.recent else None

    def queue(self, posterior: PlacePosterior) -> list[PlacePosterior]:
        """Queue ``posterior``; returns the oldest ones dropped to keep at most
        ``association.max_pending``."""
        self.pending.append(posterior)
        self.pending.sort(key=lambda p: p.stamp_ns)
        dropped = []
        while len(self.pending) > self.config.association.max_pending:
            dropped.append(self.pending.pop(0))
        return dropped

    def decide(self, latest_scan_ns: int, final: bool
               ) -> tuple[list[tuple[PlacePosterior, ScanRecord]], list[PlacePosterior]]:
        """(posteriors with their scan, posteriors no scan can take) decided now, given the
        newest processed scan's stamp; the rest stay pending. ``final``: end of data."""
        if not self.pending:
            return [], []
        tol = int(self.config.association.posterior_tolerance * NS)
        stamps = [r.stamp_ns for r in self.recent]
        matched, unmatched, remaining = [], [], []
        for post in self.pending:
            t = post.stamp_ns
            i = bisect.bisect_left(stamps, t)
            best = None
            for j in (i - 1, i):
                if 0 <= j < len(stamps) and abs(stamps[j] - t) <= tol and (
                        best is None or abs(stamps[j] - t) < abs(stamps[best] - t)):
                    best = j
            if best is not None and (final or latest_scan_ns >= t + abs(stamps[best] - t)):
                matched.append((post, self.recent[best]))
            elif best is None and (final or latest_scan_ns >= t + tol):
                unmatched.append(post)
            else:
                remaining.append(post)
        self.pending = remaining
        return matched, unmatched
