"""Object boost: eq. (6) re-weighting, proposals, and the per-frame pipeline around the CNN.

Figures:
- boosting alone (prior of the posterior + eq. 6 + renormalisation), 100 proposals x 1000
  classes, MAP and soft prior, and the same plus the top-5 before and after [ms] (target:
  <= 1 ms);
- proposal generation on a 640x480 synthetic scene and on 640x480 noise (the cluttered worst
  case) [ms], and proposal recall at IoU 0.7 on synthetic scenes against the same
  sliding-window grid ranked by its integral-image score alone (the baseline);
- per ImageNet AlexNet (torchvision layout and BVLC CaffeNet, full size, RANDOM weights written
  in the real file formats and loaded with the real loaders -- the speed does not depend on
  the weight values), all float32:
  * the tuning steps, each against its alternative in the same run: CNN ms per crop at each
    batch size, 2 vs 1 threads, channels-last vs contiguous memory, per-crop recipe vs the
    perception package's preprocess vs the former squeeze warp;
  * whole frames (proposals + crops + CNN + boost) in the three modes: exact per-crop as it
    was (squeeze, batch 50), exact batched (the reference recipe, the configured batch size,
    one worker thread per core: the default as shipped; and the same as one batch on all
    torch threads, as before the workers), shared trunk (the configured pyramid, box
    regions), interleaved for the speed-ups between them; then the exact default and the
    shared trunk each alone, frame after frame, which carry the targets (issue 17: <= 800 ms
    exact, <= 150 ms shared trunk; interleaved, six configurations evict each other's weights
    from the caches);
    and two more shared-trunk settings beside it: the same pyramid as first built (whole
    image per level, nearest level in log scale, plain head) and a finer pyramid (two more
    levels, each doubling the long side) for agreement rather than speed, with the trunk's
    input per frame (in frames of pixels);
  * agreement of each shared-trunk setting with exact per-crop classification on the
    proposals of synthetic scenes: top-1, top-5 (exact top-1 among the shared trunk's top
    5; target >= 90 % for the default setting), and for the default before and after the
    kitchen boost. With random weights this measures the approximation of the features,
    not what trained weights would give.
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

import numpy as np

# This script is bench/object_boost.py: its folder must not shadow the object_boost package.
_HERE = Path(__file__).resolve().parent
sys.path[:] = [p for p in sys.path if Path(p or '.').resolve() != _HERE]
sys.path.append(str(_HERE))
from benchlib import Bench, interleaved, time_call  # noqa: E402


def _recall(boxes_per_scene, objects_per_scene, limit: int) -> float:
    from object_boost.proposals import box_iou
    hit = total = 0
    for boxes, objects in zip(boxes_per_scene, objects_per_scene):
        for obj in objects:
            total += 1
            hit += len(boxes) > 0 and box_iou(obj, boxes[:limit]).max() >= 0.7
    return hit / total


def _random_weights(folder: Path, family: str) -> Path:
    """Full-size random ImageNet AlexNet weights in the real file format of ``family``."""
    import torch

    from semantic_perception.network.caffe_io import write_caffemodel
    from semantic_perception.network.synthetic import random_alexnet_state_dict, random_caffenet
    if family == 'torchvision':
        path = folder / 'alexnet-owt-random.pth'
        torch.save(random_alexnet_state_dict(1000, seed=0), path)
    else:
        path = folder / 'caffenet-random.caffemodel'
        write_caffemodel(random_caffenet(1000, seed=0), path)
    return path


def _agreement(exact: np.ndarray, other: np.ndarray) -> tuple[float, float, float]:
    """(top-1 agreement, exact top-1 within other's top-5, mean top-5 overlap) [%]."""
    from object_boost.boost import top_k
    e5, o5 = top_k(exact, 5)[0], top_k(other, 5)[0]
    top1 = float(np.mean(e5[:, 0] == o5[:, 0]))
    in5 = float(np.mean([e5[i, 0] in o5[i] for i in range(len(e5))]))
    overlap = float(np.mean([len(set(e5[i]) & set(o5[i])) / 5 for i in range(len(e5))]))
    return top1 * 100, in5 * 100, overlap * 100


def _cnn_figures(bench, name, family, weights, scenes, config, priors, reps) -> None:
    """Exact per-crop (as before) vs exact batched vs shared trunk for one weight family,
    with the measured tuning steps (batch size, threads, memory format, recipe)."""
    import copy

    import torch

    from object_boost.boost import boost
    from object_boost.classifier import (
        IMAGENET_BGR_MEAN,
        AlexNetClassifier,
        ClassifierSpec,
        SharedTrunkClassifier,
        imagenet_categories,
        load_classifier,
    )
    from object_boost.crop_recipes import SpreadOverCores
    from object_boost.detector import ObjectBooster, crop_boxes
    from object_boost.proposals import propose
    from semantic_perception.network import load_network
    from semantic_perception.network.preprocessing import preprocess

    settings, det = config.proposals, config.detections
    image = scenes[0]
    crops = crop_boxes(image, propose(image, settings).boxes, det.context)
    n = len(crops)
    exact = load_classifier(ClassifierSpec(weights, precision='float32'))
    model, recipe = exact.model, exact.recipe

    # -- tuning steps, each against its alternative in this run (interleaved) ---------------
    from object_boost.crop_recipes import recipe_batch
    batch = recipe_batch(crops, model.spec, recipe)
    rounds = max(2, reps // 2)

    def batched(size):
        def run():
            for start in range(0, n, size):
                model.forward(batch[start:start + size])
        return run
    sizes = (25, 50, 100) if bench.quick else (10, 25, 50, 100)
    sweep = interleaved({size: batched(size) for size in sizes}, rounds)
    per_crop = {size: wall * 1e3 / n for size, (wall, _) in sweep.items()}
    best = min(per_crop, key=per_crop.get)
    bench.add(f'{name}: CNN per crop, best batch size {best}', per_crop[best], 'ms',
              note=', '.join(f'batch {k}: {v:.2f}' for k, v in per_crop.items()))
    chunk = batch[:best]

    def threads(count):
        def run():
            torch.set_num_threads(count)
            model.forward(chunk)
            torch.set_num_threads(2)
        return run
    t = interleaved({1: threads(1), 2: threads(2)}, rounds)
    bench.add(f'{name}: 2 threads vs 1, speed-up', t[1][0] / t[2][0], 'x',
              note=f'{t[1][0] * 1e3 / len(chunk):.2f} / {t[2][0] * 1e3 / len(chunk):.2f} ms '
                   'per crop (wall)')
    plain = copy.deepcopy(model.network).to(memory_format=torch.contiguous_format)
    nchw = chunk.contiguous()

    def contiguous():
        with torch.inference_mode():
            plain(nchw)
    t = interleaved({'nhwc': lambda: model.forward(chunk), 'nchw': contiguous}, rounds)
    bench.add(f'{name}: channels-last vs contiguous memory, speed-up',
              t['nchw'][0] / t['nhwc'][0], 'x')
    t = interleaved({'fast': lambda: recipe_batch(crops, model.spec, recipe),
                      'perception': lambda: preprocess(crops, model.spec, recipe),
                      'squeeze': lambda: preprocess(crops, model.spec, 'squeeze')}, rounds)
    bench.add(f'{name}: preprocessing of {n} crops, recipe {recipe}', t['fast'][0] * 1e3, 'ms',
              note=f"perception package's preprocess: {t['perception'][0] * 1e3:.0f} ms; "
                   f"squeeze (OpenCV warp, the former default): {t['squeeze'][0] * 1e3:.0f} ms")

    # -- the three modes, whole frames -------------------------------------------------------
    categories = imagenet_categories()
    today_model = load_network(weights, architecture='caffe' if family == 'caffe' else
                               'torchvision_alexnet', vocabulary=None, precision='float32',
                               mean=IMAGENET_BGR_MEAN if family == 'caffe' else None)
    today = AlexNetClassifier(today_model, categories, 50, 'squeeze')
    shared = load_classifier(ClassifierSpec(weights, precision='float32',
                                            inference='shared_trunk', batch_size=best,
                                            trunk_sides=config.classifier.trunk_sides))
    sides = shared.trunk.sides
    # the same pyramid as first built: every level over the whole image, each box at the
    # level nearest in log scale, the plain head
    first = SharedTrunkClassifier(model, shared.categories, best, recipe, sides,
                                  regions=False, shrink_penalty=1.0, pack_head=False)
    # a finer pyramid for agreement rather than speed (each box within ~1.4x of its scale)
    fine_sides = tuple(sides) + tuple(2 * sides[-1] * 2 ** i for i in range(2))
    fine = SharedTrunkClassifier(model, shared.categories, best, recipe, fine_sides)
    # the exact default as shipped: the configured batch size (crops per predict call and per
    # forward pass; the workers split each call), not the sweep's best on all torch threads
    shipped = config.classifier.batch_size
    exact.batch_size = shipped
    side_text = ', '.join(map(str, sides))
    shared_modes = {f'shared trunk (long sides {side_text} px, box regions)': shared,
                    f'shared trunk as first built (whole levels {side_text} px)': first,
                    'shared trunk, fine pyramid (long sides '
                    f'{", ".join(map(str, fine_sides))} px, box regions)': fine}
    modes = {'exact per-crop, as before (squeeze, batch 50)':
             ObjectBooster(today, priors, settings, det, batch_size=50),
             f'exact batched (recipe {recipe}, batch {shipped}: the default)':
             ObjectBooster(exact, priors, settings, det, batch_size=shipped)}
    modes.update({label: ObjectBooster(c, priors, settings, det, batch_size=best)
                  for label, c in shared_modes.items()})
    runs = {label: (lambda b=booster: b.detect(image, place='kitchen'))
            for label, booster in modes.items()}
    exact_label = list(modes)[1]
    one_batch = 'exact batched, one batch on all torch threads (not spread over the cores)'

    def not_spread(b=modes[exact_label]):
        SpreadOverCores.enabled = False
        try:
            return b.detect(image, place='kitchen')
        finally:
            SpreadOverCores.enabled = True
    runs[one_batch] = not_spread
    timed = interleaved(runs, reps)
    # The interleaved rounds run six configurations whose weights (a second network for the
    # former mode, the shared trunk's packed heads) are ~1 GB together: each evicts the others'
    # from the caches, which the ratios share fairly but a node running one mode never sees.
    # The absolute frame-time targets apply to each mode run alone, frame after frame (the
    # same rounds, right after; timed by wall and CPU as above).
    alone = {label: interleaved({label: runs[label]}, reps)[label]
             for label in (exact_label, list(modes)[2])}
    labels = list(modes)
    targets = ['', '', '', '', '']
    for label, target in zip(labels, targets):
        wall, cpu = timed[label]
        note = (f'{n} boxes: proposals + crops + CNN + boost, float32; CPU '
                f'{cpu * 1e3:.0f} ms')
        if label in shared_modes:
            trunk = shared_modes[label].trunk
            note += (f'; trunk input {trunk.last_pixels / (image.shape[0] * image.shape[1]):.2f}'
                     f' frames of pixels in {len(trunk.last_regions)} regions')
        bench.add(f'{name} frame: {label}', wall * 1e3, 'ms', target, note=note)
    for label, target in zip((exact_label, list(modes)[2]), ('<= 800', '<= 150')):
        wall, cpu = alone[label]
        bench.add(f'{name} frame, alone: {label}', wall * 1e3, 'ms', target,
                  note=f'{n} boxes, float32, this mode frame after frame (only its weights in '
                       f'the caches); CPU {cpu * 1e3:.0f} ms')
    wall, cpu = timed[one_batch]
    bench.add(f'{name} frame: {one_batch}', wall * 1e3, 'ms',
              note=f'{n} boxes, float32; CPU {cpu * 1e3:.0f} ms; the exact default before '
                   'one worker per core')
    bench.add(f'{name}: speed-up exact spread over the cores / one batch',
              timed[one_batch][0] / timed[exact_label][0], 'x', note='interleaved runs')
    bench.add(f'{name}: speed-up exact batched / as before',
              timed[labels[0]][0] / timed[labels[1]][0], 'x', note='interleaved runs')
    bench.add(f'{name}: speed-up shared trunk / exact batched',
              timed[labels[1]][0] / timed[labels[2]][0], 'x', note='interleaved runs')
    bench.add(f'{name}: speed-up shared trunk / as first built',
              timed[labels[3]][0] / timed[labels[2]][0], 'x', note='interleaved runs')

    # -- agreement of the shared trunk with exact per-crop classification -------------------
    kitchen = priors.row('kitchen')
    exact_probs, shared_probs = [], {label: [] for label in shared_modes}
    for scene in scenes:
        boxes = propose(scene, settings).boxes
        exact_probs.append(exact.predict(crop_boxes(scene, boxes, det.context)))
        for label, classifier in shared_modes.items():
            shared_probs[label].append(classifier.predict_boxes(scene, boxes, det.context))
    boxes_total = sum(len(b) for b in exact_probs)
    e = np.concatenate(exact_probs)
    for label, probs in shared_probs.items():
        s = np.concatenate(probs)
        short = label.split(' (')[0]
        default = label == labels[2]
        for stage, (ee, ss) in (('classifier', (e, s)),
                                ('after kitchen boost', (boost(e, kitchen),
                                                         boost(s, kitchen)))):
            if not default and stage != 'classifier':
                continue
            top1, in5, overlap = _agreement(ee, ss)
            bench.add(f'{name} {short} vs exact, {stage}: top-1 agreement', top1, '%',
                      note=f'{boxes_total} boxes of {len(scenes)} synthetic scenes, RANDOM '
                           'weights')
            bench.add(f'{name} {short} vs exact, {stage}: top-5 agreement', in5, '%',
                      '>= 90' if default and stage == 'classifier' else '',
                      note=f"exact top-1 among the shared trunk's top 5; top-5 sets overlap "
                           f'{overlap:.0f} %')


def main() -> int:
    bench = Bench('object_boost', __doc__)
    import cv2

    from object_boost.boost import boost, top_k
    from object_boost.classifier import imagenet_categories
    from object_boost.config import load_object_boost_config
    from object_boost.priors import build_place_priors, load_prior_table
    from object_boost.proposals import (
        candidate_boxes,
        edge_map,
        non_max_suppression,
        prescore,
        propose,
    )
    from object_boost.synthetic import make_scene
    from semantic_perception.common.labels import load_label_set

    config = load_object_boost_config()
    labels = load_label_set(domain='office')
    categories = imagenet_categories()
    priors = build_place_priors(load_prior_table(), config.place_scenes(labels),
                                categories.names, config.priors.default_probability)
    rng = np.random.default_rng(0)
    probs = rng.dirichlet(np.full(1000, 0.05), size=100)
    posterior = rng.dirichlet(np.ones(len(labels)))
    repeat = 20 if bench.quick else 200

    def boost_only(mode):
        prior, _ = priors.prior(labels.names, posterior, mode)
        return boost(probs, prior)

    def boost_with_top5(mode):
        after = boost_only(mode)
        return top_k(probs, 5), top_k(after, 5)

    for mode, name in (('map', 'MAP'), ('soft', 'soft')):
        bench.add(f'boost (eq. 6), 100 boxes x 1000 classes, {name} prior',
                  time_call(lambda m=mode: boost_only(m), repeat=repeat) * 1e3, 'ms', '<= 1')
    for mode, name in (('map', 'MAP'), ('soft', 'soft')):
        bench.add(f'boost + top-5 before and after, {name} prior',
                  time_call(lambda m=mode: boost_with_top5(m), repeat=repeat) * 1e3, 'ms',
                  '<= 1')

    scenes = [make_scene(seed) for seed in range(6 if bench.quick else 20)]
    image = scenes[0][0]
    settings = config.proposals
    reps = 3 if bench.quick else 9
    bench.add('proposals, 640x480 image, 100 boxes', time_call(
        lambda: propose(image, settings), repeat=reps) * 1e3, 'ms',
        note=f'working side {settings.max_side} px')

    ours = [propose(img, settings).boxes for img, _ in scenes]
    baseline = []
    for img, _ in scenes:  # the same grid ranked by the integral-image score only
        h, w = img.shape[:2]
        scale = settings.max_side / max(h, w)
        work = cv2.resize(img, (round(w * scale), round(h * scale)),
                          interpolation=cv2.INTER_AREA)
        mag, _ = edge_map(work, settings.edge_min)
        integral = cv2.integral(mag.astype(np.float64))
        grid = candidate_boxes(work.shape[1], work.shape[0], settings)
        score = prescore(grid, integral, settings.kappa)
        keep = non_max_suppression(grid, score, settings.beta, 100)
        baseline.append(grid[keep] / scale)
    objects = [obj for _, obj in scenes]
    ours_recall = _recall(ours, objects, 100)
    base_recall = _recall(baseline, objects, 100)
    bench.add('proposal recall@100, IoU 0.7, synthetic scenes', ours_recall * 100, '%',
              note=f'{sum(len(o) for o in objects)} objects in {len(scenes)} scenes')
    bench.add('baseline recall@100 (grid + integral-image score only)', base_recall * 100, '%')
    bench.add('recall ratio, EdgeBoxes-style scoring / baseline',
              ours_recall / max(base_recall, 1e-9), 'x')

    import tempfile

    import torch

    torch.set_num_threads(2)
    objects_scenes = [make_scene(seed)[0] for seed in range(2 if bench.quick else 5)]
    noise = rng.integers(0, 256, (480, 640, 3), dtype=np.uint8)
    bench.add('proposals, 640x480 uniform noise (cluttered worst case)', time_call(
        lambda: propose(noise, settings), repeat=reps) * 1e3, 'ms',
        note=f'at most {settings.max_groups} edge groups (22.7 s before the cap and the '
             'compiled score)')
    with tempfile.TemporaryDirectory() as tmp:
        for family, name in (('torchvision', 'torchvision AlexNet'), ('caffe', 'CaffeNet')):
            weights = _random_weights(Path(tmp), family)
            _cnn_figures(bench, name, family, weights, objects_scenes, config, priors, reps)
    print(f'(timed at {time.strftime("%Y-%m-%d %H:%M")}; the machine may be shared)')
    return bench.report()


if __name__ == '__main__':
    sys.exit(main())
