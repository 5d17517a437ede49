"""The mapper under hostile input: validation before anything touches the grid or the graph,
rollback of a failed iSAM2 update or re-render, stamp outliers and input restarts, the
semantic_mapper console script on a bad config, and a seeded randomized stress test."""

from __future__ import annotations

import math
import subprocess
import sys
import time

import numpy as np
import pytest
from conftest import REPO_ROOT
from mapping_helpers import LABELS, NS, plain_config, scan, synthetic_drive

from semantic_nav.geometry import Pose2D
from semantic_nav.mapping import synthetic as syn
from semantic_nav.mapping.config import load_mapping_config
from semantic_nav.mapping.grid import GridLimitError, LayeredGrid
from semantic_nav.mapping.mapper import InputRejected, SemanticMapper
from semantic_nav.mapping.pose_graph import PoseGraph
from semantic_nav.mapping.scan_matching import MatchGates, ReferenceCloud, match
from semantic_nav.mapping.sequence import StampSequence
from semantic_perception.common.config import ConfigError
from semantic_perception.common.labels import load_label_set
from semantic_perception.common.posterior import PlacePosterior

OFFICE = load_label_set(domain='office')
#: 2033-05-18 03:33:20 UTC: a stamp from a clock gone wrong
Y2033 = 2_000_000_000 * NS


@pytest.fixture(scope='module')
def drive():
    """(stamp, true pose, scan, posterior) along 0.3 laps of the corridor loop at 10 Hz."""
    world = syn.corridor_loop_world()
    path = syn.loop_path(laps=0.3, step=0.1)
    return [(t, pose, the_scan, post) for _, t, pose, the_scan, post in
            synthetic_drive(world, path, OFFICE.names)]


class Recorder:
    """on_reject / log callbacks that remember what they got."""

    def __init__(self):
        self.rejected: list[str] = []
        self.problems: list[str] = []
        self.log: list[str] = []

    def reject(self, kind: str, problem: str) -> None:
        self.rejected.append(kind)
        self.problems.append(problem)

    def mapper(self, config=None) -> SemanticMapper:
        return SemanticMapper(config or load_mapping_config(), OFFICE, on_reject=self.reject,
                              log=self.log.append)


def feed(mapper: SemanticMapper, items, offset_ns: int = 0) -> list[str]:
    """Odometry, scan and posterior of each item (stamps shifted by ``offset_ns``); the kinds
    refused by raising."""
    refused = []
    for t, pose, the_scan, post in items:
        stamp = t + offset_ns
        for add, args in ((mapper.add_odometry, (stamp, pose)),
                          (mapper.add_scan, (_restamp(the_scan, stamp),)),
                          (mapper.add_posterior, (_restamp(post, stamp),))):
            try:
                add(*args)
            except InputRejected as exc:
                refused.append(exc.kind)
    return refused


def _restamp(item, stamp_ns: int):
    from dataclasses import replace

    return item if item.stamp_ns == stamp_ns else replace(item, stamp_ns=stamp_ns)


def consistent(mapper: SemanticMapper) -> None:
    """Keyframes, graph variables, estimate and rendered poses agree; iSAM2 answers."""
    n = mapper.num_keyframes
    assert mapper.graph.size == n == len(mapper.keyframe_poses()) == len(mapper._rendered)
    if n:
        assert np.all(np.isfinite(mapper.graph.marginal_covariance(n - 1)))
        robot = mapper.robot_pose()
        assert robot is not None and np.all(np.isfinite(robot.covariance))


# -- configuration ---------------------------------------------------------------------------

@pytest.mark.parametrize('text, key', [
    ('grid: {max_cells: 100000000000}', 'grid.max_cells'),
    ('grid: {extent: fixed, size: [5000, 5000]}', 'grid.size'),
    ('grid: {size: [2000, 2000]}', 'grid.size'),            # a growing grid's first extent
    ('grid: {origin: [1.0e+300, 0.0]}', 'grid.origin'),
    ('grid: {grow_margin: 1.0e+9}', 'grid.grow_margin'),
    ('association: {max_time_jump: 0}', 'association.max_time_jump'),
    ('association: {restart_confirmations: 1}', 'association.restart_confirmations'),
    ('association: {max_abs_coordinate: 1.0e+300}', 'association.max_abs_coordinate'),
    ('association: {max_gap: -1}', 'association.max_gap'),
    ('association: {max_pending: 100000000}', 'association.max_pending'),
    ('loop_closure: {max_window: [1000, 1000, 30]}', 'loop_closure.max_window'),
    ('scan_matching: {max_points: 10000000}', 'scan_matching.max_points'),
])
def test_config_values_have_sane_maxima(tmp_path, text, key):
    path = tmp_path / 'mapping.yaml'
    path.write_text(text + '\n')
    with pytest.raises(ConfigError) as info:
        load_mapping_config(path)
    assert info.value.key == key and str(path) in str(info.value)


