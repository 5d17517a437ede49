"""Launch-free replay: a recording through perception, the Bayes filter, the mapper and the
planner, in one process, in recording order, deterministically.

``replay(bag, out, config)`` writes into ``out`` (see docs/replay.md for the full list):
the map (map_server YAML + PGM, semantic layers, label PNG with legend, pose graph,
trajectory), the posterior timeline, the day/night plans, the accuracy tables when ground
truth exists, and ``report.md`` / ``report.html``. Everything is first written to
``out.partial/`` and renamed to ``out`` only when complete, so a failed replay never leaves
outputs that look complete. Nothing in the outputs depends on the wall clock.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from semantic_nav.mapping.config import load_mapping_config
from semantic_nav.mapping.mapper import InputRejected, SemanticMapper
from semantic_nav.replay import convert
from semantic_nav.replay.bag_source import BagError, BagSource
from semantic_nav.replay.config import ReplayConfig
from semantic_nav.replay.evaluation import FrameLabels
from semantic_nav.replay.laser_odometry import LaserOdometry
from semantic_nav.replay.outputs import write_outputs
from semantic_nav.replay.result import ReplayResult, ground_truth_dir
from semantic_nav.tf_odometry import TfOdometry
from semantic_nav.transforms import TransformBuffer
from semantic_perception.common.atomic import atomic_directory
from semantic_perception.common.labels import LabelSet, load_label_set
from semantic_perception.common.posterior import PlacePosterior, PosteriorError
from semantic_perception.common.progress import Progress
from semantic_perception.likelihood_filter import LikelihoodFilter


class ReplayError(ValueError):
    """The replay cannot run (bad bag, missing topics, inconsistent configuration)."""


def _check_before_replay(config: ReplayConfig, labels: LabelSet) -> None:
    """Configuration mistakes fail now, not after minutes of replay."""
    import re

    from semantic_nav.planning.config import load_cost_config

    load_cost_config(config.resolve(config.costs_config), labels)  # ConfigError names the key
    goal = config.plans.goal
    if isinstance(goal, str) and goal not in labels.names and not re.fullmatch(
            rf'({"|".join(map(re.escape, labels.names))})_\d+', goal):
        raise ReplayError(f'plans.goal {goal!r} in {config.path} is neither a class of domain '
                          f'{labels.domain!r} ({", ".join(labels.names)}), a region name '
                          f'(<class>_<n>, e.g. {labels.names[0]}_1) nor [x, y]')
    truth = ground_truth_dir(Path('.'), config.ground_truth, config)
    if config.ground_truth not in ('', 'auto') and (truth is None or not (
            truth / 'places.csv').is_file()):
        raise ReplayError(f'ground truth directory {config.ground_truth!r} has no places.csv')
    if config.weights and not config.resolve(config.weights).is_file():
        raise ReplayError(f'weights file {config.resolve(config.weights)} not found')


class _PosteriorStage:
    """Recorded posteriors (optionally re-filtered) or perception on images -> PlacePosterior
    with the per-frame likelihood attached when there is one."""

    def __init__(self, labels: LabelSet, config: ReplayConfig, source: str):
        self.labels = labels
        self.source = source
        self.refilter = config.refilter
        self.filter = LikelihoodFilter(labels, config.stay_probability)
        self.categorizer = None
        if source == 'perception':
            from semantic_perception.categorizer import build_categorizer
            from semantic_perception.perception_config import load_perception_config

            pcfg = load_perception_config(config.resolve(config.perception_config))
            if config.weights:
                import dataclasses
                pcfg = dataclasses.replace(pcfg, network=dataclasses.replace(
                    pcfg.network, weights=str(config.resolve(config.weights))))
            pcfg = _with_domain(pcfg, labels)
            from semantic_perception.network.errors import ModelFileError
            try:
                self.categorizer, _ = build_categorizer(pcfg)
            except (ModelFileError, ValueError) as exc:
                raise ReplayError(f'cannot load the Places CNN: {exc}') from exc
            if tuple(self.categorizer.labels) != labels.names:
                raise ReplayError(f'perception publishes {self.categorizer.labels}, the map '
                                  f'expects {labels.names}')

    def from_recorded(self, post: PlacePosterior) -> PlacePosterior:
        if set(post.labels) != set(self.labels.names):
            # systematic, not one bad message: stop with the fix instead of a map without labels
            raise ReplayError(f'the recorded posteriors are over {list(post.labels)} but the '
                              f'domain {self.labels.domain!r} has {list(self.labels.names)}; '
                              'set domain: in the replay config to the one the bag was '
                              'recorded with')
        post = post.aligned_to(self.labels.names)
        if self.refilter == 'always' or (self.refilter == 'auto' and post.likelihood is not None):
            return self.filter.step(post)
        return post

    def from_image(self, stamp_ns: int, frame_id: str, rgb: np.ndarray) -> PlacePosterior:
        return self.categorizer.process(rgb, stamp_ns, frame_id)


def _with_domain(pcfg, labels: LabelSet):
    import dataclasses
    return dataclasses.replace(pcfg, domain=dataclasses.replace(pcfg.domain,
                                                                domain=labels.domain))


def _choose_sources(found: dict, config: ReplayConfig, weights: bool,
                    tf_has_odometry=lambda: False) -> tuple[str, str]:
    """(posterior source, odometry source) for the bag's topics ``found``;
    ``tf_has_odometry()`` says whether its /tf carries odom -> base."""
    if config.source == 'perception' and 'image' not in found:
        raise ReplayError(f'posterior source "perception" but the bag has no image topic '
                          f'({config.topics.get("image")})')
    if config.source == 'perception' and not weights:
        raise ReplayError('posterior source "perception" needs Places CNN weights (weights: '
                          'in the replay config or network.weights in perception.yaml)')
    if config.source == 'recorded' and 'posterior' not in found:
        raise ReplayError(f'posterior source "recorded" but the bag has no '
                          f'{config.topics.get("posterior")} topic')
    if config.source == 'perception' or (config.source == 'auto' and 'image' in found
                                         and weights):
        posterior = 'perception'
    elif 'posterior' in found:
        posterior = 'recorded'
    else:
        posterior = 'none'
    if config.odometry == 'topic' and 'odom' not in found:
        raise ReplayError(f'odometry "topic" but the bag has no {config.topics.get("odom")}')
    if config.odometry == 'tf' and not tf_has_odometry():
        raise ReplayError(f'odometry "tf" but the bag\'s {config.topics.get("tf")} has no '
                          'odom -> base chain (frames of mapping.yaml)')
    if config.odometry == 'topic' or (config.odometry == 'auto' and 'odom' in found):
        odometry = 'topic'
    elif config.odometry == 'tf' or (config.odometry == 'auto' and tf_has_odometry()):
        odometry = 'tf'
    else:
        odometry = 'laser'
    return posterior, odometry


def _tf_has_odometry(source: BagSource, found: dict, frames, probe: int = 500) -> bool:
    """Whether the bag's first ``probe`` /tf messages (with /tf_static) chain odom -> base."""
    from semantic_nav.transforms import TransformBuffer, add_tf_message

    if 'tf' not in found:
        return False
    buffer = TransformBuffer(cache_time_s=3600.0)
    for _, _, msg in source.messages(['tf_static']):
        add_tf_message(buffer, msg, static=True)
    for i, (_, _, msg) in enumerate(source.messages(['tf'])):
        add_tf_message(buffer, msg, static=False)
        if buffer.can_transform(frames.odom, frames.base) or i >= probe:
            break
    return buffer.can_transform(frames.odom, frames.base)


