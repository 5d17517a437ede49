"""Planner benchmark (issue: time-of-day semantic planner).

Grid: a 1000×1000 semantic map at 0.05 m/cell (50 m × 50 m) of random rooms — 40×40-cell blocks
with random place labels — and random rectangular obstacles (about a fifth of the cells),
costed by a profile whose label factors are drawn at random in [1, 10], with the shipped
inflation (robot radius 0.25 m, penalty band to 0.75 m). A* runs corner to corner, the worst
case: with factors averaging about 5, the heuristic (scaled by the smallest factor) cannot
prune much and most free cells are expanded.

Figures:
* A* on the cost grid, with corner cutting allowed so the graph is exactly
  ``skimage.graph.route_through_array(..., fully_connected=True, geometric=True)``; the
  baseline runs on the same grid in the same process, interleaved with A* (wall and CPU
  time), and the costs must agree; the same on a raw random factor grid without the map
  pipeline;
* A* without corner cutting (the planner's default);
* "nearest office" (offices everywhere, the usual case) and "nearest kitchen" (kitchens only
  in the far quarter: a search over most of the grid), each against skimage's MCP_Geometric
  stopping at the first end reached, with the same cost check;
* first call in a fresh process (numba compiles, or loads its cache);
* building the cost grid from the map, and a whole ``SemanticPlanner.plan`` with smoothing.

Run: ``.venv/bin/python bench/planner.py`` (``make bench`` installs scikit-image first).
"""

from __future__ import annotations

import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).parent))
from benchlib import Bench, interleaved, time_call

from semantic_nav.planning.astar import astar_search, nearest_search
from semantic_nav.planning.config import CostConfig, CostProfile, load_cost_config
from semantic_nav.planning.costmap import MapLayers, cost_grid
from semantic_nav.planning.planner import SemanticPlanner
from semantic_nav.planning.schedule import Schedule
from semantic_nav.semantic_map import GridGeometry, MapLabels, SemanticMap
from semantic_perception.common.labels import load_label_set

SIZE = 1000
BLOCK = 40
START = (5, 5)
GOAL = (994, 994)


def random_map(seed: int = 0) -> tuple[SemanticMap, CostProfile]:
    rng = np.random.default_rng(seed)
    labels = MapLabels.from_label_set(load_label_set(domain='office'))
    names = labels.names
    blocks = SIZE // BLOCK
    common = [names.index(n) for n in names if n != 'kitchen']
    room = rng.choice(common, size=(blocks, blocks))
    far = np.add.outer(np.arange(blocks), np.arange(blocks)) >= int(1.5 * blocks)
    room[far & (rng.random((blocks, blocks)) < 0.3)] = names.index('kitchen')
    cell_label = room.repeat(BLOCK, 0).repeat(BLOCK, 1)
    occupied = np.zeros((SIZE, SIZE), bool)
    for _ in range(330):
        r, c = rng.integers(0, SIZE, 2)
        h, w = rng.integers(4, 60, 2)
        occupied[r:r + h, c:c + w] = True
    occupied[:30, :30] = occupied[-30:, -30:] = False
    layers = np.zeros((len(names), SIZE, SIZE), np.float32)
    for k in range(len(names)):
        layers[k][cell_label == k] = 4.0
    smap = SemanticMap(GridGeometry(0.05, 0.0, 0.0, SIZE, SIZE), labels,
                       np.where(occupied, 3.5, -2.0).astype(np.float32),
                       np.ones((SIZE, SIZE), bool), layers)
    profile = CostProfile('random', {n: float(rng.uniform(1.0, 10.0)) for n in names},
                          unlabelled=1.0)
    return smap, profile