def test_shipped_config_has_the_documented_time_rules():
    a = load_mapping_config().association
    assert (a.max_gap, a.max_abs_coordinate, a.max_time_jump, a.restart_confirmations) == (
        5.0, 1.0e5, 60.0, 5)


def test_grid_growth_is_checked_before_anything_is_allocated(monkeypatch):
    cfg = plain_config(grid={'extent': 'growing', 'max_cells': 1_000_000})
    grid = LayeredGrid(cfg, LABELS)
    grid.ensure_contains(-1.0, -1.0, 1.0, 1.0)
    before = (grid.occupancy, grid.origin_x, grid.origin_y, grid.version)
    with pytest.raises(GridLimitError) as info:
        grid.ensure_contains(-1.0, -1.0, 1.0e5, 1.0)
    assert info.value.key == 'grid.max_cells' and info.value.source == cfg.source
    assert str(info.value).startswith(f'{cfg.source}: grid.max_cells: ')
    assert (grid.occupancy, grid.origin_x, grid.origin_y, grid.version) == before
    # out of memory below max_cells: the same error, naming the file and key; grid untouched
    real_zeros = np.zeros

    def zeros(shape, *args, **kwargs):
        if np.prod(shape) > 200_000:
            raise MemoryError('Unable to allocate 2.3 GiB')
        return real_zeros(shape, *args, **kwargs)

    monkeypatch.setattr(np, 'zeros', zeros)
    with pytest.raises(GridLimitError, match='could not allocate.*lower grid.max_cells'):
        grid.ensure_contains(-1.0, -1.0, 60.0, 1.0)
    assert (grid.occupancy, grid.origin_x, grid.origin_y, grid.version) == before
    assert grid.known.shape == grid.layers.shape[:2] == grid.occupancy.shape


def test_a_runaway_beyond_max_cells_drops_scans_and_mapping_goes_on(tmp_path):
    rec = Recorder()
    cfg = plain_config(grid={'extent': 'growing', 'max_cells': 80_000})
    mapper = rec.mapper(cfg)
    stamps = iter(range(1, 10**6))
    out_and_back = [*np.arange(0.0, 60.0, 0.5), *np.arange(60.0, -0.5, -0.5)]
    for x in out_and_back:
        t = next(stamps) * NS
        mapper.add_odometry(t, Pose2D(float(x), 0.0, 0.0))
        mapper.add_scan(scan([3.0] * 90, t, angle_min=-math.pi / 4, increment=math.radians(1)))
    assert rec.rejected.count('scan_failed') > 10
    assert 'GridLimitError' in rec.problems[rec.rejected.index('scan_failed')]
    assert mapper.grid.shape[0] * mapper.grid.shape[1] <= 80_000
    consistent(mapper)
    assert mapper.stats.accepted['scan_integrated'] > 60      # out, and back again
    mapper.save(tmp_path / 'map')
    assert (tmp_path / 'map.semantic.yaml').is_file()


# -- odometry validation ---------------------------------------------------------------------

@pytest.mark.parametrize('stamp, pose', [
    (NS, Pose2D(1e15, 0.0, 0.0)), (NS, Pose2D(0.0, -1e300, 0.0)),
    (NS, Pose2D(math.nan, 0.0, 0.0)), (NS, Pose2D(0.0, 0.0, math.inf)),
    (-1, Pose2D()), (1.5, Pose2D()), (True, Pose2D()), (2**64, Pose2D()),
])
def test_impossible_odometry_and_poses_are_invalid(stamp, pose):
    mapper = SemanticMapper(plain_config(pose_graph={'use_absolute_poses': True}), LABELS)
    with pytest.raises(InputRejected) as info:
        mapper.add_odometry(stamp, pose)
    assert info.value.kind == 'odom_invalid'
    with pytest.raises(InputRejected) as info:
        mapper.add_absolute_pose(stamp, pose)
    assert info.value.kind == 'pose_invalid'
    assert mapper.latest_odometry_stamp is None