def _has_weights(config: ReplayConfig) -> bool:
    if config.weights:
        return True
    from semantic_perception.perception_config import load_perception_config
    return bool(load_perception_config(config.resolve(config.perception_config))
                .network.weights)


def replay(bag: str | Path, out: str | Path, config: ReplayConfig,
           progress: bool | None = None) -> ReplayResult:
    """Replay ``bag`` into ``out`` (replaced on success). Raises ReplayError / BagError."""
    bag, out = Path(bag), Path(out)
    labels = load_label_set(domain=config.domain or None)
    mapping_config = load_mapping_config(config.resolve(config.mapping_config))
    _check_before_replay(config, labels)
    # everything is written into OUT.partial and renamed to OUT only when complete
    with atomic_directory(out) as partial:
        with BagSource(bag, config.topics) as source:
            found = source.require(('scan',))
            posterior_source, odometry_source = _choose_sources(
                found, config, _has_weights(config) if 'image' in found else False,
                lambda: _tf_has_odometry(source, found, mapping_config.frames))
            result = ReplayResult(partial, source.path, labels, posterior_source,
                                  odometry_source, start_ns=source.start_ns,
                                  end_ns=source.end_ns)
            listing = ', '.join(t.topic for t in source.topics())
            if posterior_source == 'none':
                result.notes.append(
                    f'no place posterior ({config.topics.get("posterior")}) or image '
                    f'({config.topics.get("image")}) topic in the bag (it has: {listing}): the '
                    'map has occupancy only and no accuracy can be computed')
            if odometry_source == 'tf':
                result.notes.append(f'no odometry topic ({config.topics.get("odom")}): '
                                    f'odometry from {mapping_config.frames.odom} -> '
                                    f'{mapping_config.frames.base} on {found["tf"].topic}')
            if odometry_source == 'laser':
                result.notes.append(f'no odometry topic ({config.topics.get("odom")}; the bag '
                                    f'has: {listing}): odometry from scan matching (laser '
                                    'odometry)')
            if 'image' in found and posterior_source != 'perception':
                result.notes.append(f'the bag has images ({found["image"].topic}) but no '
                                    'Places CNN weights are configured: they are not used')
            if 'pose' in found and not mapping_config.pose_graph.use_absolute_poses:
                result.notes.append(f'the bag has localizer poses ({found["pose"].topic}) but '
                                    'pose_graph.use_absolute_poses is false in the mapping '
                                    'config: they are not used (set it to true to anchor the '
                                    'map to them)')
            mapping_config = _laser_mount(source, found, config, mapping_config, result)
            if found['scan'].msgtype.endswith('MultiEchoLaserScan'):
                result.notes.append(f'{found["scan"].topic} is a MultiEchoLaserScan: the '
                                    'first echo of each beam is used')
            _run(source, found, config, labels, mapping_config, result, progress)
        write_outputs(result, config, partial)
    result.out = out
    return result


