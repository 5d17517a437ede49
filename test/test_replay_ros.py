"""The replay's node mode: the real nodes on one executor, fed by the bag player with /clock."""

from __future__ import annotations

import re
import time

import numpy as np
import pytest

from semantic_nav.demo_world.world import generate, load_demo_world_config
from semantic_nav.replay.config import PlanRequest, load_replay_config

pytestmark = [pytest.mark.slow, pytest.mark.ros]


def test_nodes_build_a_map_and_plan_from_a_recording(tmp_path):
    from semantic_nav.map_files import load_semantic_map
    from semantic_nav.ros.replay_nodes import replay_with_nodes
    from semantic_nav.semantic_map import UNKNOWN

    world = generate(tmp_path / 'world', load_demo_world_config(duration=40.0), progress=False)
    config = load_replay_config(plans=PlanRequest(goal='corridor'))
    # 2x, not 4x: on a loaded 2-core machine the nodes (mapper re-renders, the room worker)
    # fell behind at 4x, so the tf pose was 1.1 s old when the clock stopped and the goal
    # was refused as stale (once in a fresh-clone run with another job on the cores)
    summary = replay_with_nodes(world.bag, tmp_path / 'out', config, rate=2.0)
    assert 'played' in summary and "'scan': 401" in summary
    # the nodes' start-up warm-ups do not make the player jump ahead and drop the start
    processed = int(re.search(r"mapper health: \{[^}]*'scan': (\d+)", summary).group(1))
    assert processed >= 0.95 * 401, summary
    assert 'semantic_mapper/save_map: saved' in summary
    assert "answered semantic_goal 'corridor' with a plan" in summary
    assert "from the mapper's robot pose" in summary
    smap = load_semantic_map(tmp_path / 'out' / 'map.semantic.yaml')
    labels = smap.label_map()
    corridor = smap.labels.index('corridor')
    assert np.count_nonzero(labels == corridor) > 1000       # the filtered posteriors arrived
    assert np.count_nonzero(labels != UNKNOWN) > 0
    assert np.count_nonzero(smap.occupancy_state() == 100) > 500   # and the scans


def test_a_bag_with_odometry_only_on_tf_plays_through_the_nodes(tmp_path):
    """No odom topic: the mapper node takes odom -> base_link from the played /tf and the
    laser mount from /tf_static, as on a robot that publishes only scan + tf."""
    from rosbags.highlevel import AnyReader
    from rosbags.rosbag2 import StoragePlugin, Writer

    from semantic_nav import bag_messages as bm
    from semantic_nav.map_files import load_semantic_map
    from semantic_nav.ros.replay_nodes import replay_with_nodes

    world = generate(tmp_path / 'world', load_demo_world_config(duration=40.0), progress=False)
    bag = tmp_path / 'tf_only'
    ts = bm.typestore()
    with AnyReader([world.bag], default_typestore=ts) as reader, \
            Writer(bag, version=8, storage_plugin=StoragePlugin.MCAP) as writer:
        kept = [c for c in reader.connections if c.topic != '/odom']
        conns = {c.topic: writer.add_connection(c.topic, c.msgtype, typestore=ts)
                 for c in kept}
        for conn, t, raw in reader.messages(connections=kept):
            writer.write(conns[conn.topic], t, raw)
    config = load_replay_config(plans=PlanRequest(goal='corridor'))
    summary = replay_with_nodes(bag, tmp_path / 'out', config, rate=4.0)
    assert 'no odom topic: the mapper takes odometry from /tf' in summary
    assert "'tf': 801" in summary and "'odom'" not in summary.split('\n')[0]
    assert 'semantic_mapper/save_map: saved' in summary
    assert "answered semantic_goal 'corridor' with a plan" in summary
    smap = load_semantic_map(tmp_path / 'out' / 'map.semantic.yaml')
    assert np.count_nonzero(smap.occupancy_state() == 100) > 500


def test_the_player_clock_starts_at_its_first_tick(tmp_path):
    """Time spent between building the player and spinning it (other nodes' start-up) is not
    played in one burst: the first tick publishes only what is due at the start."""
    import rclpy
    from rclpy.context import Context

    from semantic_nav.replay.bag_source import BagSource
    from semantic_nav.ros.bag_player import BagPlayer

    world = generate(tmp_path / 'world', load_demo_world_config(duration=5.0), progress=False)
    context = Context()
    rclpy.init(context=context, domain_id=97)
    try:
        with BagSource(world.bag, load_replay_config().topics) as source:
            player = BagPlayer(source.reader, {'/scan': 'scan'}, rate=4.0, context=context)
            time.sleep(0.5)                  # 2 s of the recording at 4x
            player._tick()
            assert player.sim_ns == player.start_ns
            assert sum(player.published.values()) <= 1
            time.sleep(0.1)
            player._tick()
            played_s = (player.sim_ns - player.start_ns) / 1e9
            assert 0.3 <= played_s < 1.5    # 0.1 s of wall time at 4x, with scheduling slack
            player.destroy_node()
    finally:
        context.try_shutdown()
