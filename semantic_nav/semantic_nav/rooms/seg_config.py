"""Room-segmentation configuration: the ``segmentation`` section of ``config/rooms.yaml``.

:class:`RoomConfig` is the frozen, validated form :func:`~semantic_nav.rooms.segmentation.
segment_rooms` takes; :func:`load_room_config` reads it from the file through
:class:`~semantic_perception.common.config.ConfigNode`, so a bad value fails with
``ConfigError('<file>: segmentation.<key>: <problem>')`` and unknown keys (typos) are refused.
Units: metres, square metres.
"""

from __future__ import annotations

import os
from collections.abc import Callable
from dataclasses import dataclass, fields
from typing import Any

from semantic_perception.common.config import ConfigNode, find_config, load_config_file

CONFIG_NAME = 'rooms.yaml'
VERSION = 1

#: The same ceiling as the mapper's ``grid.max_cells`` (semantic_nav.mapping.config).
MAX_CELLS_LIMIT = 400_000_000


@dataclass(frozen=True)
class RoomConfig:
    """Parameters of the room segmentation (docs/rooms.md, "Segmentation")."""

    max_door_width: float = 1.6
    """[m] widest passage that can separate two rooms (a door, a narrow opening)."""
    min_width_ratio: float = 1.5
    """A part is a room of its own only where its widest free width is at least this many
    times the passage that joins it to the rest (a door is narrower than the room behind it)."""
    min_core_area: float = 0.5
    """[m²] area a part must keep when eroded to the passage's half-width to count as a room
    (rejects alcoves, gaps between furniture and wall noise)."""
    large_core_area: float = 4.0
    """[m²] a part that keeps this much area at the passage's half-width (a long corridor
    behind a door, a hall) needs only ``large_width_ratio`` ..."""
    large_width_ratio: float = 1.2
    """... times the passage's width to be a room of its own."""
    min_door_width: float = 0.4
    """[m] a shorter border between two rooms (a corner, a gap in a wall) is not a door."""
    max_opening_width: float = 2.2
    """[m] openings in straight thin walls up to this wide are closed along the wall's line
    before segmenting (0: off)."""
    opening_jamb: float = 0.25
    """[m] how far the wall must continue on both sides of such an opening ..."""
    opening_max_wall: float = 0.3
    """[m] ... and how thick it may be at the jambs."""
    hall_split_width: float = 3.0
    """[m] a corridor narrower than this that opens without a door onto a part of its segment
    at least this wide and of ``hall_min_area`` (a hall) is split off it (0: off) ..."""
    min_corridor_area: float = 5.0
    """[m²] ... if it is elongated (``corridor_min_elongation``) and this large."""
    min_room_area: float = 1.0
    """[m²] smaller segments are merged into the neighbour they share most border with;
    smaller isolated free areas join the nearest room within ``attach_distance`` or get 0."""
    max_clutter_area: float = 1.0
    """[m²] free-standing obstacles up to this area (furniture, pillars, speckle: not touching
    a wall) are seen through: they neither separate nor narrow rooms."""
    clutter_max_length: float = 0.6
    """[m] a free-standing obstacle no longer than this is clutter whatever its shape ..."""
    clutter_min_thickness: float = 0.45
    """[m] ... a longer one only if at least this thick (a thin one is a wall)."""
    attach_distance: float = 0.5
    """[m] how far an isolated free speck may lie from a room and still join it."""
    corridor_min_elongation: float = 3.0
    """A room whose area is at least this many times its widest width squared is a corridor
    (if also no wider than ``corridor_max_width``)."""
    corridor_max_width: float = 3.0
    """[m] widest free width (twice the largest wall distance) of a corridor."""
    hall_min_area: float = 80.0
    """[m²] a room (not a corridor) of at least this area is a hall."""
    min_id_overlap: float = 0.3
    """A new room keeps a previous room's id if their overlap is at least this fraction of the
    smaller of the two."""
    max_cells: int = 40_000_000
    """Refuse larger grids (the mapper's ``grid.max_cells`` default)."""
    max_work_cells: int = 4_000_000
    """A map whose free cells' bounding box holds more cells is segmented on cells 2, 3, ...
    times larger (fewer than this many), then refined at full resolution (bounded time)."""

    def __post_init__(self):
        for f in fields(self):
            value = getattr(self, f.name)
            if f.name in ('max_cells', 'max_work_cells'):
                if not (isinstance(value, int) and 1 <= value <= MAX_CELLS_LIMIT):
                    raise ValueError(f'{f.name} must be an integer in [1, {MAX_CELLS_LIMIT}], '
                                     f'got {value!r}')
            elif not (isinstance(value, (int, float)) and value == value and 0 <= value < 1e6):
                raise ValueError(f'{f.name} must be a finite number >= 0, got {value!r}')
        for name in ('min_width_ratio', 'large_width_ratio'):
            if getattr(self, name) < 1.0:
                raise ValueError(f'{name} must be >= 1, got {getattr(self, name)}')
        if not 0.0 < self.min_id_overlap <= 1.0:
            raise ValueError(f'min_id_overlap must be in (0, 1], got {self.min_id_overlap}')

    @staticmethod
    def from_node(node: ConfigNode) -> RoomConfig:
        """Validate the ``segmentation`` mapping of rooms.yaml."""
        d = RoomConfig()
        node.reject_unknown([f.name for f in fields(RoomConfig)])

        def num(key, lo=0.0, hi=1e6, lo_incl=True):
            return node.get_float(key, getattr(d, key), min=lo, max=hi, min_inclusive=lo_incl)

        return RoomConfig(
            max_door_width=num('max_door_width', 0.0, 20.0, False),
            min_width_ratio=num('min_width_ratio', 1.0, 100.0),
            min_core_area=num('min_core_area', 0.0, 1e4),
            large_core_area=num('large_core_area', 0.0, 1e6),
            large_width_ratio=num('large_width_ratio', 1.0, 100.0),
            min_door_width=num('min_door_width', 0.0, 100.0),
            max_opening_width=num('max_opening_width', 0.0, 100.0),
            opening_jamb=num('opening_jamb', 0.0, 10.0),
            opening_max_wall=num('opening_max_wall', 0.0, 10.0),
            hall_split_width=num('hall_split_width', 0.0, 1e3),
            min_corridor_area=num('min_corridor_area', 0.0, 1e6),
            min_room_area=num('min_room_area', 0.0, 1e4),
            max_clutter_area=num('max_clutter_area', 0.0, 1e4),
            clutter_max_length=num('clutter_max_length', 0.0, 100.0),
            clutter_min_thickness=num('clutter_min_thickness', 0.0, 100.0),
            attach_distance=num('attach_distance', 0.0, 100.0),
            corridor_min_elongation=num('corridor_min_elongation', 0.0, 1e3),
            corridor_max_width=num('corridor_max_width', 0.0, 1e3),
            hall_min_area=num('hall_min_area', 0.0, 1e6),
            min_id_overlap=num('min_id_overlap', 0.0, 1.0, False),
            max_cells=node.get_int('max_cells', d.max_cells, min=1, max=MAX_CELLS_LIMIT),
            max_work_cells=node.get_int('max_work_cells', d.max_work_cells, min=10_000,
                                        max=MAX_CELLS_LIMIT),
        )


