"""Rooms: room segmentation on the Bormann et al. (ICRA 2016) benchmark maps and on floors of
our own; runtime per map.

```
.venv/bin/python bench/rooms.py --data ../shared/data/room-segmentation   # [--quick]
.venv/bin/python bench/rooms.py            # no data: generated floors only (says so)
.venv/bin/python bench/rooms.py --segmentation-only ...   # without the room-label replays
```

The data directory holds ``NAME.png`` (plain), ``NAME_furnitures.png`` and
``NAME_gt_segmentation.png`` per map (ipa_room_segmentation test maps; its SOURCE.md gives the
encodings). It is read, never copied: its licence is non-commercial. Metric (as the ipa
evaluation): free = grey >= 250, resolution 0.05 m; ground-truth rooms are the 8-connected
areas of grey > 250 in the ground truth larger than 100 px; segments (same id) larger than
100 px; recall of a room = best overlap with one segment / room area, precision of a segment
= best overlap with one room / segment area; per map the means over rooms and segments, then
the mean over maps. ``$SEMANTIC_NAV_ROOM_DATA`` stands in for ``--data`` (``make bench``).
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

import cv2
import numpy as np

sys.path.insert(0, str(Path(__file__).parent))
from benchlib import Bench, time_call

from semantic_nav.rooms import RoomConfig, segment_rooms
from semantic_nav.rooms.floors import random_floor

RESOLUTION = 0.05
"""[m/px] of every benchmark map (the ipa evaluation's ``map_resolution``)."""
MIN_AREA_PX = 100
"""Rooms and segments of this many pixels or fewer are ignored (ipa evaluation)."""

#: Published figures (mean recall %, mean precision %, runtime s) per method and map set,
#: from a secondary source (see the data's SOURCE.md): Bormann et al., ICRA 2016.
PUBLISHED = {
    'morphological': {'plain': (98.1, 88.5), 'furnished': (84.6, 90.5), 'runtime': 1.6},
    'distance transform': {'plain': (96.9, 88.4), 'furnished': (76.1, 88.4), 'runtime': 1.8},
    'Voronoi': {'plain': (95.0, 94.8), 'furnished': (86.6, 94.5), 'runtime': 13.0},
    'feature-based': {'plain': (89.2, 90.4), 'furnished': (85.1, 87.1), 'runtime': 269.0},
}
TARGETS = {'plain': (96.0, 95.0), 'furnished': (88.0, 94.0)}
MAX_RUNTIME_S = 1.0


def read_grey(path: Path) -> np.ndarray:
    """(H, W) uint8 grey of a PNG in any of L, LA, RGB, RGBA (alpha ignored)."""
    img = cv2.imread(str(path), cv2.IMREAD_GRAYSCALE)
    if img is None:
        raise SystemExit(f'cannot read {path}')
    return img


def gt_rooms(gt_grey: np.ndarray) -> np.ndarray:
    """(H, W) int32 ground-truth room ids (0 = none): grey > 250, 8-connected, > 100 px."""
    n, lab, stats, _ = cv2.connectedComponentsWithStats((gt_grey > 250).astype(np.uint8),
                                                        connectivity=8, ltype=cv2.CV_32S)
    keep = stats[:, cv2.CC_STAT_AREA] > MIN_AREA_PX
    keep[0] = False
    ids = np.zeros(n, np.int32)
    ids[keep] = np.arange(1, int(keep.sum()) + 1)
    return ids[lab]


def recall_precision(gt: np.ndarray, seg: np.ndarray) -> tuple[float, float, int, int]:
    """Mean per-room recall and mean per-segment precision [%], rooms, segments counted."""
    seg = seg.astype(np.int64)
    seg_area = np.bincount(seg.ravel())
    small = np.flatnonzero(seg_area <= MIN_AREA_PX)
    seg = np.where(np.isin(seg, small), 0, seg)
    n_gt, n_seg = int(gt.max()) + 1, int(seg.max()) + 1
    joint = np.bincount(gt.ravel().astype(np.int64) * n_seg + seg.ravel(),
                        minlength=n_gt * n_seg).reshape(n_gt, n_seg)
    inter = joint[1:, 1:]
    g_area = joint[1:, :].sum(axis=1)
    s_area = joint[:, 1:].sum(axis=0)
    rooms = g_area > 0
    segs = s_area > 0
    recall = inter.max(axis=1)[rooms] / g_area[rooms] if inter.size else np.zeros(rooms.sum())
    precision = inter.max(axis=0)[segs] / s_area[segs] if inter.size else np.zeros(segs.sum())
    r = 100.0 * float(recall.mean()) if len(recall) else 0.0
    p = 100.0 * float(precision.mean()) if len(precision) else 0.0
    return r, p, int(rooms.sum()), int(segs.sum())


def map_names(data: Path) -> list[str]:
    return sorted(p.name[:-len('_gt_segmentation.png')]
                  for p in data.glob('*_gt_segmentation.png'))


def benchmark_maps(bench: Bench, data: Path, config: RoomConfig) -> None:
    """Recall/precision/runtime on the data's maps, plain and furnished; prints the table
    next to the published figures."""
    names = map_names(data)
    if not names:
        print(f'no *_gt_segmentation.png in {data}: benchmark maps skipped')
        return
    repeat = 1 if bench.quick else 3
    rows = []
    results = {'plain': [], 'furnished': []}
    times = []
    for name in names:
        gt = gt_rooms(read_grey(data / f'{name}_gt_segmentation.png'))
        for kind, suffix in (('plain', ''), ('furnished', '_furnitures')):
            path = data / f'{name}{suffix}.png'
            if not path.exists():
                continue
            free = read_grey(path) >= 250
            seg = segment_rooms(free, RESOLUTION, config)
            seconds = time_call(lambda free=free: segment_rooms(free, RESOLUTION, config),
                                repeat=repeat, warmup=0)
            r, p, n_gt, n_seg = recall_precision(gt, seg.labels)
            results[kind].append((r, p))
            times.append(seconds)
            rows.append((name, kind, n_gt, n_seg, r, p, seconds))
    print(f'\nroom segmentation on {len(names)} maps of {data}')
    print(f'{"map":<22}{"set":<11}{"rooms":>6}{"segs":>6}{"recall%":>9}{"prec%":>8}{"s":>7}')
    for name, kind, n_gt, n_seg, r, p, s in rows:
        print(f'{name:<22}{kind:<11}{n_gt:>6}{n_seg:>6}{r:>9.1f}{p:>8.1f}{s:>7.3f}')
    print_published_table(results, times, len(names))
    for kind in ('plain', 'furnished'):
        if not results[kind]:
            continue
        r, p = np.mean(results[kind], axis=0)
        tr, tp = TARGETS[kind]
        bench.add(f'{kind} maps: mean recall', r, '%', f'>= {tr}', f'{len(results[kind])} maps')
        bench.add(f'{kind} maps: mean precision', p, '%', f'>= {tp}',
                  f'{len(results[kind])} maps')
    bench.add('runtime per benchmark map (max)', float(np.max(times)), 's',
              f'<= {MAX_RUNTIME_S}', f'median {np.median(times):.3f} s')


def _rp(pair) -> str:
    return f'{pair[0]:.1f} / {pair[1]:.1f}'


def print_published_table(results: dict, times: list[float], n_maps: int) -> None:
    """Our mean recall / precision per map set beside the published figures."""
    print(f'\n{"method":<32}{"plain R / P %":>15}{"furnished R / P %":>19}{"runtime s":>11}')
    for method, fig in PUBLISHED.items():
        print(f'{method + " (published)":<32}{_rp(fig["plain"]):>15}'
              f'{_rp(fig["furnished"]):>19}{fig["runtime"]:>11.1f}')
    ours = {k: np.mean(v, axis=0) if v else (float('nan'),) * 2 for k, v in results.items()}
    print(f'{f"this ({n_maps} maps)":<32}{_rp(ours["plain"]):>15}{_rp(ours["furnished"]):>19}'
          f'{float(np.max(times)):>11.3f} (max)\n')


def benchmark_generated(bench: Bench, config: RoomConfig) -> None:
    """Recall/precision on generated floor plans of our own (semantic_nav.rooms.floors)."""
    seeds = range(4) if bench.quick else range(12)
    rs, ps, times = [], [], []
    for seed in seeds:
        floor = random_floor(seed)
        start = time.perf_counter()
        seg = segment_rooms(floor.free, floor.resolution, config)
        times.append(time.perf_counter() - start)
        r, p, _, _ = recall_precision(floor.rooms, seg.labels)
        rs.append(r)
        ps.append(p)
    print(f'generated floors (seeds {seeds.start}..{seeds.stop - 1}): recall '
          f'{np.mean(rs):.1f} %, precision {np.mean(ps):.1f} %, worst '
          f'{min(rs):.1f} / {min(ps):.1f} %')
    bench.add('generated floors: mean recall', float(np.mean(rs)), '%', '>= 96',
              f'{len(rs)} floors')
    bench.add('generated floors: mean precision', float(np.mean(ps)), '%', '>= 95',
              f'{len(ps)} floors')
    bench.add('runtime per generated floor (max)', float(np.max(times)), 's',
              f'<= {MAX_RUNTIME_S}')


def benchmark_huge(bench: Bench, config: RoomConfig) -> None:
    """One 4000 x 4000 (16 M cells) open map with scattered wall pieces: the coarse path."""
    rng = np.random.default_rng(0)
    free = np.ones((4000, 4000), bool)
    for _ in range(300):
        r, c = rng.integers(0, 3900, 2)
        free[r:r + rng.integers(1, 80), c:c + 3] = False
    start = time.perf_counter()
    seg = segment_rooms(free, RESOLUTION, config)
    seconds = time.perf_counter() - start
    print(f'huge open map (16 M cells): {len(seg.rooms)} room(s) in {seconds:.1f} s')
    bench.add('huge open map (16 M cells)', seconds, 's', '', f'{len(seg.rooms)} room(s)')


def add_label_accuracy(bench: Bench) -> None:
    """The room-label section (room-label accuracy and map-area accuracy on the room layer,
    demo and generated floors; issue 15 item 4): ``bench/rooms_labels.py``."""
    from rooms_labels import add_label_accuracy as room_labels

    room_labels(bench)


def main() -> int:
    pre = argparse.ArgumentParser(add_help=False)
    pre.add_argument('--data', default=os.environ.get('SEMANTIC_NAV_ROOM_DATA'),
                     help='directory of the room-segmentation benchmark maps')
    pre.add_argument('--segmentation-only', action='store_true',
                     help='skip the room-label section (bench/rooms_labels.py: replays)')
    args, rest = pre.parse_known_args()
    sys.argv = [sys.argv[0], *rest]
    bench = Bench('rooms', __doc__.splitlines()[0])
    config = RoomConfig()
    start = time.perf_counter()
    segment_rooms(random_floor(0).free, RESOLUTION, config)   # load the compiled kernels
    print(f'first call (loads or compiles the numba kernels): {time.perf_counter() - start:.2f} s')
    benchmark_generated(bench, config)
    if not bench.quick:
        benchmark_huge(bench, config)
    if args.data:
        benchmark_maps(bench, Path(args.data), config)
    else:
        print('no --data directory: the Bormann et al. benchmark maps are skipped')
    if args.segmentation_only:
        print('--segmentation-only: the room-label section is skipped')
    else:
        add_label_accuracy(bench)
    return bench.report()


if __name__ == '__main__':
    sys.exit(main())