def test_a_long_gap_is_no_licence_to_teleport():
    rec = Recorder()
    mapper = rec.mapper(plain_config())
    mapper.add_odometry(NS, Pose2D())
    # 200 m in 50 s is a plausible 4 m/s, but beyond 5 m/s × min(50 s, max_gap 5 s) = 25 m
    mapper.add_odometry(51 * NS, Pose2D(200.0, 0.0, 0.0))
    assert rec.rejected == ['odom_jump'] and 'max_gap' in rec.problems[0]
    assert mapper.odometry_at(51 * NS).x == pytest.approx(0.0)
    mapper.add_odometry(52 * NS, Pose2D(201.0, 0.0, 0.0))       # 1 m/s from there: motion
    assert mapper.odometry_at(52 * NS).x == pytest.approx(1.0)
    mapper.add_odometry(60 * NS, Pose2D(220.0, 0.0, 0.0))       # 19 m in 8 s: still fine
    assert rec.rejected == ['odom_jump']


def test_the_400_km_message_after_100000_s_cannot_blow_up_the_mapper(drive, tmp_path):
    half = len(drive) // 2
    far_stamp = drive[half - 1][0] + 100_000 * NS
    far = Pose2D(drive[half - 1][1].x + 400_000.0, drive[half - 1][1].y, 0.0)
    # the defaults: beyond max_abs_coordinate, and far beyond max_time_jump
    rec = Recorder()
    mapper = rec.mapper()
    feed(mapper, drive[:half])
    with pytest.raises(InputRejected, match='max_abs_coordinate'):
        mapper.add_odometry(far_stamp, far)
    with pytest.raises(InputRejected) as info:
        mapper.add_odometry(far_stamp, Pose2D(far.x - 360_000.0, far.y, 0.0))
    assert info.value.kind == 'odom_time_jump'
    keyframes = mapper.num_keyframes
    assert feed(mapper, drive[half:]) == []
    assert mapper.num_keyframes > keyframes + 5
    consistent(mapper)
    # limits opened up: the message is in sequence, and a jump (no motion assumed)
    cfg = load_mapping_config().with_section('association', max_abs_coordinate=1.0e6,
                                             max_time_jump=2.0e5)
    rec = Recorder()
    mapper = rec.mapper(cfg)
    feed(mapper, drive[:half])
    before = mapper.robot_pose().pose
    mapper.add_odometry(far_stamp, far)
    assert rec.rejected == ['odom_jump']
    assert mapper.robot_pose().pose.distance_to(before) < 1e-9
    rest = [(t + 100_000 * NS, Pose2D(p.x + 400_000.0, p.y, p.theta), s, q)
            for t, p, s, q in drive[half:]]
    feed(mapper, rest)
    assert mapper.stats.rollbacks == 0 and mapper.num_keyframes > keyframes + 5
    assert mapper.grid.nbytes < 50e6
    consistent(mapper)
    mapper.save(tmp_path / 'map')


def test_a_guess_far_from_the_reference_builds_no_field(monkeypatch):
    rng = np.random.default_rng(3)
    points = rng.uniform(-5, 5, (200, 2))
    reference = ReferenceCloud(points, 0.05)

    def no_field(*args):
        raise AssertionError('a likelihood grid spanning 400 km was built')

    monkeypatch.setattr(ReferenceCloud, 'likelihood_grid', no_field)
    gates = MatchGates(10, 0.1, 0.0, 1.0, 0.0)
    result = match(points, reference, np.array([400_000.0, 0.0, 0.0]), (0.3, 0.3, 0.2),
                   0.05, math.radians(1), 10, 0.3, gates)
    assert not result.accepted and 'does not reach' in result.reason


# -- rollback ----------------------------------------------------------------------------------

def test_a_failing_isam2_update_is_rolled_back_and_mapping_goes_on(drive, monkeypatch, tmp_path):
    rec = Recorder()
    mapper = rec.mapper()
    half = len(drive) // 2
    feed(mapper, drive[:half])
    real_update = PoseGraph.update
    calls = []

    def failing_update(self, *args, **kwargs):
        calls.append(1)
        if len(calls) == 1:
            raise RuntimeError('injected failure')
        return real_update(self, *args, **kwargs)

    monkeypatch.setattr(PoseGraph, 'update', failing_update)
    keyframes = mapper.num_keyframes
    assert feed(mapper, drive[half:]) == []
    assert rec.rejected.count('scan_failed') == 1 and mapper.stats.rollbacks == 1
    assert 'injected failure' in rec.problems[rec.rejected.index('scan_failed')]
    assert mapper.num_keyframes > keyframes + 5
    consistent(mapper)
    saved = mapper.save(tmp_path / 'map')
    assert saved.header.is_file()


