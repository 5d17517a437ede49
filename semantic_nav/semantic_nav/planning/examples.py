"""A small synthetic office floor for examples, tests and the paper's Fig. 7.

12 m × 8 m at 0.1 m/cell (frame ``map``, origin (0, 0)): a corridor runs around a block of
two offices; each office has a 0.9 m door to the west or east corridor and a 0.9 m door
(unlabelled) between them, all around the line y = 4.05 m. Part of the north corridor is a
kitchen. From
:data:`START` in the west corridor to :data:`GOAL` in the east corridor the shortest path
crosses both offices (10.3 m); the way round through the south corridor is about 16 m.

Every cell is observed: walls occupied, the rest free, and each free cell carries strong
evidence for its class, so ``label_map()`` is exactly the layout below.
"""

from __future__ import annotations

import numpy as np

from semantic_nav.semantic_map import GridGeometry, MapLabels, SemanticMap
from semantic_perception.common.labels import load_label_set

RESOLUTION = 0.1
WIDTH, HEIGHT = 120, 80
START = (0.85, 4.05)
"""(x, y) [m] in the west corridor, level with the doors (a cell centre)."""
GOAL = (11.15, 4.05)
"""(x, y) [m] in the east corridor, level with the doors (a cell centre)."""
_EVIDENCE = 4.0
_OCCUPIED_LOGODDS, _FREE_LOGODDS = 3.5, -2.0


def office_floor_layout() -> tuple[np.ndarray, dict[str, np.ndarray]]:
    """((H, W) bool walls, {class name: (H, W) bool cells}) of the floor, row 0 at y = 0."""
    walls = np.zeros((HEIGHT, WIDTH), bool)
    walls[[0, -1], :] = True
    walls[:, [0, -1]] = True
    # the office block: rows 16..64, cols 16..104, split at col 60
    walls[16, 16:105] = walls[64, 16:105] = True
    walls[16:65, 16] = walls[16:65, 104] = walls[16:65, 60] = True
    doors = slice(36, 45)  # y = 3.6 .. 4.5 m
    walls[doors, 16] = walls[doors, 104] = walls[doors, 60] = False
    office = np.zeros_like(walls)
    office[17:64, 17:104] = True
    office[:, 60] = False  # the wall and the door between the offices: the door is unlabelled
    kitchen = np.zeros_like(walls)
    kitchen[65:79, 45:75] = True
    corridor = ~walls & ~office & ~kitchen
    corridor[:, 60] &= ~np.isin(np.arange(HEIGHT), np.arange(36, 45))
    corridor[doors, 16] = corridor[doors, 104] = True  # the outer doors are corridor
    office[doors, 16] = office[doors, 104] = False
    return walls, {'office': office & ~walls, 'corridor': corridor & ~walls,
                   'kitchen': kitchen & ~walls}


def office_floor_map(labels: MapLabels | None = None) -> SemanticMap:
    """The example floor as a :class:`SemanticMap` with the office domain's classes (or
    ``labels``, which must contain office, corridor and kitchen)."""
    if labels is None:
        labels = MapLabels.from_label_set(load_label_set(domain='office'))
    walls, areas = office_floor_layout()
    geometry = GridGeometry(RESOLUTION, 0.0, 0.0, WIDTH, HEIGHT, 'map')
    occupancy = np.where(walls, _OCCUPIED_LOGODDS, _FREE_LOGODDS).astype(np.float32)
    known = np.ones(walls.shape, bool)
    layers = np.zeros((len(labels), HEIGHT, WIDTH), np.float32)
    for name, cells in areas.items():
        layers[labels.index(name)][cells] = _EVIDENCE
    return SemanticMap(geometry, labels, occupancy, known, layers,
                       metadata={'source': 'semantic_nav.planning.examples.office_floor_map'})
