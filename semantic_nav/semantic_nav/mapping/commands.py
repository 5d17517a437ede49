"""``semantic-nav`` sub-commands of the mapping work (argument parsing only; the work is done
by the core modules).

  map-carmen LOG --out DIR/NAME [--reference LOG] ...   map a CARMEN log, save, compare
  optimize-graph FILE [--out FILE.g2o] ...              optimise a g2o/TORO pose graph
"""

from __future__ import annotations

import argparse
import sys
import time

import numpy as np

from semantic_nav.mapping.carmen import CarmenError, CarmenLog, read_carmen_log
from semantic_nav.mapping.config import MappingConfig, load_mapping_config
from semantic_nav.mapping.evaluation import (
    TrajectoryError,
    align_se2,
    match_scans_by_ranges,
    occupied_cells,
    trajectory_error,
    wall_agreement,
)
from semantic_nav.mapping.graph_files import GraphFileError, read_pose_graph, write_g2o
from semantic_nav.mapping.mapper import InputRejected, SemanticMapper
from semantic_nav.mapping.pose_graph import PoseGraphError, optimize_graph
from semantic_perception.common.config import ConfigError
from semantic_perception.common.labels import load_label_set
from semantic_perception.common.progress import Progress


def feed_carmen(mapper: SemanticMapper, log: CarmenLog, progress: Progress | None = None) -> None:
    """Feed a CARMEN log to the mapper: per laser message its robot pose as odometry at the
    scan's stamp, then the scan; finally flush. Refused messages (a repeated stamp, a gap
    beyond ``association.max_time_jump``) are counted in ``mapper.stats.rejected``."""
    for item in log.scans:
        for add, value in ((mapper.add_odometry, (item.scan.stamp_ns, item.robot_pose)),
                           (mapper.add_scan, (item.scan,))):
            try:
                add(*value)
            except InputRejected:
                pass
        if progress is not None:
            progress.update(1)
    mapper.flush()


def carmen_config(config: MappingConfig, log: CarmenLog) -> MappingConfig:
    """The config with the log's laser mount (all messages of a log share it)."""
    mount = log.scans[0].laser_mount
    return config.with_section('laser', mount=(mount.x, mount.y, mount.theta), frame_id='')


def _common_scans(log: CarmenLog, reference: CarmenLog) -> tuple[np.ndarray, np.ndarray]:
    pairs = match_scans_by_ranges([s.scan.ranges for s in log.scans],
                                  [s.scan.ranges for s in reference.scans])
    if len(pairs) < 3:
        raise CarmenError(reference.source, None, f'only {len(pairs)} scans in common with '
                          f'{log.source}: not a corrected version of the same log')
    return np.array([p[0] for p in pairs]), np.array([p[1] for p in pairs])


def compare_with_reference(log: CarmenLog, reference: CarmenLog,
                           estimate: np.ndarray) -> tuple[TrajectoryError, TrajectoryError, int]:
    """(odometry error, estimate error, pairs): both trajectories against the reference log's
    poses, on the scans the two logs share (matched by their range readings)."""
    ia, ib = _common_scans(log, reference)
    truth = reference.robot_poses()[ib]
    return (trajectory_error(log.robot_poses()[ia], truth),
            trajectory_error(estimate[ia], truth), len(ia))


def reference_map_agreement(log: CarmenLog, reference: CarmenLog, config: MappingConfig,
                            smap, estimate: np.ndarray,
                            tolerances=(0.1, 0.25)) -> tuple[list[float], list[float]]:
    """(wall agreement of the map from the log's own poses, of ``smap``) at each tolerance
    [m] with the map built from the reference log's poses (scan matching off), each aligned
    by its trajectory."""
    ia, ib = _common_scans(log, reference)
    truth = reference.robot_poses()[ib]
    plain = config.with_section('scan_matching', enabled=False) \
        .with_section('loop_closure', enabled=False)
    ref_mapper = SemanticMapper(carmen_config(plain, reference), load_label_set())
    feed_carmen(ref_mapper, reference)
    ref_map = ref_mapper.snapshot()
    raw_mapper = SemanticMapper(carmen_config(plain, log), load_label_set())
    feed_carmen(raw_mapper, log)
    raw_map = raw_mapper.snapshot()
    raw_t, our_t = align_se2(log.robot_poses()[ia], truth), align_se2(estimate[ia], truth)
    return ([wall_agreement(raw_map, ref_map, raw_t, t) for t in tolerances],
            [wall_agreement(smap, ref_map, our_t, t) for t in tolerances])


