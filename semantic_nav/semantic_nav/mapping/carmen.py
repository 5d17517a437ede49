"""Reader for CARMEN log files (``.log``, ``.clf``, optionally gzipped): ``FLASER``,
``ROBOTLASER1``, ``ODOM`` and ``PARAM`` messages.

Formats (one message per line, ``... ipc_timestamp ipc_hostname logger_timestamp`` at the end):

* ``FLASER n r_1..r_n x y theta odom_x odom_y odom_theta ...`` — the old front-laser message.
  It has no field of view: the reader uses ``PARAM laser_front_laser_fov`` [rad] /
  ``laser_front_laser_resolution`` [deg] when the log has them, else 180° with both ends
  included (``fov/(n-1)`` per beam), starting at −fov/2. On the Intel log (180 beams) this
  gives a crisper map than ``fov/n`` (fewer occupied cells with the corrected poses). The
  robot pose is ``odom_*``; the laser sits at ``PARAM robot_frontlaser_offset`` [m] ahead of
  it.
* ``ROBOTLASER1 type start_angle fov resolution max_range accuracy remission_mode n r_1..r_n
  m rem_1..rem_m laser_x laser_y laser_theta robot_x robot_y robot_theta tv rv forward_safety
  side_safety turn_axis ...`` — carries its own geometry; the laser mount is robot⁻¹ ⊕ laser.
* ``ODOM x y theta tv rv accel ...``.

Range conventions: readings at or above the laser's maximum are "no return" (SICK codes such as
81.91 m; CARMEN's ``robot_front_laser_max`` or ``range_max`` given to the reader, default 50 m).

Time stamps are the ``ipc_timestamp`` field [s], converted to integer nanoseconds exactly.
Some published logs print them with six significant digits (``1.13486e+09``), which cannot
order messages: when the scan stamps are not strictly increasing the reader replaces them
with ``index × synthetic_period`` and says so in :attr:`CarmenLog.synthetic_stamps` (ODOM
lines are then unusable and dropped).
"""

from __future__ import annotations

import math
import os
from collections import Counter
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from semantic_nav.geometry import Pose2D
from semantic_nav.mapping.scan import LaserScan2D, ScanError
from semantic_nav.mapping.textfile import records

NS_PER_S = 1_000_000_000


class CarmenError(ValueError):
    """A CARMEN log cannot be read; names the file, line and problem."""

    def __init__(self, source, line: int | None, problem: str):
        self.source, self.line, self.problem = str(source), line, problem
        where = f'{self.source}:{line}' if line is not None else self.source
        super().__init__(f'{where}: {problem}')


@dataclass(frozen=True)
class CarmenScan:
    """One laser message: the scan, the robot pose at the scan and the laser mount."""

    scan: LaserScan2D
    robot_pose: Pose2D
    """Robot pose from the message (raw odometry or a corrected pose, depending on the log)."""
    laser_mount: Pose2D
    """Laser pose in the robot frame."""
    line: int


@dataclass(frozen=True)
class CarmenOdometry:
    stamp_ns: int
    pose: Pose2D
    line: int


@dataclass
class CarmenLog:
    scans: list[CarmenScan]
    odometry: list[CarmenOdometry]
    params: dict[str, str] = field(default_factory=dict)
    skipped: Counter = field(default_factory=Counter)
    synthetic_stamps: bool = False
    source: str = ''

    def robot_poses(self) -> np.ndarray:
        """(N, 3) robot pose of every scan."""
        return np.array([[s.robot_pose.x, s.robot_pose.y, s.robot_pose.theta]
                         for s in self.scans]).reshape(-1, 3)


def _floats(tokens: list[str], what: str, source: Path, line: int) -> list[float]:
    try:
        values = [float(t) for t in tokens]
    except ValueError as exc:
        raise CarmenError(source, line, f'{what}: not a number ({exc})') from exc
    return values


def _stamp(token: str, source: Path, line: int) -> int:
    """Seconds as printed -> integer nanoseconds, exactly for plain decimals (a float would
    lose the microseconds of an epoch stamp)."""
    whole, dot, frac = token.partition('.')
    if whole.isdigit() and (not dot or frac.isdigit()):
        return int(whole) * NS_PER_S + int((frac + '000000000')[:9] or 0)
    try:
        value = float(token)
    except ValueError as exc:
        raise CarmenError(source, line, f'bad time stamp {token!r}') from exc
    if not math.isfinite(value) or value < 0:
        raise CarmenError(source, line, f'bad time stamp {token!r}')
    return int(round(value * NS_PER_S))


