"""The mutable layered grid the mapper writes into: occupancy log-odds, the known mask and one
evidence layer per place class, on one growing or fixed grid.

Level 0 (occupancy) follows OctoMap: each traced free cell gets ``logit(prob_miss)``, each end
cell ``logit(prob_hit)``, clamped to ``[logit(clamp_min), logit(clamp_max)]``. Layer k gets, on
every free cell an in-view beam passes within the semantic range,
``e_k += logit(p_k) - logit(prior_k)``, clamped to ``[semantic.clamp_min, clamp_max]`` (paper
eq. (1) in log-odds form with the prior term kept; docs/mapping.md says why). Classes with
prior 0 are never updated (their probability is 0 by definition).

:meth:`LayeredGrid.snapshot` copies the arrays into the immutable
:class:`~semantic_nav.semantic_map.SemanticMap` every consumer reads.
"""

from __future__ import annotations

import math

import numpy as np

from semantic_nav.mapping.config import MappingConfig
from semantic_nav.mapping.raycast import MARK_LIMIT, apply_events
from semantic_nav.mapping.store import ObservationStore
from semantic_nav.semantic_map import (
    GridGeometry,
    MapLabels,
    OccupancyThresholds,
    SemanticMap,
    logit,
)


class GridLimitError(RuntimeError):
    """Growing the grid would exceed ``grid.max_cells`` (a runaway pose, or a huge map)."""


def evidence_vector(probabilities: np.ndarray, prior: np.ndarray, floor: float) -> np.ndarray:
    """(K,) float32 per-observation update logit(p_k) - logit(prior_k); 0 where prior_k = 0.

    ``p`` is clipped to [floor, 1 - floor] first so that a zero entry gives a finite (and then
    clamped) update instead of -inf.
    """
    p = np.clip(np.asarray(probabilities, dtype=np.float64), floor, 1.0 - floor)
    prior = np.asarray(prior, dtype=np.float64)
    out = np.zeros(p.shape, dtype=np.float64)
    possible = prior > 0
    out[possible] = logit(p[possible]) - logit(prior[possible])
    return out.astype(np.float32)


