"""Launch-free replay of a recording through the whole stack (demo world, short drive)."""

from __future__ import annotations

import shutil
from pathlib import Path

import numpy as np
import pytest
import yaml

from semantic_nav.demo_world.world import generate, load_demo_world_config
from semantic_nav.replay.bag_source import BagError
from semantic_nav.replay.config import PlanRequest, load_replay_config
from semantic_nav.replay.pipeline import ReplayError, replay
from semantic_perception.common.config import ConfigError

pytestmark = pytest.mark.slow


@pytest.fixture(scope='module')
def world(tmp_path_factory):
    """A 150 s drive of the demo floor (the north rooms and the first loop)."""
    return generate(tmp_path_factory.mktemp('world') / 'demo',
                    load_demo_world_config(duration=150.0), progress=False)


def _config(**kwargs):
    # 150 s cover the north rooms: the conference room is the place goal seen by then
    return load_replay_config(plans=PlanRequest(goal='conference_room'), **kwargs)


@pytest.fixture(scope='module')
def replayed(world, tmp_path_factory):
    out = tmp_path_factory.mktemp('replay')
    first = replay(world.bag, out / 'a', _config(), progress=False)
    second = replay(world.bag, out / 'b', _config(), progress=False)
    return first, second


def test_outputs_are_complete_and_byte_identical(replayed):
    first, second = replayed
    names = sorted(p.name for p in first.out.iterdir())
    for expected in ('map.yaml', 'map.pgm', 'map.semantic.yaml', 'map.semantic.npz',
                     'map.labels.png', 'map.graph.g2o', 'map.trajectory.tum', 'timeline.png',
                     'plans.png', 'report.md', 'report.html', 'replay.yaml'):
        assert expected in names, expected
    assert names == sorted(p.name for p in second.out.iterdir())
    for name in names:
        assert (first.out / name).read_bytes() == (second.out / name).read_bytes(), name
    assert not first.out.with_name(first.out.name + '.partial').exists()


def test_filter_beats_per_frame_labels_and_the_map_is_labelled(replayed):
    result, _ = replayed
    assert result.posterior_source == 'recorded' and result.odometry_source == 'topic'
    table = result.accuracy
    assert table is not None and table.total.frames == result.messages['posterior'] == 750
    assert table.total.map > table.total.ml + 0.03     # the Bayes filter helps clearly
    assert result.area is not None and result.area.accuracy > 0.7
    assert result.area.coverage > 0.5
    assert result.keyframes > 20


def test_report_says_the_classifier_is_simulated(replayed):
    result, _ = replayed
    text = (result.out / 'report.md').read_text()
    assert 'SIMULATED' in text and 'Map-area accuracy' in text
    assert '| weighted average | 750 |' in text
    summary = yaml.safe_load((result.out / 'replay.yaml').read_text())
    assert summary['accuracy']['frames'] == 750
    assert [p['time'] for p in summary['plans']] == ['10:00', '22:00']
    assert (result.out / 'report.html').read_text().count('<img ') >= 3


def test_map_files_load_back(replayed):
    from semantic_nav.map_files import load_semantic_map, read_map_server
    result, _ = replayed
    smap = load_semantic_map(result.out / 'map.semantic.yaml')
    assert smap.labels.names == result.labels.names
    occ = read_map_server(result.out / 'map.yaml')
    np.testing.assert_array_equal(occ.state, smap.occupancy_state())


def test_missing_topics_are_named(world, tmp_path):
    config = load_replay_config(topics={'scan': '/laser', 'odom': '/odom',
                                        'posterior': '/place_posterior'})
    with pytest.raises(BagError, match=r'missing scan \(/laser\).*The bag has: /clock'):
        replay(world.bag, tmp_path / 'out', config)
    assert not (tmp_path / 'out').exists() and not (tmp_path / 'out.partial').exists()


