"""The ``classify`` and ``learn`` sub-commands of ``semantic-perception`` (argument parsing and
printing only; the work is done by :mod:`semantic_perception.offline`, :mod:`.forests`).

Heavy modules (torch) are imported inside the commands so ``semantic-perception labels`` stays
fast.
"""

from __future__ import annotations

import argparse
import dataclasses
import functools
import sys
import time
from pathlib import Path

from semantic_perception.perception_config import MODES, PRECISIONS


class PerceptionCliError(Exception):
    """A user-facing error of the classify/learn commands (bad file, bad input)."""


def _known_errors() -> tuple[type[BaseException], ...]:
    from semantic_perception.common.posterior import PosteriorError
    from semantic_perception.forests import ForestError
    from semantic_perception.image_sources import SourceError
    from semantic_perception.images import ImageError
    from semantic_perception.likelihood import LikelihoodError
    from semantic_perception.network.errors import ModelFileError
    return (ModelFileError, ImageError, ForestError, SourceError, LikelihoodError,
            PosteriorError)


def _add_network_options(p: argparse.ArgumentParser) -> None:
    g = p.add_argument_group('network (defaults from perception.yaml)')
    g.add_argument('--config', help='perception YAML (default: the shipped perception.yaml)')
    g.add_argument('--weights', help='.caffemodel or PyTorch checkpoint (.pth, .pth.tar)')
    g.add_argument('--prototxt', help='Caffe deploy .prototxt')
    g.add_argument('--mean', help='Caffe mean .binaryproto')
    g.add_argument('--categories', help='category file (default: shipped Places205/365 list)')
    g.add_argument('--architecture', choices=('auto', 'caffe', 'torchvision_alexnet'))
    g.add_argument('--device', help='cpu, cuda or cuda:N')
    g.add_argument('--precision', choices=PRECISIONS,
                   help='float32 (exact, default) | bfloat16 | auto (bfloat16 where native)')
    g.add_argument('--threads', type=int, help='torch threads (0 = all cores)')
    g.add_argument('--batch-size', type=int, help='images per forward pass')
    g.add_argument('--mode', choices=MODES,
                   help="preprocessing recipe (default auto: the weight family's reference)")


def _config(args: argparse.Namespace):
    """perception.yaml with the command-line overrides applied."""
    from semantic_perception.perception_config import load_perception_config

    cfg = load_perception_config(args.config)
    net = {k: v for k, v in {
        'weights': args.weights, 'prototxt': args.prototxt, 'mean': args.mean,
        'categories': args.categories, 'architecture': args.architecture,
        'device': args.device, 'precision': args.precision, 'threads': args.threads,
        'batch_size': args.batch_size}.items() if v is not None}
    if net.get('batch_size', 1) < 1:
        raise PerceptionCliError('--batch-size must be >= 1')
    cfg = dataclasses.replace(cfg, network=dataclasses.replace(cfg.network, **net))
    if args.mode:
        cfg = dataclasses.replace(cfg, mode=args.mode)
    return cfg


def _progress(total: int | None, what: str, quiet: bool):
    from semantic_perception.common.progress import Progress
    return Progress(total, what, enabled=False if quiet else None)


# -- classify ------------------------------------------------------------------------------
def add_classify_parser(sub) -> None:
    p = sub.add_parser('classify', help='classify images, folders or a rosbag2 image topic',
                       description='Per-frame maximum-likelihood (ML, eq. 2) and filtered '
                       'maximum-a-posteriori (MAP) place labels as CSV. The filter restarts '
                       'at each PATH.')
    p.add_argument('paths', nargs='+', metavar='PATH',
                   help='image file, folder (recursive) or rosbag2 (directory, .mcap, .db3)')
    p.add_argument('--topic', help='image topic of a rosbag2 (needed if it has several)')
    p.add_argument('--output', '-o', help='write the CSV here (default: stdout)')
    p.add_argument('--features-out', help='also save the fc7 features (.npz, for learn)')
    p.add_argument('--domain', help='domain of places.yaml (default: perception.yaml)')
    p.add_argument('--places-config', help='places YAML (default: the shipped one)')
    p.add_argument('--classifiers', help='directory of one-vs-all forests')
    p.add_argument('--stay-probability', type=float, help='filter stay probability [0, 1)')
    p.add_argument('--quiet', '-q', action='store_true', help='no progress bar or summary')
    _add_network_options(p)
    p.set_defaults(func=cmd_classify)


