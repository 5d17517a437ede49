"""Semantic mapping speed: grid updates, re-rendering after a loop closure, iSAM2 updates.

Figures (targets from issues 4 and 13):
* the raw MIT CSAIL log mapped as `semantic-nav map-carmen` does (424 s of data) [s, x real
  time] and its ATE against the corrected log [m];
* branch and bound against the exhaustive correlative search over the same loop-closure
  window, on the CSAIL closures' submaps, in the same run (same best score, evaluations and
  time ratios);
* drift recovery: the corrected ACES (and, without --quick, Intel) logs with drift added to
  their poses, mapped back [m ATE]: mean and max over 8 drift seeds (target on the mean; a
  single draw is chaotic, see ``bench_drift_recovery``), and the seed-7 draw;
* laser odometry alone on the Deutsches Museum ROS 1 bag (no odometry, 35 Hz) [x real time];
* scan updates/s into a 13-class grid at 0.05 m (60° camera FOV, 5 m semantic range,
  360-beam scans in a synthetic building), through the compiled kernel the mapper uses, and
  a pure-numpy implementation of the same update measured in the same run (the baseline);
* end-to-end mapper ingest (odometry + scan + posterior per frame, keyframes, iSAM2) [frames/s];
* full re-render after a loop closure that moves all of 2,000 keyframes [s], and an
  incremental one where the last 1 % moved [s];
* iSAM2 update per keyframe, mean over the 3,500 keyframes of the real M3500 graph fed
  incrementally through the mapper's PoseGraph (loop edges robust) [ms], and its final chi²;
* observation-store memory per metre driven [kB/m];
* map publication on a 2-million-cell, 5-class map: the per-cell reductions the map topics
  need (trinary occupancy, layer percentages, label map) through the compiled kernels, the same
  reductions in numpy (the implementation they replaced, measured in the same run), and the
  whole message build of the node (occupancy + layer grids + label markers) [s].

The machine is shared (2 cores, several engineers): figures can be depressed by other work.
"""

from __future__ import annotations

import math
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).parent))
from benchlib import Bench, time_call

REPO = Path(__file__).resolve().parents[1]


def numpy_scan_update(occ, layers, origin, res, pose, angles, lengths, vector, hfov, sem_range,
                      l_hit, l_miss, o_min, o_max, s_min, s_max):
    """The same update in plain numpy: rays sampled at res/4, cells de-duplicated with
    np.unique (the straightforward vectorised implementation the kernel replaces)."""
    h, w = occ.shape
    a = pose[2] + angles
    lengths = np.abs(lengths)
    steps = np.arange(0.0, lengths.max() + res, res / 4)
    r = steps[None, :]
    keep = r < lengths[:, None]
    xs = pose[0] + r * np.cos(a)[:, None]
    ys = pose[1] + r * np.sin(a)[:, None]
    cols = np.floor((xs - origin[0]) / res).astype(np.int64)
    rows = np.floor((ys - origin[1]) / res).astype(np.int64)
    ends_c = np.floor((pose[0] + lengths * np.cos(a) - origin[0]) / res).astype(np.int64)
    ends_r = np.floor((pose[1] + lengths * np.sin(a) - origin[1]) / res).astype(np.int64)
    hits = np.unique(ends_r * w + ends_c)
    free = np.unique((rows * w + cols)[keep])
    free = free[~np.isin(free, hits)]
    flat = occ.reshape(-1)
    flat[free] = np.maximum(flat[free] + l_miss, o_min)
    flat[hits] = np.minimum(flat[hits] + l_hit, o_max)
    in_view = np.abs((angles + math.pi) % (2 * math.pi) - math.pi) <= 0.5 * hfov
    sem_keep = keep & in_view[:, None] & (r <= sem_range)
    cells = np.unique((rows * w + cols)[sem_keep])
    cells = cells[~np.isin(cells, hits)]
    lay = layers.reshape(layers.shape[0], -1)
    lay[:, cells] = np.clip(lay[:, cells] + vector[:, None], s_min, s_max)


