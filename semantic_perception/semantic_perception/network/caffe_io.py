"""Caffe files: ``.caffemodel`` weights, deploy ``.prototxt`` definitions, ``.binaryproto`` means.

Everything is parsed with the protobuf package and the project's ``caffe_subset.proto``
(:func:`~semantic_perception.network.proto_subset.caffe_messages`) and normalised into plain
records (:class:`CaffeNet`, :class:`CaffeLayer`) with numpy blobs, whichever of Caffe's three
layer encodings the file uses:

* ``layer``  -- ``NetParameter.layer`` (field 100), string types (Caffe since 2015);
* ``v1``     -- ``NetParameter.layers`` (field 2), enum types (2014 files such as the original
  ``places205CNN_iter_300000.caffemodel``);
* ``v0``     -- ``layers`` entries wrapping a ``V0LayerParameter`` with inline parameters and
  separate ``padding`` layers (the oldest files).

Blob shapes come from ``BlobProto.shape`` or the legacy ``num/channels/height/width`` fields.
The writers (:func:`caffenet_to_bytes`, :func:`write_caffemodel`, :func:`write_binaryproto`)
produce any of those encodings; the tests use them to round-trip generated networks.
"""

from __future__ import annotations

import math
import os
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path
from types import MappingProxyType
from typing import Any

import numpy as np
from google.protobuf import message as pb_message
from google.protobuf import text_format

from semantic_perception.common.atomic import atomic_write_bytes, atomic_write_text
from semantic_perception.network.errors import ModelFileError
from semantic_perception.network.proto_subset import caffe_messages

ENCODINGS = ('layer', 'v1', 'v0')
SHAPE_ENCODINGS = ('shape', 'legacy')

# V1 enum name -> current string type (the ones a classification net can contain).
_V1_TYPES = {
    'CONVOLUTION': 'Convolution', 'RELU': 'ReLU', 'POOLING': 'Pooling', 'LRN': 'LRN',
    'INNER_PRODUCT': 'InnerProduct', 'DROPOUT': 'Dropout', 'SOFTMAX': 'Softmax',
    'SOFTMAX_LOSS': 'SoftmaxWithLoss', 'ACCURACY': 'Accuracy', 'DATA': 'Data',
    'IMAGE_DATA': 'ImageData', 'MEMORY_DATA': 'MemoryData', 'WINDOW_DATA': 'WindowData',
    'HDF5_DATA': 'HDF5Data', 'DUMMY_DATA': 'DummyData', 'SPLIT': 'Split', 'FLATTEN': 'Flatten',
    'SILENCE': 'Silence', 'CONCAT': 'Concat', 'SIGMOID': 'Sigmoid', 'TANH': 'TanH',
}
_V1_FROM_TYPE = {v: k for k, v in _V1_TYPES.items()}
# V0 type strings (Caffe's upgrade_proto.cpp) -> current string type.
_V0_TYPES = {
    'conv': 'Convolution', 'relu': 'ReLU', 'pool': 'Pooling', 'lrn': 'LRN',
    'innerproduct': 'InnerProduct', 'dropout': 'Dropout', 'softmax': 'Softmax',
    'softmax_loss': 'SoftmaxWithLoss', 'accuracy': 'Accuracy', 'data': 'Data',
    'images': 'ImageData', 'window_data': 'WindowData', 'hdf5_data': 'HDF5Data',
    'split': 'Split', 'flatten': 'Flatten', 'concat': 'Concat', 'sigmoid': 'Sigmoid',
    'tanh': 'TanH',
}
_V0_FROM_TYPE = {v: k for k, v in _V0_TYPES.items()}
_POOL_METHODS = ('max', 'ave', 'stochastic')
#: Layer types that carry weights.
WEIGHTED_TYPES = ('Convolution', 'InnerProduct')


