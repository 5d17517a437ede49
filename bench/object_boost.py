"""Object boost: eq. (6) re-weighting, proposals, and the per-frame pipeline around the CNN.

Figures:
- boosting alone (prior of the posterior + eq. 6 + renormalisation), 100 proposals x 1000
  classes, MAP and soft prior, and the same plus the top-5 before and after [ms] (issue 6
  target: <= 1 ms);
- proposal generation on a 640x480 synthetic scene [ms], and proposal recall at IoU 0.7 on
  synthetic scenes against the same sliding-window grid ranked by its integral-image score
  alone (the baseline: no edge-group scoring);
- the whole frame with the real network code: proposals + 100 crops + ImageNet AlexNet
  (full size, torchvision layout and BVLC CaffeNet, RANDOM weights written in the real file
  formats -- the speed does not depend on the weight values) + boost [ms], exact float32 and
  the shipped default precision (auto: bfloat16 on CPUs that compute it natively)
  (issue 6 target: <= 500 ms).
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
from benchlib import Bench, time_call  # noqa: E402


def _recall(boxes_per_scene, objects_per_scene, limit: int) -> float:
    from object_boost.proposals import box_iou
    hit = total = 0
    for boxes, objects in zip(boxes_per_scene, objects_per_scene):
        for obj in objects:
            total += 1
            hit += len(boxes) > 0 and box_iou(obj, boxes[:limit]).max() >= 0.7
    return hit / total


def main() -> int:
    bench = Bench('object_boost', __doc__)
    import cv2

    from object_boost.boost import boost, top_k
    from object_boost.classifier import imagenet_categories
    from object_boost.config import load_object_boost_config
    from object_boost.detector import ObjectBooster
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

    from object_boost.classifier import ClassifierSpec, load_classifier
    from object_boost.detector import crop_boxes
    from semantic_perception.network.caffe_io import write_caffemodel
    from semantic_perception.network.synthetic import random_alexnet_state_dict, random_caffenet

    torch.set_num_threads(2)
    crops = crop_boxes(image, propose(image, settings).boxes, config.detections.context)
    with tempfile.TemporaryDirectory() as tmp:
        tv = Path(tmp) / 'alexnet-owt-random.pth'
        torch.save(random_alexnet_state_dict(1000, seed=0), tv)
        caffe = Path(tmp) / 'caffenet-random.caffemodel'
        write_caffemodel(random_caffenet(1000, seed=0), caffe)
        for weights, name in ((tv, 'torchvision AlexNet'), (caffe, 'CaffeNet')):
            from semantic_perception.network.model import resolve_precision
            for precision in ('float32', 'auto'):   # auto: the shipped default
                classifier = load_classifier(ClassifierSpec(weights, batch_size=100,
                                                            precision=precision))
                booster = ObjectBooster(classifier, priors, settings, config.detections,
                                        batch_size=100)
                label = precision if precision != 'auto' else \
                    f'default (auto -> {resolve_precision("auto")})'
                bench.add(f'{name} {label}: {len(crops)} crops classified',
                          time_call(lambda c=classifier: c.predict(crops), repeat=reps) * 1e3,
                          'ms', note='random weights, real loader and preprocessing')
                bench.add(f'frame, {name} {label}: proposals + 100 crops + CNN + boost',
                          time_call(lambda b=booster: b.detect(image, place='kitchen'),
                                    repeat=reps) * 1e3, 'ms',
                          '<= 500' if precision == 'auto' else '',
                          note='the shipped default' if precision == 'auto' else
                          'exact float32 (the 500 ms target is for the default)')
    print(f'(timed at {time.strftime("%Y-%m-%d %H:%M")}; the machine may be shared)')
    return bench.report()


if __name__ == '__main__':
    sys.exit(main())
