"""The planner's ``semantic-nav`` sub-commands: ``plan``, ``regions``, ``rooms``, ``schedule``
and ``example-map``. Argument parsing and printing only; the work is in the planning core."""

from __future__ import annotations

import argparse
import sys
from datetime import datetime

from semantic_nav.map_files import MapFileError, load_semantic_map, save_semantic_map
from semantic_nav.planning.config import load_cost_config
from semantic_nav.planning.goals import parse_goal, parse_point
from semantic_nav.planning.schedule import parse_when
from semantic_perception.common.config import ConfigError

_MAP_HELP = 'NAME.semantic.yaml, a map_server NAME.yaml, or DIR/NAME'


def add_commands(sub: argparse._SubParsersAction) -> None:
    """Register the planning sub-commands on the ``semantic-nav`` parser."""
    plan = sub.add_parser(
        'plan', help='plan a path on a saved map at given times (and draw the paper Fig. 7)',
        description='Plan on MAP from --start to --goal under the cost profile the schedule '
                    'selects at each --at time; print cost, length and profile, and with '
                    '--png draw the map with one panel per time.')
    plan.add_argument('map', help=_MAP_HELP)
    plan.add_argument('--start', required=True,
                      help='x,y [m] in the map frame (negative values work: --start -20,-6)')
    plan.add_argument('--goal', required=True,
                      help='x,y[,theta] [m, m, rad] (--goal -20,-6 or --goal=-20,-6), a place '
                           'label (the nearest such place) or a region name (see '
                           '`semantic-nav regions`)')
    plan.add_argument('--at', action='append', default=[], metavar='TIME',
                      help='ISO 8601 (2024-05-06T10:00[+10:00]), HH:MM (today) or '
                           '"DAY HH:MM" (mon 10:00); local time of the schedule unless an '
                           'offset is given; repeatable (default: now)')
    plan.add_argument('--profile', help='force this cost profile instead of the schedule')
    plan.add_argument('--costs', help='costs.yaml (default: the shipped one)')
    plan.add_argument('--png', help='write the map with the paths here')
    plan.add_argument('--no-smooth', action='store_true',
                      help='report the raw 8-connected path instead of the smoothed one')
    plan.set_defaults(func=_cmd_plan)

    regions = sub.add_parser('regions', help='list the named regions (label components) of '
                                             'a saved map')
    regions.add_argument('map', help=_MAP_HELP)
    regions.add_argument('--min-cells', type=int, default=4,
                         help='smaller components are not regions (default 4)')
    regions.set_defaults(func=_cmd_regions)

    rooms = sub.add_parser(
        'rooms', help='list (and draw) the rooms of a saved map',
        description='Print the room layer saved with MAP (NAME.rooms.yaml: rooms labelled '
                    'from the posteriors taken inside them); a map without one, or with '
                    '--segment, is segmented now and its rooms labelled from its cells only. '
                    '--png draws the rooms with their names and doors.')
    rooms.add_argument('map', help=_MAP_HELP)
    rooms.add_argument('--segment', action='store_true',
                       help='segment the map now even if it has a saved room layer')
    rooms.add_argument('--rooms-config', help='rooms.yaml (default: the shipped one)')
    rooms.add_argument('--png', help='write the room picture here')
    rooms.set_defaults(func=_cmd_rooms)

    schedule = sub.add_parser('schedule', help='print the cost profiles and schedule, or the '
                                               'profile in force at given times')
    schedule.add_argument('--costs', help='costs.yaml (default: the shipped one)')
    schedule.add_argument('--at', action='append', default=[], metavar='TIME',
                          help='as for `plan --at`; repeatable')
    schedule.set_defaults(func=_cmd_schedule)

    example = sub.add_parser('example-map', help='write the synthetic office floor used by '
                                                 'the planner examples (DIR/NAME)')
    example.add_argument('out', help='DIR/NAME of the map files to write')
    example.set_defaults(func=_cmd_example_map)


def _fail(exc: Exception) -> int:
    print(f'semantic-nav: error: {exc}', file=sys.stderr)
    return 2


def _times(texts: list[str], zone) -> list[datetime]:
    return [parse_when(t, zone) for t in texts] or [datetime.now(zone)]


