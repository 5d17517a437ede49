"""Named regions: the connected areas of one place label in a semantic map.

A region is an 8-connected component of the cells that :meth:`SemanticMap.label_map` gives the
same class, leaving out occupied cells (walls split rooms even where their labels touch). Ids
are 1-based and follow the class order of the map, then raster order (row 0 first) of each
component's first cell, so the same map always gives the same ids; names are ``<class>_<n>``
(``office_1``, ``office_2``, ...). A region's *anchor* is the cell farthest inside it (largest
distance to the region's border): unlike the centroid of an L-shaped room it always lies in the
region, which makes it a good goal for "go to office_2".
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy import ndimage

from semantic_nav.semantic_map import OCCUPANCY_OCCUPIED, UNKNOWN, SemanticMap

_EIGHT = np.ones((3, 3), bool)


@dataclass(frozen=True)
class Region:
    """One connected area of a place label."""

    id: int
    name: str
    label: str
    cells: int
    area: float
    """[m²]"""
    centroid: tuple[float, float]
    """Mean position (x, y) [m] of the cells in the map frame; may lie outside the region."""
    anchor: tuple[float, float]
    """(x, y) [m] of the cell deepest inside the region."""
    anchor_cell: tuple[int, int]
    """(row, col) of the anchor."""
    bbox: tuple[float, float, float, float]
    """(x_min, y_min, x_max, y_max) [m] of the cells' outer edges."""


def region_labels(smap: SemanticMap, min_cells: int = 1) -> tuple[np.ndarray, list[Region]]:
    """((H, W) int32 region id per cell, 0 = none; the regions) of a map.

    Components smaller than ``min_cells`` are dropped (specks of a noisy label map).
    """
    g = smap.geometry
    labels = smap.label_map()
    labels = np.where(smap.occupancy_state() == OCCUPANCY_OCCUPIED, UNKNOWN, labels)
    ids = np.zeros(g.shape, np.int32)
    regions: list[Region] = []
    for k, name in enumerate(smap.labels.names):
        components, count = ndimage.label(labels == k, structure=_EIGHT)
        if not count:
            continue
        slices = ndimage.find_objects(components)
        n_in_class = 0
        for index, box in enumerate(slices, start=1):
            local = components[box] == index
            cells = int(local.sum())
            if cells < min_cells:
                continue
            n_in_class += 1
            region_id = len(regions) + 1
            ids[box][local] = region_id
            rows, cols = np.nonzero(local)
            rows, cols = rows + box[0].start, cols + box[1].start
            depth = ndimage.distance_transform_edt(np.pad(local, 1))[1:-1, 1:-1]
            deepest = np.unravel_index(np.argmax(np.where(local, depth, -1.0)), local.shape)
            a_row, a_col = int(deepest[0] + box[0].start), int(deepest[1] + box[1].start)
            ax, ay = g.cell_to_world(a_row, a_col)
            x0 = g.origin_x + box[1].start * g.resolution
            y0 = g.origin_y + box[0].start * g.resolution
            regions.append(Region(
                id=region_id, name=f'{name}_{n_in_class}', label=name, cells=cells,
                area=cells * g.resolution ** 2,
                centroid=(float(g.origin_x + (cols.mean() + 0.5) * g.resolution),
                          float(g.origin_y + (rows.mean() + 0.5) * g.resolution)),
                anchor=(float(ax), float(ay)), anchor_cell=(a_row, a_col),
                bbox=(float(x0), float(y0),
                      float(g.origin_x + box[1].stop * g.resolution),
                      float(g.origin_y + box[0].stop * g.resolution))))
    return ids, regions


def find_regions(smap: SemanticMap, min_cells: int = 1) -> list[Region]:
    """The named regions of a map (see module doc)."""
    return region_labels(smap, min_cells)[1]


def format_regions(regions: list[Region]) -> str:
    """A table of regions for people."""
    if not regions:
        return 'no labelled regions'
    lines = [f'{"id":>3}  {"name":<22} {"label":<16} {"area m²":>9}  {"centroid (x, y)":>18}'
             f'  {"anchor (x, y)":>18}']
    for r in regions:
        lines.append(f'{r.id:>3}  {r.name:<22} {r.label:<16} {r.area:9.2f}  '
                     f'{r.centroid[0]:8.2f}, {r.centroid[1]:8.2f}  '
                     f'{r.anchor[0]:8.2f}, {r.anchor[1]:8.2f}')
    return '\n'.join(lines)
