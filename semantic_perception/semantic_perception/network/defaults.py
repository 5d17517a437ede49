"""The table of defaults in docs/perception.md, generated from the code so the docs cannot drift
(``test/test_perception_defaults.py`` compares them).

    .venv/bin/python -m semantic_perception.network.defaults   # prints the table
"""

from __future__ import annotations

from semantic_perception.network.model import reference_recipe
from semantic_perception.network.preprocessing import (
    IMAGENET_RGB_MEAN,
    IMAGENET_RGB_STD,
    PLACES205_BGR_MEAN,
    RECIPES,
    Recipe,
)
from semantic_perception.perception_config import load_perception_config

#: (family, weight files, file format, class count) in the order of the table.
FAMILIES = (
    ('Places365 PyTorch (CSAIL)', '`alexnet_places365.pth.tar`', 'torch', 365),
    ('ImageNet AlexNet, torchvision', '`alexnet-owt-*.pth`', 'torch', 1000),
    ('Places205 / Places365 Caffe (MIT)', '`places205CNN_iter_300000.caffemodel`, '
     '`alexnet_places365.caffemodel`', 'caffe', 205),
    ('ImageNet CaffeNet (BVLC)', '`bvlc_reference_caffenet.caffemodel`', 'caffe', 1000),
)
_KERNELS = {'pil_bilinear': 'PIL bilinear (antialiased when shrinking), uint8',
            'caffe_bilinear': '`caffe.io.resize_image` bilinear, float, no antialiasing'}


def _geometry(recipe: Recipe, crop: int) -> str:
    resize = f'{recipe.side}x{recipe.side}' if recipe.resize == 'square' else \
        f'shorter side {recipe.side}'
    crops = f'10 crops of {crop} (corners, centre, mirrored; averaged)' if recipe.ten_crop \
        else f'centre {crop}x{crop}'
    return f'{resize}, {crops}'


def _values(file_format: str) -> str:
    if file_format == 'caffe':
        mean = ', '.join(f'{v:.2f}' for v in PLACES205_BGR_MEAN)
        return (f'BGR 0-255 minus the mean file\'s per-channel mean (no mean given: the '
                f'Places205 mean {mean}); `mean_mode: image` subtracts its central crop')
    mean = ', '.join(f'{v:g}' for v in IMAGENET_RGB_MEAN)
    std = ', '.join(f'{v:g}' for v in IMAGENET_RGB_STD)
    return f'RGB /255, mean {mean}, std {std}'


def defaults_table() -> str:
    """The Markdown table of the shipped defaults: precision, and the preprocessing each weight
    family gets with ``mode: auto``."""
    cfg = load_perception_config()
    rows = ['| weight family | files | `mode: auto` is | geometry | resize kernel | values | '
            'precision |', '|---|---|---|---|---|---|---|']
    for family, files, file_format, classes in FAMILIES:
        name = reference_recipe(file_format, classes)
        recipe = RECIPES[name]
        crop = 227 if file_format == 'caffe' else 224
        rows.append(f'| {family} | {files} | `{name}` | {_geometry(recipe, crop)} | '
                    f'{_KERNELS[recipe.kernel]} | {_values(file_format)} | '
                    f'`{cfg.network.precision}` |')
    rows.append('')
    rows.append(f'Shipped `config/perception.yaml`: `preprocessing.mode: {cfg.mode}`, '
                f'`network.precision: {cfg.network.precision}`. Other modes: '
                + ', '.join(f'`{m}`' for m in ('caffe_10crop', 'squeeze', 'center_crop', 'tiles'))
                + '.')
    return '\n'.join(rows)


if __name__ == '__main__':
    print(defaults_table())