def fresh_process_first_plan(cache_dir: str) -> float:
    """Seconds for import + first plan in a new interpreter with NUMBA_CACHE_DIR=cache_dir."""
    code = ('import time; t = time.perf_counter()\n'
            'from semantic_nav.planning.examples import office_floor_map, START, GOAL\n'
            'from semantic_nav.planning.config import load_cost_config\n'
            'from semantic_nav.planning.planner import SemanticPlanner\n'
            'SemanticPlanner(office_floor_map(), load_cost_config()).plan(START, GOAL)\n'
            'SemanticPlanner(office_floor_map(), load_cost_config()).plan(START, "kitchen")\n'
            'print(time.perf_counter() - t)\n')
    env = dict(os.environ, NUMBA_CACHE_DIR=cache_dir)
    out = subprocess.run([sys.executable, '-c', code], env=env, capture_output=True,
                         text=True, check=True)
    return float(out.stdout.split()[-1])


def raw_grid(seed: int = 1) -> np.ndarray:
    """Factors straight from random 40-cell blocks in {1, 1.5, 3, 6, 10}, with random
    rectangles of inf (25 % of the cells), no inflation: the grid without the map pipeline."""
    rng = np.random.default_rng(seed)
    blocks = SIZE // BLOCK
    factors = np.array([1.0, 1.5, 3.0, 6.0, 10.0])[rng.integers(0, 5, (blocks, blocks))]
    factors = factors.repeat(BLOCK, 0).repeat(BLOCK, 1)
    for _ in range(300):
        r, c = rng.integers(0, SIZE, 2)
        h, w = rng.integers(5, 60, 2)
        factors[r:r + h, c:c + w] = np.inf
    factors[:20, :20] = factors[-20:, -20:] = 1.0
    return factors


def compare_with_skimage(bench: Bench, factors: np.ndarray, grid: str, repeat: int,
                         note: str) -> None:
    """A* vs route_through_array on one grid: time (wall and CPU), ratio, cost agreement."""
    from skimage.graph import route_through_array

    def ours():
        return astar_search(factors, START, GOAL, allow_corner_cutting=True)

    def skimage():
        return route_through_array(factors, START, GOAL, fully_connected=True, geometric=True)

    res = ours()
    _, sk_cost = skimage()
    t = interleaved({'ours': ours, 'skimage': skimage}, repeat)
    free = int(np.isfinite(factors).sum())
    bench.add(f'A* {grid}, corner to corner', t['ours'][0] * 1e3, 'ms', target='<= 100',
              note=f'wall; {res.expanded} of {free} free cells expanded; {note}')
    bench.add(f'A* {grid}, CPU time', t['ours'][1] * 1e3, 'ms')
    bench.add(f'skimage route_through_array {grid}', t['skimage'][0] * 1e3, 'ms',
              note='baseline, same grid and graph, wall')
    bench.add(f'speed-up over route_through_array {grid} (wall)', t['skimage'][0] / t['ours'][0],
              'x', target='>= 5')
    bench.add(f'speed-up over route_through_array {grid} (CPU time)',
              t['skimage'][1] / t['ours'][1], 'x', target='>= 5',
              note='robust to other processes on a shared machine')
    bench.add(f'cost vs route_through_array {grid} (relative difference)',
              abs(res.cost - float(sk_cost)) / float(sk_cost), '', target='<= 1e-9',
              note=f'{res.cost:.6f} vs {float(sk_cost):.6f}')


