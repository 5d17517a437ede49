"""The mapper core end to end: loop closure re-bends the stored observations, re-rendering is
exact, association and bad input are handled as documented, sessions save and clear."""

from __future__ import annotations

import math

import numpy as np
import pytest
from mapping_helpers import LABELS, NS, cell, observe, plain_config, posterior, scan

from semantic_nav.geometry import Pose2D
from semantic_nav.map_files import load_semantic_map, read_map_server
from semantic_nav.mapping import synthetic as syn
from semantic_nav.mapping.config import load_mapping_config
from semantic_nav.mapping.graph_files import read_pose_graph
from semantic_nav.mapping.mapper import InputRejected, SemanticMapper
from semantic_perception.common.labels import load_label_set

OFFICE = load_label_set(domain='office')
DT = NS // 10


def drive(config, odometry, truth, world, rng, posteriors=True, every=1):
    mapper = SemanticMapper(config, OFFICE)
    for i, (p, o) in enumerate(zip(truth, odometry)):
        t = (i + 1) * DT
        mapper.add_odometry(t, Pose2D(*o))
        mapper.add_scan(syn.simulate_scan(world, Pose2D(*p), t, beams=240, range_max=15.0,
                                          noise=0.01, rng=rng))
        if posteriors and i % every == 0:
            mapper.add_posterior(syn.region_posterior(world, Pose2D(*p), OFFICE.names, t))
    mapper.flush()
    return mapper


def on_grid(smap, reference):
    """``smap``'s label map resampled onto ``reference``'s grid (same resolution)."""
    g, h = smap.geometry, reference.geometry
    dx = int(round((h.origin_x - g.origin_x) / g.resolution))
    dy = int(round((h.origin_y - g.origin_y) / g.resolution))
    out = np.full(h.shape, -2, np.int16)
    labels = smap.label_map()
    rows = np.arange(h.height) + dy
    cols = np.arange(h.width) + dx
    rr, cc = np.meshgrid(rows, cols, indexing='ij')
    ok = (rr >= 0) & (rr < g.height) & (cc >= 0) & (cc < g.width)
    out[ok] = labels[rr[ok], cc[ok]]
    return out


def agreement(smap, reference) -> float:
    ref = reference.label_map()
    other = on_grid(smap, reference)
    observed = ref >= 0
    return float(np.mean(other[observed] == ref[observed]))


@pytest.fixture(scope='module')
def corridor_runs():
    """The same drive around a corridor loop three times: true odometry (reference), drifting
    odometry with loop closure, drifting odometry without. Sequential scan matching is off so
    the drift is left for the loop closure to remove."""
    world = syn.corridor_loop_world()
    truth = syn.loop_path(laps=1.3, step=0.12)
    odometry = syn.drifting_odometry(truth, heading_bias=0.004, scale=1.01)
    base = load_mapping_config().with_section('scan_matching', enabled=False)
    runs = {
        'truth': drive(base.with_section('loop_closure', enabled=False), truth, truth, world,
                       np.random.default_rng(1)),
        'closed': drive(base, odometry, truth, world, np.random.default_rng(1)),
        'open': drive(base.with_section('loop_closure', enabled=False), odometry, truth, world,
                      np.random.default_rng(1)),
    }
    return world, truth, runs


def test_loop_closure_moves_the_observations_onto_the_true_map(corridor_runs):
    world, truth, runs = corridor_runs
    closed, reference, drifted = runs['closed'], runs['truth'], runs['open']
    assert len(closed.loop_closures) >= 2 and closed.stats.rerenders >= 1
    # keyframe poses end up near the truth
    index = closed.keyframe_stamps() // DT - 1
    error = np.hypot(*(closed.keyframe_poses()[:, :2] - truth[index, :2]).T)
    drift = np.hypot(*(drifted.keyframe_poses()[:, :2] - truth[index, :2]).T)
    assert drift.max() > 2.0 and error.max() < 0.3
    # the re-rendered semantic layer matches the map built from the true poses
    ref = reference.snapshot()
    closed_agreement = agreement(closed.snapshot(), ref)
    assert closed_agreement > 0.85
    assert agreement(drifted.snapshot(), ref) < closed_agreement - 0.15
    # and every region got its class
    labels = closed.snapshot()
    for name, x0, y0, x1, y1 in world.regions:
        r, c = cell(labels, 0.5 * (x0 + x1), 0.5 * (y0 + y1))
        assert labels.label_map()[r, c] == OFFICE.index(name), name