def test_a_failure_between_adding_factors_and_solving_leaves_no_stray_factor(drive,
                                                                             monkeypatch):
    """What the tester saw: scan matching ran out of memory after the keyframe's variable and
    odometry factor were added but before iSAM2 got them; the next robot_pose asked iSAM2 for
    a key it never had. Now the unsent items are dropped with the keyframe."""
    rec = Recorder()
    mapper = rec.mapper()
    half = len(drive) // 2
    feed(mapper, drive[:half])
    real_match = SemanticMapper._sequential_match
    fired = []

    def out_of_memory(self, key, poses):
        if not fired:
            fired.append(key)
            raise MemoryError('Unable to allocate 23.3 GiB for an array with shape '
                              '(8000583, 391) and data type int64')
        return real_match(self, key, poses)

    monkeypatch.setattr(SemanticMapper, '_sequential_match', out_of_memory)
    keyframes = mapper.num_keyframes
    j = half
    while not fired:
        feed(mapper, drive[j:j + 1])
        j += 1
    assert mapper.num_keyframes == keyframes and mapper.graph.stats.rollbacks == 1
    assert 'nothing had changed yet' not in rec.problems[-1]
    consistent(mapper)                      # robot_pose and the marginal of the last key work
    assert feed(mapper, drive[j:]) == []
    assert mapper.num_keyframes > keyframes + 3
    consistent(mapper)


class _BreakingISAM2:
    """Delegates to a real iSAM2 but fails after its update, as GTSAM did with a Bayes tree
    left inconsistent."""

    def __init__(self, real):
        self.real = real

    def update(self, *args):
        self.real.update(*args)
        raise IndexError('Requested the BayesTree clique for a key that is not in the '
                         'BayesTree')

    def __getattr__(self, name):
        return getattr(self.real, name)


def test_a_bayes_tree_broken_inside_isam2_is_rebuilt(drive, tmp_path):
    rec = Recorder()
    mapper = rec.mapper()
    half = len(drive) // 2
    feed(mapper, drive[:half])
    keyframes = mapper.num_keyframes
    poses = mapper.keyframe_poses()
    mapper.graph._isam = _BreakingISAM2(mapper.graph._isam)
    j = half
    while mapper.stats.rollbacks == 0:
        feed(mapper, drive[j:j + 1])
        j += 1
    assert rec.rejected.count('scan_failed') == 1 and 'BayesTree' in rec.problems[-1]
    assert mapper.num_keyframes == keyframes
    assert mapper.graph.stats.rollbacks == 1
    assert not isinstance(mapper.graph._isam, _BreakingISAM2)    # a fresh iSAM2
    # one Gauss-Newton step from the incremental estimate: micrometres apart
    np.testing.assert_allclose(mapper.keyframe_poses(), poses, atol=1e-4)
    consistent(mapper)
    assert feed(mapper, drive[j:]) == []
    assert mapper.num_keyframes > keyframes + 3
    consistent(mapper)
    mapper.save(tmp_path / 'map')


def _break_the_first_rerender(monkeypatch) -> list:
    real_rerender = SemanticMapper.rerender
    fired = []

    def half_done_rerender(self, estimate):
        if not fired:
            fired.append(1)
            self.grid.clear()                    # the damage a failure half-way leaves
            raise MemoryError('injected failure while re-rendering')
        return real_rerender(self, estimate)

    monkeypatch.setattr(SemanticMapper, 'rerender', half_done_rerender)
    return fired


def _grid(mapper):
    return (mapper.grid.occupancy.copy(), mapper.grid.known.copy(), mapper.grid.layers.copy())


def _same_grid(mapper, grid) -> None:
    np.testing.assert_array_equal(mapper.grid.occupancy, grid[0])
    np.testing.assert_array_equal(mapper.grid.known, grid[1])
    np.testing.assert_array_equal(mapper.grid.layers, grid[2])


def test_a_failing_rerender_restores_the_grid_bit_for_bit(drive, monkeypatch, tmp_path):
    rec = Recorder()
    mapper = rec.mapper()
    half = len(drive) // 2
    feed(mapper, drive[:half])
    fired = _break_the_first_rerender(monkeypatch)
    j = half
    while not fired:
        grid = _grid(mapper)
        keyframes = mapper.num_keyframes
        feed(mapper, drive[j:j + 1])
        j += 1
    assert rec.rejected.count('scan_failed') == 1 and mapper.num_keyframes == keyframes
    assert 'grid re-rendered' in rec.problems[-1]
    _same_grid(mapper, grid)
    consistent(mapper)
    before = mapper.stats.accepted['scan_integrated']
    assert feed(mapper, drive[j:]) == []
    assert mapper.stats.accepted['scan_integrated'] > before + 5
    consistent(mapper)
    mapper.save(tmp_path / 'map')


