"""What a replay writes, and the report that ties it together."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import yaml

from semantic_nav.replay.config import ReplayConfig
from semantic_nav.replay.plots import timeline
from semantic_nav.replay.report import Report
from semantic_nav.replay.result import (
    PlanOutcome,
    ReplayResult,
    evaluate,
    first_pose,
    plan_times,
)
from semantic_perception.common.atomic import atomic_write_text


def _pct(value: float | None) -> str:
    return '—' if value is None or (isinstance(value, float) and math.isnan(value)) \
        else f'{100 * value:.1f} %'


def write_outputs(result: ReplayResult, config: ReplayConfig, directory: Path) -> None:
    mapper = result.mapper
    smap = mapper.snapshot()
    saved = mapper.save(directory / config.map_name)
    for key, path in saved.__dict__.items():
        result.files[key] = Path(path).name
    _rooms(result, config, smap, directory)
    truth = evaluate(result, smap, config)
    _room_accuracy(result, smap, truth.floor_plan if truth is not None else None)
    del truth  # an hour's ground truth is tens of thousands of rows: not kept for the plots
    _plans(result, config, smap, directory)
    if result.frames:
        _timeline(result, directory)
    _world_description(result)
    _summary_yaml(result, directory)
    _report(result, config).write(directory)


# -- plans -----------------------------------------------------------------------------------

def _plans(result: ReplayResult, config: ReplayConfig, smap, directory: Path) -> None:
    from semantic_nav.planning.astar import PlanningError
    from semantic_nav.planning.config import load_cost_config
    from semantic_nav.planning.planner import SemanticPlanner
    from semantic_nav.planning.render import plan_title, render_plans_png
    from semantic_nav.semantic_map import UNKNOWN

    request = config.plans
    if isinstance(request.goal, str) and not np.any(smap.label_map() != UNKNOWN):
        # a place goal on a map without place labels can only fail (once per time)
        result.notes.append(f'no plans: the goal {request.goal!r} is a place, and the map has '
                            'no place labels (the bag has no place posteriors or images); give '
                            'plans.goal as [x, y] to plan on the occupancy')
        return
    try:
        costs = load_cost_config(config.resolve(config.costs_config), result.labels)
        planner = SemanticPlanner(smap, costs, rooms=result.rooms)
    except (ValueError, PlanningError) as exc:
        result.notes.append(f'no plans: {exc}')
        return
    if request.start == 'first_pose':
        pose = first_pose(mapper=result.mapper)
        start = (pose.x, pose.y) if pose is not None else None
    else:
        start = request.start
    if start is None:
        result.notes.append('no plans: the trajectory is empty')
        return
    for text, when in zip(request.times, plan_times(result, request.times,
                                                    costs.schedule.zone)):
        outcome = PlanOutcome(text, when)
        try:
            outcome.plan = planner.plan(start, request.goal, when=when)
        except PlanningError as exc:
            outcome.error = str(exc)
        result.plans.append(outcome)
    good = [o.plan for o in result.plans if o.plan is not None]
    if good:
        render_plans_png(smap, good, directory / 'plans.png',
                         titles=[plan_title(p) for p in good], rooms=result.rooms)
        result.files['plans'] = 'plans.png'


# -- rooms -----------------------------------------------------------------------------------

def _rooms(result: ReplayResult, config: ReplayConfig, smap, directory: Path) -> None:
    """Segment the map into rooms, label them from the posteriors taken inside each, save
    the room layer beside the map (NAME.rooms.*)."""
    from semantic_nav.rooms import load_room_config
    from semantic_nav.rooms.files import save_room_layer
    from semantic_nav.rooms.labels import load_label_config
    from semantic_nav.rooms.layer import room_layer_from_map
    from semantic_nav.rooms.observations import mapper_observations
    from semantic_perception.common.config import ConfigError

    try:
        layer = room_layer_from_map(smap, mapper_observations(result.mapper),
                                    load_label_config(), segmentation_config=load_room_config())
    except (ValueError, ConfigError) as exc:
        result.notes.append(f'no room layer: {exc}')
        return
    result.rooms = layer
    for key, path in save_room_layer(smap, layer, directory / config.map_name).items():
        result.files[key] = path.name


def _room_accuracy(result: ReplayResult, smap, floor_plan) -> None:
    from semantic_nav.rooms.evaluation import room_accuracy

    if result.rooms is not None and result.area is not None and floor_plan is not None:
        result.room_accuracy = room_accuracy(result.rooms, smap, floor_plan)


# -- figures ---------------------------------------------------------------------------------

def _timeline(result: ReplayResult, directory: Path) -> None:
    names = result.labels.names
    index = {n: i for i, n in enumerate(names)}
    t0 = result.frames[0].stamp_ns   # header stamps: their own time base, not the bag's
    times = np.array([(f.stamp_ns - t0) / 1e9 for f in result.frames])
    rows = []
    if any(f.truth is not None for f in result.frames):
        rows.append(('ground truth', [index.get(f.truth, -1) for f in result.frames]))
    if any(f.ml is not None for f in result.frames):
        rows.append(('ML (per frame)', [index.get(f.ml, -1) for f in result.frames]))
    rows.append(('MAP (filtered)', [index.get(f.map, -1) for f in result.frames]))
    timeline(directory / 'timeline.png', times, rows,
             [c.display_name for c in result.labels.classes], result.labels.colours,
             'place labels over time: maximum likelihood per frame vs the Bayes filter')
    result.files['timeline'] = 'timeline.png'


def _world_description(result: ReplayResult) -> None:
    world = result.bag.parent / 'world.yaml'
    if world.is_file():
        text = world.read_text(encoding='utf-8')
        if 'SIMULATED' in text:
            result.world = text


# -- machine-readable summary ----------------------------------------------------------------

def _summary_yaml(result: ReplayResult, directory: Path) -> None:
    def num(v):
        return None if v is None or (isinstance(v, float) and math.isnan(v)) else round(
            float(v), 6)
    summary = {
        'bag': result.bag.name,
        'duration_s': round(result.duration_s, 3),
        'posterior_source': result.posterior_source,
        'odometry_source': result.odometry_source,
        'messages': dict(sorted(result.messages.items())),
        'rejected': dict(sorted(result.rejected.items())),
        'keyframes': result.keyframes,
        'loop_closures': result.loop_closures,
        'files': dict(sorted(result.files.items())),
    }
    if result.accuracy is not None:
        summary['accuracy'] = {
            'frames': result.accuracy.total.frames,
            'ml': num(result.accuracy.total.ml), 'map': num(result.accuracy.total.map),
            'per_environment': {r.environment: {'frames': r.frames, 'ml': num(r.ml),
                                                'map': num(r.map)}
                                for r in result.accuracy.rows}}
    if result.area is not None:
        summary['map_area'] = {'accuracy': num(result.area.accuracy),
                               'coverage': num(result.area.coverage),
                               'observed_m2': num(result.area.observed_m2)}
    if result.rooms is not None:
        layer = result.rooms
        summary['rooms'] = {
            'rooms': len(layer.rooms), 'doors': len(layer.doors),
            'labelled': sum(r.label is not None for r in layer.rooms),
            'names': [r.name for r in layer.rooms]}
        if result.room_accuracy is not None:
            ra = result.room_accuracy
            summary['rooms'].update({
                'label_accuracy': num(ra.label_accuracy), 'rooms_with_truth': len(ra.rooms),
                'map_area': {'accuracy': num(ra.area.accuracy),
                             'coverage': num(ra.area.coverage)}})
    summary['plans'] = [{'time': o.time, 'profile': o.plan.profile, 'cost': num(o.plan.cost),
                         'length_m': num(o.plan.length),
                         **({'room': o.plan.goal_room} if o.plan.goal_room else {})}
                        if o.plan is not None else
                        {'time': o.time, 'error': o.error} for o in result.plans]
    if result.notes:
        summary['notes'] = list(result.notes)
    atomic_write_text(directory / 'replay.yaml', yaml.safe_dump(summary, sort_keys=False,
                                                                width=99))


# -- report ----------------------------------------------------------------------------------

def _report(result: ReplayResult, config: ReplayConfig) -> Report:
    r = Report(f'Replay of {result.bag.name}')
    if result.world:
        r.note('This recording comes from the simulated demo world (`semantic-nav '
               'demo-world`): the office floor, the robot, its laser and odometry are '
               'simulated, and the place classifier is SIMULATED too (no camera, no CNN: '
               'per-frame likelihoods with the error structure of the paper\'s Table I). '
               'The figures below show what the filter, the mapper and the planner do with '
               'such a stream, not the accuracy of a real Places CNN.')
    r.paragraph(f'{result.duration_s:.1f} s of data; place posteriors from: '
                f'{_source_text(result)}; odometry from: {result.odometry_source}; domain '
                f'{result.labels.domain!r} ({", ".join(result.labels.names)}).')
    r.table(['input', 'messages'], [[k, str(v)] for k, v in sorted(result.messages.items())])
    if result.notes:
        r.bullets(result.notes)

    r.heading('Place categorization: maximum likelihood vs the Bayes filter')
    if result.accuracy is not None:
        acc = result.accuracy
        rows = [[row.environment, str(row.frames), _pct(row.ml), _pct(row.map)]
                for row in acc.rows]
        rows.append([acc.total.environment, str(acc.total.frames), _pct(acc.total.ml),
                     _pct(acc.total.map)])
        r.paragraph('Top-1 accuracy per environment and averaged over all frames (as the '
                    'paper\'s Table I): ML is the most likely class of each frame alone, MAP '
                    'the filtered posterior\'s.')
        r.table(['environment', 'frames', 'ML', 'MAP'], rows)
        if not math.isnan(acc.total.ml) and not math.isnan(acc.total.map):
            gain = acc.total.map - acc.total.ml
            r.paragraph(f'The filter changes frame-weighted accuracy from {_pct(acc.total.ml)} '
                        f'to {_pct(acc.total.map)} ({100 * gain:+.1f} percentage points).')
        if acc.unmatched:
            r.paragraph(f'{acc.unmatched} frames had no ground-truth label within '
                        f'{config.truth_tolerance_s:g} s and are left out.')
    elif result.frames:
        r.paragraph('No ground-truth place labels: accuracy is not computed.')
    if 'timeline' in result.files:
        r.image('timeline.png', 'Place label per frame (as the paper\'s Fig. 4): ground truth, '
                'the per-frame maximum-likelihood label and the filtered MAP label.')

    r.heading('Semantic map')
    r.paragraph(f'{result.keyframes} keyframes, {result.loop_closures} loop closures. '
                'Occupancy is a map_server map (map.yaml + map.pgm); the class layers are in '
                'map.semantic.yaml/.npz.')
    if result.laser_odometry is not None:
        lo = result.laser_odometry
        r.paragraph(f'Laser odometry: {lo.matched} of {lo.scans} scans matched, {lo.rejected} '
                    f'matches rejected (kept the constant-velocity guess).')
    if 'labels_png' in result.files:
        r.image(result.files['labels_png'], 'Label map: the most probable class of each free '
                'cell where it is confident (legend: labelled area per class).')
    if result.area is not None:
        a = result.area
        r.paragraph(f'Map-area accuracy against the floor plan: {_pct(a.accuracy)} of the '
                    f'labelled area carries the true label; {_pct(a.coverage)} of the observed '
                    f'free area ({a.observed_m2:.0f} m²) is labelled. Unlike the per-frame '
                    'accuracy above, this weighs each place by its area.')
        r.table(['class', 'true area m²', 'labelled m²', 'correct m²', 'precision', 'recall'],
                [[c.name, f'{c.truth_m2:.1f}', f'{c.labelled_m2:.1f}', f'{c.correct_m2:.1f}',
                  _pct(c.precision), _pct(c.recall)] for c in a.classes])
    _rooms_section(r, result)
    if result.rejected:
        r.paragraph('Inputs the stack rejected (counted, never fatal):')
        r.table(['reason', 'count'], [[k, str(v)] for k, v in sorted(result.rejected.items())])

    r.heading('Plans by time of day')
    if result.plans:
        r.paragraph(f'From {_place(config.plans.start)} to {_place(config.plans.goal)}, '
                    'planned on the replayed map with the cost schedule of '
                    'costs.yaml (as the paper\'s Fig. 7).')
        if result.rooms is not None:
            r.paragraph('Goals by place label go to the room with that label that costs least '
                        'to reach (its deepest cell); profiles with by_room cost every cell of '
                        'a room at its room\'s label.')
        r.table(['time', 'profile', 'cost', 'length', 'reached'],
                [[o.when.strftime('%a %H:%M %Z'), o.plan.profile, f'{o.plan.cost:.1f}',
                  f'{o.plan.length:.1f} m', o.plan.goal_room or o.plan.goal_label or '—']
                 if o.plan is not None else
                 [o.when.strftime('%a %H:%M %Z'), '—', '—', '—', o.error]
                 for o in result.plans])
        if 'plans' in result.files:
            r.image('plans.png', 'Plans on the semantic map, one panel per time of day.')
    else:
        r.paragraph('No plans were made (see the notes above).')

    r.heading('Files')
    r.table(['file', 'what'], [[name, _FILE_TEXT.get(key, key)]
                               for key, name in sorted(result.files.items())]
            + [['replay.yaml', 'machine-readable summary of this report']])
    return r


def _rooms_section(r: Report, result: ReplayResult) -> None:
    layer = result.rooms
    if layer is None:
        return
    r.heading('Rooms')
    labelled = sum(room.label is not None for room in layer.rooms)
    r.paragraph(f'The free space is split into {len(layer.rooms)} rooms at {len(layer.doors)} '
                f'doors (docs/rooms.md); {labelled} rooms are labelled. A room\'s label is the '
                'most probable class of the Bayes filter\'s posteriors taken while the robot '
                'was inside it (frames near its border weigh less), or of its cells\' labels '
                'when the robot was hardly inside; a room without either is unlabelled.')
    if 'rooms_png' in result.files:
        r.image(result.files['rooms_png'], 'Room layer: rooms in the colour of their label, '
                'names with confidence, doors in red.')
    ra = result.room_accuracy
    truth = {t.name: t for t in ra.rooms} if ra is not None else {}
    header = ['room', 'label', 'confidence', 'from', 'visits', 'kind', 'area m²']
    if ra is not None:
        header.append('true class')
    rows = []
    for room in layer.rooms:
        row = [room.name, room.label or 'unlabelled',
               _pct(room.confidence) if room.label else '—', room.source, str(room.visits),
               room.kind, f'{room.area_m2:.1f}']
        if ra is not None:
            t = truth.get(room.name)
            row.append('—' if t is None else t.truth + ('' if t.correct else ' (wrong)'))
        rows.append(row)
    r.table(header, rows)
    if ra is not None:
        cell = result.area
        r.paragraph(f'Room labels against the floor plan: {ra.correct} of {len(ra.rooms)} rooms '
                    f'({_pct(ra.label_accuracy)}) carry their true class (a room\'s true class '
                    'is the majority of its cells\'). Map-area accuracy of the room layer '
                    f'(every cell of a room carries its label): {_pct(ra.area.accuracy)} at '
                    f'{_pct(ra.area.coverage)} coverage of the observed free area; the cell '
                    f'layer above: {_pct(cell.accuracy)} at {_pct(cell.coverage)}.')


def _place(value) -> str:
    if value == 'first_pose':
        return 'the first pose of the trajectory'
    if isinstance(value, str):
        return f'the nearest {value!r}'
    return f'({value[0]:g}, {value[1]:g}) in the map frame'


def _source_text(result: ReplayResult) -> str:
    if result.posterior_source == 'perception':
        return 'the Places CNN on the recorded images'
    if result.posterior_source == 'recorded':
        return 'the recorded place_posterior topic (filtered again where it carries ' \
               'per-frame likelihoods)'
    return 'none'


_FILE_TEXT = {
    'header': 'semantic map header (classes, geometry, SHA-256 of the arrays)',
    'arrays': 'semantic layers and occupancy arrays',
    'occupancy_yaml': 'map_server map (Nav2 map_server loads it)',
    'occupancy_image': 'map_server image',
    'labels_png': 'label map with legend',
    'graph': 'keyframe pose graph (g2o)',
    'trajectory': 'optimised trajectory (TUM)',
    'plans': 'day and night plans',
    'rooms_yaml': 'room layer: rooms (names, labels, confidence, doors)',
    'rooms_arrays': 'room layer: room id per cell, door cells',
    'rooms_png': 'room layer picture: labelled rooms and doors',
    'timeline': 'ML vs MAP labels over time',
}