@dataclass(frozen=True)
class CaffeLayer:
    """One layer, independent of the file's encoding.

    ``params`` by type (all spatial values as (h, w) pairs):
      Convolution: num_output, kernel, stride, pad, dilation, group, bias_term
      Pooling: method ('max'|'ave'|'stochastic'), kernel, stride, pad, global_pooling
      LRN: local_size, alpha, beta, k, region ('across_channels'|'within_channel')
      InnerProduct: num_output, bias_term, transpose, axis
      Dropout: ratio;  ReLU: negative_slope;  Softmax: axis;  Input: shape (list of dims)
    ``blobs``: float32 arrays in the file's shapes (weights first, then bias).
    """

    name: str
    type: str
    bottoms: tuple[str, ...] = ()
    tops: tuple[str, ...] = ()
    params: Mapping[str, Any] = field(default_factory=dict)
    blobs: tuple[np.ndarray, ...] = ()


@dataclass(frozen=True)
class CaffeNet:
    """A parsed network definition and/or weight file."""

    name: str
    layers: tuple[CaffeLayer, ...]
    input_shape: tuple[int, ...] | None
    """(N, C, H, W) of the input blob when the file declares it."""
    encoding: str
    source: str

    def layer(self, name: str) -> CaffeLayer | None:
        for layer in self.layers:
            if layer.name == name:
                return layer
        return None


# -- reading -------------------------------------------------------------------------------
def _pair(values: Sequence[int], h: int | None, w: int | None, default: int,
          what: str, source: str, layer: str) -> tuple[int, int]:
    if h is not None and w is not None:
        return int(h), int(w)
    values = list(values)
    if not values:
        return default, default
    if len(values) == 1:
        return int(values[0]), int(values[0])
    if len(values) == 2:
        return int(values[0]), int(values[1])
    raise ModelFileError(source, f'layer {layer!r}: {len(values)} {what} values; only 2-D '
                         'convolutions are supported')


def _opt(msg, name: str):
    return getattr(msg, name) if msg.HasField(name) else None


def _conv_params(p, source: str, layer: str) -> dict[str, Any]:
    return {
        'num_output': int(p.num_output),
        'kernel': _pair(p.kernel_size, _opt(p, 'kernel_h'), _opt(p, 'kernel_w'), 0,
                        'kernel_size', source, layer),
        'stride': _pair(p.stride, _opt(p, 'stride_h'), _opt(p, 'stride_w'), 1,
                        'stride', source, layer),
        'pad': _pair(p.pad, _opt(p, 'pad_h'), _opt(p, 'pad_w'), 0, 'pad', source, layer),
        'dilation': _pair(p.dilation, None, None, 1, 'dilation', source, layer),
        'group': int(p.group),
        'bias_term': bool(p.bias_term),
    }


def _pool_params(p) -> dict[str, Any]:
    def both(single: str, h: str, w: str) -> tuple[int, int]:
        if p.HasField(h) and p.HasField(w):
            return int(getattr(p, h)), int(getattr(p, w))
        return int(getattr(p, single)), int(getattr(p, single))
    return {
        'method': _POOL_METHODS[p.pool],
        'kernel': both('kernel_size', 'kernel_h', 'kernel_w'),
        'stride': both('stride', 'stride_h', 'stride_w'),
        'pad': both('pad', 'pad_h', 'pad_w'),
        'global_pooling': bool(p.global_pooling),
    }


def _lrn_params(p) -> dict[str, Any]:
    return {'local_size': int(p.local_size), 'alpha': float(p.alpha), 'beta': float(p.beta),
            'k': float(p.k),
            'region': 'across_channels' if p.norm_region == 0 else 'within_channel'}


def _ip_params(p) -> dict[str, Any]:
    return {'num_output': int(p.num_output), 'bias_term': bool(p.bias_term),
            'transpose': bool(p.transpose), 'axis': int(p.axis)}