def _flaser_geometry(n: int, params: dict[str, str]) -> tuple[float, float]:
    fov = float(params.get('laser_front_laser_fov', math.pi))
    default = fov / (n - 1) if n > 1 else 0.0
    inc = default
    if 'laser_front_laser_resolution' in params:
        inc = math.radians(float(params['laser_front_laser_resolution']))
        if abs(inc * (n - 1) - fov) > abs(inc) and abs(inc * n - fov) > abs(inc):
            inc = default  # the parameters disagree with the beam count
    return -0.5 * fov, inc


def read_carmen_log(path: str | os.PathLike, range_max: float | None = None,
                    range_min: float = 0.05, synthetic_period: float = 1.0,
                    frame_id: str = 'laser') -> CarmenLog:
    """Read the laser and odometry messages of a CARMEN log (see the module docstring)."""
    path = Path(path)
    params: dict[str, str] = {}
    raw_scans: list[tuple] = []
    odometry: list[tuple] = []
    skipped: Counter = Counter()
    for number, tokens in records(path, 'latin-1', CarmenError):
        tag = tokens[0]
        if tag == 'PARAM' and len(tokens) >= 3:
            params[tokens[1]] = tokens[2]
        elif tag == 'FLASER':
            raw_scans.append(_parse_flaser(tokens, params, path, number))
        elif tag == 'ROBOTLASER1':
            raw_scans.append(_parse_robotlaser(tokens, path, number))
        elif tag == 'ODOM':
            if len(tokens) < 8:
                raise CarmenError(path, number, f'ODOM needs 7 fields, got '
                                  f'{len(tokens) - 1}')
            x, y, th = _floats(tokens[1:4], 'ODOM pose', path, number)
            odometry.append((_stamp(tokens[7], path, number), Pose2D(x, y, th),
                             number))
        else:
            skipped[tag] += 1
    if not raw_scans:
        raise CarmenError(path, None, 'no FLASER or ROBOTLASER1 messages')
    laser_max = range_max if range_max is not None else float(
        params.get('robot_front_laser_max', 50.0))
    offset = float(params.get('robot_frontlaser_offset', 0.0))
    stamps = np.array([s[0] for s in raw_scans])
    synthetic = bool(np.any(np.diff(stamps) <= 0))
    scans = []
    for index, (stamp, ranges, a0, inc, max_range, robot, mount, number) in \
            enumerate(raw_scans):
        t = int(round(index * synthetic_period * NS_PER_S)) if synthetic else stamp
        mount = mount if mount is not None else Pose2D(offset, 0.0, 0.0)
        top = max_range if max_range is not None else laser_max
        try:
            scan = LaserScan2D(t, frame_id, a0, inc, range_min, top,
                               np.asarray(ranges, np.float32))
        except ScanError as exc:
            raise CarmenError(path, number, f'bad laser message: {exc}') from exc
        scans.append(CarmenScan(scan, robot, mount, number))
    odom = [] if synthetic else [CarmenOdometry(t, p, n) for t, p, n in odometry]
    return CarmenLog(scans, odom, params, skipped, synthetic, str(path))


def _parse_flaser(tokens, params, path, number):
    try:
        n = int(tokens[1])
    except (IndexError, ValueError) as exc:
        raise CarmenError(path, number, 'FLASER without a beam count') from exc
    if n <= 0 or len(tokens) < 2 + n + 7:
        raise CarmenError(path, number, f'FLASER with {n} beams needs {n + 8} fields, got '
                          f'{len(tokens) - 1}')
    ranges = _floats(tokens[2:2 + n], 'FLASER ranges', path, number)
    pose = _floats(tokens[2 + n:2 + n + 6], 'FLASER poses', path, number)
    stamp = _stamp(tokens[2 + n + 6], path, number)
    a0, inc = _flaser_geometry(n, params)
    robot = Pose2D(pose[3], pose[4], pose[5])
    return stamp, ranges, a0, inc, None, robot, None, number


def _parse_robotlaser(tokens, path, number):
    head = _floats(tokens[2:8], 'ROBOTLASER1 header', path, number)
    start_angle, _fov, resolution, max_range = head[0], head[1], head[2], head[3]
    try:
        n = int(tokens[8])
        ranges = _floats(tokens[9:9 + n], 'ROBOTLASER1 ranges', path, number)
        m = int(tokens[9 + n])
        rest = tokens[10 + n + m:]
    except (IndexError, ValueError) as exc:
        raise CarmenError(path, number, 'truncated ROBOTLASER1') from exc
    if len(ranges) != n or len(rest) < 12:
        raise CarmenError(path, number, 'truncated ROBOTLASER1')
    values = _floats(rest[:6], 'ROBOTLASER1 poses', path, number)
    laser = Pose2D(values[0], values[1], values[2])
    robot = Pose2D(values[3], values[4], values[5])
    stamp = _stamp(rest[11], path, number)
    return stamp, ranges, start_angle, resolution, max_range, robot, robot.between(laser), number
