"""The planner's warm-up (``semantic_nav.planning.warm``, run by ``semantic_planner`` on
configure): after it, what the node does with another map -- another size, resolution, origin
and layout, with unknown space and a room layer, received through the map and room messages
-- loads no numba kernel signature and imports no module that the warm-up did not load
already: masks, regions, plans to a pose, a label and a room, and a plan out of a lethal start
cell, under every profile. Each case runs in a fresh process (kernels loaded by earlier tests
would hide a miss); without the warm-up the same work does load kernels, so the check can
fail. Plus the node: the warm-up runs on configure, a failing one is a warning, ``warm_up:
false`` skips it."""

from __future__ import annotations

import json
import subprocess
import sys

import pytest

#: What the mapper sends, on another floor than the warm-up's: 171 x 133 cells at 0.05 m,
#: off-origin; kitchen (south-west) and office (north-west) behind a wall with doors, a
#: corridor and a conference room east, whose far corner was never observed; the doorways
#: carry no label; one room per area. Built in its own process and written serialized, so
#: that the planner's process gets the messages without running the mapper's conversions.
MAPPER = '''
import pickle, sys
import numpy as np
from rclpy.serialization import serialize_message
from scipy import ndimage
from semantic_nav.planning.config import load_cost_config
from semantic_nav.ros.conversions import semantic_map_to_msgs
from semantic_nav.ros.mapping_conversions import room_array_msg
from semantic_nav.rooms.layer import LabelledRoom, RoomLayer
from semantic_nav.semantic_map import GridGeometry, MapLabels, SemanticMap
from semantic_perception.common.labels import load_label_set

labels = MapLabels.from_label_set(load_label_set(domain=load_cost_config().domain))
H, W = 133, 171
geometry = GridGeometry(0.05, -2.35, 1.6, W, H, 'map')
walls = np.zeros((H, W), bool)
walls[[0, -1], :] = walls[:, [0, -1]] = True
walls[:, 100] = True
walls[66, :100] = True
walls[20:40, 100] = walls[85:105, 100] = walls[66, 40:60] = False
areas = {'kitchen': (slice(1, 66), slice(1, 100)), 'office': (slice(67, 132), slice(1, 100)),
         'corridor': (slice(1, 91), slice(101, 170)),
         'conference_room': (slice(91, 132), slice(101, 170))}
layers = np.zeros((len(labels), H, W), np.float32)
ids = np.zeros((H, W), np.int32)
for k, (name, cells) in enumerate(areas.items(), start=1):
    layers[labels.index(name)][cells] = 4.0
    ids[cells] = k
known = np.ones((H, W), bool)
known[110:132, 145:170] = False
occupancy = np.where(walls, 3.5, -2.0).astype(np.float32)
smap = SemanticMap(geometry, labels, occupancy, known, layers, stamp_ns=7)
ids[walls | ~known] = 0
rooms = []
for k, name in enumerate(areas, start=1):
    inside = ids == k
    depth = ndimage.distance_transform_edt(inside)
    row, col = np.unravel_index(np.argmax(depth), depth.shape)
    x, y = geometry.cell_to_world(row, col)
    dist = np.zeros(len(labels))
    dist[labels.index(name)] = 1.0
    rooms.append(LabelledRoom(k, f'{name}_1', name, 0.9, dist, 'visits', 20, 'room',
                              int(inside.sum()), float(inside.sum()) * 0.0025,
                              (float(x), float(y)), (float(x), float(y)),
                              (int(row), int(col)), ()))
occupancy_msg, layer_msgs = semantic_map_to_msgs(smap)
with open(sys.argv[1], 'wb') as f:
    pickle.dump({'occupancy': serialize_message(occupancy_msg),
                 'layers': {n: serialize_message(m) for n, m in layer_msgs.items()},
                 'rooms': serialize_message(room_array_msg(
                     RoomLayer(geometry, labels.names, ids, tuple(rooms), ()), 7))}, f)
'''

