"""Planner configuration (``config/costs.yaml``): cost profiles, inflation and the schedule.

Read once through :class:`~semantic_perception.common.config.ConfigNode` into the frozen
dataclasses below; every problem is a ``ConfigError`` naming the file and the key path. The
label names of the profiles are checked against the label set of the configured domain in
``config/places.yaml``, so a typo (``ofice``) fails at start-up instead of silently costing
nothing. The file format is documented in the shipped ``config/costs.yaml`` and in
docs/planner.md.
"""

from __future__ import annotations

import math
import os
from collections.abc import Mapping
from dataclasses import dataclass, field
from datetime import datetime
from pathlib import Path
from types import MappingProxyType

import numpy as np

from semantic_nav.planning.schedule import (
    Schedule,
    ScheduleRule,
    load_time_zone,
    parse_days,
    parse_time_of_day,
)
from semantic_perception.common.config import (
    ConfigError,
    ConfigNode,
    find_config,
    load_config_file,
)
from semantic_perception.common.labels import LabelSet, load_label_set

LETHAL = math.inf
"""Cost factor of a cell the planner must not enter."""
_LETHAL_WORD = 'lethal'
_TOP_KEYS = ('version', 'domain', 'robot_radius', 'inflation', 'costmap', 'goals', 'profiles',
             'schedule')
_PROFILE_KEYS = ('description', 'labels', 'other_labels', 'unlabelled', 'unknown', 'by_room')
ROOM_TARGETS = ('centre', 'door')
"""Where a room goal ends: the room's deepest cell, or inside it next to its nearest door."""


@dataclass(frozen=True)
class CostProfile:
    """Traversal cost factors of one profile (≥ 1; ``LETHAL`` = do not enter).

    A step of length l [m] between two cells costs l × the mean of their factors, so a factor
    of 3 makes a metre through that place count like three metres of corridor.
    """

    name: str
    labels: Mapping[str, float]
    """Place class name → factor."""
    other_labels: float = 1.0
    """Factor of map classes the profile does not list."""
    unlabelled: float = 1.0
    """Factor of free cells that no class is confident about."""
    unknown: float = LETHAL
    """Factor of cells never observed (occupancy unknown)."""
    description: str = ''
    by_room: bool = False
    """Cost free cells by the label of the room they lie in (a whole office costs the office
    factor) where the map has a room layer and the room is labelled; elsewhere by the cell's
    own label."""

    def __post_init__(self):
        object.__setattr__(self, 'labels', MappingProxyType(dict(self.labels)))
        for what, value in (('other_labels', self.other_labels),
                            ('unlabelled', self.unlabelled), ('unknown', self.unknown),
                            *self.labels.items()):
            if not (value >= 1.0):  # also refuses NaN
                raise ValueError(f'profile {self.name!r}: factor of {what} must be >= 1 or '
                                 f'lethal, got {value}')

    def factor(self, label: str) -> float:
        """Factor of cells labelled ``label``."""
        return self.labels.get(label, self.other_labels)

    def class_factors(self, names: tuple[str, ...]) -> np.ndarray:
        """(K,) factors of a map's classes, in the map's class order."""
        return np.array([self.factor(n) for n in names], dtype=np.float64)


@dataclass(frozen=True)
class Inflation:
    """Obstacle inflation, as Nav2's inflation layer does it, in cost-factor terms.

    Cells within ``robot_radius`` [m] of an occupied cell (centre to centre) are lethal: the
    robot's centre may not go there. Between ``robot_radius`` and ``radius`` a penalty
    ``max_penalty · exp(−cost_scaling_factor · (d − robot_radius))`` is added to the cell's
    factor, so paths keep clear of walls where there is room.
    """

    robot_radius: float = 0.25
    radius: float = 0.75
    cost_scaling_factor: float = 5.0
    """Fall-off rate [1/m] of the penalty band."""
    max_penalty: float = 3.0
    """Factor added just outside the robot radius (0 disables the band)."""

    def __post_init__(self):
        if not (self.robot_radius >= 0 and self.radius >= self.robot_radius
                and self.cost_scaling_factor >= 0 and self.max_penalty >= 0):
            raise ValueError(f'bad inflation {self}')

    def penalty(self, distance: np.ndarray) -> np.ndarray:
        """Added factor at ``distance`` [m] from the nearest obstacle; inf inside the robot
        radius, 0 beyond ``radius``."""
        d = np.asarray(distance, dtype=np.float64)
        out = np.zeros(d.shape)
        band = (d > self.robot_radius) & (d <= self.radius)
        out[band] = self.max_penalty * np.exp(-self.cost_scaling_factor
                                              * (d[band] - self.robot_radius))
        out[d <= self.robot_radius] = np.inf
        return out


