"""Ground truth for evaluating a replay: place labels per frame, poses, a labelled floor plan.

A ground-truth directory (written by the demo world; users can write one for their own bags):

* ``places.csv`` — ``stamp_ns,label,environment``: the true place class of each camera frame
  (stamp of the image / posterior), and the environment it belongs to (the rows of a Table-I
  style accuracy table; for the demo, the true class).
* ``poses.csv`` (optional) — ``stamp_ns,x,y,theta``: true robot poses in the ``world`` frame.
* ``floor_plan.yaml`` + ``floor_plan_labels.png`` (optional) — the true label of every free
  cell: an 8-bit PNG whose value is class index + 1 (0 = no label), top row = largest y; the
  YAML gives ``resolution``, ``origin`` [x, y, 0], ``classes`` and ``start_pose`` [x, y, θ],
  the robot's first pose in the ``world`` frame (the mapper's ``map`` frame starts there).
"""

from __future__ import annotations

import csv
import io
import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from semantic_nav.geometry import Pose2D
from semantic_nav.semantic_map import GridGeometry
from semantic_perception.common.atomic import atomic_write_bytes, atomic_write_text
from semantic_perception.common.config import ConfigError, load_config_file


class GroundTruthError(ValueError):
    """A ground-truth file is missing or malformed."""


@dataclass(frozen=True, eq=False)
class FloorPlanTruth:
    """The true label of every cell, in the ``world`` frame."""

    geometry: GridGeometry
    labels: np.ndarray
    """(H, W) int16, class index into ``classes`` or -1; row 0 at the origin."""
    classes: tuple[str, ...]
    start_pose: Pose2D


@dataclass(frozen=True, eq=False)
class GroundTruth:
    stamps_ns: np.ndarray
    """(N,) int64 frame stamps, sorted."""
    labels: tuple[str, ...]
    environments: tuple[str, ...]
    pose_stamps_ns: np.ndarray | None = None
    poses: np.ndarray | None = None
    """(M, 3) true poses x, y, θ in the world frame."""
    floor_plan: FloorPlanTruth | None = None

    def label_at(self, stamp_ns: int, tolerance_ns: int) -> tuple[str, str] | None:
        """(label, environment) of the frame nearest ``stamp_ns`` within ``tolerance_ns``."""
        if len(self.stamps_ns) == 0:
            return None
        i = int(np.searchsorted(self.stamps_ns, stamp_ns))
        best = None
        for j in (i - 1, i):
            if 0 <= j < len(self.stamps_ns):
                d = abs(int(self.stamps_ns[j]) - stamp_ns)
                if d <= tolerance_ns and (best is None or d < best[0]):
                    best = (d, j)
        return None if best is None else (self.labels[best[1]], self.environments[best[1]])


def write_places(path: str | os.PathLike, stamps_ns, labels, environments) -> None:
    buffer = io.StringIO()
    writer = csv.writer(buffer, lineterminator='\n')
    writer.writerow(['stamp_ns', 'label', 'environment'])
    for s, label, env in zip(stamps_ns, labels, environments):
        writer.writerow([int(s), label, env])
    atomic_write_text(path, buffer.getvalue())


def write_poses(path: str | os.PathLike, stamps_ns, poses: np.ndarray) -> None:
    buffer = io.StringIO()
    buffer.write('stamp_ns,x,y,theta\n')
    for s, (x, y, th) in zip(stamps_ns, poses):
        buffer.write(f'{int(s)},{x:.6f},{y:.6f},{th:.6f}\n')
    atomic_write_text(path, buffer.getvalue())


def write_poses_tum(path: str | os.PathLike, stamps_ns, poses: np.ndarray) -> None:
    """The same poses in TUM format (``stamp[s] x y z qx qy qz qw``), as the mapper's
    ``NAME.trajectory.tum``, so trajectory tools such as evo compare them directly."""
    from semantic_nav.mapping.outputs import format_tum

    atomic_write_text(path, format_tum(np.asarray(stamps_ns), np.asarray(poses)))


def write_floor_plan(directory: str | os.PathLike, truth: FloorPlanTruth) -> None:
    import cv2

    directory = Path(directory)
    if len(truth.classes) > 254:
        raise ValueError('at most 254 classes fit the 8-bit label image')
    image = np.flipud((truth.labels + 1).astype(np.uint8))
    ok, png = cv2.imencode('.png', image)
    if not ok:
        raise RuntimeError('PNG encoding failed')
    atomic_write_bytes(directory / 'floor_plan_labels.png', png.tobytes())
    g, p = truth.geometry, truth.start_pose
    classes = ', '.join(truth.classes)
    atomic_write_text(directory / 'floor_plan.yaml',
                      f'image: floor_plan_labels.png\n'
                      f'resolution: {float(g.resolution)!r}\n'
                      f'origin: [{float(g.origin_x)!r}, {float(g.origin_y)!r}, 0.0]\n'
                      f'frame_id: {g.frame_id}\n'
                      f'classes: [{classes}]\n'
                      f'start_pose: [{float(p.x)!r}, {float(p.y)!r}, {float(p.theta)!r}]\n')