def test_a_failing_deferred_rerender_is_rolled_back_and_retried(drive, monkeypatch, tmp_path):
    rec = Recorder()
    mapper = SemanticMapper(load_mapping_config(), OFFICE, on_reject=rec.reject,
                            log=rec.log.append, defer_rerender=True)
    half = len(drive) // 2
    feed(mapper, drive[:half])
    fired = _break_the_first_rerender(monkeypatch)
    j = half
    # deferred re-renders happen at the next map read (settle): the failure happens there
    while not fired:
        feed(mapper, drive[j:j + 1])
        j += 1
        grid = _grid(mapper)
        mapper.settle()
    assert rec.rejected.count('rerender_failed') == 1
    assert 'grid re-rendered' in rec.problems[-1]
    _same_grid(mapper, grid)
    assert mapper._rerender_pending          # retried at the next read
    mapper.settle()
    assert not mapper._rerender_pending and rec.rejected.count('rerender_failed') == 1
    consistent(mapper)
    assert feed(mapper, drive[j:]) == []
    # the result of the deferred mapper equals an eager one's on the same drive
    eager = SemanticMapper(load_mapping_config(), OFFICE)
    monkeypatch.undo()
    feed(eager, drive)
    np.testing.assert_allclose(mapper.keyframe_poses(), eager.keyframe_poses(), atol=1e-9)
    assert mapper.snapshot().geometry == eager.snapshot().geometry
    _same_grid(mapper, _grid(eager))      # the cells too, once the deferred re-render ran
    mapper.save(tmp_path / 'map')


# -- time ----------------------------------------------------------------------------------------

def test_stamp_sequence_rules():
    seq = StampSequence(max_jump_ns=10, confirmations=3)
    assert seq.in_sequence(5)
    seq.accept(100)
    assert seq.in_sequence(110) and not seq.in_sequence(111) and not seq.in_sequence(100)
    assert seq.hold(5000) is None              # an outlier far ahead ...
    seq.accept(101)                            # ... discarded by the next in-sequence stamp
    assert seq.held == 0
    assert seq.hold(3) is None and seq.hold(5) is None
    assert seq.hold(50) is None and seq.held == 1   # does not continue the run: a new one
    assert seq.hold(55) is None and seq.hold(60) == [(50, None), (55, None), (60, None)]
    with pytest.raises(ValueError):
        StampSequence(0, 3)


def test_one_odometry_message_from_2033_is_an_outlier(drive):
    rec = Recorder()
    mapper = rec.mapper()
    half = len(drive) // 2
    feed(mapper, drive[:half])
    with pytest.raises(InputRejected) as info:
        mapper.add_odometry(Y2033, drive[half][1])
    assert info.value.kind == 'odom_time_jump' and 'max_time_jump' in info.value.problem
    keyframes = mapper.num_keyframes
    assert feed(mapper, drive[half:]) == []
    assert mapper.stats.input_restarts == 0 and 'input_restart' not in rec.rejected
    assert mapper.num_keyframes > keyframes + 5
    assert mapper.robot_pose().stamp_ns == drive[-1][0]
    assert mapper.latest_odometry_stamp == drive[-1][0]


def test_one_scan_posterior_or_pose_from_2033_is_an_outlier(drive):
    rec = Recorder()
    cfg = load_mapping_config().with_section('pose_graph', use_absolute_poses=True)
    mapper = rec.mapper(cfg)
    half = len(drive) // 2
    feed(mapper, drive[:half])
    t, pose, the_scan, post = drive[half]
    for call, kind in [(lambda: mapper.add_scan(_restamp(the_scan, Y2033)), 'scan_time_jump'),
                       (lambda: mapper.add_posterior(_restamp(post, Y2033)),
                        'posterior_time_jump'),
                       (lambda: mapper.add_absolute_pose(Y2033, pose), 'pose_time_jump')]:
        with pytest.raises(InputRejected) as info:
            call()
        assert info.value.kind == kind
    integrated = mapper.stats.accepted['scan_integrated'], \
        mapper.stats.accepted['posterior_integrated']
    assert feed(mapper, drive[half:]) == []
    assert mapper.stats.accepted['scan_integrated'] > integrated[0] + 5
    assert mapper.stats.accepted['posterior_integrated'] > integrated[1] + 5
    assert mapper.stats.input_restarts == 0