def main() -> int:
    bench = Bench('planner', __doc__.splitlines()[0])
    repeat = 3 if bench.quick else 9
    note = f'load avg {os.getloadavg()[0]:.1f} on {os.cpu_count()} CPUs at start'
    try:
        import skimage.graph  # noqa: F401
        have_skimage = True
    except ImportError:
        print('scikit-image is not installed (pip install -r requirements-bench.txt); '
              'skipping the baselines', file=sys.stderr)
        have_skimage = False

    with tempfile.TemporaryDirectory() as cache:
        compile_s = fresh_process_first_plan(cache)
        # the median of three processes: one start-up on a shared machine is mostly its noise
        cached = sorted(fresh_process_first_plan(cache) for _ in range(3))
    bench.add('first plans, fresh process, no numba cache (import + compile)', compile_s, 's',
              note='once per installation: numba caches the machine code')
    bench.add('first plans, fresh process, numba cache present (import + load)', cached[1], 's',
              target='<= 1', note=f'median of 3 processes ({cached[0]:.3f}-{cached[2]:.3f} s); '
              'make setup fills the cache (python -m semantic_nav.warmup)')

    smap, profile = random_map()
    inflation = load_cost_config().inflation
    t_layers = time_call(lambda: MapLayers.from_map(smap), repeat=3)
    layers = MapLayers.from_map(smap)
    t_grid = time_call(lambda: cost_grid(layers, profile, inflation), repeat=5)
    factors = np.array(cost_grid(layers, profile, inflation).factors)
    bench.add('map layers 1000x1000 (label map, obstacle distance)', t_layers * 1e3, 'ms',
              note='once per map')
    bench.add('cost grid 1000x1000 from the layers', t_grid * 1e3, 'ms',
              note='once per map and profile')

    t_default = time_call(lambda: astar_search(factors, START, GOAL), repeat=repeat)
    bench.add('A* semantic map 1000x1000, no corner cutting (the default)', t_default * 1e3,
              'ms', target='<= 100')
    if have_skimage:
        compare_with_skimage(bench, factors, 'semantic map 1000x1000', repeat, note)
        compare_with_skimage(bench, raw_grid(), 'raw factor grid 1000x1000', repeat,
                             'no inflation')
    else:
        t = time_call(lambda: astar_search(factors, START, GOAL, allow_corner_cutting=True),
                      repeat=repeat)
        bench.add('A* semantic map 1000x1000, corner to corner', t * 1e3, 'ms',
                  target='<= 100')

    for label in ('office', 'kitchen'):
        k = smap.labels.index(label)
        targets = (layers.labels == k) & np.isfinite(factors)
        res = nearest_search(factors, START, targets, allow_corner_cutting=True)

        def ours(targets=targets):
            return nearest_search(factors, START, targets, allow_corner_cutting=True)

        fns = {'ours': ours}
        if have_skimage:
            from skimage.graph import MCP_Geometric

            ends = [tuple(c) for c in np.argwhere(targets)]

            def mcp_nearest(ends=ends):
                mcp = MCP_Geometric(factors, fully_connected=True)
                costs, _ = mcp.find_costs([START], ends, find_all_ends=False)
                reached = [e for e in ends if np.isfinite(costs[e])]
                best = min(reached, key=lambda e: costs[e])
                return mcp.traceback(best), costs[best]

            fns['mcp'] = mcp_nearest
        t = interleaved(fns, max(3, repeat // 3))
        bench.add(f'nearest {label} 1000x1000 (one multi-source search)', t['ours'][0] * 1e3,
                  'ms', target='<= 150',
                  note=f'wall; reached {tuple(int(v) for v in res.path[-1])}, {res.expanded} '
                       'cells expanded')
        if have_skimage:
            mcp_cost = float(mcp_nearest()[1])
            bench.add(f'skimage MCP_Geometric nearest {label} (stops at first end)',
                      t['mcp'][0] * 1e3, 'ms', note='baseline, wall')
            bench.add(f'nearest {label} cost vs MCP_Geometric (relative difference)',
                      abs(res.cost - mcp_cost) / mcp_cost, '', target='<= 1e-9')

    config = CostConfig('office', {'random': profile}, Schedule('UTC', 'random'), inflation)
    planner = SemanticPlanner(smap, config)
    start_xy = smap.geometry.cell_to_world(*START)
    goal_xy = smap.geometry.cell_to_world(*GOAL)
    planner.plan(start_xy, goal_xy)  # the cost grid, once
    t_plan = time_call(lambda: planner.plan(start_xy, goal_xy), repeat=max(3, repeat // 2))
    plan = planner.plan(start_xy, goal_xy)
    bench.add('SemanticPlanner.plan 1000x1000 (A* + smoothing + poses)', t_plan * 1e3, 'ms',
              note=f'{len(plan.vertices)} vertices, {len(plan.points)} poses')
    bench.add('load average at the end', os.getloadavg()[0], '', note='shared machine')
    return bench.report()


if __name__ == '__main__':
    start = time.perf_counter()
    code = main()
    print(f'({time.perf_counter() - start:.0f} s)')
    sys.exit(code)