def _typed_params(kind: str, msg, source: str, name: str) -> dict[str, Any]:
    """Parameters of a current or V1 layer message (both use the same sub-messages)."""
    if kind == 'Convolution':
        return _conv_params(msg.convolution_param, source, name)
    if kind == 'Pooling':
        return _pool_params(msg.pooling_param)
    if kind == 'LRN':
        return _lrn_params(msg.lrn_param)
    if kind == 'InnerProduct':
        return _ip_params(msg.inner_product_param)
    if kind == 'Dropout':
        return {'ratio': float(msg.dropout_param.dropout_ratio)}
    if kind == 'ReLU':
        return {'negative_slope': float(msg.relu_param.negative_slope)}
    if kind == 'Softmax':
        return {'axis': int(msg.softmax_param.axis)}
    if kind == 'Input' and hasattr(msg, 'input_param'):
        shapes = [tuple(int(d) for d in s.dim) for s in msg.input_param.shape]
        return {'shape': shapes[0] if shapes else None}
    return {}


def blob_to_array(blob, source: str, where: str) -> np.ndarray:
    """A ``BlobProto`` as a float32 array in its declared shape."""
    if blob.HasField('shape'):
        shape = tuple(int(d) for d in blob.shape.dim)
    elif any(blob.HasField(f) for f in ('num', 'channels', 'height', 'width')):
        shape = (int(blob.num), int(blob.channels), int(blob.height), int(blob.width))
    else:
        shape = None
    if len(blob.data):
        values = np.array(blob.data, dtype=np.float32)
    elif len(blob.double_data):
        values = np.array(blob.double_data, dtype=np.float64).astype(np.float32)
    else:
        values = np.zeros(0, dtype=np.float32)
    if shape is None:
        shape = (values.size,)
    if any(d < 0 for d in shape):
        raise ModelFileError(source, f'{where}: negative dimension in shape {shape}')
    expected = math.prod(shape)
    if values.size != expected:
        raise ModelFileError(source, f'{where}: shape {shape} needs {expected} values but the '
                             f'file holds {values.size} (truncated or corrupt file?)')
    if not np.all(np.isfinite(values)):
        raise ModelFileError(source, f'{where}: contains NaN or infinite values')
    return values.reshape(shape)


def _blobs(msg_blobs, source: str, layer: str) -> tuple[np.ndarray, ...]:
    return tuple(blob_to_array(b, source, f'layer {layer!r} blob {i}')
                 for i, b in enumerate(msg_blobs))


def _in_test_phase(include, exclude) -> bool:
    test = 1
    if len(include):
        return any(not r.HasField('phase') or r.phase == test for r in include)
    return not any(r.HasField('phase') and r.phase == test for r in exclude)


def _v0_layer(conn, source: str) -> CaffeLayer:
    v0 = conn.layer
    kind = _V0_TYPES.get(v0.type, v0.type)
    name = v0.name
    if kind == 'Convolution':
        k = int(v0.kernelsize)
        params = {'num_output': int(v0.num_output), 'kernel': (k, k),
                  'stride': (int(v0.stride),) * 2, 'pad': (int(v0.pad),) * 2,
                  'dilation': (1, 1), 'group': int(v0.group), 'bias_term': bool(v0.biasterm)}
    elif kind == 'Pooling':
        k = int(v0.kernelsize)
        params = {'method': _POOL_METHODS[v0.pool], 'kernel': (k, k),
                  'stride': (int(v0.stride),) * 2, 'pad': (int(v0.pad),) * 2,
                  'global_pooling': False}
    elif kind == 'LRN':
        params = {'local_size': int(v0.local_size), 'alpha': float(v0.alpha),
                  'beta': float(v0.beta), 'k': float(v0.k), 'region': 'across_channels'}
    elif kind == 'InnerProduct':
        params = {'num_output': int(v0.num_output), 'bias_term': bool(v0.biasterm),
                  'transpose': False, 'axis': 1}
    elif kind == 'Dropout':
        params = {'ratio': float(v0.dropout_ratio)}
    elif kind == 'padding':
        params = {'pad': int(v0.pad)}
    elif kind == 'ReLU':
        params = {'negative_slope': 0.0}
    elif kind == 'Softmax':
        params = {'axis': 1}
    else:
        params = {}
    return CaffeLayer(name, kind, tuple(conn.bottom), tuple(conn.top),
                      MappingProxyType(params), _blobs(v0.blobs, source, name))


