"""Classification networks (Places205/365 and ImageNet AlexNets) in torch, loaded from the real
weight files, with the preprocessing their weights expect.

Public API (shared with object_boost; see docs/perception.md):

* :func:`load_network` -> :class:`NetworkModel` with ``predict(images, mode, batch_size)``
  -> :class:`Prediction` (``prob`` (N, C), ``features`` (N, 4096) = fc7), ``categories``,
  ``spec`` (:class:`InputSpec`), ``forward(batch)`` for preprocessed tensors;
* :func:`preprocess` (RGB uint8 arrays -> batch), :data:`MODES`, the reference recipes
  :data:`RECIPES` (:class:`Recipe`; ``mode='auto'`` picks the weight family's own);
* :class:`ModelFileError` for every unusable file.

The names are loaded lazily: importing ``semantic_perception.network.errors`` (or this package)
does not import torch; touching ``load_network`` & co. does.
"""

from __future__ import annotations

import importlib
import os

# Let torch's OpenMP threads sleep instead of spinning while they wait for each other. On a
# robot (or a shared machine) the cores are busy with other nodes; spinning threads then wait
# for a descheduled peer and a 15 ms forward pass takes 50-300 ms (measured, docs/perception.md).
# Only effective when set before torch is first imported; an explicit setting wins, and so
# does GOMP_SPINCOUNT (libgomp's spin-then-sleep, for users who tune the spin themselves).
if 'GOMP_SPINCOUNT' not in os.environ:
    os.environ.setdefault('OMP_WAIT_POLICY', 'PASSIVE')

_EXPORTS = {
    'ModelFileError': 'errors',
    'ARCHITECTURES': 'model', 'PRECISIONS': 'model', 'NetworkModel': 'model',
    'Prediction': 'model', 'detect_vocabulary': 'model', 'load_network': 'model',
    'MODES': 'preprocessing', 'InputSpec': 'preprocessing', 'preprocess': 'preprocessing',
    'RECIPES': 'preprocessing', 'Recipe': 'preprocessing',
}
__all__ = sorted(_EXPORTS)


def __getattr__(name: str):
    module = _EXPORTS.get(name)
    if module is None:
        raise AttributeError(f'module {__name__!r} has no attribute {name!r}')
    value = getattr(importlib.import_module(f'{__name__}.{module}'), name)
    globals()[name] = value
    return value
