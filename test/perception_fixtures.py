"""Helpers for the perception tests: small random networks written in the real file formats.

Imported by the test modules (like ``import_rule``); not a test module itself.
"""

from __future__ import annotations

import io
import pickle
import struct
from pathlib import Path

import numpy as np
import torch

# PyTorch's legacy (pre-1.6, non-zip) serialisation constants
LEGACY_MAGIC = 0x1950A86A20F9469CFC6C
LEGACY_PROTOCOL = 1001


class _StorageRef:
    """One tensor's storage, written after the main pickle as in PyTorch 0.2 files."""

    def __init__(self, key: str, array: np.ndarray):
        self.key = key
        self.array = np.ascontiguousarray(array, dtype='<f4').reshape(-1)


class _Py2Pickler(pickle._Pickler):
    """Pickles like Python 2 + PyTorch 0.2 did: ``str`` as byte strings (SHORT_BINSTRING /
    BINSTRING, so a Python-3 reader needs ``encoding='latin1'`` for non-ASCII), tensors through
    ``torch._utils._rebuild_tensor`` with persistent storage ids."""

    dispatch = pickle._Pickler.dispatch.copy()

    def __init__(self, file, storages: list[_StorageRef]):
        super().__init__(file, protocol=2)
        self._storages = storages

    def _save_py2_str(self, obj: str) -> None:
        data = obj.encode('latin1')
        if len(data) < 256:
            self.write(pickle.SHORT_BINSTRING + bytes([len(data)]) + data)
        else:
            self.write(pickle.BINSTRING + struct.pack('<i', len(data)) + data)
        self.memoize(obj)

    dispatch[str] = _save_py2_str

    def reducer_override(self, obj):
        if isinstance(obj, torch.Tensor):
            t = obj.detach().to(torch.float32).contiguous()
            ref = _StorageRef(str(len(self._storages)), t.numpy())
            self._storages.append(ref)
            return torch._utils._rebuild_tensor, (ref, 0, tuple(t.shape), tuple(t.stride()))
        return NotImplemented

    def persistent_id(self, obj):
        if isinstance(obj, _StorageRef):
            return ('storage', torch.FloatStorage, obj.key, 'cpu', int(obj.array.size), None)
        return None


def _dump(obj, out: io.BytesIO, storages=None) -> None:
    _Py2Pickler(out, storages if storages is not None else []).dump(obj)


def save_py2_legacy_checkpoint(obj, path: Path) -> None:
    """Write ``obj`` (dicts, strings, numbers, tensors) in the PyTorch 0.2 / Python 2 format:
    magic number, protocol, sys info, the object, the storage keys, then each storage as an
    int64 element count followed by its little-endian float32 data."""
    out = io.BytesIO()
    _dump(LEGACY_MAGIC, out)
    _dump(LEGACY_PROTOCOL, out)
    _dump({'protocol_version': LEGACY_PROTOCOL, 'little_endian': True,
           'type_sizes': {'short': 2, 'int': 4, 'long': 4}}, out)
    storages: list[_StorageRef] = []
    _dump(obj, out, storages)
    _dump([s.key for s in storages], out)
    for s in storages:
        out.write(struct.pack('<q', s.array.size))
        out.write(s.array.tobytes())
    Path(path).write_bytes(out.getvalue())


# -- small random networks -----------------------------------------------------------------
SMALL_WIDTHS = (8, 16, 24, 24, 16)
SMALL_HIDDEN = 32


def small_caffenet(num_classes: int = 205, seed: int = 0, **kwargs):
    """A CaffeNet-topology network with tiny widths (fast to run and to write)."""
    from semantic_perception.network.synthetic import random_caffenet
    return random_caffenet(num_classes, widths=SMALL_WIDTHS, hidden=SMALL_HIDDEN, seed=seed,
                           **kwargs)


def small_alexnet_state(num_classes: int = 365, seed: int = 0):
    from semantic_perception.network.synthetic import random_alexnet_state_dict
    return random_alexnet_state_dict(num_classes, widths=SMALL_WIDTHS, hidden=SMALL_HIDDEN,
                                     seed=seed)


def reference_caffe_forward(net, x: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """An independent, literal implementation of a Caffe layer chain with torch.nn.functional
    and torch's own LocalResponseNorm (to check the project's network against)."""
    import torch.nn.functional as F

    blobs: dict[str, torch.Tensor] = {'data': x}
    for layer in net.layers:
        p = layer.params
        if layer.type in ('Input', 'Dropout'):
            continue
        inp = blobs[layer.bottoms[0]]
        if layer.type == 'Convolution':
            w, b = (torch.from_numpy(a) for a in layer.blobs)
            out = F.conv2d(inp, w, b, stride=p['stride'], padding=p['pad'], groups=p['group'])
        elif layer.type == 'ReLU':
            out = F.relu(inp)
        elif layer.type == 'Pooling':
            out = F.max_pool2d(inp, p['kernel'], p['stride'], p['pad'], ceil_mode=True)
        elif layer.type == 'LRN':
            out = torch.nn.LocalResponseNorm(p['local_size'], p['alpha'], p['beta'], p['k'])(inp)
        elif layer.type == 'InnerProduct':
            w, b = (torch.from_numpy(a) for a in layer.blobs)
            out = F.linear(inp.flatten(1), w.reshape(w.shape[0], -1), b)
        elif layer.type == 'Softmax':
            out = torch.softmax(inp, dim=1)
        else:
            raise AssertionError(layer.type)
        blobs[layer.tops[0]] = out
    return blobs['prob'], blobs['fc7']


def random_images(n: int, height: int = 120, width: int = 160, seed: int = 0) -> list:
    rng = np.random.default_rng(seed)
    return [rng.integers(0, 256, (height, width, 3), dtype=np.uint8) for _ in range(n)]
