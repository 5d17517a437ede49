"""The networks, defined in torch: a Caffe layer chain (CaffeNet / Places205 AlexNet) and the
torchvision-layout AlexNet (``alexnet_places365.pth.tar``, ``alexnet-owt-*.pth``).

Both modules map a (N, 3, H, W) float batch to ``(prob, features)``: ``prob`` (N, classes) is
the softmax output and ``features`` (N, D) the activation of the penultimate fully connected
layer after its ReLU (``fc7``, D = 4096 for the real networks).

Inference-only speed-ups (float32 outputs equal to float rounding):
  * a ReLU directly before a max-pooling is applied after it (max and ReLU commute), on a
    4x smaller tensor;
  * ReLUs run in place, and a convolution followed by a ReLU runs as one oneDNN operation
    (:class:`Conv2dReLU`);
  * :class:`CaffeLRN` computes ``k + alpha / n * (window sum of x^2)`` as one 1x1
    convolution with a banded (C, C) weight: four operations instead of torch's 3-D average
    pooling or a dozen shifted adds. Each elementwise operation is a parallel region that
    wakes the other OpenMP thread; with sleeping (PASSIVE) threads, and more so on shared
    cores, those wake-ups rather than the arithmetic dominate a single-image forward pass
    (``bench/perception.py``);
  * fully connected layers of a batch of 8 or more images run as oneDNN's matrix product
    (:class:`Linear`) on the same weights.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import torch
import torch.nn.functional as F
from torch import nn

from semantic_perception.network.caffe_io import CaffeLayer, CaffeNet
from semantic_perception.network.errors import ModelFileError
from semantic_perception.network.threads import local_threads_supported, set_local_threads

# Layers with no effect at inference, and layers of a training net that are not part of it.
_INFERENCE_NOOPS = ('Dropout', 'Split', 'Silence')
_TRAINING_ONLY = ('Data', 'ImageData', 'MemoryData', 'WindowData', 'HDF5Data', 'DummyData',
                  'Input', 'SoftmaxWithLoss', 'Accuracy')


class CaffeLRN(nn.Module):
    """Caffe's ACROSS_CHANNELS local response normalisation:
    ``y = x / (k + alpha / n * sum_{window of n channels} x^2) ** beta``; x (N, C, H, W) in
    either memory format (y keeps it)."""

    def __init__(self, size: int = 5, alpha: float = 1e-4, beta: float = 0.75, k: float = 1.0):
        super().__init__()
        if size < 1 or size % 2 == 0:
            raise ValueError(f'LRN local_size must be odd and positive, got {size}')
        self.size, self.alpha, self.beta, self.k = size, alpha, beta, k
        self._window: dict[tuple, tuple[torch.Tensor, torch.Tensor]] = {}

    def window(self, channels: int, dtype: torch.dtype, device: torch.device
               ) -> tuple[torch.Tensor, torch.Tensor]:
        """1x1 convolution weight (C, C, 1, 1) = alpha / n on the band |i - j| <= (n - 1) / 2
        (zero padding at the ends, as Caffe) and bias (C,) = k."""
        key = (channels, dtype, device)
        cached = self._window.get(key)
        if cached is None:
            idx = torch.arange(channels, device=device)
            band = (idx[:, None] - idx[None, :]).abs() <= (self.size - 1) // 2
            weight = (band.to(torch.float64) * (self.alpha / self.size)).to(dtype)
            bias = torch.full((channels,), self.k, dtype=dtype, device=device)
            cached = self._window[key] = (weight.reshape(channels, channels, 1, 1), bias)
        return cached

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        weight, bias = self.window(x.shape[1], x.dtype, x.device)
        scale = F.conv2d(x * x, weight, bias)
        return scale.pow_(-self.beta).mul_(x)

    def extra_repr(self) -> str:
        return f'size={self.size}, alpha={self.alpha}, beta={self.beta}, k={self.k}'


class Conv2dReLU(nn.Conv2d):
    """``relu(conv2d(x))`` as one operation: oneDNN's convolution with a ReLU post-op
    (``torch.ops.mkldnn._convolution_pointwise``, what torch's own compiler emits on CPUs) --
    one parallel region instead of two; in channels-last memory (the networks') bit-identical
    to the two-step form, which it falls back to where that operation is unavailable (another
    device, a torch without oneDNN) and when gradients are wanted.

    The weight is handed to oneDNN already in the blocked layout it computes with
    (``torch.ops.mkldnn._reorder_convolution_weight``, as torch's compiler prepacks it), so a
    forward pass does not reorder every weight again: 5-17 % per convolution of a single
    227x227 image, the same bits. One packed copy per input shape (batch size 1 or more,
    channels and size) and dtype, at most :attr:`MAX_PACKED`; it is rebuilt when the weight
    is another tensor (``load_state_dict(assign=True)``, ``.to(dtype)``) or was changed in
    place through the parameter (its version counter). An edit through ``weight.data``
    bypasses that counter: call :meth:`clear_packed` after one.
    The parameters are an ``nn.Conv2d``'s (same state_dict keys)."""

    _fused_ok: dict[tuple, bool] = {}
    #: Packed weights kept per module.
    MAX_PACKED = 8

    def clear_packed(self) -> None:
        """Forget the prepacked weights (after editing ``weight.data`` directly)."""
        self.__dict__.pop('_packed_weights', None)

    def _packed(self, x: torch.Tensor) -> torch.Tensor:
        weight = self.weight
        # the layout oneDNN picks depends on the problem, not on the exact batch size: one
        # copy for single images, one for batches (object boost's batch sizes vary by frame)
        key = (tuple(x.shape[1:]), x.shape[0] == 1, x.dtype)
        cache = self.__dict__.setdefault('_packed_weights', {})
        entry = cache.get(key)
        version = weight._version
        if entry is not None and entry[0] is weight and entry[1] == version:
            return entry[2]
        if entry is not None and entry[0] is not weight:
            cache.clear()                      # a replaced weight: drop all its copies
        try:
            packed = torch.ops.mkldnn._reorder_convolution_weight(
                weight, list(self.padding), list(self.stride), list(self.dilation),
                self.groups, list(x.shape))
        except (RuntimeError, AttributeError, NotImplementedError):
            packed = weight                    # not in this build: oneDNN reorders per call
        if key not in cache and len(cache) >= self.MAX_PACKED:
            cache.pop(next(iter(cache), None), None)    # another thread may have popped it
        # the weight itself, not its address: a new tensor can reuse a freed address
        cache[key] = (weight, version, packed)
        return packed

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        key = (x.device.type, x.dtype)
        # eager inference only: the fused operation has no autograd formula, and a traced
        # graph (torch.jit) gets the two-step form, which its own passes can fuse
        plain = torch.jit.is_tracing() or (torch.is_grad_enabled() and (
            self.weight.requires_grad or x.requires_grad))
        if x.device.type == 'cpu' and self.padding_mode == 'zeros' and not plain and \
                self._fused_ok.get(key, True):
            args = (self.bias, list(self.padding), list(self.stride), list(self.dilation),
                    self.groups, 'relu', [], '')
            try:
                return torch.ops.mkldnn._convolution_pointwise(x, self._packed(x), *args)
            except (RuntimeError, AttributeError, NotImplementedError):
                pass
            try:                               # a packed layout this build refuses
                self.__dict__.pop('_packed_weights', None)
                return torch.ops.mkldnn._convolution_pointwise(x, self.weight, *args)
            except (RuntimeError, AttributeError, NotImplementedError):
                Conv2dReLU._fused_ok[key] = False  # not in this build: the two-step form
        return torch.relu_(super().forward(x))

    def __getstate__(self):
        # the packed copies are oneDNN tensors (not picklable, and derived): rebuilt on use
        state = super().__getstate__().copy()
        state.pop('_packed_weights', None)
        return state

    @classmethod
    def from_conv(cls, conv: nn.Conv2d) -> Conv2dReLU:
        fused = cls(conv.in_channels, conv.out_channels, conv.kernel_size, conv.stride,
                    conv.padding, conv.dilation, conv.groups, conv.bias is not None,
                    conv.padding_mode)
        fused.weight, fused.bias = conv.weight, conv.bias
        return fused


class Softmax32(nn.Module):
    """Softmax over dim 1 computed and returned in float32 (also for a bfloat16 network)."""

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return torch.softmax(x, dim=1, dtype=torch.float32)


_softmax32 = Softmax32()


#: Fully connected layers with at least this many weights count as heavy (fc6, fc7, and fc8
#: of the 1000 ImageNet classes); smaller ones are light.
HEAVY_LINEAR_WEIGHTS = 2_000_000


#: Rows (images) from which a float32 fully connected layer runs as oneDNN's matrix product
#: (:class:`Linear`): faster than torch's default product for AlexNet's fc6-fc8 from 8 rows on
#: 2 cores, slower at 1-3 rows, in a probe while building it (``bench/perception.py`` times the
#: whole network against plain eager torch, not this layer alone).
ONEDNN_LINEAR_MIN_ROWS = 8


class Linear(nn.Linear):
    """``nn.Linear`` (the same parameters and state_dict keys) whose product, for a batch of
    at least :data:`ONEDNN_LINEAR_MIN_ROWS` rows of float32 on the CPU at inference (no
    autograd, not tracing), runs as oneDNN's ``torch.ops.mkldnn._linear_pointwise`` -- what
    torch's own compiler emits -- on the same, unpacked weight: no second copy of fc6's 151
    MB. The same product to float rounding (test_perception_linear). Fewer rows (a
    single image) take ``F.linear``, whose matrix-vector product streams the weights faster,
    and so does everything else (other shapes, dtypes, devices, ``torch.backends.mkldnn``
    disabled): their errors are torch's own. A torch build that has the operation's name but
    no CPU kernel for it (``NotImplementedError``) falls back to ``F.linear`` for good."""

    _onednn = hasattr(torch.ops.mkldnn, '_linear_pointwise') and \
        torch.backends.mkldnn.is_available()

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        # is_tracing() first: the shape tests below would otherwise warn inside a trace
        if not torch.jit.is_tracing() and Linear._onednn and torch.backends.mkldnn.enabled \
                and x.dim() == 2 and x.shape[0] >= ONEDNN_LINEAR_MIN_ROWS and \
                x.shape[1] == self.in_features and x.dtype == torch.float32 and \
                self.weight.dtype == torch.float32 and x.device.type == 'cpu' and \
                not torch.is_grad_enabled():
            try:
                return torch.ops.mkldnn._linear_pointwise(x, self.weight, self.bias, 'none',
                                                          [], '')
            except NotImplementedError:        # the name without a kernel for these inputs
                Linear._onednn = False
        return F.linear(x, self.weight, self.bias)


def is_heavy(module: nn.Module) -> bool:
    """Convolutions and large fully connected layers: the layers that pay for a second thread
    in a single-image forward pass (see :class:`LightOnOneThread`)."""
    return isinstance(module, nn.Conv2d) or (
        isinstance(module, nn.Linear) and module.weight.numel() >= HEAVY_LINEAR_WEIGHTS)


class LightOnOneThread:
    """Runs the light layers (pooling, LRN, ReLU, softmax, a small fc8) of a single-image
    forward pass on the calling thread alone: ``light.run(layer, x, heavy)``.

    Why: each torch operation on more than 32768 values is an OpenMP parallel region, and with
    sleeping (PASSIVE) threads the calling thread waits at its end for the other thread to
    wake up -- on a virtual machine hundreds of microseconds, more than these layers cost on
    one core. The convolutions and fc6/fc7 keep every thread. Only for batches of one image on
    the CPU, not while tracing, and only where the calling thread's count can be set alone
    (:func:`semantic_perception.network.threads.set_local_threads`: torch's own
    ``set_num_threads`` would also make 1 the default of threads starting meanwhile).
    """

    #: False: every layer on every thread (what the bench compares against).
    enabled = True

    def __init__(self, x: torch.Tensor):
        self.threads = 1
        if self.enabled and x.shape[0] == 1 and x.device.type == 'cpu' and \
                not torch.jit.is_tracing() and local_threads_supported():
            self.threads = torch.get_num_threads()

    def run(self, module: nn.Module, x: torch.Tensor, heavy: bool) -> torch.Tensor:
        if heavy or self.threads == 1:
            return module(x)
        set_local_threads(1)
        try:
            return module(x)
        finally:
            set_local_threads(self.threads)


class CaffeChainNet(nn.Module):
    """A chain of Caffe layers (each reads the previous layer's output).

    ``layers`` are (caffe layer name, module) in execution order; ``feature_after`` is the index
    of the module whose output is the feature vector.
    """

    def __init__(self, layers: Sequence[tuple[str, nn.Module]], feature_after: int,
                 input_size: tuple[int, int], feature_name: str):
        super().__init__()
        self.names = [name for name, _ in layers]
        self.body = nn.ModuleList([module for _, module in layers])
        self.feature_after = feature_after
        self.input_size = input_size
        self.feature_name = feature_name

    def forward(self, x: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        features = None
        light = LightOnOneThread(x)
        for i, module in enumerate(self.body):
            x = light.run(module, x, is_heavy(module))
            if i == self.feature_after:
                # later layers (fc8) read the same tensor; no later layer writes in place
                features = x
        return x, features


class TorchvisionAlexNet(nn.Module):
    """AlexNet in torchvision's layout (state_dict keys ``features.N.*``, ``classifier.N.*``).

    ``widths`` are the five convolution widths (torchvision: 64, 192, 384, 256, 256), ``hidden``
    the fc6/fc7 width (4096). No LRN, no groups; adaptive average pooling to 6x6 before fc6.
    """

    def __init__(self, num_classes: int, widths: Sequence[int] = (64, 192, 384, 256, 256),
                 hidden: int = 4096, in_channels: int = 3):
        super().__init__()
        c1, c2, c3, c4, c5 = widths
        # torchvision's layers and indices; the convolutions carry their ReLU (Conv2dReLU),
        # the ReLU modules stay so that the layout (and split_network users) are unchanged
        self.features = nn.Sequential(
            Conv2dReLU(in_channels, c1, kernel_size=11, stride=4, padding=2),
            nn.ReLU(inplace=True),
            nn.MaxPool2d(kernel_size=3, stride=2),
            Conv2dReLU(c1, c2, kernel_size=5, padding=2),
            nn.ReLU(inplace=True),
            nn.MaxPool2d(kernel_size=3, stride=2),
            Conv2dReLU(c2, c3, kernel_size=3, padding=1),
            nn.ReLU(inplace=True),
            Conv2dReLU(c3, c4, kernel_size=3, padding=1),
            nn.ReLU(inplace=True),
            Conv2dReLU(c4, c5, kernel_size=3, padding=1),
            nn.ReLU(inplace=True),
            nn.MaxPool2d(kernel_size=3, stride=2),
        )
        self.avgpool = nn.AdaptiveAvgPool2d((6, 6))
        self.classifier = nn.Sequential(
            nn.Dropout(),
            Linear(c5 * 6 * 6, hidden),
            nn.ReLU(inplace=True),
            nn.Dropout(),
            Linear(hidden, hidden),
            nn.ReLU(inplace=True),
            Linear(hidden, num_classes),
        )
        self.input_size = (224, 224)
        self.feature_name = 'fc7'

    def forward(self, x: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        f, c = self.features, self.classifier
        light = LightOnOneThread(x)
        x = light.run(f[2], f[0](x), False)  # conv1 + relu1 (one operation), pool1
        x = light.run(f[5], f[3](x), False)  # conv2 + relu2, pool2
        x = f[8](f[6](x))                    # conv3 + relu3, conv4 + relu4
        x = light.run(f[12], f[10](x), False)  # conv5 + relu5, pool5
        x = torch.flatten(light.run(self.avgpool, x, False), 1)
        x = torch.relu_(c[1](x))             # fc6 (dropout is identity at inference)
        features = torch.relu_(c[4](x))      # fc7
        logits = light.run(c[6], features, is_heavy(c[6]))   # fc8
        return light.run(_softmax32, logits, False), features


# -- building a chain from Caffe layers ------------------------------------------------------
@dataclass(frozen=True)
class _Blob:
    name: str
    shape: tuple[int, ...]  # (C, H, W) or (D,)


def _check_chain(layers: Sequence[CaffeLayer], source: str) -> None:
    """Every layer must read exactly the blob the previous one wrote (a plain chain)."""
    current = None
    for layer in layers:
        if len(layer.bottoms) != 1 or len(layer.tops) != 1:
            raise ModelFileError(source, f'layer {layer.name!r} ({layer.type}) has '
                                 f'{len(layer.bottoms)} inputs and {len(layer.tops)} outputs; '
                                 'only chains of single-input layers are supported')
        if current is not None and layer.bottoms[0] != current:
            raise ModelFileError(source, f'layer {layer.name!r} reads {layer.bottoms[0]!r} but '
                                 f'the previous layer wrote {current!r}; only plain chains '
                                 '(AlexNet, CaffeNet, VGG) are supported')
        current = layer.tops[0]


def _blob(layer: CaffeLayer, index: int, shape: tuple[int, ...], source: str) -> np.ndarray:
    if len(layer.blobs) <= index:
        raise ModelFileError(source, f'layer {layer.name!r} has {len(layer.blobs)} weight '
                             f'blobs, expected at least {index + 1}')
    blob = layer.blobs[index]
    if blob.shape != shape:
        # legacy 4-D blobs of fully connected layers carry leading 1s: (1, 1, out, in)
        if blob.size == int(np.prod(shape)) and \
                tuple(d for d in blob.shape if d != 1) == tuple(d for d in shape if d != 1):
            return blob.reshape(shape)
        raise ModelFileError(source, f'layer {layer.name!r} blob {index}: shape {blob.shape}, '
                             f'expected {shape}')
    return blob


def _conv(layer: CaffeLayer, in_ch: int, source: str) -> nn.Conv2d:
    p = layer.params
    out_ch, group = p['num_output'], p['group']
    if group < 1 or in_ch % group or out_ch % group:
        raise ModelFileError(source, f'layer {layer.name!r}: group {group} does not divide '
                             f'{in_ch} input / {out_ch} output channels')
    kh, kw = p['kernel']
    if kh < 1 or kw < 1:
        raise ModelFileError(source, f'layer {layer.name!r}: kernel size missing')
    conv = nn.Conv2d(in_ch, out_ch, (kh, kw), stride=p['stride'], padding=p['pad'],
                     dilation=p['dilation'], groups=group, bias=p['bias_term'])
    with torch.no_grad():
        conv.weight.copy_(torch.from_numpy(
            _blob(layer, 0, (out_ch, in_ch // group, kh, kw), source)))
        if p['bias_term']:
            conv.bias.copy_(torch.from_numpy(_blob(layer, 1, (out_ch,), source)))
    return conv


def _linear(layer: CaffeLayer, in_features: int, source: str) -> nn.Linear:
    p = layer.params
    out = p['num_output']
    if out < 1:
        raise ModelFileError(source, f'layer {layer.name!r}: num_output missing')
    linear = Linear(in_features, out, bias=p['bias_term'])
    shape = (in_features, out) if p['transpose'] else (out, in_features)
    weight = _blob(layer, 0, shape, source)
    with torch.no_grad():
        linear.weight.copy_(torch.from_numpy(weight.T.copy() if p['transpose'] else weight))
        if p['bias_term']:
            linear.bias.copy_(torch.from_numpy(_blob(layer, 1, (out,), source)))
    return linear


def _pool_out(size: int, kernel: int, stride: int, pad: int) -> int:
    # Caffe rounds up, then drops a last window that would start inside the padding only.
    out = -(-(size + 2 * pad - kernel) // stride) + 1
    if pad and (out - 1) * stride >= size + pad:
        out -= 1
    return out


def build_caffe_chain(net: CaffeNet, input_size: tuple[int, int] | None = None,
                      feature_blob: str | None = None) -> CaffeChainNet:
    """Build the torch module of a chain-shaped Caffe network with its weights.

    ``input_size`` (H, W) defaults to the definition's input shape. ``feature_blob`` names the
    Caffe blob used as the feature vector (default ``fc7`` if present, else the output of the
    second-to-last fully connected layer). A Softmax is appended when the file has none (a
    training net whose loss layer was dropped).
    """
    source = net.source
    layers = [layer for layer in net.layers if layer.type not in _TRAINING_ONLY]
    if not layers:
        raise ModelFileError(source, 'no inference layers in the network')
    _check_chain(layers, source)
    if input_size is None:
        if net.input_shape is None or len(net.input_shape) != 4:
            raise ModelFileError(source, 'the input size is not declared; pass the deploy '
                                 '.prototxt (or an input size)')
        input_size = (int(net.input_shape[2]), int(net.input_shape[3]))
        channels = int(net.input_shape[1])
    else:
        channels = 3
    first_conv = next((la for la in layers if la.type == 'Convolution'), None)
    if first_conv is not None and first_conv.blobs:
        channels = int(first_conv.blobs[0].shape[1]) * int(first_conv.params['group'])

    ip_names = [la.name for la in layers if la.type == 'InnerProduct']
    if len(ip_names) < 2:
        raise ModelFileError(source, 'expected at least two fully connected (InnerProduct) '
                             'layers: features are taken before the last one')
    if feature_blob is None:
        feature_blob = 'fc7' if any(la.tops[0] == 'fc7' for la in layers) else \
            next(la.tops[0] for la in layers if la.name == ip_names[-2])

    modules: list[tuple[str, nn.Module]] = []
    feature_after = -1
    shape: tuple[int, ...] = (channels, *input_size)
    for layer in layers:
        kind, p = layer.type, layer.params
        if kind in _INFERENCE_NOOPS:
            continue
        if kind == 'Convolution':
            if len(shape) != 3:
                raise ModelFileError(source, f'convolution {layer.name!r} after a fully '
                                     'connected layer')
            module = _conv(layer, shape[0], source)
            h = (shape[1] + 2 * p['pad'][0] - p['dilation'][0] * (p['kernel'][0] - 1) - 1) \
                // p['stride'][0] + 1
            w = (shape[2] + 2 * p['pad'][1] - p['dilation'][1] * (p['kernel'][1] - 1) - 1) \
                // p['stride'][1] + 1
            shape = (p['num_output'], h, w)
        elif kind == 'Pooling':
            if p['method'] == 'stochastic':
                raise ModelFileError(source, f'layer {layer.name!r}: stochastic pooling is not '
                                     'supported')
            kernel = shape[1:] if p['global_pooling'] else p['kernel']
            stride = (1, 1) if p['global_pooling'] else p['stride']
            pad = (0, 0) if p['global_pooling'] else p['pad']
            out = tuple(_pool_out(shape[1 + i], kernel[i], stride[i], pad[i]) for i in (0, 1))
            if p['method'] == 'max':
                module = nn.MaxPool2d(kernel, stride, pad, ceil_mode=True)
            else:
                module = nn.AvgPool2d(kernel, stride, pad, ceil_mode=True,
                                      count_include_pad=True)
            shape = (shape[0], *out)
        elif kind == 'LRN':
            if p['region'] != 'across_channels':
                raise ModelFileError(source, f'layer {layer.name!r}: WITHIN_CHANNEL LRN is not '
                                     'supported')
            module = CaffeLRN(p['local_size'], p['alpha'], p['beta'], p['k'])
        elif kind == 'ReLU':
            module = nn.LeakyReLU(p['negative_slope'], inplace=True) if p['negative_slope'] \
                else nn.ReLU(inplace=True)
        elif kind == 'InnerProduct':
            in_features = int(np.prod(shape))
            if len(shape) == 3:
                modules.append((f'{layer.name}/flatten', nn.Flatten(1)))
            expected = layer.blobs[0].shape[0 if p['transpose'] else -1] if layer.blobs else 0
            if layer.blobs and expected != in_features:
                raise ModelFileError(source, f'layer {layer.name!r} expects {expected} inputs but '
                                     f'the layers before it produce {"x".join(map(str, shape))}'
                                     f' = {in_features} at input {input_size[0]}x'
                                     f'{input_size[1]}; wrong input size or layer order?')
            module = _linear(layer, in_features, source)
            shape = (p['num_output'],)
        elif kind == 'Softmax':
            module = Softmax32()
        else:
            raise ModelFileError(source, f'layer {layer.name!r}: type {kind!r} is not supported '
                                 '(supported: Convolution, ReLU, Pooling, LRN, InnerProduct, '
                                 'Dropout, Softmax)')
        if any(d < 1 for d in shape):
            raise ModelFileError(source, f'layer {layer.name!r} leaves no output at input '
                                 f'{input_size[0]}x{input_size[1]}')
        modules.append((layer.name, module))
        if layer.tops[0] == feature_blob:
            feature_after = len(modules) - 1
    if feature_after < 0:
        raise ModelFileError(source, f'feature blob {feature_blob!r} not found')
    if not isinstance(modules[-1][1], Softmax32):
        modules.append(('prob', Softmax32()))
    modules, feature_after = _fuse_conv_relu(modules, feature_after)
    modules, feature_after = _pool_before_relu(modules, feature_after)
    chain = CaffeChainNet(modules, feature_after, tuple(input_size), feature_blob)
    return chain.eval()


def _fuse_conv_relu(modules: list[tuple[str, nn.Module]], feature_after: int
                    ) -> tuple[list[tuple[str, nn.Module]], int]:
    """Convolution -> ReLU pairs as one :class:`Conv2dReLU` (named after the convolution)
    unless the convolution's own output is the feature."""
    out: list[tuple[str, nn.Module]] = []
    new_feature = -1
    for i, (name, module) in enumerate(modules):
        prev = out[-1][1] if out else None
        if type(module) is nn.ReLU and type(prev) is nn.Conv2d and feature_after != i - 1:
            out[-1] = (out[-1][0], Conv2dReLU.from_conv(prev))
        else:
            out.append((name, module))
        if i == feature_after:
            new_feature = len(out) - 1
    return out, new_feature


def _pool_before_relu(modules: list[tuple[str, nn.Module]], feature_after: int
                      ) -> tuple[list[tuple[str, nn.Module]], int]:
    """Swap ReLU -> MaxPool pairs (exact: max-pooling commutes with a monotone ReLU)."""
    out = list(modules)
    i = 0
    while i < len(out) - 1:
        relu, pool = out[i][1], out[i + 1][1]
        if type(relu) is nn.ReLU and isinstance(pool, nn.MaxPool2d) and feature_after != i:
            # a feature read after the pair sees the same values after the swap
            out[i], out[i + 1] = out[i + 1], out[i]
            i += 2
        else:
            i += 1
    return out, feature_after
