"""What a mapping session saves next to the map, and the label-map picture.

``save_mapping(mapper, DIR/NAME)`` writes one map set, atomically as a whole (readers see the
complete old set or the complete new one; :func:`semantic_nav.map_files.saving_map_set`):

=========================  ==================================================================
``NAME.yaml``/``.pgm``     map_server occupancy map (Nav2 loads it unchanged)
``NAME.semantic.yaml/.npz`` the semantic layers (:mod:`semantic_nav.map_files`)
``NAME.labels.png``        label map render, top row = far side of the map (as map viewers
                           show it), with a legend of the classes and their labelled area
``NAME.graph.g2o``         the keyframe pose graph (optimised vertices, all factors)
``NAME.trajectory.tum``    the optimised pose at every processed scan, TUM format
                           (``stamp[s] x y z qx qy qz qw``, readable by ``evo``)
=========================  ==================================================================

From the second save of ``DIR/NAME`` on, these names are symlinks into the generation
directory ``DIR/NAME.map/`` (see :mod:`semantic_nav.map_files`).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from semantic_nav.geometry import quaternion_from_yaw
from semantic_nav.map_files import map_base, saved_map_paths, saving_map_set
from semantic_nav.semantic_map import SemanticMap


@dataclass(frozen=True)
class SavedMapping:
    header: Path
    arrays: Path
    occupancy_yaml: Path
    occupancy_image: Path
    labels_png: Path
    graph: Path
    trajectory: Path


def label_legend_image(smap: SemanticMap, scale: int = 1, title: str = '') -> np.ndarray:
    """(H', W', 3) uint8 RGB: the label map (flipped so +y is up) with a legend panel on the
    right: one swatch per class with its labelled area, plus unknown/occupied/unseen."""
    import cv2

    image = np.flipud(smap.label_image())
    if scale > 1:
        image = np.repeat(np.repeat(image, scale, axis=0), scale, axis=1)
    labels = smap.label_map()
    cell_area = smap.geometry.resolution ** 2
    rows = [(tuple(int(v) for v in smap.labels.colours[k]),
             f'{smap.labels.display_names[k]}  {np.count_nonzero(labels == k) * cell_area:.0f} m2')
            for k in range(len(smap.labels))]
    rows += [(tuple(smap.labels.unknown_colour), 'free, no label'), ((0, 0, 0), 'occupied'),
             ((255, 255, 255), 'not observed')]
    line = 20
    panel_w = 230
    header = line if title else 0
    height = max(image.shape[0], header + line * len(rows) + 10)
    out = np.full((height, image.shape[1] + panel_w, 3), 255, np.uint8)
    out[:image.shape[0], :image.shape[1]] = image
    x0 = image.shape[1] + 10
    canvas = np.ascontiguousarray(out[:, :, ::-1])  # OpenCV draws in BGR
    if title:
        cv2.putText(canvas, title[:32], (x0, 15), cv2.FONT_HERSHEY_SIMPLEX, 0.45, (0, 0, 0),
                    1, cv2.LINE_AA)
    for i, (colour, text) in enumerate(rows):
        y = header + 5 + i * line
        cv2.rectangle(canvas, (x0, y), (x0 + 14, y + 14), colour[::-1], thickness=-1)
        cv2.rectangle(canvas, (x0, y), (x0 + 14, y + 14), (0, 0, 0), thickness=1)
        cv2.putText(canvas, text[:30], (x0 + 20, y + 12), cv2.FONT_HERSHEY_SIMPLEX, 0.42,
                    (0, 0, 0), 1, cv2.LINE_AA)
    return np.ascontiguousarray(canvas[:, :, ::-1])


def encode_png(rgb: np.ndarray) -> bytes:
    import cv2

    ok, data = cv2.imencode('.png', np.ascontiguousarray(rgb[:, :, ::-1]))
    if not ok:
        raise RuntimeError('PNG encoding failed')
    return data.tobytes()


def format_tum(stamps_ns: np.ndarray, poses: np.ndarray) -> str:
    lines = []
    for t, (x, y, th) in zip(stamps_ns, poses):
        qx, qy, qz, qw = quaternion_from_yaw(float(th))
        lines.append(f'{int(t) // 1_000_000_000}.{int(t) % 1_000_000_000:09d} {x:.6f} {y:.6f} '
                     f'0.0 {qx:.9f} {qy:.9f} {qz:.9f} {qw:.9f}')
    return '\n'.join(lines) + ('\n' if lines else '')


def save_mapping(mapper, base: str | Path, *, flat_first: bool = True) -> SavedMapping:
    """Save everything of a :class:`~semantic_nav.mapping.mapper.SemanticMapper` session.

    ``flat_first=True`` (the CLIs and the replay, whose output directory is published whole):
    a first save writes plain files; the node passes False so that even its first save is
    atomic as a set (:func:`semantic_nav.map_files.saving_map_set`)."""
    base = map_base(base)
    name = base.name
    smap = mapper.snapshot()
    with saving_map_set(smap, base, flat_first=flat_first) as target:
        target.write_bytes(f'{name}.labels.png', encode_png(label_legend_image(smap, title=name)))
        mapper.graph.write_g2o(target.path(f'{name}.graph.g2o'))
        target.write_text(f'{name}.trajectory.tum', format_tum(*mapper.scan_trajectory()))
    saved = saved_map_paths(base)
    return SavedMapping(saved.header, saved.arrays, saved.occupancy_yaml,
                        saved.occupancy_image, base.with_name(f'{name}.labels.png'),
                        base.with_name(f'{name}.graph.g2o'),
                        base.with_name(f'{name}.trajectory.tum'))