#: The planner node's part, after the warm-up or without it.
PLAN = '''
import json, pickle, sys
from nav_msgs.msg import OccupancyGrid
from rclpy.serialization import deserialize_message
from semantic_nav_msgs.msg import RoomArray
from semantic_nav.warmup import kernel_signatures
from semantic_nav.planning.config import load_cost_config
from semantic_nav.planning.planner import SemanticPlanner
from semantic_nav.planning.warm import warm_planner
from semantic_nav.ros.conversions import semantic_map_from_msgs, semantic_map_to_msgs
from semantic_nav.ros.mapping_conversions import room_layer_from_msg
from semantic_nav.ros.planner_node import PARAMS
from semantic_nav.semantic_map import MapLabels
from semantic_perception.common.labels import load_label_set

node = {p.name: p.default for p in PARAMS}             # the node's defaults
config = load_cost_config()
labels = MapLabels.from_label_set(load_label_set(domain=config.domain))
planner_args = {k: node[k] for k in ('smooth', 'escape_start', 'min_region_cells')}


def as_received(smap):                                 # the node's map topics round trip
    occupancy, layers = semantic_map_to_msgs(smap)
    return semantic_map_from_msgs(occupancy, layers, labels, node['label_threshold'])


warmed = None
if sys.argv[1] == 'warm':
    w = warm_planner(config, min_speed_percent=node['min_speed_percent'],
                     to_node_map=as_received, labels=labels, **planner_args)
    warmed = {'plans': w.plans, 'refused': w.refused}
# the messages as the middleware hands them over
with open(sys.argv[2], 'rb') as f:
    sent = pickle.load(f)
occupancy_msg = deserialize_message(sent['occupancy'], OccupancyGrid)
layer_msgs = {n: deserialize_message(m, OccupancyGrid) for n, m in sent['layers'].items()}
rooms_msg = deserialize_message(sent['rooms'], RoomArray)

kernels, modules = kernel_signatures(), set(sys.modules)

# the node: the messages in, masks, regions and plans under every profile
received = semantic_map_from_msgs(occupancy_msg, layer_msgs, labels, node['label_threshold'])
room_layer = room_layer_from_msg(rooms_msg)
g = received.geometry
assert (g.width, g.height, round(g.resolution, 6)) == (171, 133, 0.05)
start = g.cell_to_world(30, 130)                        # the corridor
lethal_start = g.cell_to_world(50, 102)                 # 0.1 m from the wall
goal = g.cell_to_world(100, 50)                         # the office
made = []
for planner in (SemanticPlanner(received, config, **planner_args),
                SemanticPlanner(received, config, rooms=room_layer, **planner_args)):
    assert planner.regions
    for profile in config.profiles:
        planner.costmap(profile)
        planner.speed_mask(profile, node['min_speed_percent'])
        requests = [('pose', start, goal), ('label', start, 'kitchen'),
                    ('escape', lethal_start, goal)]
        if planner.rooms is not None:
            requests.append(('room', start, 'office_1'))
        for kind, a, b in requests:
            plan = planner.plan(a, b, profile=profile)
            assert plan.escaped == (kind == 'escape'), (kind, plan.summary())
            plan.poses()
            planner.region_at(*plan.points[-1])
            made.append(kind)
new_kernels = {k: sorted(v - kernels.get(k, frozenset()))
               for k, v in kernel_signatures().items() if v - kernels.get(k, frozenset())}
print(json.dumps({'warmed': warmed, 'made': made, 'new_kernels': new_kernels,
                  'new_modules': sorted(set(sys.modules) - modules)}))
'''


def _run(script: str, *args: str) -> str:
    run = subprocess.run([sys.executable, '-c', script, *args], capture_output=True,
                         text=True, timeout=600)
    assert run.returncode == 0, run.stderr[-3000:]
    return run.stdout


@pytest.fixture(scope='module')
def sent(tmp_path_factory) -> str:
    path = tmp_path_factory.mktemp('planner_warm_up') / 'messages.pickle'
    _run(MAPPER, str(path))
    return str(path)


def _plan(mode: str, sent: str) -> dict:
    return json.loads(_run(PLAN, mode, sent).strip().splitlines()[-1])