def _read_columns(path: Path, required: list[str], optional: tuple[str, ...] = ()
                  ) -> dict[str, list[str]]:
    """The ``required`` and present ``optional`` columns of a CSV file with a header row, as
    one list of strings per column (blank lines skipped; a field a short row lacks reads as
    ''). Columns rather than a dict per row: an hour's ``poses.csv`` has tens of thousands
    of rows, and a dict per row costs hundreds of bytes at the replay's memory peak.
    A leading UTF-8 byte-order mark (spreadsheet exports) is skipped; a header that names a
    column this reads twice is ambiguous and refused. GroundTruthError names the file (and
    line) of anything unreadable."""
    try:
        with open(path, encoding='utf-8-sig', newline='') as handle:
            reader = csv.reader(handle)
            header = next(reader, None)
            if header is None or any(c not in header for c in required):
                raise GroundTruthError(f'{path}: expected columns {required}, got {header}')
            names = [*required, *(c for c in optional if c in header)]
            twice = [c for c in names if header.count(c) > 1]
            if twice:
                raise GroundTruthError(f'{path}: the header names column(s) {twice} more than '
                                       'once')
            index = [header.index(c) for c in names]
            columns = {c: [] for c in names}
            targets = list(zip(index, columns.values()))
            last_required = max(index[:len(required)])
            for row in reader:
                if not row:
                    continue
                if len(row) <= last_required:
                    raise GroundTruthError(f'{path}: line {reader.line_num} has {len(row)} '
                                           f'fields, the header {len(header)}')
                for i, column in targets:
                    column.append(row[i] if i < len(row) else '')
    except OSError as exc:
        raise GroundTruthError(f'{path}: cannot read: {exc.strerror or exc}') from exc
    except UnicodeDecodeError as exc:
        raise GroundTruthError(f'{path}: not UTF-8 text: {exc}') from exc
    except csv.Error as exc:
        raise GroundTruthError(f'{path}: cannot parse as CSV: {exc}') from exc
    return columns


def _numbers(path: Path, column: str, values: list[str], dtype) -> np.ndarray:
    try:
        return np.array(values, dtype=dtype)
    except (ValueError, OverflowError) as exc:
        raise GroundTruthError(f'{path}: bad {column}: {exc}') from exc


def load_ground_truth(directory: str | os.PathLike) -> GroundTruth:
    """Read a ground-truth directory (see module docstring); GroundTruthError if malformed."""
    directory = Path(directory)
    places = directory / 'places.csv'
    cols = _read_columns(places, ['stamp_ns', 'label'], ('environment',))
    stamps = _numbers(places, 'stamp', cols['stamp_ns'], np.int64)
    order = np.argsort(stamps, kind='stable')
    label_col = cols['label']
    env_col = cols.get('environment', label_col)
    labels = tuple(label_col[i] for i in order)
    envs = tuple(env_col[i] or label_col[i] for i in order)
    pose_stamps = poses = None
    if (directory / 'poses.csv').is_file():
        path = directory / 'poses.csv'
        pcols = _read_columns(path, ['stamp_ns', 'x', 'y', 'theta'])
        pose_stamps = _numbers(path, 'stamp', pcols.pop('stamp_ns'), np.int64)
        poses = np.stack([_numbers(path, c, pcols.pop(c), np.float64)
                          for c in ('x', 'y', 'theta')], axis=1).reshape(-1, 3)
    floor = None
    if (directory / 'floor_plan.yaml').is_file():
        floor = _load_floor_plan(directory / 'floor_plan.yaml')
    return GroundTruth(stamps[order], labels, envs, pose_stamps, poses, floor)


def _load_floor_plan(path: Path) -> FloorPlanTruth:
    import cv2

    try:
        root = load_config_file(path)
        origin = root.get_float_list('origin', length=3)
        start = root.get_float_list('start_pose', length=3)
        classes = tuple(root.get_str_list('classes', allow_empty=False))
        image_path = path.with_name(root.get_str('image'))
        resolution = root.get_float('resolution', min=0.0, min_inclusive=False)
        frame = root.get_str('frame_id', 'world')
    except ConfigError as exc:
        raise GroundTruthError(str(exc)) from exc
    image = cv2.imread(str(image_path), cv2.IMREAD_UNCHANGED)
    if image is None or image.ndim != 2 or image.dtype != np.uint8:
        raise GroundTruthError(f'{image_path}: expected an 8-bit single-channel PNG')
    labels = np.flipud(image).astype(np.int16) - 1
    if labels.max() >= len(classes):
        raise GroundTruthError(f'{image_path}: label value {labels.max() + 1} but only '
                               f'{len(classes)} classes in {path}')
    geometry = GridGeometry(resolution, origin[0], origin[1], labels.shape[1], labels.shape[0],
                            frame)
    return FloorPlanTruth(geometry, labels, classes, Pose2D(*start))
