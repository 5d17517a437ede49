"""Faster float32 forms of network layers, swapped into a loaded network by
:func:`accelerate`; the same formulas, so outputs agree to float32 rounding.

* :class:`BandLRN` -- Caffe's across-channel LRN (``semantic_perception``'s ``CaffeLRN``)
  with the window sum of squares as one matrix product with a banded 0/1 (C, C) matrix over
  the channels-last layout, instead of ``local_size`` shifted adds over strided channel
  slices. On CaffeNet (batch 50, 2 cores) the two LRN layers took 19 % of the forward pass;
  ``bench/object_boost.py`` measures the gain.

This lives in object_boost because the perception package is another team's; the layer
could move into ``semantic_perception.network.architectures`` unchanged.
"""

from __future__ import annotations

import torch
from torch import nn


class BandLRN(nn.Module):
    """``y = x / (k + alpha / n * sum_{n-channel window} x^2) ** beta`` (Caffe's
    ACROSS_CHANNELS LRN). x: (N, C, H, W) in any memory format; y has x's format."""

    def __init__(self, size: int, alpha: float, beta: float, k: float):
        super().__init__()
        if size < 1 or size % 2 == 0:
            raise ValueError(f'LRN local_size must be odd and positive, got {size}')
        self.size, self.alpha, self.beta, self.k = size, alpha, beta, k
        self._band: torch.Tensor | None = None

    @classmethod
    def like(cls, lrn: nn.Module) -> BandLRN:
        return cls(lrn.size, lrn.alpha, lrn.beta, lrn.k)

    def band(self, channels: int, dtype: torch.dtype, device: torch.device) -> torch.Tensor:
        """(C, C) with 1 where |i - j| <= (size - 1) / 2: the channel window as a matrix."""
        band = self._band
        if band is None or band.shape[0] != channels or band.dtype != dtype or \
                band.device != device:
            idx = torch.arange(channels, device=device)
            half = (self.size - 1) // 2
            band = ((idx[:, None] - idx[None, :]).abs() <= half).to(dtype)
            self._band = band
        return band

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        channels = x.shape[1]
        squared = (x * x).permute(0, 2, 3, 1)          # (N, H, W, C), a view for NHWC
        window = torch.matmul(squared, self.band(channels, x.dtype, x.device))
        scale = window.permute(0, 3, 1, 2)              # (N, C, H, W), channels-last memory
        return x * scale.mul_(self.alpha / self.size).add_(self.k).pow_(-self.beta)

    def extra_repr(self) -> str:
        return f'size={self.size}, alpha={self.alpha}, beta={self.beta}, k={self.k}'


def accelerate(network: nn.Module) -> int:
    """Swap every ``CaffeLRN`` of ``network`` (in place) for :class:`BandLRN`; returns how many
    were swapped. Other layers are left as they are."""
    from semantic_perception.network.architectures import CaffeLRN

    swapped = 0
    for parent in network.modules():
        for name, child in list(parent.named_children()):
            if isinstance(child, CaffeLRN):
                setattr(parent, name, BandLRN.like(child))
                swapped += 1
    return swapped
