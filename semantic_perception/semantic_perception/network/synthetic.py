"""Randomly initialised networks in the real layouts, for tests and benchmarks.

No pretrained weights can be obtained in this project's environment; these generators build
networks with the exact topology and parameter layout of the real files (any width), which the
tests write in every real file format and load back.
"""

from __future__ import annotations

from collections.abc import Sequence
from types import MappingProxyType

import numpy as np
import torch

from semantic_perception.network.caffe_io import CaffeLayer, CaffeNet

#: Places205 / CaffeNet widths: conv1-5 outputs and the fc6/fc7 width.
CAFFENET_WIDTHS = (96, 256, 384, 384, 256)
CAFFENET_GROUPS = (1, 2, 1, 2, 2)
TORCHVISION_WIDTHS = (64, 192, 384, 256, 256)


def _conv_layer(name, bottom, top, out_ch, in_ch, kernel, stride, pad, group, rng, gain=1.0):
    fan_in = in_ch // group * kernel * kernel
    weight = rng.normal(0.0, gain * np.sqrt(2.0 / fan_in),
                        (out_ch, in_ch // group, kernel, kernel)).astype(np.float32)
    bias = rng.normal(0.0, 0.05, out_ch).astype(np.float32)
    params = {'num_output': out_ch, 'kernel': (kernel, kernel), 'stride': (stride, stride),
              'pad': (pad, pad), 'dilation': (1, 1), 'group': group, 'bias_term': True}
    return CaffeLayer(name, 'Convolution', (bottom,), (top,), MappingProxyType(params),
                      (weight, bias))


def _ip_layer(name, bottom, top, out, inp, rng, gain=1.0):
    weight = rng.normal(0.0, gain * np.sqrt(2.0 / inp), (out, inp)).astype(np.float32)
    bias = rng.normal(0.0, 0.05, out).astype(np.float32)
    params = {'num_output': out, 'bias_term': True, 'transpose': False, 'axis': 1}
    return CaffeLayer(name, 'InnerProduct', (bottom,), (top,), MappingProxyType(params),
                      (weight, bias))


def _simple(name, kind, blob, **params):
    return CaffeLayer(name, kind, (blob,), (blob,), MappingProxyType(params))


def random_caffenet(num_classes: int = 205, widths: Sequence[int] = CAFFENET_WIDTHS,
                    hidden: int = 4096, input_size: int = 227,
                    groups: Sequence[int] = CAFFENET_GROUPS, lrn_before_pool: bool = False,
                    seed: int = 0) -> CaffeNet:
    """A CaffeNet-topology network (Places205 AlexNet: pool then LRN, grouped conv2/4/5) with
    Gaussian weights, layer names as in ``places205CNN_deploy.prototxt``.

    ``lrn_before_pool`` gives the BVLC AlexNet order (norm before pool) instead.
    """
    rng = np.random.default_rng(seed)
    c1, c2, c3, c4, c5 = widths
    g1, g2, g3, g4, g5 = groups
    layers: list[CaffeLayer] = []

    def block(i, conv, pool):
        layers.append(conv)
        layers.append(_simple(f'relu{i}', 'ReLU', conv.tops[0], negative_slope=0.0))
        norm = _simple(f'norm{i}', 'LRN', f'norm{i}', local_size=5, alpha=1e-4, beta=0.75,
                       k=1.0, region='across_channels')
        pool_layer = CaffeLayer(f'pool{i}', 'Pooling', (conv.tops[0],), (f'pool{i}',),
                                MappingProxyType({'method': 'max', 'kernel': (3, 3),
                                                  'stride': (2, 2), 'pad': (0, 0),
                                                  'global_pooling': False}))
        if not pool:
            return conv.tops[0]
        if i > 2:  # pool5: no LRN
            layers.append(pool_layer)
            return pool_layer.tops[0]
        if lrn_before_pool:
            norm = CaffeLayer(f'norm{i}', 'LRN', (conv.tops[0],), (f'norm{i}',), norm.params)
            pool_layer = CaffeLayer(f'pool{i}', 'Pooling', (f'norm{i}',), (f'pool{i}',),
                                    pool_layer.params)
            layers.extend([norm, pool_layer])
            return pool_layer.tops[0]
        norm = CaffeLayer(f'norm{i}', 'LRN', (f'pool{i}',), (f'norm{i}',), norm.params)
        layers.extend([pool_layer, norm])
        return norm.tops[0]

    # the first layer sees mean-subtracted 0-255 values: scale its weights down
    top = block(1, _conv_layer('conv1', 'data', 'conv1', c1, 3, 11, 4, 0, g1, rng, 1 / 64), True)
    top = block(2, _conv_layer('conv2', top, 'conv2', c2, c1, 5, 1, 2, g2, rng), True)
    top = block(3, _conv_layer('conv3', top, 'conv3', c3, c2, 3, 1, 1, g3, rng), False)
    top = block(4, _conv_layer('conv4', top, 'conv4', c4, c3, 3, 1, 1, g4, rng), False)
    top = block(5, _conv_layer('conv5', top, 'conv5', c5, c4, 3, 1, 1, g5, rng), True)
    spatial = input_size
    spatial = (spatial - 11) // 4 + 1               # conv1
    for _ in range(3):                              # pool1, pool2, pool5 (ceil)
        spatial = -(-(spatial - 3) // 2) + 1
    flat = c5 * spatial * spatial
    layers.append(_ip_layer('fc6', top, 'fc6', hidden, flat, rng))
    layers.append(_simple('relu6', 'ReLU', 'fc6', negative_slope=0.0))
    layers.append(_simple('drop6', 'Dropout', 'fc6', ratio=0.5))
    layers.append(_ip_layer('fc7', 'fc6', 'fc7', hidden, hidden, rng))
    layers.append(_simple('relu7', 'ReLU', 'fc7', negative_slope=0.0))
    layers.append(_simple('drop7', 'Dropout', 'fc7', ratio=0.5))
    layers.append(_ip_layer('fc8', 'fc7', 'fc8', num_classes, hidden, rng, gain=0.5))
    layers.append(CaffeLayer('prob', 'Softmax', ('fc8',), ('prob',),
                             MappingProxyType({'axis': 1})))
    return CaffeNet('CaffeNet', tuple(layers), (1, 3, input_size, input_size), 'layer',
                    '<random CaffeNet>')


def random_alexnet_state_dict(num_classes: int = 365,
                              widths: Sequence[int] = TORCHVISION_WIDTHS,
                              hidden: int = 4096, seed: int = 0) -> dict[str, torch.Tensor]:
    """A torchvision-layout AlexNet ``state_dict`` with random weights."""
    from semantic_perception.network.architectures import TorchvisionAlexNet

    generator = torch.Generator().manual_seed(seed)
    model = TorchvisionAlexNet(num_classes, widths, hidden)
    state = {}
    for key, tensor in model.state_dict().items():
        if key.endswith('weight'):
            fan_in = int(np.prod(tensor.shape[1:]))
            state[key] = torch.randn(tensor.shape, generator=generator) * np.sqrt(2.0 / fan_in)
        else:
            state[key] = torch.randn(tensor.shape, generator=generator) * 0.05
    return state


def synthetic_fc7(rng: np.random.Generator, n: int, prototype: np.ndarray,
                  dropout: float = 0.1) -> np.ndarray:
    """``n`` fc7-like vectors (non-negative, sparse) scattered around ``prototype``.

    Each value is the prototype scaled by a Gamma(4, 0.25) factor (mean 1) plus rectified
    Gaussian noise, then zeroed with probability ``dropout``.
    """
    d = prototype.shape[0]
    x = prototype * rng.gamma(4.0, 0.25, (n, d)).astype(np.float32)
    x += np.maximum(rng.normal(-1.0, 1.0, (n, d)), 0).astype(np.float32)
    x[rng.random((n, d)) < dropout] = 0.0
    return x.astype(np.float32)


def synthetic_prototypes(rng: np.random.Generator, classes: int, dim: int = 4096) -> np.ndarray:
    """(classes, dim) sparse non-negative class prototypes for :func:`synthetic_fc7`
    (about 70 % zeros, like ReLU features)."""
    return np.maximum(rng.normal(-0.5, 1.0, (classes, dim)), 0).astype(np.float32)