def _cmd_plan(args: argparse.Namespace) -> int:
    from semantic_nav.planning.astar import PlanningError  # numba: imported only when planning
    from semantic_nav.planning.planner import SemanticPlanner

    try:
        config = load_cost_config(args.costs)
        smap = load_semantic_map(args.map)
        rooms = _saved_rooms(args.map, smap)
        start = parse_point(args.start, 'start')
        goal = parse_goal(args.goal)
        times = _times(args.at, config.schedule.zone)
        planner = SemanticPlanner(smap, config, smooth=not args.no_smooth, rooms=rooms)
    except (ConfigError, MapFileError, FileNotFoundError, ValueError) as exc:
        return _fail(exc)
    foreign = [n for n in smap.labels.names if n not in _domain_classes(config)]
    if foreign:
        print(f'semantic-nav: note: map classes not in the cost domain {config.domain!r} '
              f'cost other_labels: {", ".join(foreign)}', file=sys.stderr)
    plans = []
    for when in times:
        try:
            plan = planner.plan((start.x, start.y), goal, when=when, profile=args.profile)
        except PlanningError as exc:
            return _fail(f'{when:%a %Y-%m-%d %H:%M %Z}: {exc}')
        plans.append(plan)
        print(f'{when:%a %Y-%m-%d %H:%M %Z}  {plan.summary()}')
    if args.png:
        from semantic_nav.planning.render import render_plans_png

        render_plans_png(smap, plans, args.png, rooms=rooms)
        print(f'wrote {args.png}')
    return 0


def _saved_rooms(path, smap):
    """The room layer saved with the map at ``path``, None without one (occupancy-only
    map_server maps have none)."""
    from semantic_nav.rooms.files import load_room_layer

    if not len(smap.labels):
        return None
    return load_room_layer(path, smap.geometry, smap.labels.names)


def _cmd_rooms(args: argparse.Namespace) -> int:
    from semantic_nav.rooms import load_room_config
    from semantic_nav.rooms.layer import room_layer_from_map

    try:
        smap = load_semantic_map(args.map)
        layer = None if args.segment else _saved_rooms(args.map, smap)
        source = 'saved with the map'
        if layer is None:
            layer = room_layer_from_map(smap, segmentation_config=load_room_config(
                args.rooms_config))
            source = 'segmented now, labelled from the cells'
    except (ConfigError, MapFileError, FileNotFoundError, ValueError) as exc:
        return _fail(exc)
    print(f'{len(layer.rooms)} rooms, {len(layer.doors)} doors ({source})')
    print(f'{"id":>4}  {"name":<22} {"label":<16} {"conf":>5}  {"from":<6} {"kind":<8} '
          f'{"area m²":>8}  {"anchor (x, y)":>16}')
    for r in layer.rooms:
        conf = f'{100 * r.confidence:4.0f}%' if r.label else '    —'
        print(f'{r.id:>4}  {r.name:<22} {r.label or "unlabelled":<16} {conf}  {r.source:<6} '
              f'{r.kind:<8} {r.area_m2:8.1f}  {r.anchor[0]:7.2f}, {r.anchor[1]:7.2f}')
    if args.png:
        from semantic_nav.rooms.render import render_rooms_png

        render_rooms_png(smap, layer, args.png)
        print(f'wrote {args.png}')
    return 0


def _domain_classes(config) -> tuple[str, ...]:
    from semantic_perception.common.labels import load_label_set

    try:
        return load_label_set(domain=config.domain).names
    except ConfigError:
        return ()


def _cmd_regions(args: argparse.Namespace) -> int:
    from semantic_nav.planning.regions import find_regions, format_regions

    try:
        smap = load_semantic_map(args.map)
    except (MapFileError, FileNotFoundError) as exc:
        return _fail(exc)
    print(format_regions(find_regions(smap, max(1, args.min_cells))))
    return 0


def _cmd_schedule(args: argparse.Namespace) -> int:
    try:
        config = load_cost_config(args.costs)
        times = [parse_when(t, config.schedule.zone) for t in args.at]
    except (ConfigError, FileNotFoundError, ValueError) as exc:
        return _fail(exc)
    if times:
        for when in times:
            print(f'{when:%a %Y-%m-%d %H:%M %Z}  {config.schedule.profile_at(when)}')
        return 0
    print(f'{config.source} (domain {config.domain})')
    for profile in config.profiles.values():
        factors = ', '.join(f'{k} {_factor(v)}' for k, v in profile.labels.items())
        print(f'profile {profile.name}: {factors or "no label costs"}; other labels '
              f'{_factor(profile.other_labels)}, unlabelled {_factor(profile.unlabelled)}, '
              f'unknown {_factor(profile.unknown)}'
              + (f'  -- {profile.description}' if profile.description else ''))
    print('\n'.join(config.schedule.describe()))
    return 0


def _factor(value: float) -> str:
    return 'lethal' if value == float('inf') else f'{value:g}'


def _cmd_example_map(args: argparse.Namespace) -> int:
    from semantic_nav.planning.examples import GOAL, START, office_floor_map

    saved = save_semantic_map(office_floor_map(), args.out)
    print(f'wrote {saved.header} (start {START[0]:g},{START[1]:g}; goal '
          f'{GOAL[0]:g},{GOAL[1]:g})')
    return 0