def _first(source: BagSource, role: str):
    for _, _, msg in source.messages([role]):
        return msg
    return None


def _laser_mount(source: BagSource, found: dict, config: ReplayConfig, mapping_config,
                 result: ReplayResult):
    """The mapping config with the laser mount of the bag's /tf_static, when it has one."""
    from semantic_nav.replay.static_tf import StaticTransforms

    configured = ', '.join(f'{v:g}' for v in mapping_config.laser.mount)
    if not config.use_tf_static or 'tf_static' not in found:
        result.notes.append(f'laser mount from the mapping config (laser.mount [{configured}]'
                            + (': the bag has no /tf_static)' if config.use_tf_static
                               else ': use_tf_static is false)'))
        return mapping_config
    tf = StaticTransforms()
    for _, _, msg in source.messages(['tf_static']):
        tf.add_message(msg)
    for problem in tf.skipped:
        result.notes.append(f'/tf_static: {problem}')
    scan = _first(source, 'scan')
    odom = _first(source, 'odom') if 'odom' in found else None
    base = odom.child_frame_id if odom is not None and odom.child_frame_id else \
        mapping_config.frames.base
    mount = tf.lookup(base, scan.header.frame_id) if scan is not None else None
    if mount is None:
        result.notes.append(f'laser mount from the mapping config (laser.mount [{configured}]): '
                            f'/tf_static has no {base} -> '
                            f'{scan.header.frame_id if scan is not None else "laser"}')
        return mapping_config
    upside_down = tf.upside_down(base, scan.header.frame_id)
    result.notes.append(f'laser mount from /tf_static ({base} -> {scan.header.frame_id}): '
                        f'x {mount.x:.3f} m, y {mount.y:.3f} m, yaw {mount.theta:.3f} rad'
                        + (', mounted upside down' if upside_down else ''))
    return mapping_config.with_section('laser', mount=(mount.x, mount.y, mount.theta),
                                       upside_down=upside_down)


