"""The mapper's warm-up (``semantic_nav.mapping.warm``, run by ``semantic_mapper`` on
configure): after it, another and longer drive -- a bigger world, another laser, drift with
noise, loop closures, re-renders, map snapshots and room segmentation -- loads no numba kernel
signature and imports no module that the warm-up did not load already, so nothing holds the
interpreter lock for the tens of milliseconds that loading takes while the node runs. Each
case runs in a fresh process (kernels loaded by earlier tests would hide a miss); without the
warm-up the same drive does load kernels, so the check can fail."""

from __future__ import annotations

import json
import subprocess
import sys

import pytest

pytestmark = pytest.mark.slow

DRIVE = '''
import json, sys
import numpy as np
from semantic_nav.geometry import Pose2D
from semantic_nav.mapping import synthetic as syn
from semantic_nav.mapping.config import load_mapping_config
from semantic_nav.mapping.mapper import SemanticMapper
from semantic_nav.mapping.warm import warm_mapper
from semantic_nav.warmup import kernel_signatures
from semantic_nav.rooms import load_room_config
from semantic_nav.rooms.labels import load_label_config
from semantic_nav.rooms.observations import mapper_observations
from semantic_nav.rooms.worker import RoomWorker
from semantic_perception.common.labels import load_label_set

config, labels = load_mapping_config(), load_label_set(domain='office')
rooms = (load_room_config(), load_label_config())
warmed = None
if sys.argv[1] == 'warm':
    w = warm_mapper(config, labels, rooms)
    warmed = {'scans': w.scans, 'closures': w.loop_closures, 'rooms': w.rooms is not None}
kernels, modules = kernel_signatures(), set(sys.modules)

world = syn.corridor_loop_world()                       # 20 x 12 m, not the warm-up's
truth = syn.loop_path(laps=1.3, step=0.12)
odometry = syn.drifting_odometry(truth, heading_bias=0.004, scale=1.01, noise=(0.003, 0.001),
                                 rng=np.random.default_rng(1))
rng = np.random.default_rng(2)
mapper = SemanticMapper(config, labels)
worker = RoomWorker(*rooms)
for i, (p, o) in enumerate(zip(truth, odometry)):
    t = (i + 1) * 100_000_000
    mapper.add_odometry(t, Pose2D(*o))
    mapper.add_scan(syn.simulate_scan(world, Pose2D(*p), t, beams=180, range_max=15.0,
                                      noise=0.01, rng=rng))
    mapper.add_posterior(syn.region_posterior(world, Pose2D(*p), labels.names, t))
    mapper.map_from_odom()
    mapper.robot_pose()
    if i % 20 == 19:
        smap = mapper.snapshot()
        mapper.keyframe_poses()
    if i % 150 == 149:
        worker.submit(smap, mapper_observations(mapper), mapper.map_version)
        assert worker.idle(60)
        assert worker.take() is not None
mapper.rerender_all()
worker.stop()
new_kernels = {k: sorted(v - kernels.get(k, frozenset()))
               for k, v in kernel_signatures().items() if v - kernels.get(k, frozenset())}
print(json.dumps({'warmed': warmed, 'closures': len(mapper.loop_closures),
                  'rerenders': mapper.stats.rerenders, 'new_kernels': new_kernels,
                  'new_modules': sorted(set(sys.modules) - modules)}))
'''


def _drive(mode: str) -> dict:
    run = subprocess.run([sys.executable, '-c', DRIVE, mode], capture_output=True, text=True,
                         timeout=600)
    assert run.returncode == 0, run.stderr[-3000:]
    return json.loads(run.stdout.strip().splitlines()[-1])


def test_after_the_warm_up_a_drive_loads_nothing_new():
    out = _drive('warm')
    assert out['warmed']['scans'] > 100 and out['warmed']['closures'] >= 1
    assert out['warmed']['rooms']
    # the drive did what the node does at run time ...
    assert out['closures'] >= 1 and out['rerenders'] >= 1
    # ... and found everything loaded
    assert out['new_kernels'] == {}, out['new_kernels']
    assert out['new_modules'] == [], out['new_modules']


def test_without_the_warm_up_the_same_drive_loads_kernels_and_modules():
    out = _drive('cold')
    assert out['warmed'] is None
    assert len(out['new_kernels']) >= 5
    # numba's typing and lowering modules, imported when the first kernel is loaded
    assert any(m.startswith('numba.core') for m in out['new_modules'])
