"""``object-boost`` command line: parses arguments and calls the pure core.

Sub-commands:
  priors build     build the object prior table from NYU Depth V2 ground truth (--check: compare)
  priors show      top objects per NYU scene type or per place
  priors mapping   the NYU class -> ImageNet classes mapping of a table
  detect IMAGE     proposals, classification and top-5 before/after boosting for one image
  evaluate ROOT    top-1/top-5 before and after boosting on a folder of labelled crops
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

from object_boost.build import BuildInputs, build_prior_table
from object_boost.classifier import (
    DEVICES,
    FORMATS,
    INFERENCE_MODES,
    PRECISIONS,
    PREPROCESSING_MODES,
    ClassifierError,
    ClassifierSpec,
    ClassifierUnavailable,
    imagenet_categories,
    load_classifier,
)
from object_boost.config import load_object_boost_config
from object_boost.evaluate import DatasetError
from object_boost.nyu import STATISTICS, NyuDataError
from object_boost.priors import (
    MODES,
    MissingPriorError,
    ObjectPriorTable,
    PriorTableError,
    build_place_priors,
    format_prior_table,
    load_prior_table,
    shipped_table_path,
)
from object_boost.proposals import ProposalError
from object_boost.wordnet import MappingError
from semantic_perception.categories import CategoryFileError
from semantic_perception.common.config import ConfigError
from semantic_perception.common.labels import load_label_set
from semantic_perception.common.posterior import PlacePosterior, PosteriorError
from semantic_perception.common.progress import Progress

#: NYU classes left out of "top objects" listings unless --all-classes: structure and the
#: three catch-all classes.
NOT_OBJECTS = ('wall', 'floor', 'ceiling', 'otherprop', 'otherfurniture', 'otherstructure')
_ERRORS = (ConfigError, CategoryFileError, FileNotFoundError, NyuDataError, MappingError,
           PriorTableError, MissingPriorError, ClassifierError, ClassifierUnavailable,
           DatasetError, ProposalError, PosteriorError)


# -- shared setup -----------------------------------------------------------------------------

def _table(args: argparse.Namespace):
    """(config, prior table, default probability) from the common options."""
    config = load_object_boost_config(args.config)
    table = load_prior_table(args.table or config.priors.table)
    default = args.default_probability if args.default_probability is not None \
        else config.priors.default_probability
    return config, table, default


def _context(args: argparse.Namespace):
    """(config, label set, prior table, place priors) from the common options."""
    config, table, default = _table(args)
    labels = load_label_set(args.places, args.domain)
    priors = build_place_priors(table, config.place_scenes(labels), imagenet_categories().names,
                                default)
    return config, labels, table, priors


def _add_common(parser: argparse.ArgumentParser) -> None:
    parser.add_argument('--config', help='object_boost YAML (default: the shipped '
                        'config/object_boost.yaml)')
    parser.add_argument('--places', help='places YAML (default: the shipped config/places.yaml)')
    parser.add_argument('--domain', help="place domain (default: places.yaml's default_domain)")
    parser.add_argument('--table', help='prior table (default: priors.table of the config, '
                        'else the shipped NYU 40-class table)')
    parser.add_argument('--default-probability', type=float,
                        help='prior of non-occurring/unmapped classes (default: config)')


def _add_classifier(parser: argparse.ArgumentParser) -> None:
    group = parser.add_argument_group('classifier (ImageNet AlexNet; default: the config)')
    group.add_argument('--weights', help='alexnet-owt-*.pth (torchvision) or '
                       'bvlc_reference_caffenet.caffemodel')
    group.add_argument('--format', choices=FORMATS, help='weights format (default: auto)')
    group.add_argument('--prototxt', help='Caffe deploy .prototxt')
    group.add_argument('--categories', help='category file (default: shipped synset_words.txt)')
    group.add_argument('--mean', help='"B,G,R" mean (0-255) or a .binaryproto file '
                       "(default: the weights' convention)")
    group.add_argument('--device', choices=DEVICES, help='cpu or cuda')
    group.add_argument('--batch-size', type=int, help='crops per forward pass')
    group.add_argument('--precision', choices=PRECISIONS,
                       help='float32 (exact, the default), bfloat16, or auto (bfloat16 where '
                       'the CPU computes it natively)')
    group.add_argument('--inference', choices=INFERENCE_MODES,
                       help='exact (default: every box crop through the whole network) or '
                       'shared_trunk (conv trunk once per image; faster, approximate)')
    group.add_argument('--preprocessing', choices=PREPROCESSING_MODES,
                       help="per-crop recipe (default auto: the weights' reference recipe)")


def _classifier_spec(args: argparse.Namespace, base: ClassifierSpec) -> ClassifierSpec:
    def path(value, default):
        return Path(value) if value else default
    return ClassifierSpec(
        weights=path(args.weights, base.weights),
        format=args.format or base.format,
        prototxt=path(args.prototxt, base.prototxt),
        categories=path(args.categories, base.categories),
        mean=args.mean if args.mean is not None else base.mean,
        device=args.device or base.device,
        batch_size=args.batch_size or base.batch_size,
        precision=args.precision or base.precision,
        inference=getattr(args, 'inference', None) or base.inference,
        preprocessing=getattr(args, 'preprocessing', None) or base.preprocessing,
        trunk_sides=base.trunk_sides)


def _name(index: int) -> str:
    return imagenet_categories().descriptions[index].split(',')[0]


# -- priors -----------------------------------------------------------------------------------

def _cmd_priors_build(args: argparse.Namespace) -> int:
    inputs = BuildInputs(statistic=args.statistic, min_pixels=args.min_pixels).with_paths(
        scene_table=args.scene_table, pixel_counts=args.pixel_counts, labels40=args.labels40,
        mat=args.mat, class40_names=args.class40_names, names_to_40=args.names_to_40,
        scannet=args.scannet, wordnet=args.wordnet, synsets=args.synsets,
        exceptions=args.exceptions)
    progress = Progress(None, 'NYU label images') if args.mat else None

    def report(done: int, total: int) -> None:
        progress.total = total
        progress.update(done - progress.count)
    result = build_prior_table(inputs, report if progress is not None else None)
    if progress is not None:
        progress.close()
    text = format_prior_table(result.table)
    if args.out:
        from semantic_perception.common.atomic import atomic_write_text
        atomic_write_text(Path(args.out), text)
        print(f'wrote {args.out}: {result.table.level}, {len(result.table.scenes)} scene types, '
              f'{len(result.table.classes)} classes, {len(result.table.mapping)} mapped, '
              f'{int(result.table.images.sum())} images', file=sys.stderr)
    if args.check is not None:
        against = Path(args.check) if args.check else shipped_table_path()
        current = against.read_text(encoding='utf-8')
        if current == text:
            print(f'identical to {against}')
            return 0
        old, new = current.splitlines(), text.splitlines()
        first = next((i for i, (a, b) in enumerate(zip(old, new)) if a != b),
                     min(len(old), len(new)))
        print(f'DIFFERS from {against} (first difference at line {first + 1})')
        return 1
    if not args.out:
        sys.stdout.write(text)
    return 0


def _scene_rows(table: ObjectPriorTable, scenes: list[str], all_classes: bool, top: int):
    rows = []
    for scene in scenes:
        s = table.scene_index(scene)
        images = int(table.images[s])
        if images == 0:
            rows.append((scene, images, []))
            continue
        values = table.values[s].astype(np.float64)
        if table.statistic == 'presence':
            shown = values / images
        else:
            shown = values / values.sum()
        order = [k for k in np.argsort(-shown, kind='stable')
                 if all_classes or table.classes[k] not in NOT_OBJECTS]
        rows.append((scene, images, [(table.classes[k], float(shown[k]))
                                     for k in order[:top] if shown[k] > 0]))
    return rows


def _cmd_priors_show(args: argparse.Namespace) -> int:
    names = imagenet_categories().names
    if args.scene:
        _, table, default = _table(args)
        scenes = list(dict.fromkeys(s for s in args.scene))
        unit = 'of images' if table.statistic == 'presence' else 'of pixels'
        rows = _scene_rows(table, scenes, args.all_classes, args.top)
        if args.markdown:
            print(f'| NYU scene type | labelled images | top NYU classes (share {unit}) | '
                  'top ImageNet classes, p(c \\| scene) |')
            print('|---|---|---|---|')
        for scene, images, classes in rows:
            nyu = ', '.join(f'{c} {v:.0%}' for c, v in classes) or '(no labelled images)'
            if images:
                q = table.imagenet_distribution([scene], names)
                p = (1 - len(names) * default) * q + default
                order = np.argsort(-p, kind='stable')[:args.top]
                inet = ', '.join(f'{_name(i)} {p[i]:.3f}' for i in order)
            else:
                inet = '(none)'
            if args.markdown:
                print(f'| {scene} | {images} | {nyu} | {inet} |')
            else:
                print(f'{scene} ({images} labelled images)\n  NYU:      {nyu}\n'
                      f'  ImageNet: {inet}')
        return 0
    _, labels, _, priors = _context(args)
    places = args.place or list(priors.labels)
    if args.markdown:
        print('| place | NYU scene types | top ImageNet classes, p(c \\| place) |')
        print('|---|---|---|')
    for place in places:
        row = priors.row(place)
        scenes = priors.scenes[priors.index(place)]
        if not scenes:
            text = f'neutral (uniform, {row[0]:.4f} each)'
        else:
            order = np.argsort(-row, kind='stable')[:args.top]
            text = ', '.join(f'{_name(i)} {row[i]:.3f}' for i in order)
        where = ', '.join(scenes) or '-'
        if args.markdown:
            print(f'| {place} | {where} | {text} |')
        else:
            print(f'{place} [{labels.domain}] <- {where}\n  {text}')
    return 0


def _cmd_priors_mapping(args: argparse.Namespace) -> int:
    table = load_prior_table(args.table)
    wanted = args.nyu_class or list(table.classes)
    for name in wanted:
        if name not in table.classes:
            raise MissingPriorError(f'{name!r} is not a class of {table.source}')
        mapping = table.mapping.get(name)
        if mapping is None:
            print(f'{name}: (no ImageNet class)')
            continue
        print(f'{name}: {len(mapping.imagenet)} ImageNet classes from '
              f'{len(mapping.members)} NYU name(s)')
        for member, wnids in sorted(mapping.members.items()):
            index = imagenet_categories()
            shown = ', '.join(_name(index.index(w)) for w in wnids)
            print(f'  {member}: {shown}')
    return 0


# -- detect -----------------------------------------------------------------------------------

def _read_boxes(path: str) -> np.ndarray:
    rows = []
    for number, line in enumerate(Path(path).read_text(encoding='utf-8').splitlines(), 1):
        line = line.split('#', 1)[0].strip()
        if not line:
            continue
        parts = line.replace(',', ' ').split()
        try:
            values = [float(v) for v in parts]
        except ValueError:
            raise ProposalError(f'{path}, line {number}: expected 4 numbers x0 y0 x1 y1') \
                from None
        if len(values) != 4:
            raise ProposalError(f'{path}, line {number}: expected 4 numbers x0 y0 x1 y1')
        rows.append(values)
    return np.array(rows).reshape(-1, 4)


def _parse_posterior(text: str) -> PlacePosterior:
    labels, values = [], []
    for item in text.split(','):
        name, sep, value = item.partition('=')
        if not sep:
            raise PosteriorError(f'--posterior: expected place=probability, got {item!r}')
        labels.append(name.strip())
        try:
            values.append(float(value))
        except ValueError:
            raise PosteriorError(f'--posterior: {value!r} is not a number') from None
    return PlacePosterior(0, '', tuple(labels), np.array(values))


def _cmd_detect(args: argparse.Namespace) -> int:
    from object_boost.detector import ObjectBooster
    from object_boost.evaluate import read_image

    config, labels, _, priors = _context(args)
    if args.place is not None:
        priors.index(args.place)  # a missing prior fails before the weights are loaded
    classifier = load_classifier(_classifier_spec(args, config.classifier))
    proposals = config.proposals
    if args.max_boxes is not None:
        proposals = proposals.with_max_boxes(args.max_boxes)
    booster = ObjectBooster(classifier, priors, proposals, config.detections,
                            batch_size=args.batch_size or config.classifier.batch_size,
                            mode=args.mode or config.priors.mode)
    image = read_image(args.image)
    boxes = _read_boxes(args.boxes) if args.boxes else None
    posterior = _parse_posterior(args.posterior) if args.posterior else None
    result = booster.detect(image, place=args.place, posterior=posterior, boxes=boxes)
    print(format_detections(result, args.top_k))
    if args.annotate:
        import cv2

        from object_boost.annotate import annotate
        drawn = annotate(image, result, args.annotate_boxes)
        ok, data = cv2.imencode(Path(args.annotate).suffix or '.png', drawn[:, :, ::-1])
        if not ok:
            raise ProposalError(f'{args.annotate}: cannot encode this image type')
        from semantic_perception.common.atomic import atomic_write_bytes
        atomic_write_bytes(Path(args.annotate), data.tobytes())
    if args.json:
        from semantic_perception.common.atomic import atomic_write_text
        atomic_write_text(Path(args.json), json.dumps(detections_json(result, args.top_k),
                                                      indent=1) + '\n')
    return 0


def format_detections(result, k: int = 5) -> str:
    """Human-readable top-k before/after per box."""
    top = result.top(k)
    head = f'{len(result)} boxes; prior: {result.place or "none (not boosted)"}'
    lines = [head]
    for i in range(len(result)):
        x0, y0, x1, y1 = result.boxes[i]
        score = result.proposal_scores[i]
        lines.append(f'#{i:<3d} [{x0:.0f}, {y0:.0f}, {x1:.0f}, {y1:.0f}]'
                     + ('' if np.isnan(score) else f' proposal {score:.4f}'))
        for tag, idx, val in (('before', top.before, top.before_p),
                              ('after ', top.after, top.after_p)):
            cells = '  '.join(f'{result.label(int(c))} {v:.3f}' for c, v in zip(idx[i], val[i]))
            lines.append(f'     {tag}: {cells}')
    return '\n'.join(lines)


def detections_json(result, k: int = 5) -> dict:
    top = result.top(k)
    boxes = []
    for i in range(len(result)):
        score = float(result.proposal_scores[i])
        boxes.append({
            'box': [float(v) for v in result.boxes[i]],
            'proposal_score': None if np.isnan(score) else score,
            'before': [{'wnid': result.categories.names[int(c)], 'name': result.label(int(c)),
                        'p': float(v)} for c, v in zip(top.before[i], top.before_p[i])],
            'after': [{'wnid': result.categories.names[int(c)], 'name': result.label(int(c)),
                       'p': float(v)} for c, v in zip(top.after[i], top.after_p[i])],
        })
    return {'prior': result.place, 'boxes': boxes}


# -- evaluate ---------------------------------------------------------------------------------

def _cmd_evaluate(args: argparse.Namespace) -> int:
    from object_boost.classifier import classify_crops
    from object_boost.evaluate import evaluate, find_crops, load_scores, read_image

    config, labels, _, priors = _context(args)
    categories = imagenet_categories()
    crops = find_crops(args.root, categories, labels.names)
    if args.scores:
        probabilities = load_scores(args.scores, crops, categories)
    else:
        classifier = load_classifier(_classifier_spec(args, config.classifier))
        batch = args.batch_size or config.classifier.batch_size
        progress = Progress(len(crops), 'crops')
        parts = []
        for start in range(0, len(crops), batch):
            chunk = crops[start:start + batch]
            parts.append(classify_crops(classifier, [read_image(c.path) for c in chunk], batch))
            progress.update(len(chunk))
        progress.close()
        probabilities = np.concatenate(parts)
    result = evaluate(crops, probabilities, priors, args.top_k)
    k = result.k
    print(f'{result.overall.count} crops, domain {labels.domain!r}, top-1 / top-{k} accuracy')
    print(f'  {"place":<20} {"crops":>6}  {"top-1 before":>12} {"top-1 after":>12}'
          f'  {f"top-{k} before":>12} {f"top-{k} after":>12}')
    for name, acc in [*result.per_place.items(), ('all', result.overall)]:
        print(f'  {name:<20} {acc.count:>6}  {acc.top1_before:>12.1%} {acc.top1_after:>12.1%}'
              f'  {acc.topk_before:>12.1%} {acc.topk_after:>12.1%}')
    if args.json:
        from dataclasses import asdict

        from semantic_perception.common.atomic import atomic_write_text
        data = {'k': k, 'overall': asdict(result.overall),
                'per_place': {n: asdict(a) for n, a in result.per_place.items()},
                'per_label': {categories.names[i]: asdict(a)
                              for i, a in result.per_label.items()}}
        atomic_write_text(Path(args.json), json.dumps(data, indent=1) + '\n')
    return 0


# -- parser -----------------------------------------------------------------------------------

def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog='object-boost',
        description='Object recognition boosted by the place: NYU Depth V2 object priors, '
                    'proposals, classification before/after eq. (6).')
    sub = parser.add_subparsers(dest='command', required=True)

    priors = sub.add_parser('priors', help='build and inspect the object prior table')
    psub = priors.add_subparsers(dest='priors_command', required=True)
    build = psub.add_parser('build', help='build the prior table from NYU ground truth',
                            description='Defaults: the data shipped in object_boost/data/.')
    src = build.add_mutually_exclusive_group()
    src.add_argument('--pixel-counts', help='40-class per-image pixel-count TSV')
    src.add_argument('--labels40', help='folder or .tgz of 40-class label PNGs')
    src.add_argument('--mat', help='nyu_depth_v2_labeled.mat (HDF5): 894-name priors')
    build.add_argument('--scene-table', help='scene type of each labelled image (TSV)')
    build.add_argument('--class40-names', help='nyu40_names.tsv')
    build.add_argument('--names-to-40', help='nyu894_names_to_40.tsv')
    build.add_argument('--scannet', help='scannetv2-labels.combined.tsv')
    build.add_argument('--wordnet', help='wordnet.is_a.txt')
    build.add_argument('--synsets', help='synset_words.txt')
    build.add_argument('--exceptions', help='reviewed mapping exceptions (YAML)')
    build.add_argument('--statistic', choices=STATISTICS, default='presence',
                       help='presence: images containing the class; pixels: its pixel count')
    build.add_argument('--min-pixels', type=int, default=1,
                       help='pixels a class needs in an image to count as present')
    build.add_argument('--out', help='write the table here (atomically)')
    build.add_argument('--check', nargs='?', const='', metavar='TABLE',
                       help='compare with TABLE (default: the shipped table); exit 1 if it '
                            'differs')
    build.set_defaults(func=_cmd_priors_build)

    show = psub.add_parser('show', help='top objects per NYU scene type or per place')
    _add_common(show)
    what = show.add_mutually_exclusive_group()
    what.add_argument('--scene', nargs='+', help='NYU scene types')
    what.add_argument('--place', nargs='+', help='places of the domain (default: all)')
    show.add_argument('--top', type=int, default=8, help='entries per row')
    show.add_argument('--all-classes', action='store_true',
                      help='also list wall, floor, ceiling and the other* catch-all classes')
    show.add_argument('--markdown', action='store_true', help='print a Markdown table')
    show.set_defaults(func=_cmd_priors_show)

    mapping = psub.add_parser('mapping', help='NYU class -> ImageNet classes of a table')
    mapping.add_argument('--table', help='prior table (default: the shipped one)')
    mapping.add_argument('nyu_class', nargs='*', help='classes to show (default: all)')
    mapping.set_defaults(func=_cmd_priors_mapping)

    detect = sub.add_parser('detect', help='classify and boost the objects in one image')
    detect.add_argument('image', help='image file')
    where = detect.add_mutually_exclusive_group()
    where.add_argument('--place', help='the place the image was taken in (MAP place)')
    where.add_argument('--posterior', help='place posterior "kitchen=0.7,office=0.3"')
    detect.add_argument('--mode', choices=MODES, help='prior from a --posterior: map or soft')
    _add_common(detect)
    _add_classifier(detect)
    detect.add_argument('--boxes', help='boxes from another detector: "x0 y0 x1 y1" per line '
                        '(default: the built-in proposals)')
    detect.add_argument('--max-boxes', type=int, help='proposals per image (default: config)')
    detect.add_argument('--top-k', type=int, default=5, help='classes shown per box')
    detect.add_argument('--annotate', help='write an annotated copy of the image here')
    detect.add_argument('--annotate-boxes', type=int, default=10,
                        help='boxes drawn on the annotated image')
    detect.add_argument('--json', help='also write the detections as JSON here')
    detect.set_defaults(func=_cmd_detect)

    ev = sub.add_parser('evaluate', help='accuracy before/after boosting on labelled crops',
                        description='ROOT/<place>/<label>/<image>; label = wnid or the '
                        "class's first name with _ for spaces.")
    ev.add_argument('root', help='crop folder')
    ev.add_argument('--scores', help='classifier probabilities (.npz: files, probabilities, '
                    'categories) instead of running a classifier')
    _add_common(ev)
    _add_classifier(ev)
    ev.add_argument('--top-k', type=int, default=5, help='k of the top-k accuracy')
    ev.add_argument('--json', help='also write the figures as JSON here')
    ev.set_defaults(func=_cmd_evaluate)
    return parser


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        return args.func(args)
    except _ERRORS as exc:
        print(f'object-boost: error: {exc}', file=sys.stderr)
        return 2
    except ValueError as exc:  # settings out of range (default probability, k, ...)
        print(f'object-boost: error: {exc}', file=sys.stderr)
        return 2


if __name__ == '__main__':
    sys.exit(main())
