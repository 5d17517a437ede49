"""Place categorization speed and precision (issues: perception, 14), on full-size networks
with random weights.

Figures (torch threads = available cores; OMP_WAIT_POLICY=PASSIVE as in the node and CLI,
see docs/perception.md):
  * float32 (the shipped default, exact): CNN forward of one 227x227 image (Places205
    CaffeNet topology) [ms] (target <= 20 ms) and batched throughput, batch 32 [images/s]
    (target >= 120), each technique paired with plain eager torch (stock layers, NCHW,
    ``no_grad``, reading the same fully connected weight tensors) in the same run:
    channels-last memory, ``inference_mode``, the project's layers (and the same with its
    light layers of a single image not confined to one thread),
    ``torch.jit.freeze``, ``torch.jit.optimize_for_inference`` (oneDNN), one thread;
  * the same network with other OpenMP wait policies (ACTIVE; libgomp's bounded spin before
    sleeping), each in a separate process (the policy is fixed when torch loads), frames back
    to back and paced as the node paces its camera (``max_rate_hz``: the cores idle between
    frames);
  * the faster, inexact mode (``precision: bfloat16``): its speed and its measured deviation from
    float32 in this run (probabilities, fc7, top-1 agreement) on preprocessed synthetic images;
  * classification end to end from 640x480 RGB frames (reference recipe of the family, and the
    paper's squeeze) [images/s]; torchvision-layout AlexNet single 224x224 [ms];
  * one-vs-all forest inference per classifier and frame [ms]; training one class from 80
    positive and 26,000 negative synthetic 4096-d fc7 vectors [s] with its held-out AUC, and
    scikit-learn's plain RandomForestClassifier on the same data as the baseline;
  * Bayes filter update for 220 classes [ms] (baseline: the dense-matrix transition);
  * loading a full-size .caffemodel (230 MB) and building the network [s];
  * context: the memory bandwidth the machine gets during the run and fc6 alone for one image
    (the single-image forward is bound by streaming fc6-fc8's weights, so it follows them),
    and one core's float32 arithmetic at the start and after the float32 rows (on a shared
    virtual machine it can change too).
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


def _naive_caffenet(net, fc_from=None):
    """The same layers in torch's stock modules, NCHW, in Caffe's order.

    ``fc_from``: a network built by the project from ``net`` whose fully connected weights
    the stock layers use (the same values, the same tensors). Why: the paired rows alternate
    the two networks, and with two copies of fc6-fc8 (220 MB each) each network's pass
    evicts the other's weights from the shared last-level cache -- a cost that a process
    running one network does not pay, and that made the paired rows read slower than the
    network in a process of its own."""
    import torch
    from torch import nn

    shared = iter([m for m in fc_from.modules() if isinstance(m, nn.Linear)]
                  if fc_from is not None else [])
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
            source = next(shared, None)
            if source is not None:
                assert torch.equal(source.weight, torch.from_numpy(layer.blobs[0]))
                lin.weight, lin.bias = source.weight, source.bias
            else:
                lin.weight.data = torch.from_numpy(layer.blobs[0])
                lin.bias.data = torch.from_numpy(layer.blobs[1])
            mods.append(lin)
        elif layer.type == 'Softmax':
            mods.append(nn.Softmax(dim=1))
    return nn.Sequential(*mods).eval()


def _synthetic_frames(n: int, seed: int = 0) -> list[np.ndarray]:
    """640x480 RGB frames with smooth structure and noise (closer to camera images than
    uniform noise)."""
    rng = np.random.default_rng(seed)
    yy, xx = np.mgrid[0:480, 0:640]
    frames = []
    for _ in range(n):
        f = rng.uniform(4, 40, 6)
        base = np.stack([128 + 90 * np.sin(xx / f[c] + yy / f[c + 3] + rng.uniform(0, 6))
                         for c in range(3)], axis=-1)
        frames.append(np.clip(base + rng.normal(0, 20, base.shape), 0, 255).astype(np.uint8))
    return frames


def _traced(module, example, optimize: bool):
    import torch
    with torch.no_grad():
        frozen = torch.jit.freeze(torch.jit.trace(module, example, check_trace=False))
        return torch.jit.optimize_for_inference(frozen) if optimize else frozen


def _parallel_ops(module, x) -> tuple[int, int]:
    """(kernels, parallel kernels) run by one forward pass, counted at torch's dispatcher: a
    convolution or matrix product, or an operation on more than 32768 elements (torch's grain
    size), is an OpenMP parallel region that wakes the other threads -- with PASSIVE threads
    a wake-up each, on shared cores a scheduling delay each."""
    import torch
    from torch.utils._python_dispatch import TorchDispatchMode

    heavy = ('convolution', 'mm', 'addmm', 'linear', 'mkldnn')
    counts = [0, 0]

    class Count(TorchDispatchMode):
        def __torch_dispatch__(self, func, types, args=(), kwargs=None):
            out = func(*args, **(kwargs or {}))
            name = str(func)
            if any(v in name for v in ('view', 'slice', 'permute', 'reshape', 'as_strided',
                                       'alias', 'detach', 't.default', 'expand')):
                return out
            first = next((a for a in args if isinstance(a, torch.Tensor)), None)
            counts[0] += 1
            if any(h in name for h in heavy) or (first is not None and first.numel() > 32768):
                counts[1] += 1
            return out

    with torch.inference_mode():
        module(x)  # warm-up: cached tensors (the LRN window) are built once
        with Count():
            module(x)
    return counts[0], counts[1]


def bench_float32_techniques(bench: Bench, repeat: int, quick: bool) -> dict:
    """Single-image and batched float32 forward: each technique paired with plain eager torch
    (the baseline) so that both see the same load from other processes."""
    import torch

    from semantic_perception.network.architectures import build_caffe_chain
    from semantic_perception.network.synthetic import random_caffenet

    net = random_caffenet(205, seed=0)
    ours = build_caffe_chain(net).eval().to(memory_format=torch.channels_last)
    naive = _naive_caffenet(net, fc_from=ours)
    naive_cl = _naive_caffenet(net, fc_from=ours).to(memory_format=torch.channels_last)

    def cl(t):
        return t.contiguous(memory_format=torch.channels_last)

    def no_grad(module, x):
        with torch.no_grad():
            return module(x)

    def inference(module, x):
        with torch.inference_mode():
            return module(x)

    x1 = torch.randn(1, 3, 227, 227) * 50
    x1c = cl(x1)
    batch = 32
    xb = torch.randn(batch, 3, 227, 227) * 50
    xbc = cl(xb)
    freeze = _traced(build_caffe_chain(net).eval().to(memory_format=torch.channels_last), x1c,
                     False)
    onednn = _traced(build_caffe_chain(net).eval().to(memory_format=torch.channels_last), x1c,
                     True)
    reference = no_grad(naive, x1)  # prob (1, 205)
    for name, out in (('ours', inference(ours, x1c)), ('freeze', inference(freeze, x1c)),
                      ('onednn', inference(onednn, x1c))):
        torch.testing.assert_close(out[0], reference, rtol=1e-3, atol=1e-5,
                                   msg=lambda m, name=name: f"{name}: {m}")

    def one_thread(fn):
        def run():
            threads = torch.get_num_threads()
            torch.set_num_threads(1)
            try:
                return fn()
            finally:
                torch.set_num_threads(threads)
        return run

    from semantic_perception.network.architectures import LightOnOneThread

    def all_threads(module, x):
        LightOnOneThread.enabled = False
        try:
            return inference(module, x)
        finally:
            LightOnOneThread.enabled = True

    variants = [
        ('+ channels-last memory', lambda x, xc: no_grad(naive_cl, xc)),
        ('+ inference_mode', lambda x, xc: inference(naive_cl, xc)),
        ("the project's layers, light layers not on one thread",
         lambda x, xc: all_threads(ours, xc)),
        ("the project's layers (shipped float32 path)", lambda x, xc: inference(ours, xc)),
        ('+ torch.jit.freeze', lambda x, xc: inference(freeze, xc)),
        ('+ jit.optimize_for_inference (oneDNN)', lambda x, xc: inference(onednn, xc)),
    ]
    results = {}
    base_all = []
    for label, fn in variants:
        ours_t, base_t = paired(lambda fn=fn: fn(x1, x1c), lambda: no_grad(naive, x1),
                                repeat * 4)
        results[label] = median(ours_t)
        base_all += base_t
        shipped = label.endswith('(shipped float32 path)')
        bench.add(f'float32 forward 1x227x227: {label}', median(ours_t) * 1e3, 'ms',
                  target='<= 20' if shipped else '',
                  note=f'{median(base_t) / median(ours_t):.2f}x plain eager (paired, '
                  f'{median(base_t) * 1e3:.1f} ms); best {min(ours_t) * 1e3:.1f} ms')
    if not quick:
        t1, base_t = paired(one_thread(lambda: inference(ours, x1c)),
                            lambda: no_grad(naive, x1), repeat * 2)
        bench.add('float32 forward 1x227x227: the project\'s layers, 1 thread', median(t1) * 1e3,
                  'ms', note=f'{median(base_t) / median(t1):.2f}x plain eager (2 threads)')
    bench.add('  baseline: plain eager torch (stock layers, NCHW, no_grad)',
              median(base_all) * 1e3, 'ms', note=f'best {min(base_all) * 1e3:.1f} ms')
    for label, module, x in (("the project's layers", ours, x1c), ('plain eager', naive, x1)):
        ops, big = _parallel_ops(module, x)
        bench.add(f'operations per single-image forward: {label}', big, 'parallel',
                  note=f'of {ops} kernels: convolutions, matrix products and operations on '
                  'more than 32768 elements (parallel regions: fewer = fewer thread wake-ups)')

    # (a batch is never split by layer: the light-layer variant is the shipped one there)
    batch_variants = [v for v in (variants[2:] if quick else variants)
                      if 'light layers' not in v[0]]
    base_all = []
    for label, fn in batch_variants:
        ours_t, base_t = paired(lambda fn=fn: fn(xb, xbc), lambda: no_grad(naive, xb),
                                max(2, repeat // 2))
        base_all += base_t
        shipped = label.endswith('(shipped float32 path)')
        bench.add(f'float32 batched throughput (batch {batch}): {label}',
                  batch / median(ours_t), 'images/s', target='>= 120' if shipped else '',
                  note=f'{median(base_t) / median(ours_t):.2f}x plain eager (paired)')
    bench.add('  baseline: plain eager torch, batched', batch / median(base_all), 'images/s')
    return {'net': net, 'x1c': x1c, 'xbc': xbc}


_POLICY_PROBE = """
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
    # paced as the node paces its camera (max_rate_hz): the cores idle between frames
    tp = []
    for _ in range(int(os.environ['BENCH_REPEAT'])):
        time.sleep(float(os.environ['BENCH_PERIOD']))
        s = time.perf_counter(); m(x1); tp.append(time.perf_counter() - s)
    m(xb)
    for _ in range(3):
        s = time.perf_counter(); m(xb); tb.append(time.perf_counter() - s)