def _reporting_user_errors(command):
    """Turn the core's file/input errors into a PerceptionCliError (one line, exit 2)."""
    @functools.wraps(command)
    def run(args: argparse.Namespace) -> int:
        try:
            return command(args)
        except _known_errors() as exc:
            raise PerceptionCliError(str(exc)) from None
    return run


@_reporting_user_errors
def cmd_classify(args: argparse.Namespace) -> int:
    from semantic_perception.categorizer import build_categorizer
    from semantic_perception.common.atomic import atomic_write_text
    from semantic_perception.forests import save_features
    from semantic_perception.image_sources import count_frames
    from semantic_perception.offline import classify_paths, csv_text, feature_source

    cfg = _config(args)
    dom = {k: v for k, v in {'domain': args.domain,
                             'places_config': args.places_config}.items() if v is not None}
    cfg = dataclasses.replace(cfg, domain=dataclasses.replace(cfg.domain, **dom))
    if args.classifiers is not None:
        cfg = dataclasses.replace(cfg, classifiers=dataclasses.replace(
            cfg.classifiers, directory=args.classifiers))
    if args.stay_probability is not None:
        if not 0 <= args.stay_probability < 1:
            raise PerceptionCliError('--stay-probability must be in [0, 1)')
        cfg = dataclasses.replace(cfg, stay_probability=args.stay_probability)

    def log(message: str) -> None:
        print(f'semantic-perception: {message}', file=sys.stderr)

    total = count_frames(args.paths, args.topic)
    categorizer, _ = build_categorizer(cfg, log=log)
    if not args.quiet:
        log(categorizer.model.describe())
    start = time.perf_counter()
    with _progress(total, 'classify', args.quiet) as bar:
        results = list(classify_paths(categorizer, args.paths, args.topic,
                                      cfg.network.batch_size, bool(args.features_out),
                                      on_frame=bar.update))
    seconds = time.perf_counter() - start
    text = csv_text(results)
    if args.output:
        atomic_write_text(args.output, text)
    else:
        sys.stdout.write(text)
    if args.features_out:
        good = [r for r in results if r.features is not None]
        import numpy as np
        feats = np.stack([r.features for r in good]) if good else \
            np.zeros((0, categorizer.model.feature_dim), np.float32)
        save_features(args.features_out, feats, [r.frame.source for r in good],
                      feature_source(categorizer.model))
    bad = sum(r.posterior is None for r in results)
    if not args.quiet:
        rate = len(results) / seconds if seconds > 0 else float('inf')
        log(f'{len(results)} frames ({bad} unusable) in {seconds:.2f} s, {rate:.1f} frames/s')
        for r in results:
            if r.posterior is None:
                error = r.frame.error or ''
                log(f'skipped {error}' if error.startswith(r.frame.source)
                    else f'skipped {r.frame.source}: {error}')
    return 1 if results and bad == len(results) else 0


# -- learn ---------------------------------------------------------------------------------
def add_learn_parser(sub) -> None:
    p = sub.add_parser('learn', help='learn a new place class (one-vs-all forest on fc7)',
                       description='Train a one-vs-all random forest that separates NAME '
                       '(positives) from known classes (negatives), print the training time '
                       'and a held-out score, save NAME.forest.npz in the classifier '
                       'directory. Image folders need the network; .npz feature files '
                       '(classify --features-out) do not.')
    p.add_argument('name', metavar='NAME', help='class name ([a-z][a-z0-9_]*)')
    p.add_argument('--positives', required=True, action='append', metavar='DIR|FILE.npz',
                   help='images (folder, recursive) or a feature file of the new class; '
                   'repeatable')
    p.add_argument('--negatives', action='append', default=[], metavar='DIR|FILE.npz',
                   help='images or features of the known classes; repeatable')
    p.add_argument('--negatives-features', action='append', default=[], metavar='FILE',
                   help='feature file of the known classes; repeatable')
    p.add_argument('--output-dir', help='classifier directory (default: perception.yaml '
                   'classifiers.directory)')
    p.add_argument('--trees', type=int, help='number of trees')
    p.add_argument('--negative-ratio', type=float, help='negatives per tree / positives')
    p.add_argument('--held-out', type=float, help='fraction held out for the score (0: none)')
    p.add_argument('--seed', type=int, help='random seed')
    p.add_argument('--quiet', '-q', action='store_true', help='no progress bar')
    _add_network_options(p)
    p.set_defaults(func=cmd_learn)