def _merge_v0_padding(layers: list[CaffeLayer], source: str) -> list[CaffeLayer]:
    """Fold V0 ``padding`` layers into the convolution that reads their output (as Caffe's
    upgrade does)."""
    out: list[CaffeLayer] = []
    pending: dict[str, CaffeLayer] = {}
    for layer in layers:
        if layer.type == 'padding':
            pending[layer.tops[0]] = layer
            continue
        if layer.bottoms and layer.bottoms[0] in pending:
            pad_layer = pending.pop(layer.bottoms[0])
            if layer.type != 'Convolution':
                raise ModelFileError(source, f'padding layer {pad_layer.name!r} feeds '
                                     f'{layer.type} layer {layer.name!r}; only convolutions '
                                     'can absorb padding')
            pad = pad_layer.params['pad']
            params = dict(layer.params, pad=(pad, pad))
            layer = replace(layer, bottoms=pad_layer.bottoms + layer.bottoms[1:],
                            params=MappingProxyType(params))
        out.append(layer)
    return out


def _net_from_message(net, source: str) -> CaffeNet:
    layers: list[CaffeLayer] = []
    if len(net.layer) and len(net.layers):
        raise ModelFileError(source, 'file mixes current ("layer") and V1 ("layers") layer '
                             'definitions')
    if len(net.layer):
        encoding = 'layer'
        for msg in net.layer:
            if not _in_test_phase(msg.include, msg.exclude):
                continue
            params = _typed_params(msg.type, msg, source, msg.name)
            layers.append(CaffeLayer(msg.name, msg.type, tuple(msg.bottom), tuple(msg.top),
                                     MappingProxyType(params),
                                     _blobs(msg.blobs, source, msg.name)))
    elif len(net.layers):
        v0 = any(m.HasField('layer') for m in net.layers)
        encoding = 'v0' if v0 else 'v1'
        enum = type(net.layers[0]).LayerType
        for msg in net.layers:
            if msg.HasField('layer'):
                layers.append(_v0_layer(msg, source))
                continue
            if not _in_test_phase(msg.include, msg.exclude):
                continue
            try:
                enum_name = enum.Name(msg.type)
            except ValueError:
                enum_name = f'V1_TYPE_{msg.type}'
            kind = _V1_TYPES.get(enum_name, enum_name)
            params = _typed_params(kind, msg, source, msg.name)
            layers.append(CaffeLayer(msg.name, kind, tuple(msg.bottom), tuple(msg.top),
                                     MappingProxyType(params),
                                     _blobs(msg.blobs, source, msg.name)))
        if v0:
            layers = _merge_v0_padding(layers, source)
    else:
        raise ModelFileError(source, 'no layers found (not a Caffe network file?)')

    input_shape = None
    if len(net.input_shape):
        input_shape = tuple(int(d) for d in net.input_shape[0].dim)
    elif len(net.input_dim) >= 4:
        input_shape = tuple(int(d) for d in net.input_dim[:4])
    else:
        for layer in layers:
            if layer.type == 'Input' and layer.params.get('shape'):
                input_shape = tuple(layer.params['shape'])
                break
    return CaffeNet(net.name, tuple(layers), input_shape, encoding, source)


def _read_bytes(path: str | os.PathLike, what: str) -> bytes:
    try:
        return Path(path).read_bytes()
    except FileNotFoundError:
        raise ModelFileError(path, f'{what} not found') from None
    except OSError as exc:
        raise ModelFileError(path, f'cannot read {what}: {exc.strerror or exc}') from None