print(json.dumps({'single_ms': float(np.median(ts)) * 1e3, 'best_ms': min(ts) * 1e3,
                  'paced_ms': float(np.median(tp)) * 1e3, 'paced_best_ms': min(tp) * 1e3,
                  'batch_ips': 32 / float(np.median(tb))}))
"""


def bench_wait_policy(bench: Bench, repeat: int) -> None:
    """The float32 network with other OpenMP wait policies, each in a separate process (the
    policy is fixed when torch loads), next to PASSIVE in a process of its own."""
    policies = [('PASSIVE (shipped)', {'OMP_WAIT_POLICY': 'PASSIVE'}),
                ('ACTIVE (spinning)', {'OMP_WAIT_POLICY': 'ACTIVE'}),
                ('spin 10k then sleep', {'GOMP_SPINCOUNT': '10000'})]
    from semantic_perception.perception_config import load_perception_config
    rate = load_perception_config().node.max_rate_hz
    period = 1.0 / rate if rate > 0 else 0.1
    for label, extra in policies:
        env = dict(os.environ, BENCH_THREADS=str(_cores()), BENCH_REPEAT=str(repeat * 4),
                   BENCH_PERIOD=str(period))
        env.pop('OMP_WAIT_POLICY', None)
        env.pop('GOMP_SPINCOUNT', None)
        env.update(extra)
        out = subprocess.run([sys.executable, '-c', _POLICY_PROBE], env=env,
                             capture_output=True, text=True, timeout=600, check=True)
        res = json.loads(out.stdout.strip().splitlines()[-1])
        bench.add(f'float32 forward 1x227x227, OMP wait {label}', res['single_ms'], 'ms',
                  note=f'best {res["best_ms"]:.1f} ms; own process, frames back to back')
        bench.add(f'  the same, one frame every {period * 1e3:.0f} ms', res['paced_ms'], 'ms',
                  note=f'best {res["paced_best_ms"]:.1f} ms; the node\'s default pace '
                  f'(max_rate_hz {rate:g}): the cores idle between frames')
        bench.add(f'float32 batched throughput, OMP wait {label}', res['batch_ips'],
                  'images/s', note='network only, batch 32')


def bench_models(bench: Bench, repeat: int, shared: dict) -> None:
    import torch

    from semantic_perception.network import caffe_io
    from semantic_perception.network.architectures import build_caffe_chain
    from semantic_perception.network.model import NetworkModel
    from semantic_perception.network.preprocessing import InputSpec, preprocess
    from semantic_perception.network.synthetic import random_alexnet_state_dict
    from semantic_perception.network.torch_io import build_torchvision_alexnet

    net, x1c, xbc = shared['net'], shared['x1c'], shared['xbc']
    batch = xbc.shape[0]
    model = NetworkModel(build_caffe_chain(net), InputSpec.caffe(), None, '<bench>', 'caffe')
    assert model.precision == 'float32'  # the default
    frames = _synthetic_frames(batch)

    # the faster, inexact mode and its deviation from float32, measured now
    bf16 = NetworkModel(build_caffe_chain(net), InputSpec.caffe(), None, '<bench>', 'caffe',
                        precision='bfloat16')
    f32_t, bf_t = paired(lambda: model.forward(x1c), lambda: bf16.forward(x1c), repeat * 2)
    bench.add('bfloat16 forward 1x227x227 (opt-in, inexact)', median(bf_t) * 1e3, 'ms',
              note=f'{median(f32_t) / median(bf_t):.2f}x as fast as float32 (paired, '
              f'{median(f32_t) * 1e3:.1f} ms); fast only with AMX / AVX512-BF16')
    tb = time_call(lambda: bf16.forward(xbc), repeat=max(2, repeat // 2))
    bench.add('bfloat16 batched throughput (opt-in)', batch / tb, 'images/s')
    x, _ = preprocess(frames, model.spec, 'auto')
    p32, f32 = (t.numpy() for t in model.forward(x))
    p16, f16 = (t.numpy() for t in bf16.forward(x))
    fc7_rel = float(np.abs(f16 - f32).max() / max(float(np.abs(f32).max()), 1e-12))
    agree = float(np.mean(p16.argmax(1) == p32.argmax(1)))
    bench.add('bfloat16 deviation: max |prob - float32 prob|', float(np.abs(p16 - p32).max()),
              '', note=f'{batch} synthetic 640x480 frames, caffe recipe, random weights '
              f'(not the real network); top-1 agrees on {agree:.0%}')
    bench.add('bfloat16 deviation: max |fc7 - float32 fc7| / max |fc7|', fc7_rel, '')

    for mode in ('auto', 'squeeze'):
        t = time_call(lambda mode=mode: model.predict(frames, mode, batch),
                      repeat=max(2, repeat // 2))
        bench.add(f'classify 640x480 frames end to end (float32, {mode}'
                  f'{" = caffe recipe" if mode == "auto" else ""})', batch / t, 'images/s',
                  note='resize + normalise + network, batch 32')
    t1 = time_call(lambda: model.predict(frames[:1], 'auto', 1), repeat=repeat * 3)
    bench.add('classify one 640x480 frame end to end (float32, auto)', t1 * 1e3, 'ms')

    tv = build_torchvision_alexnet(random_alexnet_state_dict(365, seed=1))
    tv_model = NetworkModel(tv, InputSpec.torchvision(), None, '<bench>', 'torch')
    x224 = torch.randn(1, 3, 224, 224).contiguous(memory_format=torch.channels_last)
    bench.add('torchvision AlexNet forward 1x224x224 (float32)',
              time_call(lambda: tv_model.forward(x224), repeat=repeat * 3) * 1e3, 'ms')

    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / 'places205.caffemodel'
        caffe_io.write_caffemodel(net, path, 'v1', 'legacy')
        size_mb = path.stat().st_size / 1e6
        start = time.perf_counter()
        build_caffe_chain(caffe_io.read_caffemodel(path))
        bench.add('load + build a full-size .caffemodel', time.perf_counter() - start, 's',
                  note=f'{size_mb:.0f} MB, V1 layers, legacy shapes')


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


def bench_memory(bench: Bench) -> None:
    """The host's state: a single-image forward streams ~220 MB of fc6-fc8 weights, so its
    time follows the memory bandwidth the virtual machine gets, which other tenants of the
    host change from minute to minute."""
    import torch
    a = torch.ones(64 * 1024 * 1024)        # 256 MB, touched
    b = torch.empty_like(a)
    copy = time_call(lambda: b.copy_(a), number=5)
    bench.add('context: memory copy bandwidth (256 MB, all threads)', 2 * a.numel() * 4 / copy
              / 1e9, 'GB/s', note='read + write; varies with the host\'s other tenants')
    w = torch.randn(4096, 9216)
    x = torch.randn(1, 9216)
    with torch.inference_mode():
        fc6 = time_call(lambda: torch.mm(x, w.t()), number=20)
    bench.add('context: fc6 alone, one image (151 MB of weights)', fc6 * 1e3, 'ms',
              note=f'{w.numel() * 4 / fc6 / 1e9:.1f} GB/s of weights')


def bench_compute(bench: Bench, when: str) -> None:
    """The host's state, part two: one core's float32 arithmetic on data in its cache,
    measured at the start and again after the float32 rows. On a shared virtual machine it
    can vary too (another tenant on the same physical core); beside the bandwidth rows it
    tells a host that computes slowly from one whose memory or scheduling is slow."""
    import torch
    a = torch.randn(512, 512)
    b = torch.randn(512, 512)
    out = torch.empty(512, 512)
    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    try:
        with torch.inference_mode():
            seconds = time_call(lambda: torch.mm(a, b, out=out), number=50)
    finally:
        torch.set_num_threads(threads)
    bench.add(f'context: one core\'s float32 compute, {when}', 2 * 512 ** 3 / seconds / 1e9,
              'GFLOP/s', note='512x512 matrix product on one thread, in cache')


def main() -> int:
    bench = Bench('perception', __doc__)
    # first, so that it sets OMP_WAIT_POLICY before torch loads (as the node and CLI do)
    importlib.import_module('semantic_perception.network')
    import torch
    torch.set_num_threads(_cores())
    repeat = 3 if bench.quick else 7
    load_before = os.getloadavg()[0]
    bench_memory(bench)
    bench_compute(bench, 'at the start')
    shared = bench_float32_techniques(bench, repeat, bench.quick)
    bench_compute(bench, 'after the float32 rows')
    bench_models(bench, repeat, shared)
    bench_wait_policy(bench, repeat)
    bench_forests(bench, bench.quick)
    bench_filter(bench)
    bench.add('load average (1 min) before / after', load_before, '',
              note=f'after: {os.getloadavg()[0]:.2f}; above 0 = other jobs share the cores')
    return bench.report()


if __name__ == '__main__':
    sys.exit(main())