@dataclass(frozen=True)
class CostConfig:
    """Everything ``costs.yaml`` configures."""

    domain: str
    profiles: Mapping[str, CostProfile]
    schedule: Schedule
    inflation: Inflation = field(default_factory=Inflation)
    mask_max_factor: float = 20.0
    """Cost factor shown as 99 in the keepout mask (``semantic_keepout/mask``; higher ones
    saturate)."""
    goal_min_area: float = 2.0
    """A label goal ("nearest kitchen") goes to connected areas of the label at least this
    large [m²]: a few misclassified cells (a door seen from the corridor) are not a kitchen."""
    room_target: str = 'centre'
    """Where a goal by room, or by label on a map with rooms, ends (:data:`ROOM_TARGETS`)."""
    source: str = ''

    def __post_init__(self):
        object.__setattr__(self, 'profiles', MappingProxyType(dict(self.profiles)))
        names = set(self.profiles)
        for rule in self.schedule.rules:
            if rule.profile not in names:
                raise ValueError(f'schedule rule names unknown profile {rule.profile!r}')
        if self.schedule.default not in names:
            raise ValueError(f'schedule default {self.schedule.default!r} is not a profile')
        if self.room_target not in ROOM_TARGETS:
            raise ValueError(f'room_target must be one of {ROOM_TARGETS}, got '
                             f'{self.room_target!r}')
        if not self.mask_max_factor > 1.0:
            raise ValueError(f'mask_max_factor must be > 1, got {self.mask_max_factor}')

    def profile(self, name: str) -> CostProfile:
        """The profile ``name``; KeyError listing the defined ones."""
        try:
            return self.profiles[name]
        except KeyError:
            raise KeyError(f'no cost profile {name!r} (defined: '
                           f'{", ".join(self.profiles)})') from None

    def profile_at(self, when: int | datetime) -> CostProfile:
        """The profile the schedule selects at ``when`` (ns since the epoch or datetime)."""
        return self.profiles[self.schedule.profile_at(when)]


# -- parsing ---------------------------------------------------------------------------------

def _factor(node: ConfigNode, key: str, default: float | None = None) -> float:
    """A factor >= 1 or the word ``lethal``; required when ``default`` is None."""
    value = node.value.get(key) if node.has(key) else None
    if value == _LETHAL_WORD:
        return LETHAL
    if isinstance(value, str):
        raise node.error(f'expected a number >= 1 or "{_LETHAL_WORD}", got {value!r}', key)
    if default is None:
        return node.get_float(key, min=1.0)
    return node.get_float(key, default, min=1.0)


def _parse_profile(name: str, node: ConfigNode, labels: LabelSet | None) -> CostProfile:
    node.require_mapping()
    node.reject_unknown(_PROFILE_KEYS)
    factors: dict[str, float] = {}
    label_node = node.mapping('labels', required=False)
    if label_node is not None:
        for label, _ in label_node.items():
            if labels is not None and label not in labels.names:
                raise label_node.error(f'{label!r} is not a class of domain {labels.domain!r} '
                                       f'({", ".join(labels.names)})', label)
            factors[label] = _factor(label_node, label)
    return CostProfile(name=name, labels=factors,
                       other_labels=_factor(node, 'other_labels', 1.0),
                       unlabelled=_factor(node, 'unlabelled', 1.0),
                       unknown=_factor(node, 'unknown', LETHAL),
                       description=node.get_str('description', ''),
                       by_room=node.get_bool('by_room', False))


def _time(node: ConfigNode, key: str) -> int:
    value = node.value.get(key) if isinstance(node.value, dict) else None
    if isinstance(value, int) and not isinstance(value, bool):
        # YAML 1.1 reads an unquoted 19:00 as the base-60 number 1140.
        raise node.error(f'got the number {value}; write times in quotes, e.g. '
                         f"{key}: '19:00' (YAML reads unquoted 19:00 as {19 * 60})", key)
    text = node.get_str(key)
    try:
        return parse_time_of_day(text)
    except ValueError as exc:
        raise node.error(str(exc), key) from None


