"""Place categorization speed (issue: perception), on full-size networks with random weights.

Figures (torch threads = available cores; OMP_WAIT_POLICY=PASSIVE as in the node and CLI,
see docs/perception.md):
  * CNN forward of one 227x227 image (Places205 CaffeNet topology, float32, exact) [ms],
    and the same network written the obvious way (torch LRN, ReLU before pooling, NCHW) as the
    baseline measured in this run;
  * batched offline throughput: network only, and end to end from 640x480 RGB frames
    (resize + normalise + network) [images/s];
  * torchvision-layout AlexNet (alexnet_places365.pth.tar) single 224x224 [ms];
  * bfloat16 precision (not exact), and the shipped default (``precision: auto``: bfloat16 on
    CPUs that compute it natively, else float32), which carries the issue's targets for the
    single-image forward, batched throughput and end-to-end classification;
  * one-vs-all forest inference per classifier and frame [ms]; training one class from 80
    positive and 26,000 negative synthetic 4096-d fc7 vectors [s] with its held-out AUC, and
    scikit-learn's plain RandomForestClassifier on the same data as the baseline;
  * Bayes filter update for 220 classes [ms] (baseline: the dense-matrix transition);
  * loading a full-size .caffemodel (230 MB) and building the network [s];
  * the network with OMP_WAIT_POLICY=ACTIVE (spinning threads, for dedicated cores), in a
    separate process.
"""

from __future__ import annotations

import importlib
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).parent))
from benchlib import Bench, time_call


def median(values: list[float]) -> float:
    return float(np.median(values))


def paired(fa, fb, repeat: int) -> tuple[list[float], list[float]]:
    """Wall times [s] of ``fa`` and ``fb`` called alternately (after one warm-up each), so
    that both see the same load from other processes."""
    fa()
    fb()
    ta, tb = [], []
    for _ in range(repeat):
        start = time.perf_counter()
        fa()
        ta.append(time.perf_counter() - start)
        start = time.perf_counter()
        fb()
        tb.append(time.perf_counter() - start)
    return ta, tb


def _cores() -> int:
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:
        return os.cpu_count() or 1


def _naive_caffenet(net):
    """The same layers in torch's stock modules, NCHW, in Caffe's order."""
    import torch
    from torch import nn

    mods = []
    for layer in net.layers:
        p = layer.params
        if layer.type == 'Convolution':
            conv = nn.Conv2d(layer.blobs[0].shape[1] * p['group'], p['num_output'],
                             p['kernel'], p['stride'], p['pad'], groups=p['group'])
            conv.weight.data = torch.from_numpy(layer.blobs[0])
            conv.bias.data = torch.from_numpy(layer.blobs[1])
            mods.append(conv)
        elif layer.type == 'ReLU':
            mods.append(nn.ReLU())
        elif layer.type == 'Pooling':
            mods.append(nn.MaxPool2d(p['kernel'], p['stride'], ceil_mode=True))
        elif layer.type == 'LRN':
            mods.append(nn.LocalResponseNorm(p['local_size'], p['alpha'], p['beta'], p['k']))
        elif layer.type == 'InnerProduct':
            if not any(isinstance(m, nn.Linear) for m in mods):
                mods.append(nn.Flatten())
            lin = nn.Linear(layer.blobs[0].shape[1], p['num_output'])
            lin.weight.data = torch.from_numpy(layer.blobs[0])
            lin.bias.data = torch.from_numpy(layer.blobs[1])
            mods.append(lin)
        elif layer.type == 'Softmax':
            mods.append(nn.Softmax(dim=1))
    return nn.Sequential(*mods).eval()


