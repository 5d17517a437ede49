"""``semantic-nav replay``: argument parsing only; the work is in :mod:`pipeline`."""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

from semantic_perception.common.config import ConfigError


def _errors() -> tuple[type[Exception], ...]:
    """What a replay command reports as an error (imported only when one happens)."""
    from semantic_nav.map_files import MapFileError
    from semantic_nav.replay.bag_source import BagError
    from semantic_nav.replay.pipeline import ReplayError
    return (BagError, ReplayError, ConfigError, MapFileError, OSError)


def add_replay_commands(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser('replay', help='replay a rosbag2 / ROS 1 bag through the whole stack',
                       description='Feed a recording in order through perception (or the '
                       'recorded posterior and the Bayes filter), the semantic mapper and the '
                       'planner; write maps, plots, plans, accuracy tables and a report.')
    p.add_argument('bag', help='rosbag2 directory (MCAP or sqlite3) or ROS 1 .bag file')
    p.add_argument('--config', help='replay YAML (default: config/replay.yaml)')
    p.add_argument('--out', required=True, help='output directory (replaced on success)')
    p.add_argument('--ground-truth', help='ground-truth directory (default: BAG/../ground_truth '
                   'when present)')
    p.add_argument('--weights', help='Places CNN weights (image bags)')
    p.add_argument('--ros', action='store_true',
                   help='run the real ROS nodes on an executor instead, publishing the bag '
                   'with /clock (checks the node wiring; slower)')
    p.add_argument('--rate', type=float, default=4.0,
                   help='with --ros: playback speed relative to real time (default 4)')
    add_topic_flags(p)
    p.set_defaults(func=_cmd_replay)

    c = sub.add_parser('carmen-to-bag', help='convert a CARMEN log (.log, .clf, .gz) to a '
                       'rosbag2 with /scan, /odom, /tf_static and /clock')
    c.add_argument('log', help='CARMEN log')
    c.add_argument('out', help='rosbag2 directory to write (replaced)')
    c.add_argument('--storage', choices=('mcap', 'sqlite3'), default='mcap')
    c.add_argument('--range-max', type=float, help='laser range limit [m] (default: from the log, '
                   'else 50)')
    c.set_defaults(func=_cmd_carmen_to_bag)

    d = sub.add_parser('demo', help='the embedded demo: generate the simulated office floor '
                       '(if needed) and replay it (what `make demo` runs)')
    d.add_argument('--out', default='demo_out', help='output directory (default: demo_out): '
                   'OUT/world (the recording) and OUT/replay (maps, plots, report)')
    d.add_argument('--regenerate', action='store_true', help='generate the world even if an '
                   'up-to-date one exists')
    d.set_defaults(func=_cmd_demo)


def _cmd_carmen_to_bag(args: argparse.Namespace) -> int:
    from semantic_nav.mapping.carmen import CarmenError
    from semantic_nav.replay.carmen_bag import carmen_to_bag

    try:
        path, scans = carmen_to_bag(args.log, args.out, args.storage, args.range_max)
    except (CarmenError, OSError) as exc:
        print(f'semantic-nav carmen-to-bag: error: {exc}', file=sys.stderr)
        return 2
    print(f'wrote {path}: {scans} scans (/scan, /odom, /tf_static, /clock)')
    return 0


def _cmd_demo(args: argparse.Namespace) -> int:
    from semantic_nav.demo_world.world import generate, is_current, load_demo_world_config
    from semantic_nav.replay.config import load_replay_config
    from semantic_nav.replay.pipeline import replay

    out = Path(args.out)
    try:
        world_config = load_demo_world_config()
        if args.regenerate or not is_current(out / 'world', world_config):
            start = time.perf_counter()
            world = generate(out / 'world', world_config)
            print(f'generated the demo world in {time.perf_counter() - start:.1f} s: '
                  f'{world.scans} scans, {world.frames} camera frames, {world.length_m:.0f} m '
                  'driven (the floor, robot and place classifier are SIMULATED)')
        else:
            print(f'using the up-to-date demo world in {out / "world"}')
        start = time.perf_counter()
        result = replay(out / 'world' / 'bag', out / 'replay', load_replay_config())
    except _errors() as exc:
        print(f'semantic-nav demo: error: {exc}', file=sys.stderr)
        return 2
    return _print_result(result, time.perf_counter() - start)


def add_topic_flags(parser: argparse.ArgumentParser) -> None:
    """``--scan-topic`` ... ``--image-topic``: one role's topic without a config file."""
    from semantic_nav.replay.config import TOPIC_FLAGS

    for role in TOPIC_FLAGS:
        parser.add_argument(f'--{role}-topic', metavar='TOPIC',
                            help=f'the bag\'s {role} topic (default: topics.{role} of the '
                            'config)')


def topic_flags(args: argparse.Namespace) -> dict[str, str | None]:
    from semantic_nav.replay.config import TOPIC_FLAGS

    return {role: getattr(args, f'{role}_topic') for role in TOPIC_FLAGS}


def _cmd_replay(args: argparse.Namespace) -> int:
    from semantic_nav.replay.config import load_replay_config, with_topics
    from semantic_nav.replay.pipeline import replay

    try:
        overrides = {}
        # paths given on the command line are relative to the working directory
        if args.ground_truth is not None:
            overrides['ground_truth'] = str(Path(args.ground_truth).resolve()) \
                if args.ground_truth else ''
        if args.weights:
            overrides['weights'] = str(Path(args.weights).resolve())
        config = with_topics(load_replay_config(args.config, **overrides), topic_flags(args))
        if args.ros:
            if args.weights or args.ground_truth is not None:
                print('semantic-nav replay: note: --weights and --ground-truth apply to the '
                      'launch-free replay, not to --ros', file=sys.stderr)
            # the node layer runs in its own process: the CLI (a core module) never imports
            # rclpy, and the replay's DDS participants live and die with that process
            import subprocess
            cmd = [sys.executable, '-m', 'semantic_nav.ros.replay_nodes', args.bag, '--out',
                   args.out, '--rate', str(args.rate)]
            if args.config:
                cmd += ['--config', args.config]
            for role, topic in topic_flags(args).items():
                if topic:
                    cmd += [f'--{role}-topic', topic]
            return subprocess.run(cmd).returncode
        start = time.perf_counter()
        result = replay(args.bag, args.out, config)
    except _errors() as exc:
        print(f'semantic-nav replay: error: {exc}', file=sys.stderr)
        return 2
    return _print_result(result, time.perf_counter() - start)


def _print_result(result, wall: float) -> int:
    print(f'replayed {result.duration_s:.1f} s of data in {wall:.1f} s '
          f'({result.duration_s / wall:.1f}x real time) into {result.out}')
    if result.accuracy is not None:
        t = result.accuracy.total
        ml = 'n/a' if t.ml != t.ml else f'{100 * t.ml:.1f} %'   # NaN: no likelihoods
        print(f'place accuracy over {t.frames} frames: ML {ml}, MAP {100 * t.map:.1f} %')
    if result.area is not None:
        print(f'map-area accuracy {100 * result.area.accuracy:.1f} % '
              f'(coverage {100 * result.area.coverage:.1f} %)')
    if result.rooms is not None:
        rooms = result.rooms.rooms
        labelled = sum(r.label is not None for r in rooms)
        line = (f'rooms: {len(rooms)} ({labelled} labelled), {len(result.rooms.doors)} doors')
        if result.room_accuracy is not None:
            acc = result.room_accuracy
            line += (f'; labels right {acc.correct}/{len(acc.rooms)}, room-layer map-area '
                     f'accuracy {100 * acc.area.accuracy:.1f} % '
                     f'(coverage {100 * acc.area.coverage:.1f} %)')
        print(line)
    for outcome in result.plans:
        text = outcome.plan.summary() if outcome.plan is not None else outcome.error
        print(f'plan at {outcome.time}: {text}')
    for note in result.notes:
        print(f'note: {note}', file=sys.stderr)
    print(f'report: {result.out / "report.md"}')
    return 0