def test_incremental_rerender_equals_a_full_rerender(corridor_runs):
    _, _, runs = corridor_runs
    mapper = runs['closed']
    incremental = mapper.snapshot()
    mapper.rerender_all(use_estimate=False)
    full = mapper.snapshot()
    assert incremental.geometry == full.geometry
    np.testing.assert_array_equal(incremental.occupancy, full.occupancy)
    np.testing.assert_array_equal(incremental.layers, full.layers)


def test_rerender_of_the_first_keyframes_only():
    """``rerender(estimate)`` takes poses of the first N keyframes (N below the number
    rendered): those move, the rest stay, and the grid equals a full render on the same
    poses (it raised IndexError when events of later keyframes existed)."""
    world = syn.corridor_loop_world()
    truth = syn.loop_path(laps=0.3, step=0.1)
    config = load_mapping_config().with_section('loop_closure', enabled=False)
    mapper = drive(config, truth, truth, world, np.random.default_rng(3))
    poses = mapper._rendered.copy()             # the poses the grid was drawn with
    assert len(poses) > 3
    before = mapper.snapshot()
    moved = poses[:2].copy()
    moved[:, 0] += 0.2
    assert mapper.rerender(moved) > 0.0
    np.testing.assert_array_equal(mapper._rendered[:2], moved)
    np.testing.assert_array_equal(mapper._rendered[2:], poses[2:])
    partial = mapper.snapshot()
    assert not np.array_equal(partial.occupancy, before.occupancy)
    mapper.rerender_all(use_estimate=False)      # on the poses now rendered
    full = mapper.snapshot()
    np.testing.assert_array_equal(partial.occupancy, full.occupancy)
    np.testing.assert_array_equal(partial.layers, full.layers)


def test_rerender_reproduces_live_mapping_exactly():
    world = syn.corridor_loop_world()
    truth = syn.loop_path(laps=0.3, step=0.1)
    config = load_mapping_config().with_section('loop_closure', enabled=False)
    mapper = drive(config, truth, truth, world, np.random.default_rng(3))
    live = mapper.snapshot()
    seconds = mapper.rerender_all(use_estimate=False)
    again = mapper.snapshot()
    np.testing.assert_array_equal(live.occupancy, again.occupancy)
    np.testing.assert_array_equal(live.layers, again.layers)
    assert seconds < 5.0


def test_posterior_association_tolerance_and_labels():
    rejected = []
    mapper = SemanticMapper(plain_config(association={'posterior_tolerance': 0.05}), LABELS,
                            on_reject=lambda kind, problem: rejected.append(kind))
    observe(mapper, NS, scan([3.0], NS))
    # a posterior 30 ms from the scan is used, one 200 ms away is not
    mapper.add_posterior(posterior([0.7, 0.2, 0.1, 0.0], NS + 30_000_000))
    mapper.add_posterior(posterior([0.7, 0.2, 0.1, 0.0], NS + 200_000_000))
    observe(mapper, 2 * NS, scan([3.0], 2 * NS))
    assert mapper.stats.accepted['posterior_integrated'] == 1
    assert rejected == ['posterior_no_scan']
    # other labels than the configured set are refused, naming the difference
    wrong = posterior([0.5, 0.5], 2 * NS, labels=type(LABELS)(
        ('office', 'garage'), ('office', 'garage'), np.zeros((2, 3), np.uint8),
        np.array([0.5, 0.5])))
    with pytest.raises(InputRejected, match="missing.*corridor.*unexpected.*garage") as info:
        mapper.add_posterior(wrong)
    assert info.value.kind == 'posterior_labels'


def test_nearest_scan_wins_even_when_the_posterior_arrives_first():
    mapper = SemanticMapper(plain_config(association={'posterior_tolerance': 0.2}), LABELS)
    mapper.add_odometry(NS, Pose2D())
    mapper.add_scan(scan([3.0], NS))
    # posterior at 1.09 s: the scan at 1.1 s (not yet received) is nearer than the one at 1 s
    mapper.add_posterior(posterior([0.7, 0.2, 0.1, 0.0], NS + 90_000_000))
    assert mapper.stats.accepted['posterior_integrated'] == 0
    mapper.add_odometry(NS + 100_000_000, Pose2D(0, 0.3, 0))
    mapper.add_scan(scan([3.0], NS + 100_000_000))
    assert mapper.stats.accepted['posterior_integrated'] == 1
    smap = mapper.snapshot()
    assert smap.layers[0][cell(smap, 1.55, 0.35)] > 0      # along the second scan's beam
    assert smap.layers[0][cell(smap, 1.55, 0.05)] == 0     # not the first one's


