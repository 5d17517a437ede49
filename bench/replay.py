"""Replay: speed on the demo recording and peak memory on long recordings.

Figures:
- replay of the 10-minute demo bag with recorded posteriors (filter + mapper + planner +
  outputs) [s] and as a multiple of real time (issue 13 target: >= 40x on 2 cores; issue 7
  asked for 20x);
- peak resident memory of a replay of 10 and 60 minutes of simulated driving (the demo floor,
  laps repeated) [MB], each in a fresh process, and the growth per simulated hour against
  what the mapper stores per keyframe: memory must not grow linearly with time beyond the
  map and keyframes (the map stays the size of the floor; keyframes grow with distance);
  issue 13: the 60-minute peak no higher than before its faster matcher (461 MB).
"""

from __future__ import annotations

import json
import subprocess
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).parent))
from benchlib import Bench

_CHILD = '''
import json, sys, time
from semantic_nav.replay.config import load_replay_config
from semantic_nav.replay.pipeline import replay
start = time.perf_counter()
result = replay(sys.argv[1], sys.argv[2], load_replay_config(), progress=False)
wall = time.perf_counter() - start
peak_kb = next(int(line.split()[1]) for line in open('/proc/self/status')
               if line.startswith('VmHWM:'))
print(json.dumps({'wall_s': wall, 'duration_s': result.duration_s, 'peak_mb': peak_kb / 1024,
                  'keyframes': result.keyframes, 'store_mb': result.mapper.store.nbytes / 1e6,
                  'map_cells': int(result.mapper.snapshot().geometry.width
                                   * result.mapper.snapshot().geometry.height),
                  'map_acc': result.accuracy.total.map if result.accuracy else None,
                  'ml_acc': result.accuracy.total.ml if result.accuracy else None}))
'''


def _replay_in_child(bag: Path, out: Path) -> dict:
    proc = subprocess.run([sys.executable, '-c', _CHILD, str(bag), str(out)],
                          capture_output=True, text=True, check=True)
    return json.loads(proc.stdout.strip().splitlines()[-1])


def main() -> int:
    bench = Bench('replay', __doc__)
    from semantic_nav.demo_world.world import generate, load_demo_world_config

    long_minutes = 15 if bench.quick else 60
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        start = time.perf_counter()
        world = generate(tmp / 'w10', load_demo_world_config(duration=600.0), progress=False)
        bench.add('generate the 10-minute demo world', time.perf_counter() - start, 's')
        ten = _replay_in_child(world.bag, tmp / 'r10')
        bench.add('replay 10 min of demo data', ten['wall_s'], 's',
                  note='recorded posteriors, filter, mapper, planner, all outputs')
        bench.add('replay speed', ten['duration_s'] / ten['wall_s'], 'x real time', '>= 40')
        bench.add('peak RSS, replay of 10 min', ten['peak_mb'], 'MB',
                  note=f'{ten["keyframes"]} keyframes, store {ten["store_mb"]:.1f} MB')

        world = generate(tmp / 'wlong', load_demo_world_config(duration=60.0 * long_minutes),
                         progress=False)
        long = _replay_in_child(world.bag, tmp / 'rlong')
        bench.add(f'peak RSS, replay of {long_minutes} min', long['peak_mb'], 'MB',
                  '' if bench.quick else '<= 461',
                  note=f'{long["keyframes"]} keyframes, store {long["store_mb"]:.1f} MB, '
                  f'map {long["map_cells"] / 1e6:.2f} M cells (10 min: '
                  f'{ten["map_cells"] / 1e6:.2f} M)')
        extra_kf = max(long['keyframes'] - ten['keyframes'], 1)
        growth = long['peak_mb'] - ten['peak_mb']
        bench.add(f'RSS growth 10 -> {long_minutes} min per extra keyframe',
                  growth * 1e3 / extra_kf, 'kB',
                  note=f'{growth:.0f} MB over {extra_kf} keyframes; linear-in-time growth '
                  'would also scale with scans and frames')
        bench.add(f'replay speed, {long_minutes} min', long['duration_s'] / long['wall_s'],
                  'x real time', note='no target; laps over the same floor add loop closures '
                  'and re-renders of tiles holding every lap\'s events')
    return bench.report()


if __name__ == '__main__':
    sys.exit(main())
