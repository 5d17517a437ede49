"""Navigation goals: a position, or a name (a place label or a region), and their text form."""

from __future__ import annotations

import math
import re
from dataclasses import dataclass

_NUMBER = r'[-+]?(?:\d+\.?\d*|\.\d+)(?:[eE][-+]?\d+)?'
_POINT = re.compile(rf'\s*({_NUMBER})\s*,\s*({_NUMBER})\s*(?:,\s*({_NUMBER})\s*)?')


@dataclass(frozen=True)
class PointGoal:
    """A position (x, y) [m] in the map frame; ``theta`` [rad] the heading wanted there."""

    x: float
    y: float
    theta: float | None = None


@dataclass(frozen=True)
class NamedGoal:
    """A place label ("the nearest kitchen") or a region name (``office_2``)."""

    name: str


Goal = PointGoal | NamedGoal


def parse_point(text: str, what: str = 'point') -> PointGoal:
    """``'x,y'`` or ``'x,y,theta'`` [m, m, rad] → PointGoal; ValueError otherwise."""
    match = _POINT.fullmatch(text)
    if not match:
        raise ValueError(f'{what} {text!r} is not "x,y" or "x,y,theta" [m, m, rad]')
    x, y = float(match[1]), float(match[2])
    theta = float(match[3]) if match[3] is not None else None
    if not all(math.isfinite(v) for v in (x, y, theta if theta is not None else 0.0)):
        raise ValueError(f'{what} {text!r} is not finite')
    return PointGoal(x, y, theta)


def parse_goal(text: str) -> Goal:
    """A position ``x,y[,theta]``, else a label or region name."""
    text = text.strip()
    if _POINT.fullmatch(text):
        return parse_point(text, 'goal')
    if not re.fullmatch(r'[A-Za-z][A-Za-z0-9_]*', text):
        raise ValueError(f'goal {text!r} is neither "x,y" nor a place label or region name')
    return NamedGoal(text)


