"""The record a replay fills and what derives from it alone (plan times, the evaluation
against ground truth, the first pose): shared by the pipeline and the outputs stage, so
neither imports the other's internals."""

from __future__ import annotations

import datetime as dt
from collections import Counter
from dataclasses import dataclass, field
from pathlib import Path

from semantic_nav.geometry import Pose2D
from semantic_nav.replay.config import ReplayConfig
from semantic_nav.replay.evaluation import (
    AccuracyTable,
    AreaAccuracy,
    FrameLabels,
    accuracy_table,
    attach_truth,
    map_area_accuracy,
)
from semantic_nav.replay.laser_odometry import LaserOdometryStats
from semantic_perception.common.labels import LabelSet

NS = 1_000_000_000


@dataclass
class PlanOutcome:
    time: str
    when: dt.datetime
    plan: object | None = None
    error: str = ''


@dataclass
class ReplayResult:
    out: Path
    bag: Path
    labels: LabelSet
    posterior_source: str
    odometry_source: str
    messages: Counter = field(default_factory=Counter)
    rejected: Counter = field(default_factory=Counter)
    frames: list[FrameLabels] = field(default_factory=list)
    accuracy: AccuracyTable | None = None
    area: AreaAccuracy | None = None
    plans: list[PlanOutcome] = field(default_factory=list)
    start_ns: int = 0
    end_ns: int = 0
    keyframes: int = 0
    loop_closures: int = 0
    laser_odometry: LaserOdometryStats | None = None
    notes: list[str] = field(default_factory=list)
    files: dict[str, str] = field(default_factory=dict)
    world: str = ''
    mapper: object = None
    rooms: object = None
    """The room layer (semantic_nav.rooms.layer.RoomLayer), None when none was built."""
    room_accuracy: object = None
    """semantic_nav.rooms.evaluation.RoomAccuracy against the floor plan, when there is one."""

    @property
    def duration_s(self) -> float:
        return (self.end_ns - self.start_ns) / NS


def ground_truth_dir(bag: Path, setting: str, config: ReplayConfig | None = None
                      ) -> Path | None:
    if setting == '':
        return None
    if setting != 'auto':
        return config.resolve(setting) if config is not None else Path(setting)
    for candidate in (bag.parent / 'ground_truth', bag / 'ground_truth'):
        if (candidate / 'places.csv').is_file():
            return candidate
    return None


def plan_times(result: ReplayResult, times: tuple[str, ...], zone) -> list[dt.datetime]:
    """The configured local times of day on the recording's first day (schedule time zone)."""
    first = dt.datetime.fromtimestamp(result.start_ns / NS, tz=zone).date()
    out = []
    for text in times:
        parts = [int(p) for p in text.split(':')]
        out.append(dt.datetime(first.year, first.month, first.day, parts[0], parts[1],
                               parts[2] if len(parts) > 2 else 0, tzinfo=zone))
    return out


def evaluate(result: ReplayResult, smap, config: ReplayConfig):
    """Attach ground truth (when present) and compute the accuracy tables; the
    :class:`~semantic_nav.ground_truth.GroundTruth` read (None without one), so that later
    outputs use it without reading it again."""
    from semantic_nav.ground_truth import GroundTruthError, load_ground_truth

    truth_dir = ground_truth_dir(result.bag, config.ground_truth, config)
    if truth_dir is None:
        return None
    try:
        truth = load_ground_truth(truth_dir)
    except GroundTruthError as exc:
        result.notes.append(f'ground truth not used: {exc}')
        return None
    unknown = sorted(set(truth.labels) - set(result.labels.names))
    if unknown:
        result.notes.append(f'ground truth names classes the label set lacks: {unknown}')
    result.frames = attach_truth(result.frames, truth, int(config.truth_tolerance_s * NS))
    if any(f.truth is not None for f in result.frames):
        result.accuracy = accuracy_table(result.frames)
    if truth.floor_plan is not None:
        result.area = map_area_accuracy(smap, truth.floor_plan)
    return truth


def first_pose(mapper) -> Pose2D | None:
    stamps, poses = mapper.scan_trajectory()
    return Pose2D(*poses[0]) if len(stamps) else None