def building():
    """A synthetic building: the corridor loop plus rooms (walls up to ~15 m away)."""
    from semantic_nav.mapping.synthetic import corridor_loop_world

    return corridor_loop_world(width=40.0, height=24.0, corridor=6.0,
                               rng=np.random.default_rng(2), pillars=60)


def bench_scan_updates(bench: Bench) -> None:
    from semantic_nav.geometry import Pose2D
    from semantic_nav.mapping.config import load_mapping_config
    from semantic_nav.mapping.grid import LayeredGrid, evidence_vector
    from semantic_nav.mapping.scan import beam_lengths
    from semantic_nav.mapping.store import ObservationStore
    from semantic_nav.mapping.synthetic import loop_path, simulate_scan
    from semantic_nav.semantic_map import MapLabels
    from semantic_perception.common.labels import load_label_set

    labels = MapLabels.from_label_set(load_label_set(domain='campus'))
    assert len(labels) == 13
    cfg = load_mapping_config().with_section('grid', extent='fixed', origin=(-2.0, -2.0),
                                             size=(44.0, 28.0), resolution=0.05)
    world = building()
    path = loop_path(40.0, 24.0, 6.0, step=0.25, laps=1.0)
    rng = np.random.default_rng(0)
    n = 100 if bench.quick else 400
    picks = path[rng.choice(len(path), n)]
    scans = [simulate_scan(world, Pose2D(*p), 1, beams=360, range_max=20.0) for p in picks]
    lengths = [beam_lengths(s, cfg.occupancy)[0] for s in scans]
    vectors = [evidence_vector(rng.dirichlet(np.ones(13)), labels.prior, 1e-6) for _ in scans]
    mean_range = float(np.mean([np.abs(v[v != 0]).mean() for v in lengths]))

    grid = LayeredGrid(cfg, labels)
    store = ObservationStore(len(labels))
    events = []
    for s, ln, v in zip(scans, lengths, vectors):
        index = store.add_scan(len(events) // 2, np.zeros(3), s.angle_min, s.angle_increment, ln)
        events.append(store.add_occupancy_event(index))
        events.append(store.add_semantic_event(index, v))
    kf = np.asarray(picks, np.float64)   # one "keyframe" per scan at its pose
    grid.apply(store, np.array(events[:2]), kf)   # compile / warm up

    def kernel():
        for e in range(0, len(events), 2):
            grid.apply(store, np.array(events[e:e + 2]), kf)

    seconds = time_call(kernel, repeat=3 if bench.quick else 5)
    rate = n / seconds
    bench.add('scan updates, 13 classes, 0.05 m', rate, 'scans/s', '>= 1000',
              note=f'360 beams, mean range {mean_range:.1f} m, 60° FOV to 5 m; numba kernel')
    occ = np.zeros(grid.shape, np.float32)
    layers = np.zeros((13, *grid.shape), np.float32)
    angles = scans[0].angles()
    o, s_ = cfg.occupancy, cfg.semantic
    m = min(n, 60)

    def baseline():
        for p, ln, v in zip(picks[:m], lengths[:m], vectors[:m]):
            numpy_scan_update(occ, layers, (grid.origin_x, grid.origin_y), 0.05, p, angles, ln,
                              v, s_.hfov, s_.max_range, o.log_hit, o.log_miss, o.log_min,
                              o.log_max, s_.clamp_min, s_.clamp_max)

    base_rate = m / time_call(baseline, repeat=3)
    bench.add('scan updates, numpy baseline', base_rate, 'scans/s',
              note='same update, rays sampled at res/4 + np.unique')
    bench.add('kernel speed-up over numpy', rate / base_rate, 'x')


def bench_ingest_and_rerender(bench: Bench) -> None:
    from semantic_nav.geometry import Pose2D
    from semantic_nav.mapping.config import load_mapping_config
    from semantic_nav.mapping.mapper import SemanticMapper
    from semantic_nav.mapping.synthetic import (
        drifting_odometry,
        loop_path,
        region_posterior,
        simulate_scan,
    )
    from semantic_perception.common.labels import load_label_set

    labels = load_label_set(domain='campus')
    world = building()
    keyframes = 500 if bench.quick else 2000
    # default gating: a keyframe every 0.5 m (0.6 m at 0.1 m steps), scans integrated every
    # 0.2 m; the path is long enough for the requested number of keyframes
    laps = keyframes * 0.6 / (2 * (34.0 + 18.0))
    truth = loop_path(40.0, 24.0, 6.0, step=0.1, laps=laps + 0.1)
    odometry = drifting_odometry(truth, heading_bias=0.0005)
    cfg = load_mapping_config().with_section('scan_matching', enabled=False) \
        .with_section('loop_closure', enabled=False)
    mapper = SemanticMapper(cfg, labels)
    rng = np.random.default_rng(1)
    start = time.perf_counter()
    frames = 0
    for i, (p, q) in enumerate(zip(truth, odometry)):
        t = (i + 1) * 100_000_000
        scan = simulate_scan(world, Pose2D(*p), t, beams=360, range_max=20.0, noise=0.01,
                             rng=rng)
        mapper.add_odometry(t, Pose2D(*q))
        mapper.add_scan(scan)
        mapper.add_posterior(region_posterior(world, Pose2D(*p), labels.names, t))
        frames += 1
        if mapper.num_keyframes >= keyframes:
            break
    elapsed = time.perf_counter() - start
    bench.add('mapper ingest (odom+scan+posterior)', frames / elapsed, 'frames/s',
              note=f'{frames} frames incl. scan simulation; no scan matching')
    kf = mapper.num_keyframes
    poses = mapper.keyframe_poses()
    stats = mapper.stats
    bench.add('stored scans / semantic events', mapper.store.num_scans, 'scans',
              note=f'{stats.accepted["posterior_integrated"]} semantic events, '
                   f'{kf} keyframes')
    travelled = float(np.sum(np.hypot(*np.diff(truth[:frames, :2], axis=0).T)))
    bench.add('observation store per metre', mapper.store.nbytes / 1e3 / travelled, 'kB/m',
              note=f'{mapper.store.nbytes / 1e6:.1f} MB for {travelled:.0f} m')

    # a loop closure that bends the whole trajectory: every keyframe moves
    def bent(scale):
        angle = scale * np.linspace(0.0, 1.0, kf)
        c, s = np.cos(angle), np.sin(angle)
        centre = poses[0, :2]
        d = poses[:, :2] - centre
        out = poses.copy()
        out[:, 0] = centre[0] + c * d[:, 0] - s * d[:, 1]
        out[:, 1] = centre[1] + s * d[:, 0] + c * d[:, 1]
        out[:, 2] = poses[:, 2] + angle
        return out

    full = []
    for r in range(3 if bench.quick else 5):
        full.append(mapper.rerender(bent(0.02 * (r + 1) * (-1) ** r)))
    bench.add(f're-render after loop closure, {kf} keyframes', float(np.median(full)), 's',
              '<= 2', note=f'all moved; {mapper.store.num_events} events')


def bench_incremental_rerender(bench: Bench) -> None:
    """Incremental re-rendering pays off when the moved keyframes see only part of the map:
    one lap of a 60 m × 40 m office floor with 2.5 m corridors."""
    from semantic_nav.geometry import Pose2D
    from semantic_nav.mapping.config import load_mapping_config
    from semantic_nav.mapping.mapper import SemanticMapper
    from semantic_nav.mapping.synthetic import (
        corridor_loop_world,
        loop_path,
        region_posterior,
        simulate_scan,
    )
    from semantic_perception.common.labels import load_label_set

    labels = load_label_set(domain='campus')
    world = corridor_loop_world(60.0, 40.0, 2.5, rng=np.random.default_rng(4), pillars=120)
    truth = loop_path(60.0, 40.0, 2.5, step=0.1, laps=0.5 if bench.quick else 1.0)
    cfg = load_mapping_config().with_section('scan_matching', enabled=False) \
        .with_section('loop_closure', enabled=False)
    mapper = SemanticMapper(cfg, labels)
    rng = np.random.default_rng(0)
    for i, p in enumerate(truth):
        t = (i + 1) * 100_000_000
        mapper.add_odometry(t, Pose2D(*p))
        mapper.add_scan(simulate_scan(world, Pose2D(*p), t, beams=360, range_max=20.0,
                                      rng=rng))
        mapper.add_posterior(region_posterior(world, Pose2D(*p), labels.names, t))
    kf = mapper.num_keyframes
    times = {}
    for frac in (0.01, 1.0):
        samples = []
        for r in range(3):
            moved = mapper._rendered.copy()
            moved[int((1.0 - frac) * kf):, 0] += 0.05 * (r + 1) * (-1) ** r
            samples.append(mapper.rerender(moved))
        times[frac] = float(np.median(samples))
    bench.add(f're-render, 1 % of {kf} keyframes moved', times[0.01], 's',
              note=f'office floor; all moved: {times[1.0]:.3f} s '
                   f'({times[1.0] / times[0.01]:.1f}x longer)')

CARMEN = REPO / 'test' / 'data' / 'carmen'
DEUTSCHES_MUSEUM = REPO / 'test' / 'data' / 'rosbag1' / 'b0-2014-07-21-12-42-53-short.bag'


def _map_carmen(log, odometry_log=None):
    """(mapper, wall s, CPU s): ``odometry_log``'s poses (default: the log's) through the
    mapper with the shipped config, the final re-render included."""
    from semantic_nav.mapping.commands import carmen_config, feed_carmen
    from semantic_nav.mapping.config import load_mapping_config
    from semantic_nav.mapping.mapper import SemanticMapper
    from semantic_perception.common.labels import load_label_set

    mapper = SemanticMapper(carmen_config(load_mapping_config(), log), load_label_set(),
                            defer_rerender=True)
    start, cpu = time.perf_counter(), time.process_time()
    feed_carmen(mapper, odometry_log or log)
    mapper.settle()
    return mapper, time.perf_counter() - start, time.process_time() - cpu


def bench_csail(bench: Bench):
    """The raw MIT CSAIL log as `semantic-nav map-carmen` maps it; returns the mapper."""
    from semantic_nav.mapping.carmen import read_carmen_log
    from semantic_nav.mapping.commands import compare_with_reference

    log = read_carmen_log(CARMEN / 'mit-csail.clf.gz')
    reference = read_carmen_log(CARMEN / 'csail-corrected.log.gz')
    duration = (log.scans[-1].scan.stamp_ns - log.scans[0].scan.stamp_ns) / 1e9
    mapper, wall, cpu = _map_carmen(log)
    _, error, _ = compare_with_reference(log, reference, mapper.scan_trajectory()[1])
    s = mapper.stats
    note = (f'{duration:.0f} s of data, {len(log.scans)} scans, {mapper.num_keyframes} '
            f'keyframes, {len(mapper.loop_closures)} closures from {s.loop_attempts} attempts')
    bench.add('CSAIL map-carmen, mapping', wall, 's', '<= 11', note=f'{note}; {cpu:.1f} s CPU')
    bench.add('CSAIL map-carmen speed', duration / wall, 'x real time', '>= 40',
              note=f'{duration / cpu:.0f}x in CPU time')
    bench.add('CSAIL ATE rms vs the corrected log', error.rms, 'm', '<= 0.20',
              note=f'max {error.max:.2f} m, heading rms {math.degrees(error.heading_rms):.1f}°')
    return mapper


#: Seeds of the drift added to the logs: one recovered map per seed and case.
DRIFT_SEEDS = tuple(range(1, 9))
#: The drift seed of the former single figure, one of :data:`DRIFT_SEEDS`: its map's ATE is
#: printed on its own as well.
FORMER_DRIFT_SEED = 7


def bench_drift_recovery(bench: Bench) -> None:
    """Corrected Intel / ACES logs with drift added to their poses, mapped back.

    One case's ATE from a single drift draw is chaotic: moving every drifted pose by a few
    nanometres flips some gate decisions and moves ACES case 2 between 0.22 and 0.27 m
    (docs/mapping.md; found with throwaway scripts), with this code and the one before. So
    the target applies to the mean over :data:`DRIFT_SEEDS`; the max over them and the
    :data:`FORMER_DRIFT_SEED` draw (the former single figure) are printed beside it."""
    if FORMER_DRIFT_SEED not in DRIFT_SEEDS:
        # its row reads that seed's map: refused before any map is built, not after all
        raise ValueError(f'FORMER_DRIFT_SEED {FORMER_DRIFT_SEED} is not one of DRIFT_SEEDS '
                         f'{DRIFT_SEEDS}')
    from semantic_nav.mapping.carmen import read_carmen_log
    from semantic_nav.mapping.commands import compare_with_reference
    from semantic_nav.mapping.synthetic import drifted_log

    cases = [('aces', 0.01, 1.02), ('aces', 0.02, 0.98)]
    if not bench.quick:
        cases += [('intel', 0.01, 1.02), ('intel', 0.02, 0.98)]
    for name, bias, scale in cases:
        log = read_carmen_log(CARMEN / f'{name}-corrected.log.gz')
        errors, walls, drift = {}, [], []
        for seed in DRIFT_SEEDS:
            drifted = drifted_log(log, bias, scale, (0.005, 0.002), np.random.default_rng(seed))
            mapper, wall, _ = _map_carmen(log, drifted)
            odometry, error, _ = compare_with_reference(drifted, log,
                                                        mapper.scan_trajectory()[1])
            errors[seed] = error.rms
            walls.append(wall)
            drift.append(odometry.rms)
        over = [errors[s] for s in DRIFT_SEEDS]
        label = f'{name} + drift ({bias} rad/m, scale {scale})'
        bench.add(f'{label}: ATE rms, mean of {len(over)} drift seeds', float(np.mean(over)),
                  'm', '<= 0.23', note=f'max {max(over):.3f} m (seed '
                  f'{max(DRIFT_SEEDS, key=errors.get)}); drift {np.mean(drift):.1f} m rms on '
                  f'average; {np.mean(walls):.1f} s per map')
        bench.add(f'{label}: ATE rms, seed {FORMER_DRIFT_SEED}', errors[FORMER_DRIFT_SEED], 'm',
                  note='one draw (the former single figure; chaotic, see the docstring)')


def bench_laser_odometry(bench: Bench) -> None:
    """Laser odometry alone on the Deutsches Museum ROS 1 bag (no odometry, 35 Hz)."""
    from semantic_nav.mapping.config import load_mapping_config
    from semantic_nav.replay import convert
    from semantic_nav.replay.bag_source import BagSource
    from semantic_nav.replay.laser_odometry import LaserOdometry

    with BagSource(DEUTSCHES_MUSEUM, {'scan': 'horizontal_laser_2d'}) as bag:
        scans = [convert.scan(m) for _, _, m in bag.messages(['scan'])]
    duration = (scans[-1].stamp_ns - scans[0].stamp_ns) / 1e9
    cpu = []

    def run():
        lo = LaserOdometry(load_mapping_config())
        start = time.process_time()
        for scan in scans:
            lo.add_scan(scan)
        cpu.append(time.process_time() - start)
        return lo

    wall = time_call(run, repeat=1 if bench.quick else 3)
    lo = run()
    bench.add('laser odometry speed (Deutsches Museum bag)', duration / wall, 'x real time',
              '>= 20', note=f'{len(scans)} scans over {duration:.1f} s in {wall:.2f} s '
              f'({duration / float(np.median(cpu)):.0f}x in CPU time); {lo.stats.matched} '
              f'matched, {lo.stats.rejected} refused')


def bench_branch_and_bound(bench: Bench, mapper) -> None:
    """The loop-closure search window on real submaps: branch and bound against the
    exhaustive search over the same discretisation, on the CSAIL closures' keyframes."""
    from semantic_nav.mapping.correlative import search
    from semantic_nav.mapping.graph_files import between
    from semantic_nav.mapping.scan_matching import ReferenceCloud, submap_points

    lc = mapper.config.loop_closure
    poses = mapper.keyframe_poses()
    keyframes = mapper._keyframes
    events = mapper.loop_closures[::max(1, len(mapper.loop_closures) // (4 if bench.quick
                                                                        else 10))]
    window = (3.0, 3.0, math.radians(15.0))
    offset = np.array([0.6, -0.4, math.radians(4.0)])
    cases = []
    for e in events:
        idx = list(range(max(0, e.other - lc.submap_keyframes),
                         min(len(keyframes), e.other + lc.submap_keyframes + 1)))
        reference = ReferenceCloud(submap_points([keyframes[i].points for i in idx],
                                                 poses[idx], poses[e.other]), 0.05)
        grid = reference.likelihood_grid(lc.coarse_resolution)
        guess = between(poses[e.other], poses[e.keyframe]) + offset
        cases.append((grid, keyframes[e.keyframe].points, guess))
    found = {}

    def run(method):
        found[method] = [search(g, q, c, window, lc.angle_step, method) for g, q, c in cases]

    repeat = 1 if bench.quick else 3
    slow = time_call(lambda: run('exhaustive'), repeat=repeat, warmup=1)
    fast = time_call(lambda: run('bnb'), repeat=repeat, warmup=1)
    same = all(a.score == b.score for a, b in zip(found['exhaustive'], found['bnb']))
    evals = (sum(r.evaluations for r in found['exhaustive'])
             / max(1, sum(r.evaluations for r in found['bnb'])))
    note = (f'{len(cases)} CSAIL closures, window ±3 m ±15° at {lc.coarse_resolution} m / '
            f'{math.degrees(lc.angle_step):g}°, guess off by 0.72 m, 4°')
    bench.add('B&B vs exhaustive: same best score', float(same), 'bool', '>= 1', note=note)
    bench.add('B&B vs exhaustive: fewer evaluations', evals, 'x', '>= 10')
    bench.add('B&B vs exhaustive: speed-up', slow / fast, 'x', '>= 5',
              note=f'exhaustive {slow / len(cases) * 1e3:.0f} ms, B&B '
              f'{fast / len(cases) * 1e3:.1f} ms per search')



