"""Detections <-> ``sensor_msgs/PointCloud2`` (one record per box; see docs/interfaces.md).

common_interfaces has no detection message (vision_msgs is not part of it, and the PyPI ROS
wheels cannot build a custom interface), so the detections travel as a PointCloud2 used as a
typed table: ``header`` = the image's stamp and frame, ``height`` = 1, ``width`` = number of
boxes, one record per box with these little-endian fields:

  x0, y0, x1, y1     float32   box in image pixels (x right, y down; x1, y1 exclusive)
  proposal_score     float32   EdgeBoxes-style score (NaN for boxes from another detector)
  score_before       float32×k classifier probabilities p(c | pi) of the top-k, best first
  score_after        float32×k boosted probabilities p(c | pi, place) of their top-k
  class_before       uint16×k  class indices of score_before: line number (0-based) in
                               synset_words.txt, i.e. the AlexNet output index
  class_after        uint16×k  class indices of score_after
  boosted            uint8     1 if a place prior was applied, 0 if not (no recent posterior)

Readers use the ``fields`` (name, offset, datatype, count) as usual for PointCloud2, e.g.
:func:`detections_from_msg` here or ``numpy.frombuffer`` with the matching dtype.
"""

from __future__ import annotations

import numpy as np
from sensor_msgs.msg import PointCloud2, PointField

from object_boost.detector import Detections

_FLOAT, _UINT16, _UINT8 = PointField.FLOAT32, PointField.UINT16, PointField.UINT8
_NUMPY = {PointField.FLOAT32: '<f4', PointField.UINT16: '<u2', PointField.UINT8: 'u1'}
_SIZES = {PointField.FLOAT32: 4, PointField.UINT16: 2, PointField.UINT8: 1}


class DetectionMessageError(ValueError):
    """A detections message does not have the documented layout."""


def detection_fields(k: int) -> tuple[list[PointField], int]:
    """The PointField list and point_step for top-``k`` records."""
    layout = [('x0', _FLOAT, 1), ('y0', _FLOAT, 1), ('x1', _FLOAT, 1), ('y1', _FLOAT, 1),
              ('proposal_score', _FLOAT, 1), ('score_before', _FLOAT, k),
              ('score_after', _FLOAT, k), ('class_before', _UINT16, k),
              ('class_after', _UINT16, k), ('boosted', _UINT8, 1)]
    fields, offset = [], 0
    for name, datatype, count in layout:
        fields.append(PointField(name=name, offset=offset, datatype=datatype, count=count))
        offset += _SIZES[datatype] * count
    return fields, (offset + 3) // 4 * 4  # keep records 4-byte aligned


def _dtype(fields, point_step: int) -> np.dtype:
    return np.dtype({'names': [f.name for f in fields],
                     'formats': [(_NUMPY[f.datatype], (f.count,)) if f.count > 1
                                 else _NUMPY[f.datatype] for f in fields],
                     'offsets': [f.offset for f in fields], 'itemsize': point_step})


def detections_to_msg(detections: Detections, k: int, header) -> PointCloud2:
    """Encode the top-``k`` before/after of every box."""
    if len(detections.categories) > 65535:
        raise ValueError('class indices must fit uint16')
    fields, step = detection_fields(k)
    records = np.zeros(len(detections), dtype=_dtype(fields, step))
    if len(detections):
        top = detections.top(k)
        for name, column in zip(('x0', 'y0', 'x1', 'y1'), detections.boxes.T):
            records[name] = column
        records['proposal_score'] = detections.proposal_scores
        for name, values in (('score_before', top.before_p), ('score_after', top.after_p),
                             ('class_before', top.before), ('class_after', top.after)):
            records[name] = values if k > 1 else values[:, 0]
        records['boosted'] = 1 if detections.boosted else 0
    msg = PointCloud2()
    msg.header = header
    msg.height, msg.width = 1, len(detections)
    msg.fields = fields
    msg.is_bigendian = False
    msg.point_step = step
    msg.row_step = step * len(detections)
    msg.data = records.tobytes()
    msg.is_dense = True
    return msg


def detections_from_msg(msg: PointCloud2) -> np.ndarray:
    """Decode to a numpy structured array with the documented field names (one row per box)."""
    if msg.is_bigendian:
        raise DetectionMessageError('big-endian detections are not supported')
    names = [f.name for f in msg.fields]
    needed = ('x0', 'y0', 'x1', 'y1', 'proposal_score', 'score_before', 'score_after',
              'class_before', 'class_after', 'boosted')
    missing = [n for n in needed if n not in names]
    if missing:
        raise DetectionMessageError(f'not a detections message: no field(s) {missing}')
    if any(f.datatype not in _NUMPY for f in msg.fields):
        raise DetectionMessageError('unsupported field datatype')
    count = int(msg.width) * int(msg.height)
    if len(msg.data) != count * msg.point_step:
        raise DetectionMessageError(f'{len(msg.data)} data bytes for {count} records of '
                                    f'{msg.point_step} bytes')
    return np.frombuffer(bytes(msg.data), dtype=_dtype(msg.fields, msg.point_step), count=count)