def _run(source: BagSource, found: dict, config: ReplayConfig, labels: LabelSet,
         mapping_config, result: ReplayResult, progress: bool | None) -> None:
    # the mapper counts every rejection in mapper.stats.rejected (merged below)
    mapper = SemanticMapper(mapping_config, labels, defer_rerender=True)
    stage = _PosteriorStage(labels, config, result.posterior_source) \
        if result.posterior_source != 'none' else None
    laser_odom = LaserOdometry(mapping_config) if result.odometry_source == 'laser' else None
    tf_odom = TfOdometry(mapping_config.frames.odom, mapping_config.frames.base,
                         TransformBuffer(cache_time_s=60.0)) \
        if result.odometry_source == 'tf' else None
    roles = ['scan']
    if result.odometry_source == 'topic':
        roles.append('odom')
    elif tf_odom is not None:
        roles += ['tf', 'tf_static'] if 'tf_static' in found else ['tf']
    if 'pose' in found:
        roles.append('pose')
    if result.posterior_source == 'recorded':
        roles.append('posterior')
    elif result.posterior_source == 'perception':
        roles.append('image')
    total = sum(found[r].count for r in roles)

    def feed_posterior(post: PlacePosterior) -> None:
        result.frames.append(FrameLabels(post.stamp_ns, post.ml_label, post.map_label))
        mapper.add_posterior(post)

    with Progress(total, f'replay {result.bag.name}', enabled=progress) as bar:
        for role, _, msg in source.messages(roles):
            bar.update()
            result.messages[role] += 1
            try:
                if role == 'scan':
                    scan = convert.scan(msg)
                    if laser_odom is not None:
                        odom = laser_odom.add_scan(scan)
                        if odom is not None:          # None: a stale or repeated scan
                            mapper.add_odometry(*odom)
                    mapper.add_scan(scan)
                elif role == 'odom':
                    mapper.add_odometry(*convert.odometry(msg))
                elif role in ('tf', 'tf_static'):
                    samples, problems = tf_odom.add_message(msg, static=role == 'tf_static')
                    for problem in problems:
                        result.rejected[f'bad_{role}'] += 1
                        if result.rejected[f'bad_{role}'] == 1:
                            result.notes.append(f'first rejected {role} transform: {problem}')
                    for sample in samples:
                        try:
                            mapper.add_odometry(*sample)
                        except InputRejected:
                            pass   # counted by the mapper
                elif role == 'pose':
                    mapper.add_absolute_pose(*convert.localizer_pose(msg))
                elif role == 'posterior':
                    feed_posterior(stage.from_recorded(convert.posterior(msg)))
                elif role == 'image':
                    feed_posterior(stage.from_image(*convert.image_rgb(msg)))
            except InputRejected:
                pass  # counted by the mapper (stats.rejected)
            except convert.ConversionError as exc:
                result.rejected[f'bad_{role}'] += 1
                if result.rejected[f'bad_{role}'] == 1:
                    result.notes.append(f'first malformed {role} message: {exc}')
            except PosteriorError as exc:
                result.rejected['bad_posterior'] += 1
                if result.rejected['bad_posterior'] == 1:
                    result.notes.append(f'first rejected posterior: {exc}')
    mapper.flush()
    for role in roles:
        stated, read = found[role].count, result.messages[role]
        if stated != read:
            result.notes.append(f'the bag\'s index says {stated} messages on '
                                f'{found[role].topic}, {read} were read: its metadata.yaml '
                                'does not match its data (rewritten or cut short?)')
    if result.messages['scan'] == 0:
        raise BagError(f'{result.bag}: the scan topic has no messages')
    if stage is not None and stage.filter.resets:
        result.notes.append(f'the Bayes filter was reset {stage.filter.resets} times (posterior '
                            'stamps went back by more than 1 s)')
    result.keyframes = mapper.num_keyframes
    result.loop_closures = len(mapper.loop_closures)
    result.laser_odometry = laser_odom.stats if laser_odom is not None else None
    for kind, n in mapper.stats.rejected.items():
        result.rejected[kind] += n
    result.mapper = mapper  # the outputs stage saves it