def _cmd_map_carmen(args: argparse.Namespace) -> int:
    try:
        config = load_mapping_config(args.config)
        labels = load_label_set(args.labels, domain=args.domain)
        log = read_carmen_log(args.log, range_max=args.range_max)
        reference = read_carmen_log(args.reference) if args.reference else None
    except (ConfigError, CarmenError) as exc:
        print(f'semantic-nav: error: {exc}', file=sys.stderr)
        return 2
    config = carmen_config(config, log)
    if args.resolution:
        config = config.with_section('grid', resolution=args.resolution)
    if args.no_loop_closure:
        config = config.with_section('loop_closure', enabled=False)
    if args.no_scan_matching:
        config = config.with_section('scan_matching', enabled=False)
        config = config.with_section('loop_closure', enabled=False)
    messages: list[str] = []
    mapper = SemanticMapper(config, labels, log=messages.append if not args.verbose else
                            (lambda m: print(m, file=sys.stderr)), defer_rerender=True)
    start, cpu = time.perf_counter(), time.process_time()
    with Progress(len(log.scans), 'mapping', unit='scan') as bar:
        feed_carmen(mapper, log, bar)
    mapper.settle()               # the last re-render is part of the mapping
    seconds, cpu = time.perf_counter() - start, time.process_time() - cpu
    smap = mapper.snapshot()
    stats = mapper.stats
    duration = (log.scans[-1].scan.stamp_ns - log.scans[0].scan.stamp_ns) / 1e9
    print(f'{log.source}: {len(log.scans)} scans'
          + (' (time stamps unusable: replaced by the message order)'
             if log.synthetic_stamps else f' over {duration:.0f} s'))
    refused = ', '.join(f'{k} {v}' for k, v in sorted(stats.match_refused.items()))
    speed = f' ({duration / seconds:.0f}x real time)' if not log.synthetic_stamps else ''
    print(f'mapped in {seconds:.1f} s{speed}, {cpu:.1f} s of CPU: {mapper.num_keyframes} '
          'keyframes, '
          f'{stats.accepted["scan_integrated"]} scans integrated, '
          f'{stats.sequential_matches} sequential matches ({stats.sequential_failures} '
          f'refused), {len(mapper.loop_closures)} loop closures from '
          f'{stats.loop_attempts} attempts ({stats.loop_inconsistent} inconsistent refused), '
          f'{stats.rerenders} re-renders ({stats.rerender_seconds:.1f} s)'
          + (f'; refused matches: {refused}' if refused else ''))
    g = smap.geometry
    print(f'map {g.width}×{g.height} cells at {g.resolution:g} m, '
          f'{occupied_cells(smap.occupancy_state())} occupied cells; observation store '
          f'{mapper.store.nbytes / 1e6:.1f} MB')
    if mapper.graph.stats.conditioned or mapper.graph.stats.rebuilds:
        print(f'warning: {mapper.graph.stats.conditioned} ill-conditioned information matrices '
              f'conditioned, {mapper.graph.stats.rebuilds} solver rebuilds')
    if reference is not None:
        _, poses = mapper.scan_trajectory()
        try:
            odom_err, est_err, n = compare_with_reference(log, reference, poses)
        except CarmenError as exc:
            print(f'semantic-nav: error: {exc}', file=sys.stderr)
            return 2
        print(f'against {reference.source} ({n} common scans, after a rigid alignment):')
        print(f'  input poses: {odom_err.summary()}')
        print(f'  mapper     : {est_err.summary()}')
        raw_walls, our_walls = reference_map_agreement(log, reference, config, smap, poses)
        print(f'  occupied cells within 0.1 / 0.25 m of an occupied cell of the map built from '
              f'the reference poses: input poses {raw_walls[0]:.1%} / {raw_walls[1]:.1%}, '
              f'mapper {our_walls[0]:.1%} / {our_walls[1]:.1%}')
    if args.out:
        saved = mapper.save(args.out)
        print(f'saved {saved.header} (+ {saved.occupancy_yaml.name}, '
              f'{saved.labels_png.name}, {saved.graph.name}, {saved.trajectory.name})')
    return 0