def parse_caffemodel(data: bytes, source: str = '<bytes>') -> CaffeNet:
    """Parse the bytes of a binary ``NetParameter`` (a ``.caffemodel``)."""
    if not data:
        raise ModelFileError(source, 'file is empty')
    net = caffe_messages().NetParameter()
    try:
        net.ParseFromString(data)
    except pb_message.DecodeError as exc:
        raise ModelFileError(source, f'not a valid .caffemodel (truncated or corrupt: {exc})'
                             ) from None
    return _net_from_message(net, source)


def read_caffemodel(path: str | os.PathLike) -> CaffeNet:
    """Read a ``.caffemodel`` (binary protobuf, any layer encoding)."""
    return parse_caffemodel(_read_bytes(path, 'weight file'), str(path))


def parse_prototxt(text: str, source: str = '<text>') -> CaffeNet:
    """Parse a network definition in protobuf text format (a deploy ``.prototxt``).

    Fields outside the project's subset (fillers, learning rates, ...) are skipped.
    """
    net = caffe_messages().NetParameter()
    try:
        text_format.Parse(text, net, allow_unknown_field=True)
    except text_format.ParseError as exc:
        raise ModelFileError(source, f'not a valid network definition: {exc}') from None
    return _net_from_message(net, source)


def read_prototxt(path: str | os.PathLike) -> CaffeNet:
    raw = _read_bytes(path, 'network definition')
    try:
        text = raw.decode('utf-8')
    except UnicodeDecodeError as exc:
        raise ModelFileError(path, f'not UTF-8 text (byte {exc.start}); is this a binary '
                             '.caffemodel?') from None
    return parse_prototxt(text, str(path))


def attach_weights(definition: CaffeNet, weights: CaffeNet) -> CaffeNet:
    """The layers of ``definition`` with the blobs of the same-named layers of ``weights``.

    This is how Caffe itself combines a deploy ``.prototxt`` with a ``.caffemodel``
    (``CopyTrainedLayersFrom``: match by layer name).
    """
    by_name = {layer.name: layer for layer in weights.layers}
    layers = []
    for layer in definition.layers:
        if layer.type in WEIGHTED_TYPES:
            source = by_name.get(layer.name)
            if source is None or not source.blobs:
                raise ModelFileError(weights.source, f'no weights for layer {layer.name!r} '
                                     f'of {definition.source}')
            layer = replace(layer, blobs=source.blobs)
        layers.append(layer)
    return CaffeNet(definition.name or weights.name, tuple(layers),
                    definition.input_shape or weights.input_shape, weights.encoding,
                    weights.source)


def read_mean_binaryproto(path: str | os.PathLike) -> np.ndarray:
    """A Caffe mean file (``BlobProto``) as a float32 (C, H, W) array, usually BGR 0-255."""
    data = _read_bytes(path, 'mean file')
    blob = caffe_messages().BlobProto()
    try:
        blob.ParseFromString(data)
    except pb_message.DecodeError as exc:
        raise ModelFileError(path, f'not a valid .binaryproto mean file ({exc})') from None
    mean = blob_to_array(blob, str(path), 'mean blob')
    if mean.ndim == 4 and mean.shape[0] == 1:
        mean = mean[0]
    if mean.ndim != 3 or mean.shape[0] not in (1, 3) or mean.size == 0:
        raise ModelFileError(path, f'expected a (1, C, H, W) mean image with C = 1 or 3, '
                             f'got shape {mean.shape}')
    return mean