def test_a_first_message_from_2033_is_left_behind_after_n_agree(drive):
    rec = Recorder()
    mapper = rec.mapper()
    mapper.add_odometry(Y2033, Pose2D())
    refused = feed(mapper, drive)
    n = mapper.config.association.restart_confirmations
    assert refused.count('odom_out_of_order') == n - 1
    assert mapper.stats.input_restarts == 1 and rec.rejected.count('input_restart') == 1
    assert mapper.latest_odometry_stamp == drive[-1][0]
    assert mapper.num_keyframes > 10
    consistent(mapper)


def test_a_looped_bag_restarts_the_input_and_keeps_the_map(drive, tmp_path):
    rec = Recorder()
    mapper = SemanticMapper(load_mapping_config(), OFFICE, log=rec.log.append)
    half = len(drive) // 2
    feed(mapper, drive[:half])
    keyframes = mapper.num_keyframes
    before = mapper.robot_pose()
    # the bag plays again from its start: stamps and odometry go back to the beginning
    refused = feed(mapper, drive[:half])
    n = mapper.config.association.restart_confirmations
    assert refused.count('odom_out_of_order') == n - 1
    assert set(refused) <= {'odom_out_of_order', 'scan_stale', 'posterior_stale',
                            'posterior_time_jump'}
    assert mapper.stats.input_restarts == 1 and mapper.stats.rejected['input_restart'] == 1
    restarts = [line for line in rec.log if 'input_restart' in line]
    assert len(restarts) == 1 and 'went back' in restarts[0]
    # the map and the pose graph were kept and the new segment was mapped onto them
    assert mapper.num_keyframes > keyframes + 5
    consistent(mapper)
    robot = mapper.robot_pose()
    assert robot.stamp_ns == drive[half - 1][0]
    # attached at the current pose: the first held odometry continued from `before`
    first = mapper._keyframes[keyframes]
    assert Pose2D(*mapper.keyframe_poses()[keyframes]).distance_to(before.pose) < 1.5
    assert first.stamp_ns < before.stamp_ns
    assert mapper.stats.rollbacks == 0
    mapper.save(tmp_path / 'map')


def test_a_reordered_message_is_refused_and_is_no_restart():
    rec = Recorder()
    mapper = rec.mapper(plain_config())
    for i in range(20):
        t = NS + i * 100_000_000
        mapper.add_odometry(t, Pose2D(0.01 * i, 0.0, 0.0))
        if i % 5 == 4:
            with pytest.raises(InputRejected) as info:
                mapper.add_odometry(t - 50_000_000, Pose2D(0.01 * i, 0.0, 0.0))
            assert info.value.kind == 'odom_out_of_order'
    assert mapper.stats.input_restarts == 0 and mapper.stats.accepted['odom'] == 20


def test_a_scan_stamped_ahead_of_the_odometry_cannot_hold_back_the_stream(drive):
    rec = Recorder()
    mapper = rec.mapper()
    half = len(drive) // 2
    feed(mapper, drive[:half])
    t, _, the_scan, _ = drive[half]
    mapper.add_scan(_restamp(the_scan, t + 30 * NS))    # within max_time_jump: it waits
    integrated = mapper.stats.accepted['scan_integrated']
    refused = feed(mapper, drive[half:])
    n = mapper.config.association.restart_confirmations
    assert refused == ['scan_stale'] * (n - 1)
    assert mapper.stats.input_restarts == 1 and 'scan_no_odometry' in rec.rejected
    assert mapper.stats.accepted['scan_integrated'] > integrated + 5


# -- the console script ----------------------------------------------------------------------

@pytest.mark.ros
@pytest.mark.parametrize('param, text, key', [
    ('config_file', 'version: 1\ngrid: {max_cells: 100000000000}\n', 'grid.max_cells'),
    ('config_file', 'version: 1\ngrid: {extent: fixed, size: [5000, 5000]}\n', 'grid.size'),
    ('config_file', 'version: 1\nassociation: {max_time_jump: -3}\n',
     'association.max_time_jump'),
    ('labels_file', 'version: 1\ndomains: {office: 3}\n', 'domains.office'),
])
def test_semantic_mapper_reports_a_bad_config_in_one_line(tmp_path, param, text, key):
    path = tmp_path / 'bad.yaml'
    path.write_text(text)
    result = subprocess.run([sys.executable, '-m', 'semantic_nav.ros.semantic_mapper',
                             '--ros-args', '-p', f'{param}:={path}'],
                            capture_output=True, text=True, timeout=120, cwd=REPO_ROOT)
    assert result.returncode == 2, result.stderr
    ours = [line for line in result.stderr.splitlines()
            if line.startswith('semantic_mapper: error:')]
    assert len(ours) == 1 and f'{path}: {key}: ' in ours[0], result.stderr
    assert 'Traceback' not in result.stderr


