"""Object boost: eq. (6) re-weighting, proposals, and the per-frame pipeline around the CNN.

Figures:
- boosting alone (prior of the posterior + eq. 6 + renormalisation), 100 proposals x 1000
  classes, MAP and soft prior, and the same plus the top-5 before and after [ms] (issue 6
  target: <= 1 ms);
- proposal generation on a 640x480 synthetic scene [ms], and proposal recall at IoU 0.7 on
  synthetic scenes against the same sliding-window grid ranked by its integral-image score
  alone (the baseline: no edge-group scoring);
- the frame pipeline with a STAND-IN classifier (NOT AlexNet: resizes every crop to 227x227
  and applies one random linear layer), i.e. proposals + crops + resize + boost for 100 boxes
  [ms]. The issue's "100 proposals classified and boosted <= 0.5 s" needs the real ImageNet
  AlexNet and is not measured here;
- an ESTIMATE (not a measurement) of the AlexNet forward for 100 crops: 100 x 0.72 GMAC at
  the float32 matrix-multiply rate torch reaches on this machine.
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

#: Multiply-accumulates of one 227x227 CaffeNet / 224x224 torchvision AlexNet forward pass
#: (conv1..5 + fc6..8, from the layer shapes in shared/notes/model-facts.md).
ALEXNET_GMAC = 0.72


class StandInClassifier:
    """NOT AlexNet. Resizes each crop to 227x227 (as the real preprocessing will) and maps a
    strided sample of its pixels to 1000 softmax outputs with one random linear layer, so the
    pipeline around the classifier can be timed."""

    def __init__(self, categories, seed: int = 0):
        self.categories = categories
        self._w = np.random.default_rng(seed).normal(0, 0.01, (3 * 15 * 15, 1000)).astype(
            np.float32)

    def predict(self, crops):
        import cv2
        batch = np.stack([cv2.resize(c, (227, 227), interpolation=cv2.INTER_LINEAR)
                          for c in crops]).astype(np.float32)
        logits = (batch[:, ::16, ::16, :].reshape(len(crops), -1) @ self._w).astype(np.float64)
        logits -= logits.max(axis=1, keepdims=True)
        e = np.exp(logits)
        return e / e.sum(axis=1, keepdims=True)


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

    stand_in = StandInClassifier(categories)
    booster = ObjectBooster(stand_in, priors, settings, config.detections,
                            batch_size=config.classifier.batch_size)
    from object_boost.detector import crop_boxes
    crops = crop_boxes(image, propose(image, settings).boxes, config.detections.context)
    bench.add(f'STAND-IN classifier alone, {len(crops)} crops (resize to 227 + float batch)',
              time_call(lambda: stand_in.predict(crops), repeat=reps) * 1e3, 'ms',
              note='the resize/float part is what any 227-px CNN input costs')
    bench.add('frame: proposals + 100 crops + resize + STAND-IN classifier + boost',
              time_call(lambda: booster.detect(image, place='kitchen'), repeat=reps) * 1e3,
              'ms', note='stand-in, not AlexNet: the CNN forward is not included')

    import torch
    torch.set_num_threads(2)
    a = torch.randn(2048, 2048)
    b = torch.randn(2048, 2048)
    seconds = time_call(lambda: a @ b, repeat=5)
    gflops = 2 * 2048 ** 3 / seconds / 1e9
    bench.add('float32 matmul rate, torch, 2 threads', gflops, 'GFLOP/s')
    estimate = 100 * ALEXNET_GMAC * 2 / gflops
    bench.add('ESTIMATE: AlexNet forward, 100 crops, at that rate', estimate * 1e3, 'ms',
              note='lower bound from FLOPs, not a measurement; issue target 500 ms for all')
    print(f'(timed at {time.strftime("%Y-%m-%d %H:%M")}; the machine may be shared)')
    return bench.report()


if __name__ == '__main__':
    sys.exit(main())
