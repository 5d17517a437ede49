"""PyTorch checkpoints: ``alexnet_places365.pth.tar`` (CSAILVision) and torchvision's
``alexnet-owt-*.pth``.

Loaded with ``torch.load(weights_only=True)``: the unpickler only rebuilds tensors and plain
containers, so a model file can never run code. Accepted layouts:

* a bare ``state_dict`` (torchvision);
* a dict holding it under ``state_dict`` / ``model_state_dict`` / ``model`` (training
  checkpoints such as ``{'epoch', 'arch', 'state_dict', 'best_prec1'}``);
* ``module.`` anywhere in the keys (``nn.DataParallel``: ``features.module.0.weight``);
* Python-2 era pickles (PyTorch 0.2 legacy format, ``str`` keys as byte strings), read with
  ``encoding='latin1'``.
"""

from __future__ import annotations

import os
import pickle
import warnings
import zipfile
from collections.abc import Mapping
from pathlib import Path

import torch

from semantic_perception.network.architectures import TorchvisionAlexNet
from semantic_perception.network.errors import ModelFileError

_STATE_KEYS = ('state_dict', 'model_state_dict', 'model')
#: (module index in features, in classifier) of the weighted layers of torchvision's AlexNet.
_CONV_KEYS = ('features.0', 'features.3', 'features.6', 'features.8', 'features.10')
_FC_KEYS = ('classifier.1', 'classifier.4', 'classifier.6')


def load_state_dict(path: str | os.PathLike) -> dict[str, torch.Tensor]:
    """The tensors of a checkpoint, keys without ``module.``; ModelFileError if unusable."""
    path = Path(path)
    if not path.is_file():
        raise ModelFileError(path, 'weight file not found')
    if path.stat().st_size == 0:
        raise ModelFileError(path, 'file is empty')
    try:
        with warnings.catch_warnings():
            # torch warns that pickle arguments need weights_only=False, yet passes the
            # encoding to its restricted unpickler, which honours it for Python-2 strings
            warnings.filterwarnings('ignore', message='pickle_load_args only works')
            warnings.filterwarnings('ignore', message='Detected pickle protocol')
            # latin1 only affects Python-2 byte strings; Python-3 pickles are unaffected
            obj = torch.load(path, map_location='cpu', weights_only=True, encoding='latin1')
    except pickle.UnpicklingError as exc:
        first = str(exc).strip().splitlines()[0] if str(exc).strip() else ''
        if 'Weights only load failed' in str(exc) and 'Unsupported global' not in str(exc) \
                and 'Unsupported operand' in str(exc):
            # an opcode the restricted unpickler does not accept: garbage bytes, a cut-off
            # file, or a plain pickle.dump (protocol >= 4) rather than torch.save
            raise ModelFileError(path, 'refused by the restricted (weights_only) unpickler: '
                                 f'{_unsafe_detail(str(exc))} -- a corrupt or truncated '
                                 'file, or a pickle not written by torch.save') from None
        if 'Weights only load failed' in str(exc):
            raise ModelFileError(path, 'refused: the checkpoint contains Python objects other '
                                 'than tensors and plain containers (e.g. a whole pickled '
                                 'nn.Module); save model.state_dict() instead. '
                                 f'({_unsafe_detail(str(exc))})') from None
        raise ModelFileError(path, f'not a PyTorch checkpoint ({first})') from None
    except (EOFError, zipfile.BadZipFile, RuntimeError, ValueError, OSError, KeyError,
            AttributeError, UnicodeDecodeError) as exc:
        detail = str(exc).splitlines()[0] if str(exc) else ''
        raise ModelFileError(path, f'not a valid PyTorch checkpoint (truncated or corrupt: '
                             f'{type(exc).__name__}: {detail})') from None
    return _extract_state(obj, path)


def _unsafe_detail(message: str) -> str:
    for line in message.splitlines():
        if 'Unsupported global' in line or 'Unsupported operand' in line:
            return line.strip()
    return 'see torch.load weights_only'


