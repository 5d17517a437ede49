"""Rooms: segmentation of the occupancy map into rooms and doors (pure core).

``segment_rooms(free, resolution, config, previous)`` -> :class:`RoomSegmentation`
(docs/rooms.md).
"""

from semantic_nav.rooms import labels as _labels  # noqa: F401  (registers rooms.yaml: labels)
from semantic_nav.rooms.seg_config import RoomConfig, load_room_config
from semantic_nav.rooms.segmentation import (
    Door,
    Room,
    RoomSegmentation,
    empty_segmentation,
    find_doors,
    segment_rooms,
)

__all__ = ['Door', 'Room', 'RoomConfig', 'RoomSegmentation', 'empty_segmentation',
           'find_doors', 'load_room_config', 'segment_rooms']