def _parse_rule(node: ConfigNode, profiles: Mapping[str, CostProfile]) -> ScheduleRule:
    node.require_mapping()
    node.reject_unknown(('days', 'start', 'end', 'profile'))
    profile = node.get_str('profile')
    if profile not in profiles:
        raise node.error(f'{profile!r} is not a profile (defined: {", ".join(profiles)})',
                         'profile')
    try:
        days = parse_days(node.value.get('days', 'daily'))
    except ValueError as exc:
        raise node.error(str(exc), 'days') from None
    start, end = _time(node, 'start'), _time(node, 'end')
    if start == 24 * 3600:
        raise node.error('a window cannot start at 24:00 (use 00:00)', 'start')
    if start == end:
        raise node.error('empty window (start == end); use 00:00 to 24:00 for a whole day',
                         'end')
    return ScheduleRule(profile=profile, days=days, start=start, end=end)


def parse_cost_config(root: ConfigNode, labels: LabelSet | None = None) -> CostConfig:
    """Build a :class:`CostConfig` from a parsed ``costs.yaml``.

    ``labels``: the label set to check profile labels against (default: the domain the file
    names, from the shipped ``places.yaml``).
    """
    root.require_mapping()
    root.reject_unknown(_TOP_KEYS)
    version = root.get_int('version', 1)
    if version != 1:
        raise root.error(f'unsupported version {version} (this release reads version 1)',
                         'version')
    if labels is None:
        domain = root.get_str('domain', None)
        try:
            labels = load_label_set(domain=domain)
        except ConfigError as exc:
            raise root.error(f'cannot load the label set of domain {domain!r}: {exc}',
                             'domain') from None
    elif root.has('domain') and root.get_str('domain') != labels.domain:
        raise root.error(f'profiles are for domain {root.get_str("domain")!r} but the '
                         f'label set is {labels.domain!r}', 'domain')

    robot_radius = root.get_float('robot_radius', 0.25, min=0.0, max=10.0)
    inflation_node = root.mapping('inflation', required=False) or ConfigNode({}, root.source,
                                                                             'inflation')
    inflation_node.reject_unknown(('radius', 'cost_scaling_factor', 'max_penalty'))
    radius = inflation_node.get_float('radius', max(robot_radius, 0.75), min=0.0, max=20.0)
    if radius < robot_radius:
        raise inflation_node.error(f'{radius:g} m is smaller than robot_radius '
                                   f'{robot_radius:g} m', 'radius')
    inflation = Inflation(robot_radius, radius,
                          inflation_node.get_float('cost_scaling_factor', 5.0, min=0.0),
                          inflation_node.get_float('max_penalty', 3.0, min=0.0, max=1e6))
    costmap_node = root.mapping('costmap', required=False) or ConfigNode({}, root.source,
                                                                         'costmap')
    costmap_node.reject_unknown(('max_factor',))
    mask_max = costmap_node.get_float('max_factor', 20.0, min=1.0, min_inclusive=False)
    goals_node = root.mapping('goals', required=False) or ConfigNode({}, root.source, 'goals')
    goals_node.reject_unknown(('min_area', 'room_target'))
    goal_min_area = goals_node.get_float('min_area', 2.0, min=0.0, max=1e6)
    room_target = goals_node.get_str('room_target', 'centre', choices=ROOM_TARGETS)

    profile_nodes = root.mapping('profiles')
    profiles = {name: _parse_profile(name, node, labels)
                for name, node in profile_nodes.items()}
    if not profiles:
        raise profile_nodes.error('define at least one profile')

    sched = root.mapping('schedule')
    sched.reject_unknown(('time_zone', 'default', 'rules'))
    zone = sched.get_str('time_zone')
    try:
        load_time_zone(zone)
    except ValueError as exc:
        raise sched.error(str(exc), 'time_zone') from None
    default = sched.get_str('default')
    if default not in profiles:
        raise sched.error(f'{default!r} is not a profile (defined: {", ".join(profiles)})',
                          'default')
    rules_node = sched.child('rules', required=False)
    rules = tuple(_parse_rule(n, profiles) for n in rules_node.elements()) \
        if rules_node is not None and rules_node.value is not None else ()
    return CostConfig(domain=labels.domain, profiles=profiles,
                      schedule=Schedule(zone, default, rules), inflation=inflation,
                      mask_max_factor=mask_max, goal_min_area=goal_min_area,
                      room_target=room_target, source=root.source)


def load_cost_config(path: str | os.PathLike | None = None,
                     labels: LabelSet | None = None) -> CostConfig:
    """Load ``costs.yaml`` (default: the shipped one, found like every config file)."""
    path = Path(path) if path is not None else find_config('costs.yaml')
    return parse_cost_config(load_config_file(path), labels)
