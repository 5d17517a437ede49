"""A loaded classification network: weights + input convention + category names, with batched
prediction of ``prob`` and ``fc7`` from RGB images.

This is the public API the place categorizer and object boost share::

    from semantic_perception.network import load_network
    model = load_network('alexnet_places365.pth.tar')            # or a .caffemodel
    out = model.predict([rgb1, rgb2])       # (H, W, 3) uint8 RGB, the weights' own recipe
    out.prob      # (2, 365) float32, rows sum to 1, columns = model.categories.names
    out.features  # (2, 4096) float32, fc7 after ReLU
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch
from torch import nn

from semantic_perception.categories import (
    SHIPPED,
    CategoryFileError,
    CategoryList,
    load_category_file,
    shipped_categories,
)
from semantic_perception.network.architectures import CaffeChainNet, build_caffe_chain
from semantic_perception.network.caffe_io import (
    attach_weights,
    read_caffemodel,
    read_mean_binaryproto,
    read_prototxt,
)
from semantic_perception.network.errors import ModelFileError
from semantic_perception.network.preprocessing import (
    PLACES205_BGR_MEAN,
    InputSpec,
    mean_image_to_input,
    preprocess,
)
from semantic_perception.network.torch_io import load_torchvision_alexnet
from semantic_perception.perception_config import ARCHITECTURES, MEAN_MODES, PRECISIONS

_TORCH_SUFFIXES = ('.pth', '.pt', '.tar', '.pkl', '.ckpt')


@dataclass(frozen=True)
class Prediction:
    """Network outputs for N images: ``prob`` (N, classes) and ``features`` (N, D), float32.
    With ``tiles`` both are averaged over an image's tiles."""

    prob: np.ndarray
    features: np.ndarray


def native_bfloat16(cpuinfo: str = '/proc/cpuinfo') -> bool:
    """True when this CPU computes bfloat16 natively (AMX-BF16 or AVX512-BF16 among the x86
    ``flags`` of ``cpuinfo``): there oneDNN runs bfloat16 convolutions several times faster
    than float32. Without those instructions (or without ``/proc/cpuinfo``, e.g. not Linux)
    bfloat16 is emulated and no faster, so ``auto`` stays with float32."""
    try:
        with open(cpuinfo, encoding='ascii', errors='replace') as handle:
            flags = next((line for line in handle if line.startswith('flags')), '')
    except OSError:
        return False
    words = set(flags.split())
    return bool(words & {'amx_bf16', 'avx512_bf16'}) and \
        bool(torch.ops.mkldnn._is_mkldnn_bf16_supported())


def resolve_precision(precision: str, device: str = 'cpu') -> str:
    """``float32`` or ``bfloat16``: ``auto`` is bfloat16 on a CPU with native bfloat16, else
    float32 (also on CUDA, where float32 is fast enough for AlexNet)."""
    if precision not in PRECISIONS:
        raise ValueError(f'precision must be one of {", ".join(PRECISIONS)}')
    if precision != 'auto':
        return precision
    return 'bfloat16' if str(device) == 'cpu' and native_bfloat16() else 'float32'