@pytest.mark.ros
def test_the_node_survives_a_malformed_burst_and_a_looped_bag(ros_context, tmp_path):
    """Through the middleware: a drive, a burst of malformed and far-future messages, more
    drive, then the same drive again from its first stamp (a looped bag). The node keeps
    mapping, counts the restart once, and still answers save_map."""
    from conftest import spin_until
    from nav_msgs.msg import Odometry
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.node import Node
    from rclpy.parameter import Parameter
    from sensor_msgs.msg import LaserScan
    from std_srvs.srv import Trigger

    from semantic_nav.ros.mapping_conversions import odometry_to_msg, scan_to_msg
    from semantic_nav.ros.semantic_mapper import SemanticMapperNode
    from semantic_perception.ros.conversions import PLACE_POSTERIOR_MSG, posterior_to_msg

    node = SemanticMapperNode(context=ros_context, parameter_overrides=[
        Parameter('domain', value='office'), Parameter('publish_period', value=0.2),
        Parameter('save_path', value=str(tmp_path / 'saved' / 'office'))])
    robot = Node('robot', context=ros_context)
    scan_pub = robot.create_publisher(LaserScan, 'scan', 50)
    odom_pub = robot.create_publisher(Odometry, 'odom', 100)
    post_pub = robot.create_publisher(PLACE_POSTERIOR_MSG, 'place_posterior', 50)
    save = robot.create_client(Trigger, 'semantic_mapper/save_map')
    executor = SingleThreadedExecutor(context=ros_context)
    executor.add_node(node)
    executor.add_node(robot)
    world = syn.corridor_loop_world()
    steps = list(synthetic_drive(world, syn.loop_path(laps=0.12, step=0.1), OFFICE.names))

    def play(items, label):
        for _, t, pose, the_scan, post in items:
            before = node.health.counts['scan'] + sum(node.health.rejected.values())
            odom_pub.publish(odometry_to_msg(t, pose))
            scan_pub.publish(scan_to_msg(the_scan))
            post_pub.publish(posterior_to_msg(post))
            # best effort scans: let each arrive before the next
            spin_until(executor, lambda b=before: node.health.counts['scan'] + sum(
                node.health.rejected.values()) > b, timeout_s=2.0)
        spin_until(executor, lambda: False, timeout_s=0.3)
        return node.mapper.num_keyframes

    try:
        assert spin_until(executor, lambda: scan_pub.get_subscription_count() > 0
                          and post_pub.get_subscription_count() > 0
                          and odom_pub.get_subscription_count() > 0)
        half = len(steps) // 2
        first = play(steps[:half], 'first half')
        # the burst: odometry from 2033, at 1e300 m, NaN; a scan from 2033; a bad scan; a
        # posterior of other classes
        _, t, pose, the_scan, post = steps[half]
        for bad in (odometry_to_msg(Y2033, pose), odometry_to_msg(t, Pose2D(1e300, 0.0, 0.0)),
                    odometry_to_msg(t, Pose2D(math.nan, 0.0, 0.0))):
            odom_pub.publish(bad)
        far_scan = scan_to_msg(_restamp(the_scan, Y2033))
        broken = scan_to_msg(the_scan)
        broken.intensities = [1.0, 2.0]
        for bad in (far_scan, broken):
            scan_pub.publish(bad)
        post_pub.publish(posterior_to_msg(PlacePosterior(t, 'camera', ('a', 'b'),
                                                         np.array([0.5, 0.5]))))
        assert spin_until(executor, lambda: node.health.rejected['odom_time_jump'] >= 1
                          and node.health.rejected['scan_time_jump'] >= 1, timeout_s=5.0), \
            dict(node.health.rejected)
        second = play(steps[half:], 'second half')
        assert second > first + 3 and node.mapper.stats.input_restarts == 0
        # the bag loops: the same drive from its first stamp again
        third = play(steps, 'loop')
        assert node.health.rejected['input_restart'] == 1, dict(node.health.rejected)
        assert third > second + 3
        # the last odometry message may still be queued on a loaded machine
        assert spin_until(executor, lambda: node.mapper.latest_odometry_stamp == steps[-1][1],
                          timeout_s=5.0), node.mapper.latest_odometry_stamp
        assert node.health.rejected.get('scan_failed', 0) == 0
        consistent(node.mapper)
        assert save.wait_for_service(timeout_sec=5.0)
        future = save.call_async(Trigger.Request())
        assert spin_until(executor, future.done)
        assert future.result().success, future.result().message
        assert (tmp_path / 'saved' / 'office.semantic.yaml').is_file()
    finally:
        executor.shutdown()
        node.destroy_node()
        robot.destroy_node()


