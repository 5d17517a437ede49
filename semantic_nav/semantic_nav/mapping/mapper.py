"""The semantic mapper core: odometry, scans, place posteriors and optional absolute poses in;
a layered semantic grid on an iSAM2 pose graph out. ROS-free: the ``semantic_mapper`` node, the
CARMEN CLI and the replay feed it the same way.

Feeding (any interleaving, each stream in stamp order; the replay feeds everything in stamp
order)::

    mapper = SemanticMapper(config, labels)
    mapper.add_odometry(stamp_ns, Pose2D(...))          # odom -> base_link
    mapper.add_scan(LaserScan2D(...))                   # waits until odometry covers its stamp
    mapper.add_posterior(PlacePosterior(...))           # nearest scan in time, within tolerance
    mapper.add_absolute_pose(stamp_ns, pose, cov)       # optional localizer poses (map frame)
    mapper.flush()                                      # end of data: decide what is pending
    smap = mapper.snapshot(); mapper.save('out/run')

What happens to a scan: its pose is the odometry interpolated at its stamp; when the robot has
moved ``keyframes.distance`` or turned ``keyframes.angle`` since the last keyframe it becomes a
new keyframe (odometry factor, sequential scan match against the previous keyframes, loop
closure search against older nearby keyframes, one iSAM2 update). The scan is integrated into
the occupancy layer when the sensor moved ``integration.min_travel`` / ``min_rotation`` since
the last integrated scan (every keyframe scan is). A posterior is integrated along the in-view
beams of the scan nearest to it in time. Every integration is stored with its keyframe and
relative pose (:mod:`semantic_nav.mapping.store`); when an optimisation moves keyframes by more
than the re-render thresholds, the affected tiles of the grid are rebuilt from the stored events.

Bad input never raises out of the ``add_*`` methods except as :class:`InputRejected`
(``.kind`` names the reason; the node counts it per kind). Rejections found later (a scan
that never got odometry, a posterior that never got a scan) go to ``on_reject``.

Every input is validated before it touches the grid or the graph (stamps, finite poses within
``association.max_abs_coordinate``, implied speed, grid room within ``grid.max_cells``), and
each processed item (a scan, a posterior, an absolute pose) is a transaction: any exception
while it changes the graph or the grid (an iSAM2 failure, a re-render, memory) rolls the
mapper back to the state before it (``<kind>_failed``), so the Bayes tree and the grid always
match the keyframes. Stamp discontinuities (:mod:`semantic_nav.mapping.sequence`) are either
outliers or, once confirmed, a restart of the input (``input_restart``): a new segment of the
same map (docs/mapping.md, "Time").
"""

from __future__ import annotations

import bisect
import math
import time
import traceback
from collections import Counter, deque
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from semantic_nav.geometry import Pose2D, interpolate_pose, wrap_angle
from semantic_nav.mapping.config import MappingConfig
from semantic_nav.mapping.graph_files import compose
from semantic_nav.mapping.grid import LayeredGrid, evidence_vector
from semantic_nav.mapping.keyframes import Keyframe, is_keyframe, keyframe_points, odometry_sigma
from semantic_nav.mapping.loop_search import LoopClosureSearch, LoopHypothesis
from semantic_nav.mapping.pose_graph import GraphCheckpoint, PoseGraph, sigmas_information
from semantic_nav.mapping.posterior_timing import PosteriorTiming, ScanRecord
from semantic_nav.mapping.rendering import apply_event, render_all, render_threads, rerender_moved
from semantic_nav.mapping.robot_pose import RobotPose, RobotPoseEstimator
from semantic_nav.mapping.scan import LaserScan2D, beam_lengths, sensor_angles
from semantic_nav.mapping.scan_matching import MatchResult, constrained_information, points_length
from semantic_nav.mapping.sequence import StampSequence
from semantic_nav.mapping.sequential import sequential_match
from semantic_nav.mapping.store import Column, ObservationStore, beam_box
from semantic_nav.semantic_map import MapLabels, SemanticMap
from semantic_perception.common.labels import LabelSet
from semantic_perception.common.posterior import PlacePosterior, PosteriorError

__all__ = ['InputRejected', 'LoopClosureEvent', 'MapperStats', 'RobotPose', 'SemanticMapper']

NS = 1_000_000_000


class InputRejected(ValueError):
    """An input was refused; ``kind`` is the diagnostics key (``scan_stale``, ...)."""

    def __init__(self, kind: str, problem: str):
        self.kind = kind
        self.problem = problem
        super().__init__(f'{kind}: {problem}')


@dataclass
class LoopClosureEvent:
    keyframe: int
    other: int
    result: MatchResult


@dataclass
class MapperStats:
    accepted: Counter = field(default_factory=Counter)
    rejected: Counter = field(default_factory=Counter)
    rerenders: int = 0
    full_rerenders: int = 0
    rerender_seconds: float = 0.0
    sequential_matches: int = 0
    sequential_failures: int = 0
    sequential_constrained: int = 0
    """Degenerate sequential matches (among the failures) whose constrained directions were
    kept as a factor (heading and across a corridor, nothing along it)."""
    loop_attempts: int = 0
    match_refused: Counter = field(default_factory=Counter)
    """Refused scan matches by ``sequential/<gate>`` and ``loop/<gate>``: the gate names of
    :attr:`~semantic_nav.mapping.scan_matching.MatchResult.kind`, and for loop closures also
    ``loop/free_space`` and ``loop/inconsistent`` (the free-space and χ² gates after the
    match; the latter read back as :attr:`loop_inconsistent`). A refused match adds no
    factor, so the estimate keeps the odometry (no jump) — except that a degenerate
    sequential match keeps the directions it constrains (``sequential_constrained``). The
    node publishes each key on /diagnostics as ``match_refused/<key>``."""
    rollbacks: int = 0
    """Items whose processing failed and was undone (``<kind>_failed``)."""
    input_restarts: int = 0
    """Confirmed stamp discontinuities (``input_restart``; docs/mapping.md, "Time")."""

    # A read-only view, not a field: ``match_refused`` is the one count, so the view and it
    # can never disagree (they were counted twice before).
    @property
    def loop_inconsistent(self) -> int:
        """Loop closures refused by the χ² gate: ``match_refused['loop/inconsistent']``."""
        return self.match_refused['loop/inconsistent']