def test_stale_out_of_order_and_jumping_inputs():
    rejected = []
    mapper = SemanticMapper(plain_config(), LABELS,
                            on_reject=lambda kind, problem: rejected.append(kind))
    observe(mapper, 2 * NS, scan([3.0], 2 * NS))
    with pytest.raises(InputRejected) as info:
        mapper.add_scan(scan([3.0], NS))
    assert info.value.kind == 'scan_stale'
    with pytest.raises(InputRejected) as info:
        mapper.add_odometry(NS, Pose2D())
    assert info.value.kind == 'odom_out_of_order'
    with pytest.raises(InputRejected) as info:
        mapper.add_odometry(3 * NS, Pose2D(math.nan, 0, 0))
    assert info.value.kind == 'odom_invalid'
    # an odometry jump (a reset to far away) is absorbed: the trajectory stays continuous
    mapper.add_odometry(2 * NS + 50_000_000, Pose2D(100.0, 0.0, 0.0))
    mapper.add_odometry(2 * NS + 100_000_000, Pose2D(100.1, 0.0, 0.0))
    assert rejected == ['odom_jump']
    pose = mapper.odometry_at(2 * NS + 100_000_000)
    assert (pose.x, pose.y) == pytest.approx((0.1, 0.0))
    # absolute poses are refused unless enabled
    with pytest.raises(InputRejected, match='disabled'):
        mapper.add_absolute_pose(2 * NS, Pose2D())


def test_scan_without_odometry_waits_then_is_dropped():
    rejected = []
    mapper = SemanticMapper(plain_config(association={'max_pending': 3}), LABELS,
                            on_reject=lambda kind, problem: rejected.append(kind))
    for t in range(1, 6):
        mapper.add_scan(scan([3.0], t * NS))
    assert rejected == ['scan_no_odometry', 'scan_no_odometry']
    mapper.add_odometry(10 * NS, Pose2D())
    mapper.flush()
    assert not mapper.snapshot().occupancy_known.any()


def test_absolute_poses_become_priors_and_jumps_are_refused():
    rejected = []
    config = plain_config(pose_graph={'use_absolute_poses': True})
    mapper = SemanticMapper(config, LABELS, on_reject=lambda k, p: rejected.append(k))
    observe(mapper, NS, scan([3.0], NS))
    mapper.add_absolute_pose(NS, Pose2D(2.0, 1.0, 0.0), np.diag([0.01, 0.01, 0.01]))
    assert mapper.keyframe_poses()[0, :2] == pytest.approx([2.0, 1.0], abs=0.05)
    # keep driving; a pose 20 m away is a jump and is refused (once; three agreeing ones
    # would be accepted as a relocalisation)
    for k in range(2, 6):
        observe(mapper, k * NS, scan([3.0], k * NS), pose=Pose2D(0.6 * (k - 1), 0, 0))
    mapper.add_absolute_pose(5 * NS, Pose2D(30.0, 1.0, 0.0), None)
    assert rejected == ['pose_jump']


def test_stationary_robot_adds_nothing_to_the_store():
    config = load_mapping_config().with_section('loop_closure', enabled=False)
    mapper = SemanticMapper(config, LABELS)
    room = syn.World(np.array([[-5, -5, 5, -5], [5, -5, 5, 5], [5, 5, -5, 5], [-5, 5, -5, -5]],
                              float))
    for i in range(1, 300):
        t = i * DT
        mapper.add_odometry(t, Pose2D())
        mapper.add_scan(syn.simulate_scan(room, Pose2D(), t))
        mapper.add_posterior(posterior([0.7, 0.2, 0.1, 0.0], t))
    assert mapper.store.num_scans == 1 and mapper.store.num_events == 2
    assert mapper.stats.accepted['posterior_skipped_stationary'] == 298


def test_save_writes_every_file_and_they_load(tmp_path):
    world = syn.corridor_loop_world()
    truth = syn.loop_path(laps=0.25, step=0.1)
    mapper = drive(load_mapping_config(), truth, truth, world, np.random.default_rng(5))
    saved = mapper.save(tmp_path / 'maps' / 'run')
    smap = load_semantic_map(saved.header)
    np.testing.assert_array_equal(smap.label_map(), mapper.snapshot().label_map())
    occupancy = read_map_server(saved.occupancy_yaml)
    np.testing.assert_array_equal(occupancy.state, mapper.snapshot().occupancy_state())
    assert saved.labels_png.read_bytes()[:8] == b'\x89PNG\r\n\x1a\n'
    graph = read_pose_graph(saved.graph)
    assert len(graph.vertices) == mapper.num_keyframes
    lines = saved.trajectory.read_text().splitlines()
    assert len(lines) == len(truth)
    stamp, x, y = (float(v) for v in lines[-1].split()[:3])
    assert stamp == pytest.approx(len(truth) * 0.1)
    assert (x, y) == pytest.approx(tuple(truth[-1, :2]), abs=0.1)