def bench_networks(bench: Bench, repeat: int) -> None:
    import torch

    from semantic_perception.network import caffe_io
    from semantic_perception.network.architectures import build_caffe_chain
    from semantic_perception.network.model import NetworkModel
    from semantic_perception.network.preprocessing import InputSpec
    from semantic_perception.network.synthetic import random_alexnet_state_dict, random_caffenet
    from semantic_perception.network.torch_io import build_torchvision_alexnet

    net = random_caffenet(205, seed=0)
    model = NetworkModel(build_caffe_chain(net), InputSpec.caffe(), None, '<bench>', 'caffe')
    naive = _naive_caffenet(net)

    def run_naive(x):
        with torch.inference_mode():
            return naive(x)

    x1 = torch.randn(1, 3, 227, 227).contiguous(memory_format=torch.channels_last) * 50
    x1n = x1.contiguous()
    torch.testing.assert_close(run_naive(x1n), model.forward(x1)[0], rtol=1e-3, atol=1e-6)
    ours, base = paired(lambda: model.forward(x1), lambda: run_naive(x1n), repeat * 4)
    bench.add('CNN forward 1x227x227 (float32, exact, PASSIVE)', median(ours) * 1e3, 'ms',

              note=f'best {min(ours) * 1e3:.1f} ms; exact; the 20 ms target is for the shipped '
              'default below; paper: 31 ms on a Quadro K4000 GPU')
    bench.add('  baseline: stock torch layers, NCHW', median(base) * 1e3, 'ms',
              note=f'best {min(base) * 1e3:.1f} ms; interleaved with ours: '
              f'{median(base) / median(ours):.2f}x')

    batch = 32
    xb = torch.randn(batch, 3, 227, 227).contiguous(memory_format=torch.channels_last) * 50
    xbn = xb.contiguous()
    ours, base = paired(lambda: model.forward(xb), lambda: run_naive(xbn), max(3, repeat // 2))
    bench.add(f'CNN batched throughput, network only (batch {batch}, PASSIVE)',
              batch / median(ours), 'images/s',
              note=f'best {batch / min(ours):.0f} images/s')
    bench.add('  baseline: stock torch layers, NCHW', batch / median(base), 'images/s',
              note=f'best {batch / min(base):.0f} images/s')

    rng = np.random.default_rng(0)
    frames = [rng.integers(0, 256, (480, 640, 3), dtype=np.uint8) for _ in range(batch)]
    t = time_call(lambda: model.predict(frames, 'squeeze', batch), repeat=max(2, repeat // 2))
    bench.add('classify 640x480 frames end to end (float32, squeeze)', batch / t, 'images/s',
              note='resize + normalise + network, batch 32')
    t1 = time_call(lambda: model.predict(frames[:1], 'squeeze', 1), repeat=repeat * 3)
    bench.add('classify one 640x480 frame end to end', t1 * 1e3, 'ms')

    tv = build_torchvision_alexnet(random_alexnet_state_dict(365, seed=1))
    tv_model = NetworkModel(tv, InputSpec.torchvision(), None, '<bench>', 'torch')
    x224 = torch.randn(1, 3, 224, 224).contiguous(memory_format=torch.channels_last)
    bench.add('torchvision AlexNet forward 1x224x224 (float32)',
              time_call(lambda: tv_model.forward(x224), repeat=repeat * 3) * 1e3, 'ms')

    bf16 = NetworkModel(build_caffe_chain(net), InputSpec.caffe(), None, '<bench>', 'caffe',
                        precision='bfloat16')
    bench.add('CNN forward 1x227x227 (bfloat16)',
              time_call(lambda: bf16.forward(x1), repeat=repeat * 3) * 1e3, 'ms',
              note='not bit-exact; AMX/AVX512-BF16 CPUs')
    tb = time_call(lambda: bf16.forward(xb), repeat=max(2, repeat // 2))
    diff = float((bf16.forward(xb)[0] - model.forward(xb)[0]).abs().max())
    bench.add('CNN batched throughput (bfloat16)', batch / tb, 'images/s',
              note=f'max |prob - float32 prob| = {diff:.2g} on random weights')

    # the shipped default (config/perception.yaml, precision: auto)
    from semantic_perception.network.model import resolve_precision
    default = NetworkModel(build_caffe_chain(net), InputSpec.caffe(), None, '<bench>', 'caffe',
                           precision='auto')
    resolved = resolve_precision('auto')
    bench.add(f'CNN forward 1x227x227, shipped default (auto -> {resolved})',
              median(paired(lambda: default.forward(x1), lambda: None, repeat * 4)[0]) * 1e3,
              'ms', target='<= 20', note='precision: auto in config/perception.yaml')
    bench.add(f'CNN batched throughput, shipped default (auto -> {resolved})',
              batch / time_call(lambda: default.forward(xb), repeat=max(2, repeat // 2)),
              'images/s', target='>= 100')
    bench.add(f'classify 640x480 frames end to end, shipped default (auto -> {resolved})',
              batch / time_call(lambda: default.predict(frames, 'squeeze', batch),
                                repeat=max(2, repeat // 2)), 'images/s', target='>= 100',
              note='resize + normalise + network, batch 32')

    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / 'places205.caffemodel'
        caffe_io.write_caffemodel(net, path, 'v1', 'legacy')
        size_mb = path.stat().st_size / 1e6
        start = time.perf_counter()
        build_caffe_chain(caffe_io.read_caffemodel(path))
        bench.add('load + build a full-size .caffemodel', time.perf_counter() - start, 's',
                  note=f'{size_mb:.0f} MB, V1 layers, legacy shapes')


_ACTIVE_PROBE = """
import json, os, time
import numpy as np
import semantic_perception.network
import torch
from semantic_perception.network.architectures import build_caffe_chain
from semantic_perception.network.synthetic import random_caffenet
torch.set_num_threads(int(os.environ['BENCH_THREADS']))
m = build_caffe_chain(random_caffenet(205, seed=0)).to(memory_format=torch.channels_last)
x1 = (torch.randn(1, 3, 227, 227) * 50).contiguous(memory_format=torch.channels_last)
xb = (torch.randn(32, 3, 227, 227) * 50).contiguous(memory_format=torch.channels_last)
ts, tb = [], []
with torch.inference_mode():
    for _ in range(3):
        m(x1)
    for _ in range(int(os.environ['BENCH_REPEAT'])):
        s = time.perf_counter(); m(x1); ts.append(time.perf_counter() - s)
    m(xb)
    for _ in range(3):
        s = time.perf_counter(); m(xb); tb.append(time.perf_counter() - s)
print(json.dumps({'single_ms': float(np.median(ts)) * 1e3, 'best_ms': min(ts) * 1e3,
                  'batch_ips': 32 / float(np.median(tb))}))
"""


def bench_wait_policy(bench: Bench, repeat: int) -> None:
    """The same network with spinning OpenMP threads (a separate process: the policy is fixed
    when torch loads). Faster on dedicated cores, much slower when other jobs share them."""
    env = dict(os.environ, OMP_WAIT_POLICY='ACTIVE', BENCH_THREADS=str(_cores()),
               BENCH_REPEAT=str(repeat * 4))
    out = subprocess.run([sys.executable, '-c', _ACTIVE_PROBE], env=env, capture_output=True,
                         text=True, timeout=600, check=True)
    res = json.loads(out.stdout.strip().splitlines()[-1])
    bench.add('CNN forward 1x227x227, OMP_WAIT_POLICY=ACTIVE', res['single_ms'], 'ms',
              note=f'best {res["best_ms"]:.1f} ms; for dedicated cores')
    bench.add('CNN batched throughput, OMP_WAIT_POLICY=ACTIVE', res['batch_ips'], 'images/s',
              note='network only, batch 32')


def bench_forests(bench: Bench, quick: bool) -> None:
    from semantic_perception.forests import ForestParams, learn_class
    from semantic_perception.network.synthetic import synthetic_fc7, synthetic_prototypes

    rng = np.random.default_rng(0)
    protos = synthetic_prototypes(rng, 206)
    neg = np.concatenate([synthetic_fc7(rng, 127, protos[k]) for k in range(205)])[:26000]
    pos = synthetic_fc7(rng, 100, protos[205])
    result = learn_class('new_place', pos[:80], neg, ForestParams(n_trees=100), held_out=0.2)
    forest = result.forest
    held_pos = forest.predict_proba(pos[80:])
    bench.add('train one class: 80 pos / 26,000 neg, 4096-d', result.training_seconds, 's',
              target='<= 10', note=f'100 trees; held-out AUC {result.held_out_auc:.4f} '
              f'(trained on 64 pos / 20,800 neg); paper: 57 s')
    bench.add('  unseen positives: mean p(y|I)', float(held_pos.mean()), '',
              note=f'{len(held_pos)} vectors never used in training')
    frame = pos[95]
    bench.add('one-vs-all inference per classifier per frame',
              time_call(lambda: forest.predict_proba(frame), number=200) * 1e3, 'ms',
              target='<= 1', note=f'{forest.n_trees} trees, depth {forest.depth}; paper: 3 ms')
    if not quick:
        from sklearn.ensemble import RandomForestClassifier
        x = np.concatenate([pos[:80], neg])
        y = np.r_[np.ones(80), np.zeros(len(neg))]
        start = time.perf_counter()
        RandomForestClassifier(n_estimators=100, n_jobs=_cores(), random_state=0).fit(x, y)
        baseline = time.perf_counter() - start
        bench.add('  baseline: sklearn RandomForestClassifier', baseline, 's',
                  note=f'plain bootstrap; ours {baseline / result.training_seconds:.1f}x faster')


def bench_filter(bench: Bench) -> None:
    from semantic_perception.bayes_filter import PlaceFilter
    from semantic_perception.likelihood import CombinedLikelihood

    k = 220
    rng = np.random.default_rng(0)
    prior = rng.random(k)
    prior[rng.random(k) < 0.3] = 0
    liks = rng.dirichlet(np.ones(k), 64)
    f = PlaceFilter(prior, 0.95)
    i = [0]

    def step(filt):
        filt.update(liks[i[0] % 64])
        i[0] += 1
    bench.add(f'Bayes filter update, {k} classes', time_call(lambda: step(f), number=2000) * 1e3,
              'ms', target='<= 0.1')
    dense = PlaceFilter(prior, 0.95, transition=PlaceFilter.structured_transition(prior, 0.95))
    bench.add('  baseline: dense (K, K) transition', time_call(lambda: step(dense),
                                                               number=2000) * 1e3, 'ms')
    names = [f'c{j}' for j in range(205)]
    model = CombinedLikelihood([f'k{j}' for j in range(13)], names,
                               {f'k{j}': names[j * 10:j * 10 + 3] for j in range(13)},
                               {'k12': 'f'}, ['f'])
    prob = rng.dirichlet(np.ones(205))
    bench.add('eq. (2) combined likelihood, 205 + 1 -> 13 classes',
              time_call(lambda: model(prob, np.array([0.3])), number=2000) * 1e3, 'ms')


def main() -> int:
    bench = Bench('perception', __doc__)
    # first, so that it sets OMP_WAIT_POLICY before torch loads (as the node and CLI do)
    importlib.import_module('semantic_perception.network')
    import torch
    torch.set_num_threads(_cores())
    repeat = 3 if bench.quick else 7
    load_before = os.getloadavg()[0]
    bench_networks(bench, repeat)
    bench_wait_policy(bench, repeat)
    bench_forests(bench, bench.quick)
    bench_filter(bench)
    bench.add('load average (1 min) before / after', load_before, '',
              note=f'after: {os.getloadavg()[0]:.2f}; above 0 = other jobs share the cores')
    return bench.report()


if __name__ == '__main__':
    sys.exit(main())
