"""show_rgb: map pictures drawn as palette indices give the same PNG as matplotlib's own RGB
path, with a fraction of its transient memory."""

import io
import tracemalloc

import numpy as np
import pytest
from matplotlib.figure import Figure
from PIL import Image

from semantic_nav.rooms.render import indexed_image, show_rgb


def _png(draw, size=(6.0, 4.0)) -> np.ndarray:
    fig = Figure(figsize=size)
    ax = fig.subplots()
    draw(ax)
    buffer = io.BytesIO()
    fig.savefig(buffer, format='png', dpi=100)
    buffer.seek(0)
    return np.asarray(Image.open(buffer).convert('RGBA'))


def _plain(rgb, **kwargs):
    rgba = np.concatenate([rgb, np.full((*rgb.shape[:2], 1), 255, np.uint8)], axis=2)
    return lambda ax: ax.imshow(rgba, interpolation='nearest', **kwargs)


def _map_like(rng, shape=(90, 140), colours=12):
    palette = rng.integers(0, 256, (colours, 3), dtype=np.uint8)
    return palette[rng.integers(0, colours, shape)]


def _every_level():
    strip = np.zeros((12, 3 * 256, 3), np.uint8)
    for c in range(3):
        strip[:, c * 256:(c + 1) * 256, c] = np.arange(256)
    return strip


@pytest.mark.parametrize('case', ['map', 'levels', 'many colours', 'photograph'])
def test_same_png_as_matplotlib_rgb(case):
    rng = np.random.default_rng(3)
    rgb = {'map': lambda: _map_like(rng),
           'levels': _every_level,  # every 8-bit level of each channel: no rounding drift
           'many colours': lambda: _map_like(rng, (120, 150), 2000),  # uint16 indices
           'photograph': lambda: rng.integers(0, 256, (300, 300, 3), dtype=np.uint8),
           }[case]()
    extent = (-3.0, 11.0, 2.0, 9.5)
    ours = _png(lambda ax: show_rgb(ax, rgb, extent=extent))
    assert np.array_equal(ours, _png(_plain(rgb, extent=extent)))


def test_about_half_the_transient_memory_of_rgb():
    rgb = np.flipud(_map_like(np.random.default_rng(5), (470, 740), 20))

    def peak(draw):
        _png(draw, (10.0, 7.0))  # warm: fonts, caches
        tracemalloc.start()
        try:
            _png(draw, (10.0, 7.0))
            return tracemalloc.get_traced_memory()[1]
        finally:
            tracemalloc.stop()

    ours, plain = peak(lambda ax: show_rgb(ax, rgb)), peak(_plain(rgb))
    assert ours < 0.6 * plain, (ours, plain)


def test_one_indexed_image_on_several_axes():
    rgb = _map_like(np.random.default_rng(9))
    rgba = np.concatenate([rgb, np.full((*rgb.shape[:2], 1), 255, np.uint8)], axis=2)

    def two_panels(draw):
        fig = Figure(figsize=(5.0, 6.0))
        for ax in fig.subplots(2, 1):
            draw(ax)
        buffer = io.BytesIO()
        fig.savefig(buffer, format='png', dpi=100)
        buffer.seek(0)
        return np.asarray(Image.open(buffer).convert('RGBA'))

    picture = indexed_image(rgb)
    ours = two_panels(lambda ax: ax.imshow(**picture, extent=(0, 7, 0, 4.5)))
    assert np.array_equal(ours, two_panels(
        lambda ax: ax.imshow(rgba, interpolation='nearest', extent=(0, 7, 0, 4.5))))