def bench_isam2(bench: Bench) -> None:
    import gtsam

    from semantic_nav.mapping.config import PoseGraphConfig
    from semantic_nav.mapping.graph_files import chi2_g2o, edge_arrays, read_pose_graph
    from semantic_nav.mapping.pose_graph import PoseGraph

    data = read_pose_graph(REPO / 'test' / 'data' / 'pose-graphs' / 'input_M3500_g2o.g2o.gz')
    keys = data.keys()
    limit = 1200 if bench.quick else len(keys)
    by_target: dict[int, list] = {}
    for e in data.edges:
        by_target.setdefault(max(e.i, e.j), []).append(e)
    graph = PoseGraph(PoseGraphConfig())
    times = []
    for k in keys[:limit]:
        if k == 0:
            graph.add_pose(data.vertices[0])
            graph.add_prior(0, data.vertices[0], np.eye(3) * 1e6, kind='anchor', robust=False)
        else:
            est = graph.estimate()
            odo = next((e for e in by_target.get(k, []) if e.i == k - 1), None)
            guess = data.vertices[k] if odo is None else _compose(est[k - 1], odo.measurement)
            graph.add_pose(guess)
            for e in by_target.get(k, []):
                loop = abs(e.i - e.j) != 1
                graph.add_between(e.i, e.j, e.measurement, e.information,
                                  'loop' if loop else 'odometry', robust=loop)
        start = time.perf_counter()
        graph.update()
        times.append(time.perf_counter() - start)
    times = np.array(times)
    bench.add(f'iSAM2 update per keyframe ({limit} keyframes)', times.mean() * 1e3, 'ms',
              '<= 10', note='M3500 fed incrementally, loop edges Huber; incl. estimate')
    bench.add('iSAM2 update, last 1000 keyframes', times[-1000:].mean() * 1e3, 'ms')
    if limit == len(keys):
        i, j, z, info = edge_arrays(data)
        chi2 = chi2_g2o(graph.estimate(), i, j, z, info)
        bench.add('M3500 chi2 after incremental iSAM2', chi2, '',
                  note='batch Gauss-Newton reaches 137.91 (test_mapping_pose_graph)')
    del gtsam