class LayeredGrid:
    """Occupancy + K evidence layers; grows in whole cells so cell centres never move."""

    def __init__(self, config: MappingConfig, labels: MapLabels):
        self.config = config
        self.labels = labels
        g = config.grid
        self.resolution = g.resolution
        self.frame_id = config.frames.map
        self.origin_x, self.origin_y = g.origin
        width = max(1, int(round(g.size[0] / g.resolution)))
        height = max(1, int(round(g.size[1] / g.resolution)))
        self._allocate(height, width)
        # a growing grid takes its first extent from the first thing it must contain, so a
        # robot whose odometry starts far from the origin does not get a huge empty grid
        self._placed = g.fixed
        self._token = 1
        self.version = 0
        """Incremented on every change (the node republishes when it changed)."""

    def _allocate(self, height: int, width: int) -> None:
        if height * width > self.config.grid.max_cells:
            raise GridLimitError(f'a {width}×{height} grid exceeds grid.max_cells '
                                 f'({self.config.grid.max_cells})')
        k = len(self.labels)
        self.occupancy = np.zeros((height, width), np.float32)
        self.known = np.zeros((height, width), bool)
        # cell-major (H, W, K): a semantic update touches all K values of a cell, which then
        # share a cache line (the snapshot hands out the (K, H, W) layout of SemanticMap)
        self.layers = np.zeros((height, width, k), np.float32)
        self.mark = np.zeros((height, width), np.int32)

    @property
    def shape(self) -> tuple[int, int]:
        return self.occupancy.shape

    @property
    def geometry(self) -> GridGeometry:
        h, w = self.shape
        return GridGeometry(self.resolution, self.origin_x, self.origin_y, w, h, self.frame_id)

    def clear(self) -> None:
        """Forget everything (same extent)."""
        self.occupancy[:] = 0
        self.known[:] = False
        self.layers[:] = 0
        self.version += 1

    def reset_extent(self) -> None:
        """Back to the configured initial extent, empty."""
        g = self.config.grid
        self.origin_x, self.origin_y = g.origin
        self._allocate(max(1, int(round(g.size[1] / g.resolution))),
                       max(1, int(round(g.size[0] / g.resolution))))
        self._placed = g.fixed
        self.version += 1

    # -- extent ------------------------------------------------------------------------------
    def ensure_contains(self, x_min: float, y_min: float, x_max: float, y_max: float) -> bool:
        """Grow (extent ``growing``) so the box [m] lies inside; True if the grid grew."""
        if self.config.grid.fixed:
            return False
        res = self.resolution
        margin = self.config.grid.grow_margin
        if not self._placed:
            self._placed = True
            h, w = self.shape
            cx = 0.5 * (x_min + x_max)
            cy = 0.5 * (y_min + y_max)
            half_w = max(0.5 * w * res, 0.5 * (x_max - x_min) + margin)
            half_h = max(0.5 * h * res, 0.5 * (y_max - y_min) + margin)
            self.origin_x = math.floor((cx - half_w) / res) * res
            self.origin_y = math.floor((cy - half_h) / res) * res
            self._allocate(int(math.ceil(2 * half_h / res)) + 1,
                           int(math.ceil(2 * half_w / res)) + 1)
            self.version += 1
            return True
        h, w = self.shape
        gx0, gy0 = self.origin_x, self.origin_y
        gx1, gy1 = gx0 + w * res, gy0 + h * res
        if x_min >= gx0 and y_min >= gy0 and x_max <= gx1 and y_max <= gy1:
            return False
        # grow by whole cells on each side that is too small (plus the margin)
        add_left = math.ceil((gx0 - x_min + margin) / res) if x_min < gx0 else 0
        add_bottom = math.ceil((gy0 - y_min + margin) / res) if y_min < gy0 else 0
        add_right = math.ceil((x_max - gx1 + margin) / res) if x_max > gx1 else 0
        add_top = math.ceil((y_max - gy1 + margin) / res) if y_max > gy1 else 0
        new_h, new_w = h + add_bottom + add_top, w + add_left + add_right
        old = (self.occupancy, self.known, self.layers)
        self._allocate(new_h, new_w)
        rows = slice(add_bottom, add_bottom + h)
        cols = slice(add_left, add_left + w)
        self.occupancy[rows, cols] = old[0]
        self.known[rows, cols] = old[1]
        self.layers[rows, cols] = old[2]
        self.origin_x = gx0 - add_left * res
        self.origin_y = gy0 - add_bottom * res
        self._token = 1
        self.version += 1
        return True

    # -- updates -----------------------------------------------------------------------------
    def apply(self, store: ObservationStore, events: np.ndarray, keyframe_poses: np.ndarray,
              tile_mask: np.ndarray | None = None, tile_shift: int = 5,
              threads: int = 1) -> None:
        """Apply stored events (indices into the store, in the given order) with the keyframe
        poses (N, 3); with ``tile_mask`` only cells of set tiles are written. ``threads`` > 1
        splits the grid into row bands rendered in parallel (same result)."""
        events = np.asarray(events, dtype=np.int64)
        if events.size == 0:
            return
        if self._token + 2 * events.size + 4 >= MARK_LIMIT:
            self.mark[:] = 0
            self._token = 1
        occ, sem = self.config.occupancy, self.config.semantic
        restrict = tile_mask is not None
        if tile_mask is None:
            tile_mask = np.ones((1, 1), bool)
        fov_centre = sem.camera_yaw - self.config.laser.mount[2]
        self._token = apply_events(
            store.ev_scan.view[events], store.ev_sem.view[events], store.scan_kf.view,
            store.scan_rel.view, store.scan_a0.view, store.scan_inc.view,
            store.scan_start.view, store.scan_n.view, store.beams.view, store.sem_vec.view,
            np.ascontiguousarray(keyframe_poses, dtype=np.float64), self.occupancy,
            self.known, self.layers, self.mark, self._token, self.origin_x, self.origin_y,
            self.resolution, occ.log_hit, occ.log_miss, occ.log_min, occ.log_max,
            sem.clamp_min, sem.clamp_max, sem.max_range, fov_centre, 0.5 * sem.hfov,
            tile_mask, tile_shift, restrict, bands=threads)
        self.version += 1

    def clear_tiles(self, tile_mask: np.ndarray, tile_shift: int) -> None:
        """Zero every cell of the set tiles."""
        cells = np.repeat(np.repeat(tile_mask, 1 << tile_shift, axis=0), 1 << tile_shift,
                          axis=1)[:self.shape[0], :self.shape[1]]
        self.occupancy[cells] = 0
        self.known[cells] = False
        self.layers[cells] = 0
        self.version += 1

    # -- output ------------------------------------------------------------------------------
    def observed_bounds(self) -> tuple[slice, slice] | None:
        """(rows, cols) slices of the cells any laser ray touched, None if none."""
        rows = np.flatnonzero(self.known.any(axis=1))
        if rows.size == 0:
            return None
        cols = np.flatnonzero(self.known.any(axis=0))
        return slice(int(rows[0]), int(rows[-1]) + 1), slice(int(cols[0]), int(cols[-1]) + 1)

    def snapshot(self, stamp_ns: int = 0, metadata: dict | None = None) -> SemanticMap:
        """An immutable copy as a :class:`SemanticMap` (SemanticMap copies the arrays).

        A growing grid is cropped to the observed cells plus ``grid.crop_margin``, so the
        growth margins do not end up in files and messages; a fixed grid is returned whole.
        """
        occ = self.config.occupancy
        rows, cols = slice(None), slice(None)
        geometry = self.geometry
        bounds = self.observed_bounds()
        if not self.config.grid.fixed and bounds is not None:
            m = int(math.ceil(self.config.grid.crop_margin / self.resolution))
            h, w = self.shape
            rows = slice(max(0, bounds[0].start - m), min(h, bounds[0].stop + m))
            cols = slice(max(0, bounds[1].start - m), min(w, bounds[1].stop + m))
            geometry = GridGeometry(self.resolution, self.origin_x + cols.start * self.resolution,
                                    self.origin_y + rows.start * self.resolution,
                                    cols.stop - cols.start, rows.stop - rows.start,
                                    self.frame_id)
        return SemanticMap(geometry, self.labels, self.occupancy[rows, cols],
                           self.known[rows, cols],
                           np.moveaxis(self.layers[rows, cols], 2, 0),
                           label_threshold=self.config.semantic.label_threshold,
                           thresholds=OccupancyThresholds(occ.occupied_threshold,
                                                          occ.free_threshold),
                           stamp_ns=stamp_ns, metadata=dict(metadata or {}))

    @property
    def nbytes(self) -> int:
        return int(self.occupancy.nbytes + self.known.nbytes + self.layers.nbytes
                   + self.mark.nbytes)