def _extract_state(obj, path: Path) -> dict[str, torch.Tensor]:
    if isinstance(obj, Mapping):
        for key in _STATE_KEYS:
            if key in obj and isinstance(obj[key], Mapping):
                obj = obj[key]
                break
    if not isinstance(obj, Mapping) or not obj:
        raise ModelFileError(path, f'expected a state_dict (a mapping of parameter names to '
                             f'tensors), got {type(obj).__name__}')
    state: dict[str, torch.Tensor] = {}
    for key, value in obj.items():
        if not isinstance(key, str):
            raise ModelFileError(path, f'parameter name {key!r} is not a string')
        if not isinstance(value, torch.Tensor):
            if key.endswith('num_batches_tracked'):
                continue
            raise ModelFileError(path, f'entry {key!r} is a {type(value).__name__}, not a '
                                 'tensor (is this a state_dict?)')
        clean = '.'.join(part for part in key.split('.') if part != 'module')
        if clean in state:
            raise ModelFileError(path, f'two entries map to {clean!r} after removing "module."')
        state[clean] = value
    return state


def build_torchvision_alexnet(state: Mapping[str, torch.Tensor],
                              source: str | os.PathLike = '<state_dict>') -> TorchvisionAlexNet:
    """A :class:`TorchvisionAlexNet` holding ``state``; widths and class count come from the
    tensor shapes. ModelFileError names missing, unexpected or mis-shaped entries."""
    expected = {f'{k}.{p}' for k in _CONV_KEYS + _FC_KEYS for p in ('weight', 'bias')}
    missing = sorted(expected - set(state))
    extra = sorted(set(state) - expected)
    if missing:
        hint = ''
        if any(k.startswith(('conv1.', 'layer1.', 'fc.')) for k in state):
            hint = ' (this looks like a ResNet; only AlexNet checkpoints are supported)'
        raise ModelFileError(source, f'not a torchvision-layout AlexNet: missing '
                             f'{", ".join(missing[:6])}{"..." if len(missing) > 6 else ""}{hint}')
    if extra:
        raise ModelFileError(source, f'unexpected entries for an AlexNet: '
                             f'{", ".join(extra[:6])}{"..." if len(extra) > 6 else ""}')
    for key in expected:
        if not torch.is_floating_point(state[key]):
            raise ModelFileError(source, f'{key} is {state[key].dtype}, not floating point')
        if not torch.isfinite(state[key]).all():
            raise ModelFileError(source, f'{key} contains NaN or infinite values')
    conv_w = [state[f'{k}.weight'] for k in _CONV_KEYS]
    if any(w.ndim != 4 for w in conv_w):
        raise ModelFileError(source, 'convolution weights must be 4-D')
    widths = [int(w.shape[0]) for w in conv_w]
    in_channels = int(conv_w[0].shape[1])
    if in_channels != 3:
        raise ModelFileError(source, f'features.0.weight takes {in_channels} input channels; '
                             'an image network takes 3 (RGB)')
    fc6, fc7, fc8 = (state[f'{k}.weight'] for k in _FC_KEYS)
    if fc6.ndim != 2 or fc7.ndim != 2 or fc8.ndim != 2:
        raise ModelFileError(source, 'fully connected weights must be 2-D')
    hidden, num_classes = int(fc7.shape[0]), int(fc8.shape[0])
    model = TorchvisionAlexNet(num_classes, widths, hidden, in_channels)
    own = model.state_dict()
    for key, tensor in own.items():
        if tuple(state[key].shape) != tuple(tensor.shape):
            raise ModelFileError(source, f'{key}: shape {tuple(state[key].shape)}, expected '
                                 f'{tuple(tensor.shape)} for an AlexNet with widths {widths}, '
                                 f'{hidden} hidden units and {num_classes} classes')
    model.load_state_dict({k: state[k].to(torch.float32) for k in own}, strict=True)
    return model.eval()


def load_torchvision_alexnet(path: str | os.PathLike) -> TorchvisionAlexNet:
    """Read a checkpoint and build the AlexNet it holds."""
    return build_torchvision_alexnet(load_state_dict(path), str(path))