def _compose(a, b):
    from semantic_nav.mapping.graph_files import compose

    return compose(np.asarray(a), np.asarray(b))


def numpy_map_reductions(smap):
    """The numpy definitions of occupancy_state, layer_percent and label_map (the baseline)."""
    from semantic_nav.semantic_map import UNKNOWN, logit, sigmoid

    p = sigmoid(smap.occupancy)
    p[~smap.occupancy_known] = 0.5
    state = np.full(p.shape, -1, np.int8)
    state[p <= smap.thresholds.free] = 0
    state[p >= smap.thresholds.occupied] = 100
    state[~smap.occupancy_known] = -1
    percent = np.rint(smap.layer_probability() * 100.0).astype(np.int8)
    percent[smap.layers == 0] = -1
    possible = np.flatnonzero(smap.labels.prior > 0)
    log_odds = smap.layers[possible] + logit(smap.labels.prior[possible]).astype(
        np.float32)[:, None, None]
    best = np.argmax(log_odds, axis=0)
    confident = np.take_along_axis(log_odds, best[None], axis=0)[0] >= logit(
        smap.label_threshold)
    labels = possible[best].astype(np.int16)
    labels[~(confident & np.any(smap.layers != 0, axis=0))] = UNKNOWN
    return state, percent, labels