@dataclass
class _Checkpoint:
    """The mapper's state before one item is processed (what a rollback returns to)."""

    graph: GraphCheckpoint
    store: dict[str, int]
    keyframes: int
    scans: int
    loop_closures: int
    loops: tuple
    rendered: np.ndarray
    grid_version: int
    scalars: dict


#: Attributes a rollback restores as they were (references: they are replaced, never mutated).
_ROLLBACK_SCALARS = ('_last_integrated', '_last_semantic', '_rerender_pending',
                     '_latest_pose', '_newest_beams', '_travel', '_last_travel_pose',
                     '_stamp_ns')

#: Largest stamp [ns] accepted (int64, year 2262).
MAX_STAMP_NS = 2**63 - 1


def _odom_pose(p: Pose2D) -> np.ndarray:
    return np.array([p.x, p.y, p.theta])


def _config_provenance(source: str) -> dict:
    """The config file's name and content hash: provenance that does not depend on where the
    checkout lives (so identical runs save identical files on any machine)."""
    import hashlib

    path = Path(source)
    try:
        digest = hashlib.sha256(path.read_bytes()).hexdigest()[:16]
    except OSError:
        return {'config': source}
    return {'config': path.name, 'config_sha256': digest}


class SemanticMapper:
    """See the module docstring. ``labels`` fixes the classes (their order is the layer order
    and posteriors are aligned to it)."""

    def __init__(self, config: MappingConfig, labels: LabelSet | MapLabels,
                 on_reject: Callable[[str, str], None] | None = None,
                 log: Callable[[str], None] | None = None, defer_rerender: bool = False):
        self.config = config
        self.defer_rerender = defer_rerender
        """True: re-renders wait for the next map read (:meth:`settle`), one for all the
        optimisations in between (batch jobs: map-carmen, the replay); False: after every
        optimisation, inside the item that caused it (the live node)."""
        self.labels = labels if isinstance(labels, MapLabels) else MapLabels.from_label_set(
            labels)
        self._on_reject = on_reject
        self._log = log or (lambda message: None)
        self.stats = MapperStats()
        self.loop_closures: list[LoopClosureEvent] = []
        self._prior = np.asarray(self.labels.prior, dtype=np.float64)
        self._provenance = _config_provenance(config.source)
        self._reset(map_from_odom=None)

    # -- state -------------------------------------------------------------------------------
    def _reset(self, map_from_odom: np.ndarray | None) -> None:
        cfg = self.config
        self.grid = LayeredGrid(cfg, self.labels)
        self.store = ObservationStore(len(self.labels))
        self.graph = PoseGraph(cfg.pose_graph, warn=self._warn)
        self._keyframes: list[Keyframe] = []
        self._rendered = np.zeros((0, 3))
        self._rerender_pending = False
        self._map_from_odom_start = map_from_odom
        # odometry history (stamps ascending), with the correction applied after jumps
        self._odom_stamps: list[int] = []
        self._odom_poses: list[Pose2D] = []
        self._odom_correction = Pose2D()
        self._pending_scans: deque[LaserScan2D] = deque()
        self._timing = PosteriorTiming(cfg)
        self._pending_poses: deque[tuple[int, Pose2D, np.ndarray | None]] = deque()
        self._last_scan_stamp = -1
        self._last_integrated: Pose2D | None = None
        self._last_semantic: Pose2D | None = None
        self._loops = LoopClosureSearch(cfg, self.stats, self._log)
        self._prior_keyframes: set[int] = set()
        self._jump_deltas: deque[np.ndarray] = deque(maxlen=3)
        self._latest_pose: tuple | None = None
        self._robot_pose = RobotPoseEstimator(cfg, self._warn)
        self._newest_beams: tuple[np.ndarray, np.ndarray] = (np.zeros(0), np.zeros(0))
        self._travel = 0.0
        self._last_travel_pose: Pose2D | None = None
        self._stamp_ns = 0
        # every processed scan: stamp, keyframe, relative base pose (for trajectories); numpy
        # columns, 40 bytes a scan (5.8 MB for an hour of a 40 Hz laser)
        self._scan_stamps = Column(np.int64)
        self._scan_kf = Column(np.int64)
        self._scan_rel = Column(np.float64, 3)
        # stamp order per stream (outliers, restarts) and the state a restart needs
        a = cfg.association
        self._odom_sequence = StampSequence(int(a.max_time_jump * NS), a.restart_confirmations)
        self._scan_sequence = StampSequence(int(a.max_time_jump * NS), a.restart_confirmations)
        self._restart_anchor: Pose2D | None = None
        self._grid_stale = False

    def clear(self) -> None:
        """Forget the map, the keyframes and the pose graph; keep the map frame where it was
        (the next keyframe starts at the robot's current map pose)."""
        keep = self.map_from_odom()
        self._reset(map_from_odom=None if keep is None else _odom_pose(keep))
        self.grid.version += 1

    def _warn(self, message: str) -> None:
        self._log(message)

    def _reject(self, kind: str, problem: str, raise_it: bool = True) -> None:
        self.stats.rejected[kind] += 1
        if raise_it:
            raise InputRejected(kind, problem)
        if self._on_reject is not None:
            self._on_reject(kind, problem)

    def _report(self, kind: str, problem: str) -> None:
        """An event worth a line in the log (a restart, a rollback): counted like a rejection
        (so the node's /diagnostics show it) and logged once — by ``on_reject`` when there is
        one, else through ``log``."""
        if self._on_reject is None:
            self._log(f'{kind}: {problem}')
        self._reject(kind, problem, raise_it=False)

    def set_laser_mount(self, mount: Pose2D, upside_down: bool = False) -> None:
        """Use this laser pose in the base frame (e.g. from ``/tf_static``) instead of
        ``laser.mount`` of the config. Only before the first keyframe: a mount that changed
        under a map would tear it (ValueError)."""
        if self._keyframes:
            raise ValueError('the laser mount cannot change once mapping started (clear the '
                             'map first)')
        self.config = self.config.with_section('laser', mount=(mount.x, mount.y, mount.theta),
                                               upside_down=bool(upside_down))
        self.grid.config = self.config

    # -- validation --------------------------------------------------------------------------
    def _valid_stamp(self, stamp_ns, kind: str) -> int:
        """``stamp_ns`` as an int, or InputRejected(``kind``) unless it is an integer in
        [0, 2⁶³)."""
        if isinstance(stamp_ns, bool) or not isinstance(stamp_ns, (int, np.integer)) \
                or not 0 <= int(stamp_ns) <= MAX_STAMP_NS:
            self._reject(kind, f'stamp {stamp_ns!r} is not an integer number of nanoseconds '
                         'in [0, 2^63)')
        return int(stamp_ns)

    def _valid_pose(self, pose: Pose2D, kind: str) -> Pose2D:
        """The pose (heading wrapped into [-π, π) if it is outside [-π, π]), or
        InputRejected(``kind``) if it is not finite or farther than
        ``association.max_abs_coordinate`` from the origin on either axis."""
        try:
            x, y, theta = float(pose.x), float(pose.y), float(pose.theta)
        except (AttributeError, TypeError, ValueError):
            self._reject(kind, f'not a pose: {pose!r}')
        if not all(math.isfinite(v) for v in (x, y, theta)):
            self._reject(kind, 'pose contains NaN or inf')
        limit = self.config.association.max_abs_coordinate
        if abs(x) > limit or abs(y) > limit:
            self._reject(kind, f'position ({x:.6g}, {y:.6g}) m is beyond '
                         f'association.max_abs_coordinate ({limit:g} m) of '
                         f'{self.config.source}')
        if abs(theta) > math.pi:
            return Pose2D(x, y, wrap_angle(theta))
        return pose if isinstance(pose, Pose2D) else Pose2D(x, y, theta)

    # -- odometry ----------------------------------------------------------------------------
    def add_odometry(self, stamp_ns: int, pose: Pose2D) -> None:
        """Odometry pose of the base in the odometry frame at ``stamp_ns``."""
        stamp_ns = self._valid_stamp(stamp_ns, 'odom_invalid')
        pose = self._valid_pose(pose, 'odom_invalid')
        sequence = self._odom_sequence
        if not sequence.in_sequence(stamp_ns):
            run = sequence.hold(stamp_ns, pose)
            if run is None:
                last = sequence.last_ns
                if stamp_ns <= last:
                    self._reject('odom_out_of_order', f'stamp {stamp_ns} ns is not after the '
                                 f'last odometry ({last} ns)')
                self._reject('odom_time_jump', f'stamp {stamp_ns} ns is '
                             f'{(stamp_ns - last) / NS:.6g} s after the last odometry, more '
                             f'than association.max_time_jump '
                             f'({self.config.association.max_time_jump:g} s): an outlier '
                             f'unless {sequence.confirmations} in a row agree (a restart)')
            self._restart_input(run)
            return
        sequence.accept(stamp_ns)
        self._accept_odometry(stamp_ns, pose)

    def _accept_odometry(self, stamp_ns: int, pose: Pose2D) -> None:
        if self._restart_anchor is not None and not self._odom_stamps:
            # the first odometry of a new segment continues from where the robot was
            self._odom_correction = self._restart_anchor.compose(pose.inverse())
            self._restart_anchor = None
        corrected = self._odom_correction.compose(pose)
        if self._odom_stamps:
            last = self._odom_poses[-1]
            dt = (stamp_ns - self._odom_stamps[-1]) / NS
            step = last.between(corrected)
            distance = math.hypot(step.x, step.y)
            a = self.config.association
            # a long gap is no licence to teleport: at most max_gap's worth of motion
            if distance > a.max_linear_speed * min(dt, a.max_gap) or \
                    abs(step.theta) > a.max_angular_speed * dt:
                # a jump (reset, teleport): keep the odometry continuous, assume no motion
                self._odom_correction = last.compose(pose.inverse())
                corrected = last
                self._reject('odom_jump', f'odometry jumped {distance:.6g} m / '
                             f'{math.degrees(step.theta):.1f}° in {dt:.6g} s (more than '
                             f'max_linear_speed × min(gap, max_gap) = '
                             f'{a.max_linear_speed * min(dt, a.max_gap):.3g} m or '
                             f'max_angular_speed); treated as a reset (no motion assumed)',
                             raise_it=False)
        self._odom_stamps.append(int(stamp_ns))
        self._odom_poses.append(corrected)
        self.stats.accepted['odom'] += 1
        self._trim_odometry()
        self._drain()

    # -- restarts ----------------------------------------------------------------------------
    def _restart_input(self, run: list[tuple[int, Pose2D]]) -> None:
        """Odometry confirmed a discontinuity (``run``: the held messages, oldest first): end
        the current segment (what is pending is decided with the odometry there is), forget
        every stamp-keyed history and start a new segment with ``run``, attached at the
        robot's current pose (map, pose graph and keyframes are kept)."""
        old_last = self._odom_sequence.last_ns
        first = run[0][0]
        self.stats.input_restarts += 1
        direction = 'went back' if first <= old_last else 'jumped ahead'
        problem = (f'odometry time {direction} {abs(first - old_last) / NS:.6g} s '
                   f'({old_last} ns -> {first} ns) and {len(run)} messages in a row agree: '
                   'the input restarted (a bag looped, a robot rebooted, a clock was set); '
                   'odometry, scan and posterior histories reset, the map and the pose graph '
                   'kept, the new segment starts at the current pose')
        self._report('input_restart', problem)
        self.flush()
        while self._pending_poses:
            stamp_ns = self._pending_poses.popleft()[0]
            self._reject('pose_no_odometry', f'no odometry at the pose stamp {stamp_ns} ns '
                         '(input restart)', raise_it=False)
        if self._odom_poses:
            self._restart_anchor = self._odom_poses[-1]
        self._odom_stamps, self._odom_poses = [], []
        self._timing.recent.clear()
        self._last_scan_stamp = -1
        held_scans = self._scan_sequence.take_held()   # refused as stale: the new segment's
        self._scan_sequence.reset()
        self._latest_pose = None
        self._jump_deltas.clear()
        self._stamp_ns = 0
        self._odom_sequence.reset()
        for stamp_ns, pose in run:
            self._odom_sequence.accept(stamp_ns)
            self._accept_odometry(stamp_ns, pose)
        for stamp_ns, scan in held_scans:
            if self._scan_sequence.in_sequence(stamp_ns) and \
                    self._scan_usable(scan, raise_it=False):
                self._scan_sequence.accept(stamp_ns)
                self._queue_scan(scan)

    def _restart_scans(self, run: list[tuple[int, LaserScan2D]]) -> None:
        """The scan stream confirmed a discontinuity of its own (its stamps went back while
        the odometry did not): scans still waiting for odometry are dropped and the stream
        goes on with ``run``."""
        self.stats.input_restarts += 1
        problem = (f'scan time went back to {run[0][0]} ns from {self._scan_sequence.last_ns} '
                   f'ns and {len(run)} scans in a row agree: the scan stream restarted; '
                   f'{len(self._pending_scans)} waiting scan(s) dropped')
        self._report('input_restart', problem)
        while self._pending_scans:
            old = self._pending_scans.popleft()
            self._reject('scan_no_odometry', f'no odometry reached the scan at {old.stamp_ns} '
                         'ns (scan stream restart)', raise_it=False)
        if run[0][0] <= self._last_scan_stamp:
            # back before scans already processed: those are done with (the posterior
            # association needs the processed scans in stamp order)
            self._resolve_posteriors(final=True)
            self._timing.recent.clear()
            self._last_scan_stamp = -1
        self._scan_sequence.reset()
        for stamp_ns, scan in run:
            self._scan_sequence.accept(stamp_ns)
            if self._scan_usable(scan, raise_it=False):
                self._queue_scan(scan)

    def _trim_odometry(self) -> None:
        keep_ns = int(self.config.association.history * NS)
        oldest_needed = self._odom_stamps[-1] - keep_ns
        if self._pending_scans:
            oldest_needed = min(oldest_needed, self._pending_scans[0].stamp_ns)
        cut = bisect.bisect_left(self._odom_stamps, oldest_needed) - 1
        if cut > 64:
            del self._odom_stamps[:cut]
            del self._odom_poses[:cut]

    def odometry_at(self, stamp_ns: int) -> Pose2D | None:
        """Interpolated odometry pose, or the nearest sample within ``odom_tolerance``."""
        stamps = self._odom_stamps
        if not stamps:
            return None
        i = bisect.bisect_left(stamps, stamp_ns)
        if i < len(stamps) and stamps[i] == stamp_ns:
            return self._odom_poses[i]
        tol = int(self.config.association.odom_tolerance * NS)
        if 0 < i < len(stamps):
            t0, t1 = stamps[i - 1], stamps[i]
            return interpolate_pose(self._odom_poses[i - 1], self._odom_poses[i],
                                    (stamp_ns - t0) / (t1 - t0))
        if i == 0 and stamps[0] - stamp_ns <= tol:
            return self._odom_poses[0]
        if i == len(stamps) and stamp_ns - stamps[-1] <= tol:
            return self._odom_poses[-1]
        return None

    # -- scans -------------------------------------------------------------------------------
    def add_scan(self, scan: LaserScan2D) -> None:
        """Queue a scan; it is processed once odometry reaches its stamp."""
        if not isinstance(scan, LaserScan2D):
            self._reject('scan_malformed', f'not a LaserScan2D: {type(scan).__name__}')
        laser = self.config.laser
        if laser.frame_id and scan.frame_id != laser.frame_id:
            self._reject('scan_frame', f'scan frame {scan.frame_id!r} is not the configured '
                         f'laser frame {laser.frame_id!r}')
        sequence = self._scan_sequence
        if sequence.last_ns is not None and scan.stamp_ns <= sequence.last_ns:
            # the scan stream restarts on its own only while the odometry is steady and covers
            # the scan; else only a restart of the odometry can make it usable (it is then fed
            # again)
            coverable = not self._odom_stamps or scan.stamp_ns >= self._odom_stamps[0] - int(
                self.config.association.odom_tolerance * NS)
            run = sequence.hold(scan.stamp_ns, scan,
                                confirm=coverable and self._odom_sequence.held == 0)
            if run is None:
                self._reject('scan_stale', f'stamp {scan.stamp_ns} ns is not after the '
                             f'previous scan ({sequence.last_ns} ns)')
            self._restart_scans(run)
            return
        self._scan_usable(scan, raise_it=True)
        sequence.accept(scan.stamp_ns)
        self._queue_scan(scan)

    def _scan_usable(self, scan: LaserScan2D, raise_it: bool) -> bool:
        """Can the odometry there is (or will be) cover this scan's stamp?"""
        if not self._odom_stamps:
            return True
        a = self.config.association
        if scan.stamp_ns > self._odom_stamps[-1] + int(a.max_time_jump * NS):
            self._reject('scan_time_jump', f'stamp {scan.stamp_ns} ns is '
                         f'{(scan.stamp_ns - self._odom_stamps[-1]) / NS:.6g} s after the '
                         f'newest odometry, more than association.max_time_jump '
                         f'({a.max_time_jump:g} s)', raise_it=raise_it)
            return False
        if scan.stamp_ns < self._odom_stamps[0] - int(a.odom_tolerance * NS):
            self._reject('scan_stale', 'scan is older than the odometry history',
                         raise_it=raise_it)
            return False
        return True

    def _queue_scan(self, scan: LaserScan2D) -> None:
        self._pending_scans.append(scan)
        self.stats.accepted['scan'] += 1
        while len(self._pending_scans) > self.config.association.max_pending:
            old = self._pending_scans.popleft()
            self._reject('scan_no_odometry', f'no odometry reached the scan at {old.stamp_ns} '
                         'ns (queue full)', raise_it=False)
        self._drain()

    def _drain(self) -> None:
        if self._pending_scans and self._odom_stamps:
            # scans far ahead of the odometry can never be covered (a poisoned stamp); they
            # must not hold back the scans behind them
            horizon = self._odom_stamps[-1] + int(self.config.association.max_time_jump * NS)
            while self._pending_scans and self._pending_scans[-1].stamp_ns > horizon:
                old = self._pending_scans.pop()
                self._reject('scan_time_jump', f'stamp {old.stamp_ns} ns is more than '
                             'association.max_time_jump after the newest odometry',
                             raise_it=False)
                self._scan_sequence.last_ns = (self._pending_scans[-1].stamp_ns
                                               if self._pending_scans else
                                               self._last_scan_stamp
                                               if self._last_scan_stamp >= 0 else None)
        while self._pending_scans and self._odom_stamps and \
                self._pending_scans[0].stamp_ns <= self._odom_stamps[-1]:
            self._process_next_scan()
        if self._pending_poses and self._odom_stamps:
            latest = self._odom_stamps[-1]
            ready = sorted((p for p in self._pending_poses if p[0] <= latest),
                           key=lambda p: p[0])
            if ready:
                self._pending_poses = deque(p for p in self._pending_poses if p[0] > latest)
            for item in ready:
                self._transaction('pose', self._process_pose, *item)
        self._resolve_posteriors(final=False)

    def flush(self) -> None:
        """End of input: process scans the odometry no longer reaches (within tolerance) and
        decide every pending posterior."""
        while self._pending_scans:
            self._process_next_scan()
        self._resolve_posteriors(final=True)

    def _process_next_scan(self) -> None:
        scan = self._pending_scans.popleft()
        odom = self.odometry_at(scan.stamp_ns)
        if odom is None:
            self._reject('scan_no_odometry', f'no odometry around the scan at '
                         f'{scan.stamp_ns} ns', raise_it=False)
            return
        self._transaction('scan', self._process_scan, scan, odom)

    # -- transactions ------------------------------------------------------------------------
    def _checkpoint(self) -> _Checkpoint:
        return _Checkpoint(self.graph.checkpoint(), self.store.sizes(), len(self._keyframes),
                           self._scan_stamps.size, len(self.loop_closures),
                           self._loops.checkpoint(), self._rendered,
                           self.grid.version,
                           {name: getattr(self, name) for name in _ROLLBACK_SCALARS}
                           | {'_jump_deltas': deque(self._jump_deltas, maxlen=3)})

    def _transaction(self, kind: str, fn: Callable, *args) -> bool:
        """Run ``fn(*args)``; if it raises, undo what it changed (:meth:`_roll_back`) and count
        ``<kind>_failed``. True if it succeeded."""
        if self._grid_stale:
            self._repair_grid()
        checkpoint = self._checkpoint()
        try:
            fn(*args)
        except Exception as exc:  # any failure: the map must stay consistent and go on
            frame = traceback.extract_tb(exc.__traceback__)[-1]
            where = f'{Path(frame.filename).name}:{frame.lineno}'
            undone = self._roll_back(checkpoint)
            self.stats.rollbacks += 1
            problem = (f'{type(exc).__name__} at {where}: {exc}; {undone}; the mapper goes on '
                       'from its last consistent state')
            self._report(f'{kind}_failed', problem)
            return False
        return True

    def _roll_back(self, cp: _Checkpoint) -> str:
        """Back to ``cp``: the graph without what was added since (iSAM2 rebuilt if it was
        touched), the store and keyframes truncated, and — if the grid changed — the grid
        re-rendered from the kept events on the poses it had (bit for bit what it was)."""
        graph_changed = self.graph.changed_since(cp.graph)
        grid_changed = self.grid.version != cp.grid_version
        self.store.truncate(cp.store)
        del self._keyframes[cp.keyframes:]
        for column in (self._scan_stamps, self._scan_kf, self._scan_rel):
            column.truncate(cp.scans)
        del self.loop_closures[cp.loop_closures:]
        self._loops.restore(cp.loops)
        for name, value in cp.scalars.items():
            setattr(self, name, value)
        stored = cp.store['scan_kf']
        for record in self._timing.recent:
            if record.store_index is not None and record.store_index >= stored:
                record.store_index = None
        self._robot_pose.forget()
        self._rendered = cp.rendered
        done = []
        if graph_changed:
            try:
                self.graph.rollback(cp.graph)
            except Exception as exc:  # the kept graph could not be solved again
                self._grid_stale = True
                return f'rolling the pose graph back failed too ({exc})'
            self._prior_keyframes = {f.i for f in self.graph.factors if f.kind == 'prior'}
            done.append('pose graph rolled back')
        if grid_changed or self._grid_stale:
            self._grid_stale = True
            self._repair_grid()
            done.append('grid re-rendered' if not self._grid_stale
                        else 'grid re-render failed (retried with the next input)')
        return ', '.join(done) or 'nothing had changed yet'

    def _repair_grid(self) -> None:
        """Re-render the whole grid on the poses it was rendered with (after a rollback)."""
        try:
            self.rerender_all(use_estimate=False)
        except Exception as exc:  # retried before the next item
            self._warn(f're-rendering the grid after a rollback failed: '
                       f'{type(exc).__name__}: {exc}')
            return
        self._grid_stale = False

    def _check_grid_room(self, odom: Pose2D, scan: LaserScan2D, lengths: np.ndarray) -> None:
        """GridLimitError (nothing changed yet) if this scan, at the map pose the current
        estimate predicts, would grow the grid past ``grid.max_cells``."""
        if self.config.grid.fixed:
            return
        correction = self._map_from_corrected()
        if correction is None:
            start = self._map_from_odom_start
            correction = Pose2D() if start is None else Pose2D(*start)
        sensor = correction.compose(odom).compose(Pose2D(*self.config.laser.mount))
        reach = float(np.max(np.abs(lengths))) + 0.5 if lengths.size else 0.5
        if self.grid.covers(sensor.x - reach, sensor.y - reach, sensor.x + reach,
                            sensor.y + reach):
            return                                    # well inside: nothing can grow
        a0, inc = sensor_angles(scan, self.config.laser)
        box = beam_box(a0, inc, lengths)
        corners = sensor.transform_points(np.array([[box[0], box[1]], [box[2], box[1]],
                                                    [box[0], box[3]], [box[2], box[3]]]))
        lo, hi = corners.min(axis=0), corners.max(axis=0)
        self.grid.check_contains(float(lo[0]), float(lo[1]), float(hi[0]), float(hi[1]))

    def _process_scan(self, scan: LaserScan2D, odom: Pose2D) -> None:
        cfg = self.config
        lengths, summary = beam_lengths(scan, cfg.occupancy)
        if summary.returns + summary.no_return < cfg.laser.min_valid_beams:
            self._reject('scan_no_valid_beams', f'{summary.returns} returns and '
                         f'{summary.no_return} no-return beams of {scan.size} (need '
                         f'{cfg.laser.min_valid_beams}); {summary.ignored} NaN/-inf/'
                         'out-of-range', raise_it=False)
            self._last_scan_stamp = scan.stamp_ns
            return
        self._last_scan_stamp = scan.stamp_ns
        self._check_grid_room(odom, scan, lengths)
        self._stamp_ns = max(self._stamp_ns, scan.stamp_ns)
        self._update_travel(odom)
        new_keyframe = self._maybe_keyframe(scan, odom, lengths)
        kf = len(self._keyframes) - 1
        kf_odom = self._keyframes[kf].odom
        mount = Pose2D(*cfg.laser.mount)
        base_rel = kf_odom.between(odom)
        sensor_rel = base_rel.compose(mount)
        odom_sensor = odom.compose(mount)
        a0, inc = sensor_angles(scan, cfg.laser)
        record = ScanRecord(scan.stamp_ns, kf, _odom_pose(sensor_rel), odom_sensor, a0, inc,
                             lengths)
        self._scan_stamps.append(scan.stamp_ns)
        self._scan_kf.append(kf)
        self._scan_rel.append((base_rel.x, base_rel.y, base_rel.theta))
        if new_keyframe or self._moved(self._last_integrated, odom_sensor,
                                       cfg.integration.min_travel,
                                       cfg.integration.min_rotation):
            index = self._store_scan(record)
            event = self.store.add_occupancy_event(index)
            self._apply_live(event)
            self._last_integrated = odom_sensor
            self.stats.accepted['scan_integrated'] += 1
        self._timing.add_scan(record)

    def _update_travel(self, odom: Pose2D) -> None:
        if self._last_travel_pose is not None:
            self._travel += self._last_travel_pose.distance_to(odom)
        self._last_travel_pose = odom

    @staticmethod
    def _moved(last: Pose2D | None, now: Pose2D, travel: float, rotation: float) -> bool:
        if last is None:
            return True
        step = last.between(now)
        return math.hypot(step.x, step.y) >= travel or abs(step.theta) >= rotation

    def _store_scan(self, record: ScanRecord) -> int:
        if record.store_index is None:
            record.store_index = self.store.add_scan(record.keyframe, record.rel, record.angle0,
                                                     record.increment, record.lengths)
        return record.store_index

    def _apply_live(self, event: int) -> None:
        apply_event(self.grid, self.store, event, self._rendered)

    # -- keyframes and the pose graph --------------------------------------------------------
    def _maybe_keyframe(self, scan: LaserScan2D, odom: Pose2D, lengths: np.ndarray) -> bool:
        cfg = self.config
        if not is_keyframe(self._keyframes[-1] if self._keyframes else None, odom, cfg):
            return False
        keyframe = Keyframe(scan.stamp_ns, odom, keyframe_points(scan, lengths, cfg),
                            self._travel)
        # the newest keyframe's beams, for the free-space check of its loop closures
        a0, inc = sensor_angles(scan, cfg.laser)
        angles = a0 + inc * np.arange(scan.size)
        order = np.argsort(angles, kind='stable')
        self._newest_beams = (angles[order], lengths[order])
        pg = cfg.pose_graph
        if not self._keyframes:
            start = self._map_from_odom_start
            initial = _odom_pose(odom) if start is None else compose(start, _odom_pose(odom))
            key = self.graph.add_pose(initial)
            sigma = pg.pose_prior_sigma_max if pg.use_absolute_poses else pg.anchor_sigma
            self.graph.add_prior(key, initial, sigmas_information(sigma), kind='anchor',
                                 robust=False)
            self._keyframes.append(keyframe)
            self._attach_pending_pose(key)
            self._optimise(loop=False)
            return True
        prev = len(self._keyframes) - 1
        delta = self._keyframes[prev].odom.between(odom)
        estimate = self.graph.estimate()
        initial = compose(estimate[prev], _odom_pose(delta))
        key = self.graph.add_pose(initial)
        self.graph.add_between(prev, key, delta,
                               sigmas_information(odometry_sigma(delta, self.config)),
                               'odometry')
        self._keyframes.append(keyframe)
        if cfg.scan_matching.enabled:
            self._sequential_match(key, np.vstack([estimate, initial[None]]))
        self._attach_pending_pose(key)
        self._optimise(loop=False)
        # loop closures are searched on the updated estimate, with the new keyframe solved,
        # so their consistency can be checked against the graph's own uncertainty
        if cfg.loop_closure.enabled:
            confirmed = self._loops.search(key, self.graph.estimate(), self._keyframes,
                                           self.graph, self._newest_beams)
            for hypothesis in confirmed:
                self._add_loop(hypothesis)
            if confirmed:
                self._optimise(loop=True)
        return True

    def _sequential_match(self, key: int, poses: np.ndarray) -> None:
        result = sequential_match(self._keyframes, key, poses, self.config)
        if result.accepted:
            self.graph.add_between(key - 1, key, result.pose,
                                   sigmas_information(self.config.scan_matching.sigma),
                                   'sequential')
            self.stats.sequential_matches += 1
        else:
            self.stats.sequential_failures += 1
            self.stats.match_refused[f'sequential/{result.kind}'] += 1
            if result.kind == 'degenerate':
                self._add_constrained(key, result)

    def _add_constrained(self, key: int, result: MatchResult) -> None:
        """A degenerate sequential match: a factor on the directions it does constrain
        (heading, across the corridor; :func:`~semantic_nav.mapping.scan_matching.
        constrained_information`), none along the corridor."""
        sm = self.config.scan_matching
        information = constrained_information(result, sm.sigma,
                                              points_length(self._keyframes[key].points),
                                              sm.degeneracy_ratio)
        if information is None:
            return
        self.graph.add_between(key - 1, key, result.pose, information, 'sequential')
        self.stats.sequential_constrained += 1

    def _add_loop(self, h: LoopHypothesis) -> None:
        self.graph.add_between(h.other, h.keyframe, h.result.pose, h.information, 'loop',
                               robust=True)
        h.added = True
        self.loop_closures.append(LoopClosureEvent(h.keyframe, h.other, h.result))
        correction = float(np.hypot(*(h.result.pose[:2] - h.guess[:2])))
        self._log(f'loop closure {h.other} -> {h.keyframe}: correction {correction:.2f} m, '
                  f'{math.degrees(wrap_angle(h.result.pose[2] - h.guess[2])):.1f}°, inliers '
                  f'{h.result.inlier_fraction:.2f}, rms {h.result.rmse:.3f} m')

    def _optimise(self, loop: bool) -> None:
        extra = self.config.pose_graph.extra_iterations if loop else 0
        estimate = self.graph.update(extra_iterations=extra).copy()
        n_old = len(self._rendered)
        if len(estimate) > n_old:
            self._rendered = np.vstack([self._rendered, estimate[n_old:]])
        if n_old:
            # the old keyframes are re-rendered now, or with defer_rerender when the map is
            # next read (settle()), once for all the optimisations in between
            self._rerender_pending = True
            if not self.defer_rerender:
                self._settle_now()

    def settle(self) -> None:
        """Bring the grid up to the current estimate: re-render the keyframes the
        optimisations since the last call moved (see :meth:`rerender`). Every map reader
        (``snapshot``, ``map_version``, ``save``) calls it; a failure is rolled back like any
        item (``rerender_failed``) and retried at the next read."""
        if self._rerender_pending or self._grid_stale:
            self._transaction('rerender', self._settle_now)

    def _settle_now(self) -> None:
        if self._rerender_pending:
            self.rerender(self.graph.estimate()[:len(self._rendered)])
            self._rerender_pending = False

    # -- re-rendering ------------------------------------------------------------------------
    def rerender(self, estimate: np.ndarray) -> float:
        """Re-render the grid for new poses (N, 3) of the first N keyframes: only keyframes
        that moved more than the re-render thresholds since they were last rendered, and only
        the tiles their old and new footprints touch (everything when most of the map is
        dirty; :func:`~semantic_nav.mapping.rendering.rerender_moved`). :meth:`settle` calls
        it; returns the seconds it took."""
        start = time.perf_counter()
        self._rendered, done = rerender_moved(self.grid, self.store, self._rendered, estimate,
                                              self.config.rerender, self._render_threads())
        if not done:
            return 0.0
        seconds = time.perf_counter() - start
        self.stats.rerenders += 1
        self.stats.full_rerenders += done == 'full'
        self.stats.rerender_seconds += seconds
        return seconds

    def rerender_all(self, use_estimate: bool = True) -> float:
        """Rebuild the whole grid from the stored events on the current estimate (or, with
        ``use_estimate=False``, on the poses the grid was last rendered with, which must give
        back exactly the current grid); returns the seconds it took."""
        start = time.perf_counter()
        if use_estimate:
            self._rendered = self.graph.estimate().copy()
            self._rerender_pending = False
        render_all(self.grid, self.store, self._rendered, self._render_threads())
        return time.perf_counter() - start

    def _render_threads(self) -> int:
        return render_threads(self.config.rerender)

    # -- posteriors --------------------------------------------------------------------------
    def add_posterior(self, posterior: PlacePosterior) -> None:
        """Queue a place posterior for the scan nearest to it in time."""
        if not isinstance(posterior, PlacePosterior):
            self._reject('posterior_malformed', f'not a PlacePosterior: '
                         f'{type(posterior).__name__}')
        try:
            aligned = posterior.aligned_to(self.labels.names)
        except PosteriorError as exc:
            self._reject('posterior_labels', str(exc))
        if not np.all(np.isfinite(aligned.probabilities)):
            self._reject('posterior_malformed', 'probabilities contain NaN or inf')
        jump = self.config.association.max_time_jump
        if self._odom_stamps and abs(aligned.stamp_ns - self._odom_stamps[-1]) > jump * NS:
            self._reject('posterior_time_jump', f'stamp {aligned.stamp_ns} ns is '
                         f'{(aligned.stamp_ns - self._odom_stamps[-1]) / NS:.6g} s from the '
                         f'newest odometry, more than association.max_time_jump ({jump:g} s)')
        tol = int(self.config.association.posterior_tolerance * NS)
        oldest = self._timing.oldest_scan_ns
        if oldest is not None and aligned.stamp_ns < oldest - tol:
            self._reject('posterior_stale', f'stamp {aligned.stamp_ns} ns is older than the '
                         f'scans kept ({self.config.association.history:g} s history)')
        self.stats.accepted['posterior'] += 1
        for old in self._timing.queue(aligned):
            self._reject('posterior_no_scan', f'no scan decided for the posterior at '
                         f'{old.stamp_ns} ns (queue full)', raise_it=False)
        self._resolve_posteriors(final=False)

    def _resolve_posteriors(self, final: bool) -> None:
        matched, unmatched = self._timing.decide(self._last_scan_stamp, final)
        for post, record in matched:
            self._transaction('posterior', self._integrate_semantic, post, record)
        for post in unmatched:
            self._reject('posterior_no_scan', f'no scan within '
                         f'{self.config.association.posterior_tolerance:g} s of the '
                         f'posterior at {post.stamp_ns} ns', raise_it=False)

    def _integrate_semantic(self, post: PlacePosterior, record: ScanRecord) -> None:
        sem = self.config.semantic
        if not self._moved(self._last_semantic, record.odom_sensor, sem.min_travel,
                           sem.min_rotation):
            self.stats.accepted['posterior_skipped_stationary'] += 1
            return
        index = self._store_scan(record)
        vector = evidence_vector(post.probabilities, self._prior, sem.probability_floor)
        event = self.store.add_semantic_event(index, vector)
        self._apply_live(event)
        self._last_semantic = record.odom_sensor
        self.stats.accepted['posterior_integrated'] += 1

    # -- absolute poses ----------------------------------------------------------------------
    def add_absolute_pose(self, stamp_ns: int, pose: Pose2D,
                          covariance: np.ndarray | None = None) -> None:
        """A localizer's pose of the base in the map frame; ``covariance`` (3, 3) over
        (x, y, yaw) or None for ``pose_prior_sigma``."""
        if not self.config.pose_graph.use_absolute_poses:
            self._reject('pose_disabled', 'absolute poses are disabled '
                         '(pose_graph.use_absolute_poses: false)')
        stamp_ns = self._valid_stamp(stamp_ns, 'pose_invalid')
        pose = self._valid_pose(pose, 'pose_invalid')
        jump = self.config.association.max_time_jump
        if self._odom_stamps and abs(stamp_ns - self._odom_stamps[-1]) > jump * NS:
            self._reject('pose_time_jump', f'stamp {stamp_ns} ns is '
                         f'{(stamp_ns - self._odom_stamps[-1]) / NS:.6g} s from the newest '
                         f'odometry, more than association.max_time_jump ({jump:g} s)')
        if covariance is not None:
            covariance = np.asarray(covariance, dtype=np.float64)
            if covariance.shape != (3, 3) or not np.all(np.isfinite(covariance)):
                covariance = None
        self._pending_poses.append((int(stamp_ns), pose, covariance))
        self.stats.accepted['pose'] += 1
        while len(self._pending_poses) > self.config.association.max_pending:
            self._pending_poses.popleft()
            self._reject('pose_no_odometry', 'pose queue full', raise_it=False)
        self._drain()

    def _pose_information(self, covariance: np.ndarray | None) -> np.ndarray:
        pg = self.config.pose_graph
        if covariance is None:
            return sigmas_information(pg.pose_prior_sigma)
        sym = 0.5 * (covariance + covariance.T)
        w, u = np.linalg.eigh(sym)
        if w[-1] <= 0:
            return sigmas_information(pg.pose_prior_sigma)
        lo = min(pg.pose_prior_sigma_min) ** 2
        hi = max(pg.pose_prior_sigma_max) ** 2
        w = np.clip(w, lo, hi)
        return (u / w) @ u.T

    def _process_pose(self, stamp_ns: int, pose: Pose2D, covariance) -> None:
        odom = self.odometry_at(stamp_ns)
        if odom is None:
            self._reject('pose_no_odometry', f'no odometry at the pose stamp {stamp_ns} ns',
                         raise_it=False)
            return
        self._latest_pose = (stamp_ns, pose, covariance, odom)
        if self._keyframes:
            self._attach_pending_pose(len(self._keyframes) - 1, optimise=True)

    def _attach_pending_pose(self, key: int, optimise: bool = False) -> None:
        latest = self._latest_pose
        if latest is None or key in self._prior_keyframes:
            return
        stamp_ns, pose, covariance, odom = latest
        kf = self._keyframes[key]
        if abs(kf.stamp_ns - stamp_ns) > self.config.association.pose_tolerance * NS:
            return
        self._latest_pose = None
        # transport the pose to the keyframe's stamp with the odometry in between
        prior = pose.compose(odom.between(kf.odom))
        estimate = self.graph.estimate()
        current = estimate[key] if key < len(estimate) else None
        if current is not None:
            delta = np.array([prior.x - current[0], prior.y - current[1]])
            if np.hypot(*delta) > self.config.pose_graph.pose_prior_max_jump:
                self._jump_deltas.append(delta)
                consistent = len(self._jump_deltas) == self._jump_deltas.maxlen and all(
                    np.hypot(*(d - delta)) < 0.5 for d in self._jump_deltas)
                if not consistent:
                    self._reject('pose_jump', f'absolute pose {np.hypot(*delta):.2f} m from '
                                 'the estimate', raise_it=False)
                    return
                self._log('absolute poses consistently disagree with the estimate: '
                          'accepting the relocalisation')
            self._jump_deltas.clear()
        self.graph.add_prior(key, prior, self._pose_information(covariance))
        self._prior_keyframes.add(key)
        if optimise:
            self._optimise(loop=True)

    # -- results -----------------------------------------------------------------------------
    @property
    def num_keyframes(self) -> int:
        return len(self._keyframes)

    def keyframe_stamps(self) -> np.ndarray:
        return np.array([k.stamp_ns for k in self._keyframes], dtype=np.int64)

    def keyframe_poses(self) -> np.ndarray:
        """(N, 3) optimised keyframe poses of the base in the map frame."""
        return self.graph.estimate().copy()

    def scan_trajectory(self) -> tuple[np.ndarray, np.ndarray]:
        """(stamps (M,), poses (M, 3)): the map pose of the base at every processed scan, on
        the current estimate (keyframe pose ⊕ odometry since the keyframe)."""
        if self._scan_stamps.size == 0:
            return np.zeros(0, np.int64), np.zeros((0, 3))
        est = self.graph.estimate()
        poses = compose(est[self._scan_kf.view], self._scan_rel.view)
        return self._scan_stamps.view.copy(), poses

    @property
    def latest_odometry_stamp(self) -> int | None:
        """Stamp [ns] of the newest odometry accepted (None before any)."""
        return self._odom_stamps[-1] if self._odom_stamps else None

    def _map_from_corrected(self) -> Pose2D | None:
        """map ← the mapper's continuous odometry (raw odometry with the jump corrections
        applied; what the keyframes store), from the latest keyframe."""
        if not self._keyframes:
            return None
        est = self.graph.estimate()[-1]
        return Pose2D(*est).compose(self._keyframes[-1].odom.inverse())

    def map_from_odom(self) -> Pose2D | None:
        """The transform map ← odom (the odometry frame of the incoming messages, as tf would
        have it) implied by the latest keyframe; None before the first. After an odometry
        jump (``odom_jump``) it includes the correction that keeps the mapper's odometry
        continuous, so it stays right for the raw poses the odometry source publishes."""
        correction = self._map_from_corrected()
        return None if correction is None else correction.compose(self._odom_correction)

    def robot_pose(self) -> RobotPose | None:
        """The base's pose in the map frame at the newest odometry stamp: that odometry carried
        by :meth:`map_from_odom` (None before the first keyframe or without odometry). This is
        what a planner needs when no external localizer runs; the node publishes it."""
        correction = self._map_from_corrected()
        if correction is None or not self._odom_stamps:
            return None
        key = len(self._keyframes) - 1
        return self._robot_pose.estimate(self.graph, key, self._keyframes[key].odom,
                                         self._odom_stamps[-1], self._odom_poses[-1],
                                         correction, self._odom_correction)

    def snapshot(self) -> SemanticMap:
        self.settle()
        meta = {'keyframes': self.num_keyframes, 'loop_closures': len(self.loop_closures),
                'scans_integrated': self.stats.accepted['scan_integrated'],
                'posteriors_integrated': self.stats.accepted['posterior_integrated'],
                **self._provenance}
        return self.grid.snapshot(self._stamp_ns, meta)

    @property
    def map_version(self) -> int:
        """Changes whenever the grid changed (to republish only when needed)."""
        self.settle()
        return self.grid.version

    def save(self, base: str | Path):
        """Save the map, label PNG, pose graph and trajectory (see
        :func:`semantic_nav.mapping.outputs.save_mapping`)."""
        from semantic_nav.mapping.outputs import save_mapping

        return save_mapping(self, base)