def _cmd_optimize_graph(args: argparse.Namespace) -> int:
    try:
        data = read_pose_graph(args.graph)
        with Progress(args.max_iterations, 'Gauss-Newton') as bar:
            def iteration(_: int, chi2: float) -> None:
                bar.update(1)
                bar.set_postfix(f'chi2 {chi2:.6g}')

            report = optimize_graph(data, max_iterations=args.max_iterations,
                                    linear_solver=args.solver, max_condition=args.max_condition,
                                    warn=lambda m: print(f'warning: {m}', file=sys.stderr),
                                    on_iteration=iteration)
    except (GraphFileError, PoseGraphError) as exc:
        print(f'semantic-nav: error: {exc}', file=sys.stderr)
        return 2
    skipped = ', '.join(f'{n} {t}' for t, n in sorted(data.skipped.items()))
    print(f'{data.source}: {len(data.vertices)} poses, {len(data.edges)} edges'
          + (f', {len(data.priors)} priors' if data.priors else '')
          + (' (no vertices: initial guess from the odometry chain)'
             if data.vertices_from_edges else '')
          + (f'; skipped {skipped}' if skipped else ''))
    print(f'Gauss-Newton ({report.linear_solver}), {report.iterations} iterations, '
          f'{report.seconds:.2f} s')
    # full precision: a well-solved graph ends near 0 (0.0002 at 4 decimals says nothing)
    print(f'chi2 (GTSAM error, Logmap(z^-1 xi^-1 xj)): {report.chi2_initial:.10g} -> '
          f'{report.chi2_final:.10g}')
    print(f'chi2 (g2o error, toVector(z^-1 xi^-1 xj)): {report.chi2_g2o_initial:.10g} -> '
          f'{report.chi2_g2o_final:.10g}')
    if report.ill_conditioned:
        print('note: the two conventions differ at second order; with near-singular '
              'information (see the warning) that difference is multiplied by it, so the '
              'g2o-convention score of this optimum is not its own minimum')
    if args.reference is not None:
        rel = abs(report.chi2_final - args.reference) / args.reference
        print(f'reference {args.reference:g}: GTSAM-convention chi2 differs by {rel:.4%}')
    if args.out:
        write_g2o(args.out, dict(zip(report.keys, report.poses)), data.edges, data.priors,
                  data.fixed)
        print(f'wrote {args.out}')
    return 0


def add_mapping_commands(sub: argparse._SubParsersAction) -> None:
    """Register ``map-carmen`` and ``optimize-graph`` on the ``semantic-nav`` parser."""
    carmen = sub.add_parser('map-carmen', help='build a map from a CARMEN log (FLASER, '
                            'ROBOTLASER1) and optionally compare with a corrected log')
    carmen.add_argument('log', help='CARMEN log (.log, .clf, optionally .gz)')
    carmen.add_argument('--out', help='save the map as DIR/NAME (NAME.yaml, .pgm, '
                        '.semantic.yaml/.npz, .labels.png, .graph.g2o, .trajectory.tum)')
    carmen.add_argument('--reference', help='a corrected log of the same run: print the '
                        'trajectory error of the input poses and of the mapper against it')
    carmen.add_argument('--config', help='mapping.yaml (default: the shipped one)')
    carmen.add_argument('--labels', help='places.yaml (default: the shipped one)')
    carmen.add_argument('--domain', help='label-set domain (default: the file\'s default)')
    carmen.add_argument('--range-max', type=float, help='readings at or above this are "no '
                        'return" [m] (default: the log\'s robot_front_laser_max, else 50)')
    carmen.add_argument('--resolution', type=float, help='grid resolution [m/cell]')
    carmen.add_argument('--no-loop-closure', action='store_true')
    carmen.add_argument('--no-scan-matching', action='store_true',
                        help='odometry only (implies --no-loop-closure)')
    carmen.add_argument('--verbose', action='store_true', help='print loop closures')
    carmen.set_defaults(func=_cmd_map_carmen)

    graph = sub.add_parser('optimize-graph', help='optimise a g2o/TORO 2D pose graph with '
                           'GTSAM and print chi2 before/after')
    graph.add_argument('graph', help='.g2o or TORO .graph file (optionally .gz)')
    graph.add_argument('--out', help='write the optimised graph (g2o)')
    graph.add_argument('--solver', choices=('auto', 'cholesky', 'qr'), default='auto',
                       help='linear solver (auto: QR when an information matrix is '
                       'ill-conditioned)')
    graph.add_argument('--max-iterations', type=int, default=50)
    graph.add_argument('--max-condition', type=float, default=1e8,
                       help='condition number above which an information matrix counts as '
                       'ill-conditioned')
    graph.add_argument('--reference', type=float, help='published chi2 to compare with')
    graph.set_defaults(func=_cmd_optimize_graph)

