"""Map sets for the atomic-save tests: a few distinct, moderately large mapping sessions, and
what a child process runs to save them in a loop until it is killed."""

from __future__ import annotations

import numpy as np

from semantic_nav.semantic_map import GridGeometry, MapLabels, SemanticMap

#: Distinct contents the saves rotate through: the old and the new set of any save differ, and
#: a set older than the old one would be seen too.
VERSIONS = 3
SHAPE = (500, 800)   # (H, W) cells: about 11 MB of arrays per save, with six classes
CLASSES = ('office', 'corridor', 'kitchen', 'lab', 'meeting', 'storage')
LABELS = MapLabels(CLASSES, CLASSES,
                   np.array([[255, 127, 0], [178, 223, 138], [51, 160, 44], [0, 0, 255],
                             [200, 0, 200], [90, 90, 0]], np.uint8),
                   np.full(len(CLASSES), 1.0 / len(CLASSES)))


def version_map(version: int, shape: tuple[int, int] = SHAPE) -> SemanticMap:
    """Map ``version % VERSIONS``: random log-odds, origin and stamp from the version."""
    v = version % VERSIONS
    rng = np.random.default_rng(1000 + v)
    h, w = shape
    occupancy = rng.standard_normal(shape, dtype=np.float32) * 2
    known = rng.random(shape, dtype=np.float32) < 0.8
    layers = rng.standard_normal((len(CLASSES), h, w), dtype=np.float32)
    geometry = GridGeometry(0.05, -10.0 - v, -5.0 + v, width=w, height=h)
    return SemanticMap(geometry, LABELS, occupancy, known, layers, stamp_ns=1 + v,
                       metadata={'version': v})


class FakeGraph:
    def __init__(self, version: int):
        self.version = version % VERSIONS

    def write_g2o(self, path) -> None:
        from semantic_perception.common.atomic import atomic_write_text

        atomic_write_text(path, ''.join(f'VERTEX_SE2 {i} {i * 0.1 + self.version} 0.0 0.0\n'
                                        for i in range(2000)))


class FakeMapper:
    """What :func:`semantic_nav.mapping.outputs.save_mapping` uses of a SemanticMapper."""

    def __init__(self, version: int, shape: tuple[int, int] = SHAPE):
        self.version = version % VERSIONS
        self._map = version_map(version, shape)
        self.graph = FakeGraph(version)

    def snapshot(self) -> SemanticMap:
        return self._map

    def scan_trajectory(self) -> tuple[np.ndarray, np.ndarray]:
        n = 5000
        stamps = np.arange(n, dtype=np.int64) * 100_000_000 + self.version
        poses = np.stack([np.linspace(0, 10, n) + self.version, np.zeros(n), np.zeros(n)], 1)
        return stamps, poses


def save_forever(base: str, first_version: int, progress, flat_first: bool = True) -> None:
    """Save versions ``first_version``, ``+1``, ... of the set at ``base`` until killed;
    ``progress`` (3 shared ints): ready, saves started, saves completed; ``flat_first`` as in
    :func:`semantic_nav.mapping.outputs.save_mapping`."""
    import multiprocessing

    from semantic_nav.mapping.outputs import save_mapping

    # this process forks nothing: numba's threading start-up then takes no process lock (a
    # semaphore that every killed process would leak)
    multiprocessing.set_start_method('spawn', force=True)
    mappers = {0: FakeMapper(first_version)}
    progress[0] = 1
    k = 0
    while True:
        if k % VERSIONS not in mappers:
            mappers[k % VERSIONS] = FakeMapper(first_version + k)
        progress[1] = k + 1
        save_mapping(mappers[k % VERSIONS], base, flat_first=flat_first)
        progress[2] = k + 1
        k += 1