@pytest.mark.slow
def test_after_the_warm_up_another_map_loads_nothing_new(sent):
    out = _plan('warm', sent)
    assert out['warmed']['plans'] >= 18 and out['warmed']['refused'] == 0
    # every request of every profile, without and with rooms, was planned ...
    assert sorted(set(out['made'])) == ['escape', 'label', 'pose', 'room']
    assert len(out['made']) == 3 * 3 + 3 * 4
    # ... and found everything loaded
    assert out['new_kernels'] == {}, out['new_kernels']
    assert out['new_modules'] == [], out['new_modules']


@pytest.mark.slow
def test_without_the_warm_up_the_same_plans_load_kernels_and_modules(sent):
    out = _plan('cold', sent)
    assert out['warmed'] is None and len(out['made']) == 21
    # the search and the smoothing (read-only grids, and the escape's writable copy), and the
    # label map of the received map
    for kernel in ('planning.astar._search', 'planning.astar._scan',
                   'planning.smoothing._smooth', 'map_kernels.label_map'):
        assert f'semantic_nav.{kernel}' in out['new_kernels'], out['new_kernels']
    assert len(out['new_kernels']['semantic_nav.planning.astar._search']) == 2
    # numba's typing and lowering modules, imported when the first kernel is loaded, and the
    # room layer's, imported by the first room message
    assert any(m.startswith('numba.core') for m in out['new_modules'])
    assert 'semantic_nav.rooms.layer' in out['new_modules']


@pytest.mark.ros
def test_configure_warms_up_a_throwaway_planner(ros_context, monkeypatch, tmp_path):
    """``warm_up`` (default true) plans on the synthetic floor on configure -- logged, with the
    node's own map still absent -- on the map topics' round trip with the node's classes, or
    with a map file's classes; a failing warm-up is logged as a warning and the node still
    activates; ``warm_up: false`` skips it."""
    from rclpy.impl.rcutils_logger import RcutilsLogger
    from rclpy.parameter import Parameter

    import semantic_nav.planning.warm as warm
    from semantic_nav.map_files import save_semantic_map
    from semantic_nav.planning.examples import office_floor_map
    from semantic_nav.ros.planner_node import SemanticPlannerNode

    runs, infos, warnings = [], [], []
    real = warm.warm_planner

    def counted(*args, **kwargs):
        runs.append(kwargs)
        return real(*args, **kwargs)

    monkeypatch.setattr(warm, 'warm_planner', counted)
    monkeypatch.setattr(RcutilsLogger, 'info',
                        lambda self, message, **kwargs: infos.append(message))
    monkeypatch.setattr(RcutilsLogger, 'warning',
                        lambda self, message, **kwargs: warnings.append(message))
    node = SemanticPlannerNode(context=ros_context)
    try:
        assert len(runs) == 1 and node.active and node.planner is None   # no map of its own
        assert runs[0]['to_node_map'] is not None and runs[0]['labels'] == node.map_labels
        assert runs[0]['smooth'] is True and runs[0]['min_speed_percent'] == 30
        assert node.warmed_up is not None and node.warmed_up.plans >= 18
        assert any(m.startswith('warmed up in ') and m.endswith(f': {node.warmed_up.plans} '
                                                                'plans') for m in infos)
        assert not warnings
    finally:
        node.destroy_node()

    save_semantic_map(office_floor_map(), tmp_path / 'office')
    node = SemanticPlannerNode(context=ros_context, parameter_overrides=[
        Parameter('map_file', value=str(tmp_path / 'office'))])
    try:
        assert len(runs) == 2 and node.active and node.warmed_up is not None
        assert runs[1]['to_node_map'] is None           # the file's map is converted already
        assert runs[1]['labels'] == node.planner.map.labels
    finally:
        node.destroy_node()

    def broken(*args, **kwargs):
        raise RuntimeError('no kernels here')

    monkeypatch.setattr(warm, 'warm_planner', broken)
    node = SemanticPlannerNode(context=ros_context)
    try:
        assert node.active and node.warmed_up is None and node._actions
        assert any('warm-up failed (RuntimeError: no kernels here)' in m for m in warnings)
    finally:
        node.destroy_node()

    monkeypatch.setattr(warm, 'warm_planner', counted)
    node = SemanticPlannerNode(context=ros_context, parameter_overrides=[
        Parameter('warm_up', value=False)])
    try:
        assert len(runs) == 2 and node.active and node.warmed_up is None
    finally:
        node.destroy_node()