# -- randomized stress -----------------------------------------------------------------------

def _random_input(rng: np.random.Generator, t_ns: int, near: Pose2D, names: tuple[str, ...]):
    """One random call: (method name, args), mostly malformed or out of place; half of the
    poses are plausible ones near ``near``."""
    def stamp():
        choice = rng.integers(6)
        return [t_ns + int(rng.normal(0, 2e8)), int(rng.integers(0, 2**63 - 1)), -5,
                t_ns - int(rng.integers(0, 10**12)), Y2033 + int(rng.integers(10**9)),
                t_ns + int(rng.integers(1, 10**8))][choice]

    def number():
        return float(rng.choice([np.nan, np.inf, -np.inf, 1e300, -1e15, 0.0,
                                 rng.normal(0, 5), rng.normal(0, 1e6)]))

    def pose():
        if rng.random() < 0.5:
            return Pose2D(near.x + rng.normal(0, 1), near.y + rng.normal(0, 1),
                          near.theta + rng.normal(0, 0.5))
        return Pose2D(number(), number(), number())

    kind = rng.integers(4)
    if kind == 0:
        return 'add_odometry', (stamp(), pose())
    if kind == 1:
        n = int(rng.integers(1, 400))
        ranges = rng.choice([np.nan, np.inf, -np.inf, -1.0, 0.0, 1e30, 3.0, 0.01], n) \
            if rng.random() < 0.5 else rng.uniform(-5, 60, n)
        increment = float(rng.choice([1e-4, 0.01, 2 * math.pi / n, -0.01]))
        s = max(0, stamp())
        return 'add_scan', (scan(ranges, s, angle_min=float(rng.uniform(-4, 4)),
                                 increment=increment, range_min=float(rng.uniform(0, 0.5)),
                                 range_max=float(rng.choice([1.0, 30.0, 1e30]))),)
    if kind == 2:
        labels = names if rng.random() < 0.7 else tuple(rng.permutation(names))[:-1]
        p = rng.dirichlet(np.ones(len(labels)))
        if rng.random() < 0.3:
            p = np.zeros(len(labels))
            p[int(rng.integers(len(labels)))] = 1.0
        return 'add_posterior', (PlacePosterior(max(0, stamp()), 'camera', labels, p),)
    covariances = [None, np.zeros((3, 3)), np.full((3, 3), np.nan), -np.eye(3),
                   np.diag([1e-30, 1e30, 1.0]), rng.normal(0, 1, (3, 3)), np.eye(3) * 0.01]
    cov = covariances[int(rng.integers(len(covariances)))]
    return 'add_absolute_pose', (stamp(), pose(), cov)


def test_randomized_hostile_inputs_never_break_the_mapper(drive, tmp_path):
    """A few thousand random and malformed inputs interleaved with a valid drive (seeded,
    bounded time): nothing but InputRejected comes out, the mapper stays consistent, and the
    rest of the drive, fed cleanly afterwards, is mapped."""
    from semantic_nav.mapping.scan import ScanError

    rng = np.random.default_rng(20260301)
    cfg = load_mapping_config().with_section('pose_graph', use_absolute_poses=True)
    rec = Recorder()
    mapper = rec.mapper(cfg)
    hostile_part, clean_part = drive[:2 * len(drive) // 3], drive[2 * len(drive) // 3:]
    feed(mapper, hostile_part[:10])              # a valid stream first, then the garbage
    hostile_part = hostile_part[10:]
    deadline = time.monotonic() + 120.0
    hostile = 0
    for t, pose, the_scan, post in hostile_part:
        if time.monotonic() > deadline:
            break
        for _ in range(int(rng.integers(20, 50))):
            try:
                name, args = _random_input(rng, t, pose, OFFICE.names)
            except (ScanError, ValueError):
                continue                           # not even a valid record: never reaches us
            hostile += 1
            try:
                getattr(mapper, name)(*args)
            except InputRejected:
                pass
        feed(mapper, [(t, pose, the_scan, post)])
    assert hostile > 3000
    consistent(mapper)
    keyframes, integrated = mapper.num_keyframes, mapper.stats.accepted['scan_integrated']
    feed(mapper, clean_part)
    mapper.flush()
    consistent(mapper)
    assert mapper.num_keyframes > keyframes + 5
    assert mapper.stats.accepted['scan_integrated'] > integrated + 0.3 * len(clean_part)
    assert np.count_nonzero(mapper.snapshot().occupancy_state() == 100) > 50
    mapper.save(tmp_path / 'map')
