"""The laser scan record of the mapping core and the LaserScan conventions for its beams.

A :class:`LaserScan2D` is what the node layer makes of a ``sensor_msgs/LaserScan`` (once, at
the boundary) and what the CARMEN reader and the replay produce. :func:`beam_lengths` turns
its ranges into the traced beams, following REP-117 and the LaserScan message comments:

=====================================  =====================================================
reading                                 treatment
=====================================  =====================================================
``range_min <= r < range_max``          a return: free space up to ``r``, the end cell is hit
                                        (if ``r > occupancy.max_range``: free up to that,
                                        nothing hit, as OctoMap's ``maxrange``)
``+inf`` or ``r >= range_max``          no return: clears free space up to
                                        ``min(range_max, occupancy.no_return_range)``, marks
                                        nothing
``-inf``                                too close to measure: ignored
``NaN``, ``r < range_min`` (negative)   invalid: ignored
=====================================  =====================================================
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from semantic_nav.mapping.config import LaserConfig, OccupancyConfig


class ScanError(ValueError):
    """A scan is malformed (its arrays or angles do not describe a laser scan)."""


@dataclass(frozen=True, eq=False)
class LaserScan2D:
    """One planar laser scan, in the laser's frame.

    Attributes:
        stamp_ns: acquisition time of the first beam [ns, ROS time].
        frame_id: the laser frame.
        angle_min: angle of beam 0 [rad] (CCW, x forward).
        angle_increment: angle between beams [rad]; negative for a clockwise scan.
        range_min, range_max: valid range interval [m].
        ranges: (N,) float32 [m], read-only; NaN/inf/out-of-range values allowed (see module).
    """

    stamp_ns: int
    frame_id: str
    angle_min: float
    angle_increment: float
    range_min: float
    range_max: float
    ranges: np.ndarray

    def __post_init__(self):
        ranges = np.asarray(self.ranges, dtype=np.float32)
        if ranges.ndim != 1 or ranges.size == 0:
            raise ScanError(f'ranges must be a non-empty vector, got shape {ranges.shape}')
        for name in ('angle_min', 'angle_increment', 'range_min', 'range_max'):
            if not math.isfinite(getattr(self, name)):
                raise ScanError(f'{name} is {getattr(self, name)} (must be finite)')
        if ranges.size > 1 and self.angle_increment == 0.0:
            raise ScanError(f'angle_increment is 0 with {ranges.size} beams')
        if abs(self.angle_increment) * (ranges.size - 1) > 2.0 * math.pi + 1e-6:
            raise ScanError(f'{ranges.size} beams of {self.angle_increment:g} rad span more '
                            'than a full turn')
        if self.range_min < 0.0:
            raise ScanError(f'range_min is negative ({self.range_min:g})')
        if self.range_max <= self.range_min:
            raise ScanError(f'range_max ({self.range_max:g}) must exceed range_min '
                            f'({self.range_min:g})')
        if not isinstance(self.stamp_ns, (int, np.integer)) or self.stamp_ns < 0:
            raise ScanError(f'stamp_ns must be a non-negative integer, got {self.stamp_ns!r}')
        ranges = ranges.copy() if ranges is self.ranges else ranges
        ranges.setflags(write=False)
        object.__setattr__(self, 'ranges', ranges)
        object.__setattr__(self, 'stamp_ns', int(self.stamp_ns))

    @property
    def size(self) -> int:
        return int(self.ranges.size)

    def angles(self) -> np.ndarray:
        """(N,) float64 beam angles [rad] in the laser frame."""
        return self.angle_min + self.angle_increment * np.arange(self.size, dtype=np.float64)


def scan_from_fields(stamp_ns: int, frame_id: str, angle_min: float, angle_max: float,
                     angle_increment: float, range_min: float, range_max: float, ranges,
                     intensities=()) -> LaserScan2D:
    """A :class:`LaserScan2D` from the fields of a ``sensor_msgs/LaserScan`` (an rclpy message
    in the node, a rosbags message in the replay), checking what the record alone cannot:
    ``angle_max`` consistent with the beam count and the intensities' length. ScanError names
    the problem."""
    n = len(ranges)
    if len(intensities) not in (0, n):
        raise ScanError(f'{len(intensities)} intensities for {n} ranges')
    if n > 1 and angle_increment != 0 and all(
            math.isfinite(v) for v in (angle_min, angle_max, angle_increment)):
        end = angle_min + angle_increment * (n - 1)
        if abs(end - angle_max) > 1.5 * abs(angle_increment) + 1e-6:
            raise ScanError(f'{n} ranges from angle_min {angle_min:.4f} by '
                            f'{angle_increment:.6f} end at {end:.4f}, not at angle_max '
                            f'{angle_max:.4f}')
    values = np.asarray(ranges, dtype=np.float32)  # array('f') and ndarray: no copy
    return LaserScan2D(int(stamp_ns), frame_id, float(angle_min), float(angle_increment),
                       float(range_min), float(range_max), values if n else np.zeros(0))


@dataclass(frozen=True)
class BeamSummary:
    """How the beams of one scan were classified (for diagnostics)."""

    returns: int
    no_return: int
    ignored: int


def beam_lengths(scan: LaserScan2D, occupancy: OccupancyConfig) -> tuple[np.ndarray,
                                                                          BeamSummary]:
    """Signed trace length per beam, float32 (N,) [m]: ``+L`` a return at ``L`` (end cell
    hit), ``-L`` free up to ``L`` with nothing hit, ``0`` ignored (see the module table)."""
    r = scan.ranges.astype(np.float64)
    out = np.zeros(r.shape, dtype=np.float64)
    finite = np.isfinite(r)
    valid_return = finite & (r >= scan.range_min) & (r < scan.range_max)
    no_return = (np.isposinf(r)) | (finite & (r >= scan.range_max))
    clear = min(scan.range_max, occupancy.no_return_range)
    far = valid_return & (r > occupancy.max_range)
    hit = valid_return & ~far
    out[hit] = r[hit]
    out[far] = -occupancy.max_range
    if clear > 0:
        out[no_return] = -clear
    ignored = int(np.count_nonzero(out == 0.0))
    summary = BeamSummary(int(np.count_nonzero(hit | far)), int(np.count_nonzero(no_return)),
                          ignored)
    return out.astype(np.float32), summary


def sensor_angles(scan: LaserScan2D, laser: LaserConfig) -> tuple[float, float]:
    """(first angle, increment) of the beams in the laser-mount frame, i.e. with an upside-down
    laser mirrored; add the mount yaw for the base frame."""
    sign = -1.0 if laser.upside_down else 1.0
    return sign * scan.angle_min, sign * scan.angle_increment


def hit_points(scan: LaserScan2D, lengths: np.ndarray, laser: LaserConfig) -> np.ndarray:
    """(M, 2) float64 returns in the base frame (beams with a hit only) [m]."""
    a0, inc = sensor_angles(scan, laser)
    keep = lengths > 0
    angles = a0 + inc * np.flatnonzero(keep) + laser.mount[2]
    rng = lengths[keep].astype(np.float64)
    return np.column_stack((laser.mount[0] + rng * np.cos(angles),
                            laser.mount[1] + rng * np.sin(angles)))
