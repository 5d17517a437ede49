"""Rendering the grid from the observation store on keyframe poses: one event live, every
event, or — after an optimisation — only the events of the keyframes that moved beyond the
re-render thresholds, in only the tiles their old and new footprints touch (everything when
most of the map is dirty).

``rendered`` (K, 3) are the map poses of the keyframes the grid was drawn with; rendering
the same events on the same poses always gives the same grid, bit for bit (what a rollback
relies on).
"""

from __future__ import annotations

import numpy as np

from semantic_nav.geometry import wrap_angle
from semantic_nav.mapping.config import RerenderConfig
from semantic_nav.mapping.grid import LayeredGrid
from semantic_nav.mapping.raycast import (
    box_tiles,
    event_footprints,
    mark_tile_ranges,
    ranges_touch,
)
from semantic_nav.mapping.store import ObservationStore


def render_threads(config: RerenderConfig) -> int:
    """Row bands rendered in parallel (``rerender.threads``, 0 = numba's thread count)."""
    threads = config.threads
    if threads <= 0:
        import numba

        threads = numba.get_num_threads()
    return threads


def _footprints(store: ObservationStore, events: np.ndarray, rendered: np.ndarray
                ) -> np.ndarray:
    return event_footprints(store.ev_scan.view[events], store.scan_kf.view,
                            store.scan_rel.view, store.scan_box.view, rendered)


def apply_event(grid: LayeredGrid, store: ObservationStore, event: int,
                rendered: np.ndarray) -> None:
    """Draw one new event (growing the grid to hold it)."""
    boxes = _footprints(store, np.array([event]), rendered)
    grid.ensure_contains(*boxes[0])
    grid.apply(store, np.array([event]), rendered)


def render_all(grid: LayeredGrid, store: ObservationStore, rendered: np.ndarray,
               threads: int) -> None:
    """Clear the grid and draw every event on ``rendered``."""
    events = np.arange(store.num_events, dtype=np.int64)
    if events.size:
        boxes = _footprints(store, events, rendered)
        grid.ensure_contains(boxes[:, 0].min(), boxes[:, 1].min(), boxes[:, 2].max(),
                             boxes[:, 3].max())
    grid.clear()
    grid.apply(store, events, rendered, threads=threads)


def rerender_moved(grid: LayeredGrid, store: ObservationStore, rendered: np.ndarray,
                   estimate: np.ndarray, config: RerenderConfig, threads: int
                   ) -> tuple[np.ndarray, str]:
    """(poses now rendered (K, 3), what was done: '' nothing, 'tiles' or 'full') after
    moving the first N keyframes to ``estimate`` (N, 3) where they moved beyond the
    thresholds."""
    old = rendered[:len(estimate)]
    shift = np.hypot(estimate[:, 0] - old[:, 0], estimate[:, 1] - old[:, 1])
    turn = np.abs(wrap_angle(estimate[:, 2] - old[:, 2]))
    moved = np.zeros(len(rendered), bool)     # keyframes beyond the first N stay put
    moved[:len(estimate)] = (shift > config.translation_threshold) | \
        (turn > config.rotation_threshold)
    if not np.any(moved):
        return rendered, ''
    new_rendered = rendered.copy()
    new_rendered[moved] = estimate[moved[:len(estimate)]]
    ev_kf = store.event_keyframes()
    ev_all = np.arange(store.num_events, dtype=np.int64)
    moved_events = ev_all[moved[ev_kf]] if len(ev_kf) else ev_all[:0]
    if moved_events.size == 0:
        return new_rendered, ''
    new_boxes = _footprints(store, moved_events, new_rendered)
    old_boxes = _footprints(store, moved_events, rendered)
    grid.ensure_contains(new_boxes[:, 0].min(), new_boxes[:, 1].min(), new_boxes[:, 2].max(),
                         new_boxes[:, 3].max())
    shift_bits = int(config.tile_size).bit_length() - 1
    h, w = grid.shape
    tiles_shape = ((h + config.tile_size - 1) // config.tile_size,
                   (w + config.tile_size - 1) // config.tile_size)
    dirty = np.zeros(tiles_shape, bool)
    for boxes in (new_boxes, old_boxes):
        mark_tile_ranges(box_tiles(boxes, grid.origin_x, grid.origin_y, grid.resolution,
                                   shift_bits, tiles_shape), dirty)
    if dirty.mean() > config.full_fraction:
        grid.clear()
        grid.apply(store, ev_all, new_rendered, threads=threads)
        return new_rendered, 'full'
    all_boxes = _footprints(store, ev_all, new_rendered)
    touching = ranges_touch(box_tiles(all_boxes, grid.origin_x, grid.origin_y,
                                      grid.resolution, shift_bits, tiles_shape), dirty)
    grid.clear_tiles(dirty, shift_bits)
    grid.apply(store, ev_all[touching], new_rendered, tile_mask=dirty, tile_shift=shift_bits,
               threads=threads)
    return new_rendered, 'tiles'