class NetworkModel:
    """A classification network ready for inference (see module docstring)."""

    def __init__(self, network: nn.Module, spec: InputSpec, categories: CategoryList | None,
                 source: str, file_format: str, device: str = 'cpu',
                 precision: str = 'float32', vocabulary: str | None = None):
        self.requested_precision = precision
        precision = resolve_precision(precision, device)
        self.device = torch.device(device)
        self.dtype = torch.bfloat16 if precision == 'bfloat16' else torch.float32
        self.precision = precision
        self.network = network.eval().to(device=self.device, dtype=self.dtype,
                                         memory_format=torch.channels_last)
        self.spec = spec
        self.source = source
        self.file_format = file_format
        self.vocabulary = vocabulary
        # one forward pass tells the output sizes and warms up the kernels
        probe = torch.zeros((1, 3, *spec.size), dtype=self.dtype, device=self.device)
        prob, features = self.forward(probe.contiguous(memory_format=torch.channels_last))
        self.num_classes = int(prob.shape[1])
        self.feature_dim = int(features.shape[1])
        self.feature_name = getattr(network, 'feature_name', 'features')
        if categories is not None and len(categories) != self.num_classes:
            raise ModelFileError(categories.source, f'{len(categories)} categories but the '
                                 f'network {source} has {self.num_classes} outputs')
        self.categories = categories

    @property
    def names(self) -> tuple[str, ...]:
        """Category name of every output (``output_<i>`` when no category file is known)."""
        if self.categories is not None:
            return self.categories.names
        return tuple(f'output_{i}' for i in range(self.num_classes))

    def forward(self, batch: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """Run a preprocessed (M, 3, H, W) batch; returns float32 (prob, features) on the CPU."""
        with torch.inference_mode():
            batch = batch.to(device=self.device, dtype=self.dtype).contiguous(
                memory_format=torch.channels_last)
            prob, features = self.network(batch)
            return prob.float().cpu(), features.float().cpu()

    def predict(self, images: Sequence[np.ndarray], mode: str = 'auto',
                batch_size: int = 32) -> Prediction:
        """Classify (H, W, 3) uint8 RGB images, ``batch_size`` images per forward pass.
        ``mode='auto'`` prepares them by the weights' reference recipe (``spec.reference``);
        with several crops per image (``tiles``, ``caffe_10crop``) the crops' ``prob`` and
        ``features`` are averaged."""
        if batch_size < 1:
            raise ValueError(f'batch_size must be >= 1, got {batch_size}')
        n = len(images)
        probs = np.zeros((n, self.num_classes), dtype=np.float32)
        feats = np.zeros((n, self.feature_dim), dtype=np.float32)
        for start in range(0, n, batch_size):
            chunk = images[start:start + batch_size]
            batch, owner = preprocess(chunk, self.spec, mode)
            prob, features = self.forward(batch)
            prob, features = prob.numpy(), features.numpy()
            if len(owner) == len(chunk):
                probs[start:start + len(chunk)] = prob
                feats[start:start + len(chunk)] = features
            else:  # tiles: average the crops of each image
                counts = np.bincount(owner, minlength=len(chunk)).astype(np.float32)[:, None]
                p_sum = np.zeros((len(chunk), self.num_classes), dtype=np.float64)
                f_sum = np.zeros((len(chunk), self.feature_dim), dtype=np.float64)
                np.add.at(p_sum, owner, prob)
                np.add.at(f_sum, owner, features)
                probs[start:start + len(chunk)] = p_sum / counts
                feats[start:start + len(chunk)] = f_sum / counts
        return Prediction(probs, feats)

    def describe(self) -> str:
        cats = f'{len(self.categories)} categories from {self.categories.source}' \
            if self.categories is not None else 'no category names'
        return (f'{self.file_format} network {Path(self.source).name}: {self.num_classes} '
                f'outputs ({cats}), {self.feature_name} {self.feature_dim}-d, input '
                f'{self.spec.describe()}, {self.device.type} {self.precision}')


def guess_format(path: Path, architecture: str = 'auto') -> str:
    """``caffe`` or ``torch``: forced by ``architecture``, else by extension, else by content."""
    if architecture == 'caffe':
        return 'caffe'
    if architecture == 'torchvision_alexnet':
        return 'torch'
    name = path.name.lower()
    if name.endswith('.caffemodel'):
        return 'caffe'
    if name.endswith(_TORCH_SUFFIXES):
        return 'torch'
    try:
        with path.open('rb') as handle:
            head = handle.read(4)
    except OSError as exc:
        raise ModelFileError(path, f'cannot read weight file: {exc.strerror or exc}') from None
    # zip archive (PyTorch >= 1.6) or a pickle (legacy PyTorch)
    if head.startswith(b'PK') or head[:1] == b'\x80':
        return 'torch'
    return 'caffe'


def reference_recipe(file_format: str, num_classes: int | None = None) -> str:
    """The recipe (:data:`~semantic_perception.network.preprocessing.RECIPES`) that
    ``mode='auto'`` uses for a weight family: ``caffe`` for every ``.caffemodel`` (Caffe's
    classifier; the Places205/365 and BVLC releases were evaluated with Caffe's tools),
    ``places365_csail`` for a torchvision-layout checkpoint with 365 outputs (CSAIL's
    Places365 release), ``torchvision`` for the other torchvision AlexNets (ImageNet)."""
    if file_format == 'caffe':
        return 'caffe'
    return 'places365_csail' if num_classes == 365 else 'torchvision'


def _caffe_mean(mean, mean_mode: str, size: tuple[int, int]) -> np.ndarray:
    if mean is None:
        return np.asarray(PLACES205_BGR_MEAN, np.float32)
    if isinstance(mean, (str, os.PathLike)):
        image = read_mean_binaryproto(mean)
        if image.shape[0] == 1:
            image = np.repeat(image, 3, axis=0)
        if mean_mode == 'channel':
            return image.reshape(3, -1).mean(axis=1).astype(np.float32)
        return mean_image_to_input(image, size)
    values = np.asarray(mean, dtype=np.float32).reshape(-1)
    if values.shape != (3,) or not np.all(np.isfinite(values)):
        raise ValueError(f'per-channel mean must be 3 finite values, got {mean!r}')
    return values


def _categories(path, num_classes_hint: int | None) -> CategoryList | None:
    if path:
        try:
            return load_category_file(path)
        except CategoryFileError as exc:
            raise ModelFileError(path, str(exc).split(': ', 1)[-1]) from None
    for vocab in SHIPPED:
        cats = shipped_categories(vocab)
        if len(cats) == num_classes_hint:
            return cats
    return None


def detect_vocabulary(categories: CategoryList | None) -> str | None:
    """``places205`` / ``places365`` when the names equal a shipped list, else None."""
    if categories is None:
        return None
    for vocab in SHIPPED:
        if categories.names == shipped_categories(vocab).names:
            return vocab
    return None


def _check_device(device: str) -> str:
    if device.startswith('cuda') and not torch.cuda.is_available():
        raise ValueError(f'device {device!r} requested but CUDA is not available to this '
                         f'torch build ({torch.__version__})')
    if not (device == 'cpu' or device.startswith('cuda')):
        raise ValueError(f"device must be 'cpu', 'cuda' or 'cuda:N', got {device!r}")
    return device


def load_network(weights: str | os.PathLike, *, prototxt: str | os.PathLike | None = None,
                 mean: str | os.PathLike | Sequence[float] | None = None,
                 mean_mode: str = 'channel',
                 categories: str | os.PathLike | None = None,
                 architecture: str = 'auto', input_size: tuple[int, int] | None = None,
                 device: str = 'cpu', precision: str = 'float32',
                 threads: int | None = None, vocabulary: str | None = 'auto',
                 feature_blob: str | None = None) -> NetworkModel:
    """Load a Places / ImageNet AlexNet from the files users have.

    Args:
        weights: ``.caffemodel`` (any Caffe encoding) or a PyTorch checkpoint (``.pth``,
            ``.pth.tar``; state_dict bare or inside a dict; ``module.`` prefixes; Python-2
            pickles). Format by extension, else by content; ``architecture`` forces it.
        prototxt: deploy definition for a Caffe model (needed when the ``.caffemodel`` does
            not carry the layer parameters or the input size; its layers decide the network).
        mean: Caffe mean -- a ``.binaryproto`` path, or 3 per-channel values in the network's
            channel order (BGR, 0-255). Default: the Places205 per-channel mean.
            Ignored for torchvision checkpoints (ImageNet mean/std, RGB 0-1).
        mean_mode: ``channel`` (average the mean image per channel, as Caffe's classification
            example does) or ``image`` (subtract the central crop of the mean image).
        categories: category file (Places205 ``categoryIndex_places205.csv``, Places365
            ``categories_places365.txt``, ``synset_words.txt``, one name per line). Default:
            the shipped Places205/365 list when the class count is 205/365, else none.
        input_size: (H, W); default from the prototxt (Caffe, 227) or 224 (torchvision).
        device: ``cpu``, ``cuda`` or ``cuda:N``.  precision: ``float32`` (exact, the
            default), ``bfloat16`` (faster on CPUs with AMX/AVX-512-BF16; the outputs deviate,
            ``bench/perception.py`` prints by how much) or ``auto`` (bfloat16 where the CPU
            computes it natively, else float32): both only when asked for.
        threads: torch intra-op threads (``torch.set_num_threads``: the calling thread's, and the
            default of threads that have not used torch yet); None leaves torch's default.
        vocabulary: ``auto`` detects ``places205``/``places365`` from the category names.
        feature_blob: Caffe blob used as the feature (default ``fc7``).
    """
    if architecture not in ARCHITECTURES:
        raise ValueError(f'architecture must be one of {", ".join(ARCHITECTURES)}')
    if mean_mode not in MEAN_MODES:
        raise ValueError(f'mean_mode must be one of {", ".join(MEAN_MODES)}')
    device = _check_device(device)
    if threads is not None and threads > 0:
        torch.set_num_threads(int(threads))
    path = Path(weights)
    if not path.is_file():
        raise ModelFileError(path, 'weight file not found')
    file_format = guess_format(path, architecture)
    if file_format == 'caffe':
        net = read_caffemodel(path)
        if prototxt:
            net = attach_weights(read_prototxt(prototxt), net)
        chain: CaffeChainNet = build_caffe_chain(net, input_size, feature_blob)
        spec = InputSpec.caffe(chain.input_size, _caffe_mean(mean, mean_mode, chain.input_size),
                               reference_recipe('caffe'))
        network: nn.Module = chain
        num_classes = chain.body[-2].out_features if isinstance(chain.body[-2], nn.Linear) \
            else None
    else:
        network = load_torchvision_alexnet(path)
        size = tuple(input_size) if input_size else network.input_size
        num_classes = network.classifier[6].out_features
        # CSAIL's demo recipe for the Places365 release, torchvision's for ImageNet AlexNets
        spec = InputSpec.torchvision(size, reference_recipe('torch', num_classes))
    cats = _categories(categories, num_classes)
    if vocabulary == 'auto':
        vocabulary = detect_vocabulary(cats)
    return NetworkModel(network, spec, cats, str(path), file_format, device, precision,
                        vocabulary)