def _load_examples(paths: list[str], what: str, cfg, state: dict, quiet: bool):
    import numpy as np

    from semantic_perception.forests import load_features
    from semantic_perception.images import list_image_files

    blocks, sources = [], []
    for path in paths:
        if path.endswith('.npz'):
            feats, source = load_features(path)
            blocks.append(feats)
            sources.append(source)
            continue
        if not Path(path).is_dir():
            raise PerceptionCliError(f'{path}: not a folder of images or a .npz feature file')
        if 'model' not in state:
            from semantic_perception.categorizer import load_model
            state['model'] = load_model(cfg.network)
        from semantic_perception.offline import extract_features, feature_source
        model = state['model']
        total = len(list_image_files([path]))
        with _progress(total, f'fc7 {what}', quiet) as bar:
            feats, _, errors = extract_features(model, [path], cfg.mode,
                                                cfg.network.batch_size, bar.update)
        for problem in errors:
            print(f'semantic-perception: skipped {problem}', file=sys.stderr)
        if feats.shape[0] == 0:
            raise PerceptionCliError(f'{path}: no readable images')
        blocks.append(feats)
        sources.append(feature_source(model))
    dims = {b.shape[1] for b in blocks}
    if len(dims) != 1:
        raise PerceptionCliError(f'{what}: feature sizes differ between inputs ({sorted(dims)})')
    return np.concatenate(blocks), sources


@_reporting_user_errors
def cmd_learn(args: argparse.Namespace) -> int:
    from semantic_perception.forests import ForestParams, learn_class, save_forest

    cfg = _config(args)
    negatives = list(args.negatives) + list(args.negatives_features)
    if not negatives:
        raise PerceptionCliError('give --negatives DIR|FILE.npz or --negatives-features FILE '
                                 '(examples of the known classes)')
    out_dir = args.output_dir or cfg.classifiers.directory
    if not out_dir:
        raise PerceptionCliError('no classifier directory: give --output-dir or set '
                                 'classifiers.directory in perception.yaml')
    tr = cfg.training
    params = ForestParams(
        n_trees=args.trees if args.trees is not None else tr.trees,
        max_depth=tr.max_depth or None, min_samples_leaf=tr.min_samples_leaf,
        negative_ratio=args.negative_ratio if args.negative_ratio is not None
        else tr.negative_ratio,
        seed=args.seed if args.seed is not None else tr.seed,
        threads=cfg.network.threads)
    held_out = args.held_out if args.held_out is not None else tr.held_out
    state: dict = {}
    pos, pos_src = _load_examples(args.positives, 'positives', cfg, state, args.quiet)
    neg, neg_src = _load_examples(negatives, 'negatives', cfg, state, args.quiet)
    if pos.shape[1] != neg.shape[1]:
        raise PerceptionCliError(f'positives are {pos.shape[1]}-d, negatives '
                                 f'{neg.shape[1]}-d features')
    known = sorted({s for s in pos_src + neg_src if s})
    if len(known) > 1:
        print('semantic-perception: warning: features come from different networks: '
              + '; '.join(known), file=sys.stderr)
    result = learn_class(args.name, pos, neg, params, held_out,
                         feature_source=known[0] if known else '')
    path = save_forest(result.forest, out_dir)
    print(f'class {args.name!r}: {pos.shape[0]} positives, {neg.shape[0]} negatives, '
          f'{pos.shape[1]}-d features, {params.n_trees} trees')
    if result.held_out_auc is not None:
        npos, nneg = result.held_out_counts
        print(f'held-out ({npos} positives, {nneg} negatives): AUC {result.held_out_auc:.4f}, '
              f'recall {result.held_out_recall:.3f}, false positives '
              f'{result.held_out_false_positive_rate:.4f} at p > 0.5 '
              f'(trained in {result.evaluation_seconds:.2f} s without them)')
    print(f'training time {result.training_seconds:.2f} s (all examples), '
          f'{result.forest.n_nodes} nodes, depth {result.forest.depth}')
    print(f'saved {path}')
    return 0
