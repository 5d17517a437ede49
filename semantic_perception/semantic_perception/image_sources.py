"""Recorded images for offline classification: image files, folders, rosbag2 image topics.

Frames come out in order (files sorted by path per folder; bag messages by receive time) as
:class:`Frame` records holding an RGB uint8 array, or the problem that made the frame unusable
(a bad message must not end a long job).
"""

from __future__ import annotations

import os
from collections.abc import Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from semantic_perception.images import (
    ImageError,
    decode_compressed,
    list_image_files,
    raw_to_rgb8,
    read_image_file,
)

IMAGE_TYPES = ('sensor_msgs/msg/Image', 'sensor_msgs/msg/CompressedImage')


class SourceError(ValueError):
    """A path is neither images nor a readable rosbag2 with an image topic."""


@dataclass(frozen=True)
class Frame:
    """One image: where it came from, its stamp [ns] (0 for files) and pixels or a problem."""

    source: str
    stamp_ns: int
    frame_id: str
    rgb: np.ndarray | None
    error: str | None = None


def is_rosbag(path: Path) -> bool:
    """A rosbag2 directory (``metadata.yaml``) or a single ``.mcap``/``.db3`` file."""
    return (path.is_dir() and (path / 'metadata.yaml').is_file()) or \
        (path.is_file() and path.suffix in ('.mcap', '.db3'))


def _bag_reader(path: Path):
    from rosbags.rosbag2 import Reader

    try:
        return Reader(path)
    except Exception as exc:  # rosbags raises several types for unreadable bags
        raise SourceError(f'{path}: cannot open rosbag2: {exc}') from None


def bag_image_topics(path: str | os.PathLike) -> dict[str, str]:
    """Topic -> message type of the image topics of a rosbag2."""
    with _bag_reader(Path(path)) as reader:
        return {c.topic: c.msgtype for c in reader.connections if c.msgtype in IMAGE_TYPES}


def _choose_topic(path: Path, topic: str | None) -> str:
    topics = bag_image_topics(path)
    if topic is not None:
        if topic not in topics:
            raise SourceError(f'{path}: no image topic {topic!r} (image topics: '
                              f'{", ".join(sorted(topics)) or "none"})')
        return topic
    if len(topics) != 1:
        raise SourceError(f'{path}: {len(topics)} image topics ({", ".join(sorted(topics))}); '
                          'choose one with --topic')
    return next(iter(topics))


def count_frames(paths: Sequence[str | os.PathLike], topic: str | None = None) -> int:
    """How many frames :func:`iter_frames` will yield (for a progress bar)."""
    total = 0
    for p in map(Path, paths):
        if is_rosbag(p):
            chosen = _choose_topic(p, topic)
            with _bag_reader(p) as reader:
                total += sum(c.msgcount for c in reader.connections if c.topic == chosen)
        else:
            total += len(list_image_files([p]))
    return total


def _bag_frames(path: Path, topic: str | None) -> Iterator[Frame]:
    from rosbags.typesys import Stores, get_typestore

    chosen = _choose_topic(path, topic)
    store = get_typestore(Stores.ROS2_JAZZY)
    with _bag_reader(path) as reader:
        conns = [c for c in reader.connections if c.topic == chosen]
        for index, (conn, _, raw) in enumerate(reader.messages(connections=conns)):
            where = f'{path}:{chosen}#{index}'
            try:
                msg = store.deserialize_cdr(raw, conn.msgtype)
            except Exception as exc:  # a corrupt record: report it, keep reading
                yield Frame(where, 0, '', None, f'cannot deserialise message: {exc}')
                continue
            stamp = int(msg.header.stamp.sec) * 1_000_000_000 + int(msg.header.stamp.nanosec)
            try:
                if conn.msgtype.endswith('CompressedImage'):
                    rgb = decode_compressed(msg.data, msg.format)
                else:
                    rgb = raw_to_rgb8(msg.data, msg.width, msg.height, msg.encoding, msg.step,
                                      bool(msg.is_bigendian))
            except ImageError as exc:
                yield Frame(where, stamp, msg.header.frame_id, None, str(exc))
                continue
            yield Frame(where, stamp, msg.header.frame_id, rgb)


def iter_frames(paths: Sequence[str | os.PathLike], topic: str | None = None
                ) -> Iterator[Frame]:
    """Frames of image files, folders (recursive) and rosbag2 image topics, in order."""
    for p in map(Path, paths):
        if is_rosbag(p):
            yield from _bag_frames(p, topic)
            continue
        for f in list_image_files([p]):
            try:
                yield Frame(str(f), 0, '', read_image_file(f))
            except ImageError as exc:
                yield Frame(str(f), 0, '', None, str(exc))