# -- writing -------------------------------------------------------------------------------
def _fill_blob(msg, array: np.ndarray, shape_encoding: str) -> None:
    array = np.asarray(array, dtype=np.float32)
    if shape_encoding == 'shape':
        msg.shape.dim.extend(int(d) for d in array.shape)
    else:
        if array.ndim > 4:
            raise ValueError(f'legacy blob shapes hold at most 4 dimensions, got {array.shape}')
        dims = (1,) * (4 - array.ndim) + tuple(array.shape)
        msg.num, msg.channels, msg.height, msg.width = dims
    msg.data.extend(array.ravel().tolist())


def _set_conv(p, params: Mapping[str, Any]) -> None:
    p.num_output = params['num_output']
    p.bias_term = params.get('bias_term', True)
    kh, kw = params['kernel']
    sh, sw = params.get('stride', (1, 1))
    ph, pw = params.get('pad', (0, 0))
    if kh == kw:
        p.kernel_size.append(kh)
    else:
        p.kernel_h, p.kernel_w = kh, kw
    if sh == sw:
        p.stride.append(sh)
    else:
        p.stride_h, p.stride_w = sh, sw
    if ph == pw:
        if ph:
            p.pad.append(ph)
    else:
        p.pad_h, p.pad_w = ph, pw
    if params.get('group', 1) != 1:
        p.group = params['group']


def _set_pool(p, params: Mapping[str, Any]) -> None:
    p.pool = _POOL_METHODS.index(params.get('method', 'max'))
    kh, kw = params['kernel']
    sh, sw = params.get('stride', (1, 1))
    ph, pw = params.get('pad', (0, 0))
    if kh == kw:
        p.kernel_size = kh
    else:
        p.kernel_h, p.kernel_w = kh, kw
    if sh == sw:
        p.stride = sh
    else:
        p.stride_h, p.stride_w = sh, sw
    if ph == pw:
        if ph:
            p.pad = ph
    else:
        p.pad_h, p.pad_w = ph, pw


def _set_lrn(p, params: Mapping[str, Any]) -> None:
    p.local_size = params['local_size']
    p.alpha = params['alpha']
    p.beta = params['beta']
    p.k = params.get('k', 1.0)


def _fill_typed(msg, layer: CaffeLayer) -> None:
    params = layer.params
    if layer.type == 'Convolution':
        _set_conv(msg.convolution_param, params)
    elif layer.type == 'Pooling':
        _set_pool(msg.pooling_param, params)
    elif layer.type == 'LRN':
        _set_lrn(msg.lrn_param, params)
    elif layer.type == 'InnerProduct':
        msg.inner_product_param.num_output = params['num_output']
        if not params.get('bias_term', True):
            msg.inner_product_param.bias_term = False
        if params.get('transpose'):
            msg.inner_product_param.transpose = True
    elif layer.type == 'Dropout':
        msg.dropout_param.dropout_ratio = params.get('ratio', 0.5)


def _fill_v0(v0, layer: CaffeLayer) -> None:
    params = layer.params
    v0.name = layer.name
    v0.type = _V0_FROM_TYPE.get(layer.type, layer.type.lower())
    if layer.type in ('Convolution', 'Pooling'):
        for key in ('kernel', 'stride', 'pad'):
            values = params.get(key, (0, 0))
            if values[0] != values[1]:
                raise ValueError(f'V0 layers hold square {key}s only; {layer.name} has {values}')
        v0.kernelsize = params['kernel'][0]
        v0.stride = params.get('stride', (1, 1))[0]
        v0.pad = params.get('pad', (0, 0))[0]
    if layer.type == 'Convolution':
        v0.num_output = params['num_output']
        v0.group = params.get('group', 1)
        v0.biasterm = params.get('bias_term', True)
    elif layer.type == 'Pooling':
        v0.pool = _POOL_METHODS.index(params.get('method', 'max'))
    elif layer.type == 'LRN':
        v0.local_size = params['local_size']
        v0.alpha = params['alpha']
        v0.beta = params['beta']
        v0.k = params.get('k', 1.0)
    elif layer.type == 'InnerProduct':
        v0.num_output = params['num_output']
        v0.biasterm = params.get('bias_term', True)
    elif layer.type == 'Dropout':
        v0.dropout_ratio = params.get('ratio', 0.5)
    elif layer.type == 'padding':
        v0.pad = params['pad']


