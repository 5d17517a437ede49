"""Message <-> core conversions shared by every node of the project.

Place posterior on the wire: ``sensor_msgs/JointState`` (see docs/interfaces.md for why)
  * ``header.stamp``    stamp of the image the distribution describes
  * ``header.frame_id`` camera frame of that image
  * ``name``            class labels, in the order of the vectors below
  * ``position``        filtered posterior p(x_t | I_0:t), sums to 1
  * ``effort``          per-frame combined likelihood L(I_t | x), normalised; empty if not sent
  * ``velocity``        always empty
The MAP label also goes out as ``std_msgs/String`` on ``place_label``.

Camera images (``sensor_msgs/Image``, ``CompressedImage``) become numpy arrays through the pure
core functions of :mod:`semantic_perception.images`, so recorded data decodes identically.
"""

from __future__ import annotations

import numpy as np
from builtin_interfaces.msg import Time
from sensor_msgs.msg import CompressedImage, Image, JointState
from std_msgs.msg import String

from semantic_perception.common.posterior import (
    PlacePosterior,
    likelihood_from_joint_state,
    posterior_from_joint_state,
)
from semantic_perception.images import decode_compressed, decode_raw, to_rgb8

NS_PER_S = 1_000_000_000


def stamp_to_ns(stamp: Time) -> int:
    """``builtin_interfaces/Time`` -> integer nanoseconds."""
    return int(stamp.sec) * NS_PER_S + int(stamp.nanosec)


def ns_to_stamp(ns: int) -> Time:
    """Integer nanoseconds (>= 0) -> ``builtin_interfaces/Time``."""
    if ns < 0:
        raise ValueError(f'negative time {ns} ns cannot be a ROS stamp')
    sec, nanosec = divmod(int(ns), NS_PER_S)
    return Time(sec=sec, nanosec=nanosec)


def posterior_to_msg(posterior: PlacePosterior) -> JointState:
    """Encode a :class:`PlacePosterior` as ``sensor_msgs/JointState``."""
    msg = JointState()
    msg.header.stamp = ns_to_stamp(posterior.stamp_ns)
    msg.header.frame_id = posterior.frame_id
    msg.name = list(posterior.labels)
    msg.position = posterior.probabilities.tolist()
    if posterior.likelihood is not None:
        msg.effort = posterior.likelihood.tolist()
    return msg


def posterior_from_msg(msg: JointState) -> PlacePosterior:
    """Decode a ``sensor_msgs/JointState`` place posterior; PosteriorError if malformed."""
    return posterior_from_joint_state(stamp_to_ns(msg.header.stamp), msg.header.frame_id,
                                      msg.name, msg.position, msg.velocity, msg.effort)


def likelihood_from_msg(msg: JointState) -> PlacePosterior:
    """Decode a per-frame place likelihood (``place_filter`` input; see
    :func:`~semantic_perception.common.posterior.likelihood_from_joint_state`)."""
    return likelihood_from_joint_state(stamp_to_ns(msg.header.stamp), msg.header.frame_id,
                                       msg.name, msg.position, msg.velocity, msg.effort)


def label_to_msg(label: str) -> String:
    """The MAP label as ``std_msgs/String``."""
    return String(data=label)


# -- camera images -------------------------------------------------------------------------
def image_from_msg(msg: Image) -> tuple[np.ndarray, str]:
    """``sensor_msgs/Image`` -> (pixels (H, W[, C]) uint8/uint16, encoding); ImageError if the
    encoding, size or buffer length is wrong (see semantic_perception.images)."""
    pixels = decode_raw(msg.data, msg.width, msg.height, msg.encoding, msg.step,
                        bool(msg.is_bigendian))
    return pixels, msg.encoding


def compressed_image_from_msg(msg: CompressedImage) -> tuple[np.ndarray, str]:
    """``sensor_msgs/CompressedImage`` (JPEG, PNG) -> (pixels (H, W, 3) uint8, 'rgb8')."""
    return decode_compressed(msg.data, msg.format), 'rgb8'


def rgb8_from_msg(msg: Image | CompressedImage) -> np.ndarray:
    """Either image message as (H, W, 3) uint8 RGB (grey replicated, alpha dropped)."""
    if isinstance(msg, CompressedImage):
        return compressed_image_from_msg(msg)[0]
    pixels, encoding = image_from_msg(msg)
    return to_rgb8(pixels, encoding)


def image_to_msg(pixels: np.ndarray, encoding: str, stamp_ns: int, frame_id: str) -> Image:
    """(H, W[, C]) pixels -> ``sensor_msgs/Image`` (tightly packed, little-endian)."""
    pixels = np.ascontiguousarray(pixels)
    msg = Image()
    msg.header.stamp = ns_to_stamp(stamp_ns)
    msg.header.frame_id = frame_id
    msg.height, msg.width = int(pixels.shape[0]), int(pixels.shape[1])
    msg.encoding = encoding
    msg.is_bigendian = 0
    msg.step = int(pixels.strides[0])
    msg.data = pixels.astype(pixels.dtype.newbyteorder('<'), copy=False).tobytes()
    return msg