#: Further top-level sections of rooms.yaml and their parsers (the room-label and planning
#: parts register theirs here); each parser takes the section's ConfigNode.
OTHER_SECTIONS: dict[str, Callable[[ConfigNode], Any]] = {}


def parse_room_config(root: ConfigNode) -> RoomConfig:
    """Validate a parsed rooms.yaml and return its ``segmentation`` section.

    Other registered sections (:data:`OTHER_SECTIONS`) are validated too, so a typo anywhere
    in the file fails here; their values are read with their own loaders.
    """
    root.require_mapping()
    root.reject_unknown(('version', 'segmentation', *OTHER_SECTIONS))
    version = root.get_int('version', VERSION)
    if version != VERSION:
        raise root.error(f'unsupported version {version} (this release reads {VERSION})',
                         'version')
    for name, parser in OTHER_SECTIONS.items():
        node = root.mapping(name, required=False)
        if node is not None:
            parser(node)
    node = root.mapping('segmentation', required=False)
    return RoomConfig() if node is None else RoomConfig.from_node(node)


def load_room_config(path: str | os.PathLike | None = None) -> RoomConfig:
    """Load and validate ``path`` (default: the shipped ``rooms.yaml`` via find_config).

    Raises ConfigError naming the file, the key and the problem.
    """
    path = find_config(CONFIG_NAME) if path is None else path
    return parse_room_config(load_config_file(path))
