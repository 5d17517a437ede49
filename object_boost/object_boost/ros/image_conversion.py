"""TEMPORARY minimal ``sensor_msgs/Image`` <-> RGB numpy converter for the object_booster node.

TO BE REPLACED by the shared image converter the perception work (issue 3) is adding to
``semantic_perception/ros/conversions.py``; once that is merged, import it in
``object_booster.py`` and delete this module (nothing else uses it). It covers only what the
node needs: the encodings of docs/interfaces.md ("Standard inputs") to RGB uint8, and RGB uint8
back to an ``rgb8`` message for the annotated image.
"""

from __future__ import annotations

import numpy as np
from sensor_msgs.msg import Image

_CHANNELS = {'rgb8': 3, 'bgr8': 3, 'rgba8': 4, 'bgra8': 4, 'mono8': 1, 'mono16': 1}


class ImageConversionError(ValueError):
    """An Image message cannot be converted; the message says why."""


def rgb_from_image_msg(msg: Image) -> np.ndarray:
    """``sensor_msgs/Image`` -> (H, W, 3) uint8 RGB (grey replicated, mono16 scaled by 1/256)."""
    encoding = msg.encoding.lower()
    if encoding not in _CHANNELS:
        raise ImageConversionError(f'unsupported image encoding {msg.encoding!r} (supported: '
                                   f'{", ".join(_CHANNELS)})')
    height, width = int(msg.height), int(msg.width)
    if height == 0 or width == 0:
        raise ImageConversionError(f'zero-size image {width}x{height}')
    channels = _CHANNELS[encoding]
    depth = 2 if encoding == 'mono16' else 1
    row = width * channels * depth
    step = int(msg.step)
    if step < row:
        raise ImageConversionError(f'step {step} < width × pixel size {row}')
    data = np.frombuffer(bytes(msg.data), dtype=np.uint8)
    if data.size < step * height:
        raise ImageConversionError(f'{data.size} data bytes, expected step × height = '
                                   f'{step * height}')
    rows = data[:step * height].reshape(height, step)[:, :row]
    if depth == 2:
        dtype = '>u2' if msg.is_bigendian else '<u2'
        grey = np.ascontiguousarray(rows).view(dtype).reshape(height, width)
        return np.repeat((grey >> 8).astype(np.uint8)[:, :, None], 3, axis=2)
    pixels = rows.reshape(height, width, channels)
    if channels == 1:
        return np.repeat(pixels, 3, axis=2)
    if encoding.startswith('bgr'):
        pixels = pixels[:, :, 2::-1]
    return np.ascontiguousarray(pixels[:, :, :3])


def image_msg_from_rgb(rgb: np.ndarray, header) -> Image:
    """(H, W, 3) uint8 RGB -> ``sensor_msgs/Image`` (``rgb8``) with ``header``."""
    rgb = np.ascontiguousarray(rgb, dtype=np.uint8)
    msg = Image()
    msg.header = header
    msg.height, msg.width = int(rgb.shape[0]), int(rgb.shape[1])
    msg.encoding = 'rgb8'
    msg.is_bigendian = 0
    msg.step = msg.width * 3
    msg.data = rgb.tobytes()
    return msg