def test_clear_keeps_the_map_frame():
    mapper = SemanticMapper(plain_config(), LABELS)
    observe(mapper, NS, scan([3.0], NS))
    observe(mapper, 2 * NS, scan([3.0], 2 * NS), pose=Pose2D(1.0, 0, 0))
    mapper.clear()
    assert not mapper.snapshot().occupancy_known.any() and mapper.num_keyframes == 0
    observe(mapper, 3 * NS, scan([3.0], 3 * NS), pose=Pose2D(1.5, 0, 0))
    assert mapper.keyframe_poses()[0, 0] == pytest.approx(1.5)


def test_robot_pose_is_odometry_carried_by_the_loop_closures(corridor_runs):
    world, truth, runs = corridor_runs
    closed, drifted = runs['closed'], runs['open']
    robot = closed.robot_pose()
    odometry = syn.drifting_odometry(truth, heading_bias=0.004, scale=1.01)
    assert robot.stamp_ns == len(truth) * DT
    # the raw odometry drifted metres away; the map-frame pose is back on the truth
    assert math.hypot(*(odometry[-1, :2] - truth[-1, :2])) > 2.0
    assert math.hypot(robot.pose.x - truth[-1, 0], robot.pose.y - truth[-1, 1]) < 0.3
    # it is the correction map <- odom applied to the newest odometry
    expected = closed.map_from_odom().compose(Pose2D(*odometry[-1]))
    assert robot.pose.as_array() == pytest.approx(expected.as_array(), abs=1e-9)
    # a proper covariance, smaller once loops closed than after the same drive without them
    cov = robot.covariance
    assert np.allclose(cov, cov.T) and np.all(np.linalg.eigvalsh(cov) > 0)
    open_cov = drifted.robot_pose().covariance
    assert np.trace(cov[:2, :2]) < 0.5 * np.trace(open_cov[:2, :2])


def test_robot_pose_before_and_between_keyframes():
    mapper = SemanticMapper(plain_config(), LABELS)
    assert mapper.robot_pose() is None
    mapper.add_odometry(NS, Pose2D(0.0, 0.0, 0.0))
    assert mapper.robot_pose() is None                      # no keyframe yet: no map frame
    observe(mapper, 2 * NS, scan([3.0], 2 * NS), pose=Pose2D(0.0, 0.0, 0.0))
    first = mapper.robot_pose()
    # odometry after the keyframe moves the pose and grows its uncertainty along the motion
    mapper.add_odometry(3 * NS, Pose2D(0.1, 0.0, 0.5))
    moved = mapper.robot_pose()
    assert moved.stamp_ns == 3 * NS
    assert (moved.pose.x, moved.pose.theta) == pytest.approx((0.1, 0.5))
    assert np.trace(moved.covariance) > np.trace(first.covariance)


def test_map_from_odom_is_for_the_raw_odometry_after_a_jump_and_survives_clear():
    """After an odometry reset the mapper keeps its own odometry continuous; map <- odom must
    still carry the *published* (raw) odometry onto the robot's map pose, and clear() must keep
    the robot where it was."""
    mapper = SemanticMapper(plain_config(), LABELS)
    observe(mapper, NS, scan([3.0], NS), pose=Pose2D(0.0, 0.0, 0.0))
    raw = Pose2D(-5.0, 3.0, 1.0)                     # the odometry source reset far away
    mapper.add_odometry(NS + 50_000_000, raw)
    moved = raw.compose(Pose2D(0.1, 0.0, 0.0))       # then drove 0.1 m straight on
    mapper.add_odometry(NS + 100_000_000, moved)
    robot = mapper.robot_pose()
    assert (robot.pose.x, robot.pose.y, robot.pose.theta) == pytest.approx((0.1, 0.0, 0.0))
    via_tf = robot.map_from_odom.compose(moved)      # what tf's map -> odom -> base gives
    assert via_tf.as_array() == pytest.approx(robot.pose.as_array(), abs=1e-9)
    assert mapper.map_from_odom().as_array() == pytest.approx(
        robot.map_from_odom.as_array(), abs=1e-12)
    mapper.clear()
    observe(mapper, 2 * NS, scan([3.0], 2 * NS), pose=moved)
    assert mapper.keyframe_poses()[0] == pytest.approx([0.1, 0.0, 0.0], abs=1e-9)