def caffenet_to_message(net: CaffeNet, encoding: str = 'layer', shape_encoding: str = 'shape',
                        packed: bool = True, with_blobs: bool = True):
    """A ``NetParameter`` message holding ``net`` in the chosen encodings."""
    if encoding not in ENCODINGS:
        raise ValueError(f'encoding must be one of {ENCODINGS}, got {encoding!r}')
    if shape_encoding not in SHAPE_ENCODINGS:
        raise ValueError(f'shape_encoding must be one of {SHAPE_ENCODINGS}')
    messages = caffe_messages(packed)
    msg = messages.NetParameter()
    if net.name:
        msg.name = net.name
    if net.input_shape is not None:
        msg.input.append('data')
        if encoding == 'layer':
            msg.input_shape.add().dim.extend(net.input_shape)
        else:
            msg.input_dim.extend(net.input_shape)
    for layer in net.layers:
        if layer.type == 'Input':
            continue
        blobs = layer.blobs if with_blobs else ()
        if encoding == 'layer':
            lm = msg.layer.add(name=layer.name, type=layer.type)
            lm.bottom.extend(layer.bottoms)
            lm.top.extend(layer.tops)
            _fill_typed(lm, layer)
            for blob in blobs:
                _fill_blob(lm.blobs.add(), blob, shape_encoding)
        elif encoding == 'v1':
            if layer.type not in _V1_FROM_TYPE:
                raise ValueError(f'layer type {layer.type} has no V1 encoding')
            lm = msg.layers.add(name=layer.name)
            lm.type = type(lm).LayerType.Value(_V1_FROM_TYPE[layer.type])
            lm.bottom.extend(layer.bottoms)
            lm.top.extend(layer.tops)
            _fill_typed(lm, layer)
            for blob in blobs:
                _fill_blob(lm.blobs.add(), blob, shape_encoding)
        else:
            conn = msg.layers.add()
            conn.bottom.extend(layer.bottoms)
            conn.top.extend(layer.tops)
            _fill_v0(conn.layer, layer)
            for blob in blobs:
                _fill_blob(conn.layer.blobs.add(), blob, shape_encoding)
    return msg


def caffenet_to_bytes(net: CaffeNet, encoding: str = 'layer', shape_encoding: str = 'shape',
                      packed: bool = True) -> bytes:
    """Serialise ``net`` as ``.caffemodel`` bytes."""
    return caffenet_to_message(net, encoding, shape_encoding, packed).SerializeToString()


def write_caffemodel(net: CaffeNet, path: str | os.PathLike, encoding: str = 'layer',
                     shape_encoding: str = 'shape', packed: bool = True) -> None:
    atomic_write_bytes(path, caffenet_to_bytes(net, encoding, shape_encoding, packed))


def write_prototxt(net: CaffeNet, path: str | os.PathLike, encoding: str = 'layer') -> None:
    """Write the definition of ``net`` (no blobs) as a deploy ``.prototxt``."""
    msg = caffenet_to_message(net, encoding, with_blobs=False)
    atomic_write_text(path, text_format.MessageToString(msg))


def write_binaryproto(mean: np.ndarray, path: str | os.PathLike,
                      shape_encoding: str = 'legacy') -> None:
    """Write a (C, H, W) mean image as a Caffe ``.binaryproto`` (shape (1, C, H, W))."""
    mean = np.asarray(mean, dtype=np.float32)
    if mean.ndim != 3:
        raise ValueError(f'mean must be (C, H, W), got {mean.shape}')
    blob = caffe_messages().BlobProto()
    _fill_blob(blob, mean[None], shape_encoding)
    atomic_write_bytes(path, blob.SerializeToString())
