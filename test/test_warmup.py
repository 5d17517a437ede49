"""No cold start: after ``python -m semantic_nav.warmup`` (run by ``make setup``) a fresh
process doing a demo's work -- another drive than the warm-up's, replayed with odometry and
with laser odometry, then planned on -- loads every numba kernel from the cache and compiles
none. Run against an empty private cache (NUMBA_CACHE_DIR), so it tests the warm-up alone,
not what earlier tests left in the shared cache."""

from __future__ import annotations

import json
import os
import subprocess
import sys

import pytest

pytestmark = pytest.mark.slow

WORK = '''
import json, sys, tempfile
from pathlib import Path
from semantic_nav.demo_world.world import generate, load_demo_world_config
from semantic_nav.planning.config import load_cost_config
from semantic_nav.planning.examples import START, office_floor_map
from semantic_nav.planning.planner import SemanticPlanner
from semantic_nav.replay.config import PlanRequest, load_replay_config
from semantic_nav.replay.pipeline import replay
from semantic_nav.warmup import compiled_here

with tempfile.TemporaryDirectory() as tmp:
    tmp = Path(tmp)
    world = generate(tmp / 'w', load_demo_world_config(duration=90.0, seed=11), progress=False)
    for odometry in ('auto', 'laser'):
        replay(world.bag, tmp / odometry, load_replay_config(
            odometry=odometry, plans=PlanRequest(goal='office')), progress=False)
planner = SemanticPlanner(office_floor_map(), load_cost_config())
planner.plan(START, 'office')
planner.plan(START, (11.15, 4.05), when=0)
print(json.dumps(compiled_here()))
'''


def test_a_fresh_process_after_the_warmup_compiles_nothing(tmp_path):
    env = dict(os.environ, NUMBA_CACHE_DIR=str(tmp_path / 'numba-cache'))
    warm = subprocess.run([sys.executable, '-m', 'semantic_nav.warmup'], env=env,
                          capture_output=True, text=True, timeout=900)
    assert warm.returncode == 0, warm.stderr[-3000:]
    assert 'kernels cached' in warm.stdout
    assert any((tmp_path / 'numba-cache').rglob('*.nbi')), 'the warm-up cached nothing'
    run = subprocess.run([sys.executable, '-c', WORK], env=env, capture_output=True,
                         text=True, timeout=900)
    assert run.returncode == 0, run.stderr[-3000:]
    compiled = json.loads(run.stdout.strip().splitlines()[-1])
    assert compiled == {}, f'compiled in a fresh process despite the warm-up: {compiled}'
