"""The room pipeline on a background thread, so a mapper node never blocks on it.

:class:`RoomWorker` takes map snapshots (immutable) with their place observations through
:meth:`~RoomWorker.submit`, which never waits: the newest request replaces one not yet started.
A single thread segments each (keeping room ids through ``previous``: a growing grid's new
origin is handled by the cell offset between the two grids) and labels the rooms; the latest
result (:class:`RoomResult`) is fetched with :meth:`~RoomWorker.take`. A failing request is
reported through ``on_error`` and the worker goes on with the next one.
"""

from __future__ import annotations

import threading
from collections.abc import Callable
from typing import NamedTuple

from semantic_nav.rooms.labels import DEFAULT_LABEL_CONFIG, PlaceObservations, RoomLabelConfig
from semantic_nav.rooms.layer import RoomLayer, build_room_layer, free_cells
from semantic_nav.semantic_map import GridGeometry, SemanticMap


def grid_offset(old: GridGeometry, new: GridGeometry) -> tuple[int, int] | None:
    """(rows, cols) to add to a cell of ``old`` to get the same cell of ``new``; None when the
    grids do not share cell centres (another resolution or frame, or a fractional shift)."""
    if old.frame_id != new.frame_id or abs(old.resolution - new.resolution) > 1e-9:
        return None
    dr = (old.origin_y - new.origin_y) / new.resolution
    dc = (old.origin_x - new.origin_x) / new.resolution
    if abs(dr - round(dr)) > 1e-6 or abs(dc - round(dc)) > 1e-6:
        return None
    return int(round(dr)), int(round(dc))


class RoomResult(NamedTuple):
    layer: RoomLayer
    version: int
    """The caller's map version given to :meth:`RoomWorker.submit`."""
    map: SemanticMap
    """The snapshot it was segmented from."""


class RoomWorker:
    """Runs segmentation + labels off the caller's thread (module doc)."""

    def __init__(self, segmentation_config=None,
                 label_config: RoomLabelConfig = DEFAULT_LABEL_CONFIG,
                 on_error: Callable[[Exception], None] | None = None):
        self.segmentation_config = segmentation_config
        self.label_config = label_config
        self.on_error = on_error or (lambda exc: None)
        self._lock = threading.Condition()
        self._pending: tuple[SemanticMap, PlaceObservations | None, int] | None = None
        self._result: RoomResult | None = None
        self._taken = -1
        self._previous = None       # (segmentation, geometry) of the last result
        self._stop = False
        self.busy = False
        self.runs = 0
        self._thread = threading.Thread(target=self._loop, name='room_worker', daemon=True)
        self._thread.start()

    def submit(self, smap: SemanticMap, observations: PlaceObservations | None,
               version: int) -> None:
        """Queue ``smap`` (``version``: the caller's map version, returned with the result);
        replaces a request not yet started. Never blocks on the computation."""
        with self._lock:
            self._pending = (smap, observations, version)
            self._lock.notify()

    def take(self) -> RoomResult | None:
        """The newest result if it was not taken before, else None."""
        with self._lock:
            if self._result is None or self._result.version == self._taken:
                return None
            self._taken = self._result.version
            return self._result

    @property
    def latest(self) -> RoomResult | None:
        """The newest result, taken or not (None before the first)."""
        with self._lock:
            return self._result

    def idle(self, timeout: float | None = None) -> bool:
        """Wait until nothing is pending or running (tests, shutdown); True if idle."""
        with self._lock:
            return self._lock.wait_for(lambda: self._pending is None and not self.busy,
                                       timeout)

    def reset(self) -> None:
        """Forget the previous segmentation and result (the map was cleared)."""
        with self._lock:
            self._pending = None
            self._previous = None
            self._result = None
            self._taken = -1

    def stop(self, timeout: float = 5.0) -> None:
        with self._lock:
            self._stop = True
            self._lock.notify_all()
        self._thread.join(timeout)

    def _loop(self) -> None:
        while True:
            with self._lock:
                self._lock.wait_for(lambda: self._stop or self._pending is not None)
                if self._stop:
                    return
                smap, observations, version = self._pending
                self._pending = None
                previous = self._previous
                self.busy = True
            try:
                layer, segmentation = self._compute(smap, observations, previous)
            except Exception as exc:  # reported; the next request may succeed
                with self._lock:
                    self.busy = False
                    self._lock.notify_all()
                self.on_error(exc)
                continue
            with self._lock:
                self._previous = (segmentation, smap.geometry)
                self._result = RoomResult(layer, version, smap)
                self.busy = False
                self.runs += 1
                self._lock.notify_all()

    def _compute(self, smap: SemanticMap, observations, previous):
        from semantic_nav.rooms.segmentation import segment_rooms

        kwargs = {} if self.segmentation_config is None else {
            'config': self.segmentation_config}
        prev, offset = None, (0, 0)
        if previous is not None:
            shift = grid_offset(previous[1], smap.geometry)
            if shift is not None:
                prev, offset = previous[0], shift
        seg = segment_rooms(free_cells(smap), smap.geometry.resolution, previous=prev,
                            offset=offset, **kwargs)
        return build_room_layer(smap, seg, observations, self.label_config), seg