def test_truncated_bag_is_a_clear_error_and_leaves_no_outputs(world, tmp_path):
    bag = tmp_path / 'cut'
    shutil.copytree(world.bag, bag)
    mcap = next(bag.glob('*.mcap'))
    mcap.write_bytes(mcap.read_bytes()[: mcap.stat().st_size // 2])
    with pytest.raises(BagError, match='cannot open|truncated|corrupt'):
        replay(bag, tmp_path / 'out', load_replay_config())
    assert not any(tmp_path.glob('out*'))


def test_a_failed_replay_keeps_the_previous_outputs(world, tmp_path):
    out = tmp_path / 'out'
    out.mkdir()
    (out / 'report.md').write_text('previous run')
    with pytest.raises(BagError):
        replay(tmp_path / 'no-such-bag', out, load_replay_config())
    assert (out / 'report.md').read_text() == 'previous run'


def test_posteriors_of_another_domain_stop_the_replay(world, tmp_path):
    # with the shipped (office) costs the domain mismatch is caught before reading the bag
    with pytest.raises(ConfigError, match="profiles are for domain 'office' but the label set "
                                          "is 'campus'"):
        replay(world.bag, tmp_path / 'out', load_replay_config(domain='campus'))
    costs = tmp_path / 'campus_costs.yaml'
    costs.write_text('version: 1\ndomain: campus\nprofiles:\n  any:\n    labels: {}\n'
                     'schedule:\n  time_zone: UTC\n  default: any\n')
    config = load_replay_config(domain='campus', costs_config=str(costs),
                                plans=PlanRequest(goal='office'))
    with pytest.raises(ReplayError, match="domain 'campus' has"):
        replay(world.bag, tmp_path / 'out', config)
    assert not any(tmp_path.glob('out*'))


def test_plan_requests_are_checked_before_the_replay(world, tmp_path):
    with pytest.raises(ReplayError, match="plans.goal 'kitchn'"):
        replay(world.bag, tmp_path / 'out', load_replay_config(plans=PlanRequest(goal='kitchn')))
    with pytest.raises(ReplayError, match='no places.csv'):
        replay(world.bag, tmp_path / 'out', _config(ground_truth=str(tmp_path / 'nothing')))
    with pytest.raises(ConfigError, match='file not found'):
        replay(world.bag, tmp_path / 'out', _config(costs_config=str(tmp_path / 'no.yaml')))
    assert not any(tmp_path.glob('out*'))
    from semantic_perception.common.config import find_config
    bad = tmp_path / 'replay.yaml'
    bad.write_text(find_config('replay.yaml').read_text().replace(
        'start: first_pose', 'start: firstpose'))
    with pytest.raises(ConfigError, match="plans.start: 'firstpose': expected first_pose"):
        load_replay_config(bad)


def test_a_bag_given_by_its_metadata_file_finds_its_ground_truth(world, replayed, tmp_path):
    result = replay(world.bag / 'metadata.yaml', tmp_path / 'out', _config())
    assert result.bag == world.bag and result.accuracy is not None and result.world
    first, _ = replayed
    assert (tmp_path / 'out' / 'report.md').read_bytes() == (first.out / 'report.md'
                                                              ).read_bytes()


def test_corruption_in_the_middle_of_a_bag(world, tmp_path):
    bag = tmp_path / 'damaged'
    shutil.copytree(world.bag, bag)
    mcap = next(bag.glob('*.mcap'))
    data = bytearray(mcap.read_bytes())
    middle = len(data) // 2
    data[middle:middle + 4096] = b'\xff' * 4096          # footer and index intact
    mcap.write_bytes(bytes(data))
    with pytest.raises(BagError, match='damaged'):
        replay(bag, tmp_path / 'out', _config())
    assert not any(tmp_path.glob('out*'))


def test_a_separate_process_gives_the_same_bytes(world, replayed, tmp_path):
    """Determinism across processes (hash seeds, thread pools), not only within one."""
    import subprocess
    import sys
    out = tmp_path / 'cli'
    code = ('import sys\nfrom semantic_nav.replay.config import PlanRequest, '
            'load_replay_config\nfrom semantic_nav.replay.pipeline import replay\n'
            "replay(sys.argv[1], sys.argv[2], load_replay_config(plans=PlanRequest("
            "goal='conference_room')), progress=False)\n")
    subprocess.run([sys.executable, '-c', code, str(world.bag), str(out)], check=True,
                   env={**__import__('os').environ, 'PYTHONHASHSEED': '12345'})
    first, _ = replayed
    for path in sorted(first.out.iterdir()):
        assert (out / path.name).read_bytes() == path.read_bytes(), path.name


def test_bad_replay_config_names_the_key(tmp_path):
    from semantic_perception.common.config import find_config
    text = find_config('replay.yaml').read_text()
    bad = tmp_path / 'replay.yaml'
    bad.write_text(text.replace('source: auto', 'source: camera'))
    with pytest.raises(ConfigError, match=r"posterior.source: 'camera' is not one of"):
        load_replay_config(bad)
    bad.write_text(text.replace('times: ["10:00", "22:00"]', 'times: ["25:00"]'))
    with pytest.raises(ConfigError, match='plans.times'):
        load_replay_config(bad)
    bad.write_text(text.replace('  scan: /scan', '  scann: /scan'))
    with pytest.raises(ConfigError, match='topics.scann: unknown key'):
        load_replay_config(bad)


def test_a_partial_replay_config_merges_over_the_defaults(tmp_path):
    partial = tmp_path / 'mine.yaml'
    partial.write_text('topics:\n  scan: /base_scan\nplans:\n  goal: [1.0, 2.0]\n')
    config = load_replay_config(partial)
    defaults = load_replay_config()
    assert config.topics == {**defaults.topics, 'scan': '/base_scan'}
    assert config.plans.goal == (1.0, 2.0) and config.plans.times == defaults.plans.times
    assert config.source == defaults.source and config.path == str(partial)
    partial.write_text('posterior:\n  source: camera\n')
    with pytest.raises(ConfigError, match=rf"{partial}: posterior.source: 'camera'"):
        load_replay_config(partial)
    partial.write_text('topic:\n  scan: /x\n')
    with pytest.raises(ConfigError, match='topic: unknown key'):
        load_replay_config(partial)


def test_topic_flags_name_one_topic_without_a_config_file(world, tmp_path, capsys):
    from semantic_nav.cli import main
    assert main(['replay', str(world.bag), '--out', str(tmp_path / 'out'),
                 '--scan-topic', '/laser/scan']) == 2
    assert 'missing scan (/laser/scan)' in capsys.readouterr().err


def test_cli_replay(world, tmp_path, capsys):
    from semantic_nav.cli import main
    assert main(['replay', str(world.bag), '--out', str(tmp_path / 'o')]) == 0
    out = capsys.readouterr().out
    assert 'x real time' in out and 'MAP' in out and 'plan at 22:00' in out
    rooms = next(line for line in out.splitlines() if line.startswith('rooms: '))
    assert 'labelled' in rooms and 'doors' in rooms and 'labels right' in rooms
    # the default goal, a kitchen, is not in the map after 150 s: said, not fatal
    assert "no 'kitchen' area" in out or "labelled 'kitchen'" in out
    assert main(['replay', str(tmp_path / 'none'), '--out', str(tmp_path / 'p')]) == 2
    assert 'no such bag' in capsys.readouterr().err


def test_out_of_order_and_malformed_messages_are_counted(world, tmp_path):
    """Re-record the bag with every 10th scan stamped in the past and a NaN posterior."""
    from rosbags.highlevel import AnyReader
    from rosbags.rosbag2 import StoragePlugin, Writer

    from semantic_nav.bag_messages import serialize, typestore
    bag = tmp_path / 'shuffled'
    ts = typestore()
    with AnyReader([world.bag], default_typestore=ts) as reader, \
            Writer(bag, version=8, storage_plugin=StoragePlugin.MCAP) as writer:
        conns = {c.topic: writer.add_connection(c.topic, c.msgtype, typestore=ts)
                 for c in reader.connections}
        scans = posts = 0
        for conn, t, raw in reader.messages():
            msg = reader.deserialize(raw, conn.msgtype)
            if conn.topic == '/scan':
                scans += 1
                if scans % 10 == 0:
                    msg.header.stamp.sec -= 5
            if conn.topic == '/place_posterior':
                posts += 1
                if posts == 7:
                    msg.posterior = msg.posterior.copy()
                    msg.posterior[0] = float('nan')
            writer.write(conns[conn.topic], t, serialize(msg))
    result = replay(bag, tmp_path / 'out', _config(ground_truth=''))
    assert result.rejected['bad_posterior'] == 1
    # each scan stamped 5 s in the past is refused once, for being stale
    from collections import Counter
    assert result.rejected == result.mapper.stats.rejected + Counter(bad_posterior=1)
    assert sum(result.mapper.stats.rejected.values()) == scans // 10
    assert (tmp_path / 'out' / 'report.md').is_file()
    assert result.accuracy is None  # ground truth switched off


def test_the_demo_bag_records_place_posterior_messages(world, replayed):
    from semantic_nav.replay.bag_source import BagSource
    with BagSource(world.bag, _config().topics) as source:
        assert source.present()['posterior'].msgtype == 'semantic_nav_msgs/msg/PlacePosterior'
    assert replayed[0].messages['posterior'] == 750


def test_older_bags_with_joint_state_posteriors_replay_the_same(world, replayed, tmp_path):
    """The same recording with the posteriors as the sensor_msgs/JointState of older bags
    (name, position, effort) gives byte-identical outputs."""
    from semantic_nav import bag_messages as bm
    from semantic_nav.replay import convert

    def to_joint_state(raw, reader, conn):
        post = convert.posterior(reader.deserialize(raw, conn.msgtype))
        return bm.serialize(bm.joint_state_posterior(post.stamp_ns, post.frame_id, post.labels,
                                                     post.probabilities, post.likelihood))

    legacy = _rewrite(world, tmp_path / 'legacy', retype={
        '/place_posterior': ('sensor_msgs/msg/JointState', to_joint_state)}).parent
    result = replay(legacy / 'bag', tmp_path / 'out', _config(), progress=False)
    assert result.messages['posterior'] == 750 and result.accuracy is not None
    first, _ = replayed
    names = sorted(p.name for p in first.out.iterdir())
    assert names == sorted(p.name for p in result.out.iterdir())
    for name in names:
        assert (result.out / name).read_bytes() == (first.out / name).read_bytes(), name


def test_image_bags_go_through_the_places_cnn(world, tmp_path):
    """A bag with camera images and Places CNN weights: the replay runs perception itself
    (a small random network in the real .caffemodel format; its labels mean nothing)."""
    from perception_fixtures import small_caffenet
    from rosbags.highlevel import AnyReader
    from rosbags.rosbag2 import StoragePlugin, Writer

    from semantic_nav.bag_messages import header, serialize, typestore
    from semantic_perception.network.caffe_io import write_caffemodel

    weights = tmp_path / 'places205.caffemodel'
    write_caffemodel(small_caffenet(205, seed=3), weights)
    ts = typestore()
    image_type = ts.types['sensor_msgs/msg/Image']
    rng = np.random.default_rng(0)
    bag = tmp_path / 'with_images'
    images = 0
    with AnyReader([world.bag], default_typestore=ts) as reader, \
            Writer(bag, version=8, storage_plugin=StoragePlugin.MCAP) as writer:
        keep = [c for c in reader.connections if c.topic in ('/scan', '/odom')]
        conns = {c.topic: writer.add_connection(c.topic, c.msgtype, typestore=ts) for c in keep}
        cam = writer.add_connection('/camera/image_raw', 'sensor_msgs/msg/Image', typestore=ts)
        for conn, t, raw in reader.messages(connections=keep):
            writer.write(conns[conn.topic], t, raw)
            if conn.topic == '/scan' and t < reader.start_time + 20 * 10**9 and \
                    (t - reader.start_time) % (4 * 10**8) < 10**8:
                pixels = rng.integers(0, 256, (48, 64, 3), dtype=np.uint8)
                msg = image_type(header=header(t, 'camera'), height=48, width=64,
                                 encoding='rgb8', is_bigendian=0, step=64 * 3,
                                 data=pixels.reshape(-1))
                writer.write(cam, t, serialize(msg))
                images += 1
    config = _config(topics={'scan': '/scan', 'odom': '/odom', 'image': '/camera/image_raw'},
                     weights=str(weights), ground_truth='')
    result = replay(bag, tmp_path / 'out', config)
    assert result.posterior_source == 'perception'
    assert result.messages['image'] == images > 10
    assert len(result.frames) == images and all(f.ml is not None for f in result.frames)
    assert (tmp_path / 'out' / 'timeline.png').is_file()


def _rewrite(world, out: Path, drop: tuple[str, ...] = (), retype=None) -> Path:
    """A copy of the demo recording (with its ground truth) in ``out``, without the ``drop``
    topics; ``retype`` maps a topic to (new type, fn(raw, reader, connection) -> raw)."""
    from rosbags.highlevel import AnyReader
    from rosbags.rosbag2 import StoragePlugin, Writer

    from semantic_nav import bag_messages as bm
    retype = retype or {}
    out.mkdir()
    shutil.copytree(world.ground_truth, out / 'ground_truth')
    shutil.copy(world.directory / 'world.yaml', out / 'world.yaml')
    ts = bm.typestore()
    with AnyReader([world.bag], default_typestore=ts) as reader, \
            Writer(out / 'bag', version=8, storage_plugin=StoragePlugin.MCAP) as writer:
        kept = [c for c in reader.connections if c.topic not in drop]
        conns = {c.topic: writer.add_connection(
            c.topic, retype[c.topic][0] if c.topic in retype else c.msgtype, typestore=ts)
            for c in kept}
        for conn, t, raw in reader.messages(connections=kept):
            if conn.topic in retype:
                raw = retype[conn.topic][1](raw, reader, conn)
            writer.write(conns[conn.topic], t, raw)
    return out / 'bag'


def test_a_bag_with_odometry_only_on_tf_replays_from_tf(world, replayed, tmp_path):
    bag = _rewrite(world, tmp_path / 'tf_only', drop=('/odom',))
    result = replay(bag, tmp_path / 'out', _config(), progress=False)
    assert result.odometry_source == 'tf'
    assert any('odom -> base_link on /tf' in note for note in result.notes)
    assert result.messages['tf'] > 1000 and result.messages['odom'] == 0
    first, _ = replayed
    # the demo's /tf carries the same odometry as its /odom topic: the same map
    assert result.keyframes == first.keyframes
    assert result.area.accuracy == pytest.approx(first.area.accuracy, abs=0.005)
    assert result.accuracy.total.map == pytest.approx(first.accuracy.total.map, abs=1e-9)
    with pytest.raises(ReplayError, match='odometry "tf"'):
        replay(_rewrite(world, tmp_path / 'no_tf', drop=('/odom', '/tf')),
               tmp_path / 'out2', _config(odometry='tf'), progress=False)


def test_inputs_the_replay_does_not_use_or_guesses_are_said(world, tmp_path):
    """Localizer poses without use_absolute_poses, a laser mount taken from the config because
    the bag has no /tf_static, and an index (metadata.yaml) that lies about its counts: each
    is a note in the result and the report, not silence."""
    bag = _rewrite(world, tmp_path / 'quiet', drop=('/tf_static',))
    metadata = bag / 'metadata.yaml'
    text = metadata.read_text()
    data = yaml.safe_load(text)
    for entry in data['rosbag2_bagfile_information']['topics_with_message_count']:
        if entry['topic_metadata']['name'] == '/scan':
            entry['message_count'] *= 10
    metadata.write_text(yaml.safe_dump(data))
    config = _config(topics={**_config().topics, 'pose': '/ground_truth/pose'})
    result = replay(bag, tmp_path / 'out', config, progress=False)
    notes = '\n'.join(result.notes)
    assert 'localizer poses (/ground_truth/pose) but pose_graph.use_absolute_poses is false' \
        in notes
    assert 'laser mount from the mapping config (laser.mount [0, 0, 0]: the bag has no ' \
        '/tf_static)' in notes
    assert f"says {result.messages['scan'] * 10} messages on /scan, " \
        f"{result.messages['scan']} were read" in notes
    assert 'use_absolute_poses' in (result.out / 'report.md').read_text()