def bench_map_publication(bench: Bench) -> None:
    from semantic_nav.ros.conversions import semantic_map_to_msgs
    from semantic_nav.ros.mapping_conversions import labels_marker_array
    from semantic_nav.semantic_map import GridGeometry, MapLabels, SemanticMap
    from semantic_perception.common.labels import load_label_set

    labels = MapLabels.from_label_set(load_label_set(domain='office'))
    h, w = 1000, 2000
    rng = np.random.default_rng(0)
    known = rng.random((h, w)) < 0.7
    layers = rng.normal(0.0, 2.0, (len(labels), h, w)).astype(np.float32)
    layers[:, ~known] = 0.0
    smap = SemanticMap(GridGeometry(0.05, 0.0, 0.0, w, h), labels,
                       rng.normal(0.0, 2.0, (h, w)).astype(np.float32), known, layers)

    def kernels():
        return smap.occupancy_state(), smap.layer_percent(), smap.label_map()

    for got, want in zip(kernels(), numpy_map_reductions(smap)):
        assert np.array_equal(got, want), 'kernels and numpy disagree'
    repeat = 3 if bench.quick else 7
    fast = time_call(kernels, repeat=repeat)
    slow = time_call(lambda: numpy_map_reductions(smap), repeat=repeat)
    note = f'{h * w / 1e6:.0f} M cells, {len(labels)} classes'
    bench.add('map reductions for publishing, kernels', fast, 's', note=note)
    bench.add('map reductions for publishing, numpy baseline', slow, 's', note=note)
    bench.add('map reductions speed-up', slow / fast, 'x')
    whole = time_call(lambda: (semantic_map_to_msgs(smap),
                               labels_marker_array(smap, max_points=50_000)), repeat=repeat)
    bench.add('node map messages (grids + label markers)', whole, 's',
              note=f'{note}; 50,000 marker cubes (~0.2 s of Python Point objects)')


def main() -> int:
    bench = Bench('mapping', __doc__)
    mapper = bench_csail(bench)
    bench_branch_and_bound(bench, mapper)
    del mapper
    bench_drift_recovery(bench)
    bench_laser_odometry(bench)
    bench_map_publication(bench)
    bench_scan_updates(bench)
    bench_ingest_and_rerender(bench)
    bench_incremental_rerender(bench)
    bench_isam2(bench)
    return bench.report()


if __name__ == '__main__':
    sys.exit(main())
