"""The demo robot's route, its true trajectory and its drifting wheel odometry.

The route visits every room of the :mod:`floor_plan` through its door, drives the ring
corridor (so the pose graph has a loop to close), and repeats laps until the requested
duration. The robot turns on the spot towards the next waypoint, then drives straight: a
differential-drive robot under a simple waypoint controller.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from semantic_nav.demo_world.floor_plan import FloorPlan, Room
from semantic_nav.geometry import wrap_angle


@dataclass(frozen=True)
class DriveConfig:
    """Motion and odometry-error parameters."""

    speed: float = 0.5
    """Cruise speed [m/s]."""
    turn_rate: float = 0.8
    """Turn-on-the-spot rate [rad/s]."""
    rate_hz: float = 50.0
    """Simulation rate [Hz]."""
    clearance: float = 0.3
    """Required distance from the route to any obstacle [m] (robot radius)."""
    odom_scale_error: float = 0.01
    """Systematic distance scale error (wheel radius) [fraction]."""
    odom_heading_bias: float = 0.001
    """Systematic heading drift per metre driven [rad/m]."""
    odom_noise_distance: float = 0.01
    """Random distance error [m/√m]."""
    odom_noise_heading: float = 0.003
    """Random heading error [rad/√m and rad/√rad]."""


@dataclass(frozen=True, eq=False)
class Trajectory:
    """Sampled motion: ``times`` (N,) [s from start], ``true`` and ``odom`` (N, 3) x, y, θ.

    ``true`` is in the floor plan's ``world`` frame; ``odom`` in the ``odom`` frame, which
    coincides with the robot's start pose (odometry starts at zero).
    """

    times: np.ndarray
    true: np.ndarray
    odom: np.ndarray
    linear: np.ndarray
    """(N,) true forward speed [m/s]."""
    angular: np.ndarray
    """(N,) true turn rate [rad/s]."""

    @property
    def duration(self) -> float:
        return float(self.times[-1]) if len(self.times) else 0.0

    def length(self) -> float:
        """Distance driven [m]."""
        return float(np.sum(np.hypot(*np.diff(self.true[:, :2], axis=0).T)))


def _visit(room: Room, into: float, corridor_side: float) -> list[tuple[float, float]]:
    """Waypoints from the corridor in front of a door, into the room and back."""
    dx, dy = room.door
    horizontal_wall = abs(dy - room.y0) < 1e-6 or abs(dy - room.y1) < 1e-6
    if not horizontal_wall:
        return [room.centre]
    inward = 1.0 if abs(dy - room.y0) < 1e-6 else -1.0
    outside = (dx, dy - inward * corridor_side)
    return [outside, (dx, dy + inward * into), outside]


def route(plan: FloorPlan) -> list[tuple[float, float]]:
    """One lap of waypoints [m, world frame]. It starts and ends in the north corridor in front
    of the through-office ``office C2`` (so a plan from the start pose can cut through the
    offices or go round them), visits the north rooms going west, the lobby, the south rooms
    going east, and the remaining north rooms coming back."""
    ring = plan.room('corridor')
    lane_s, lane_n = ring.y0 + 1.0, ring.y1 - 1.0          # centre lines of south/north legs
    lane_w, lane_e = ring.x0 + 1.0, ring.x1 - 1.0          # centre lines of west/east legs
    start_x = plan.room('office C2').door[0]
    rooms = [r for r in plan.rooms if r.label != 'corridor' and r.name != 'lobby']
    north = sorted((r for r in rooms if r.door[1] > (ring.y0 + ring.y1) / 2),
                   key=lambda r: -r.door[0])
    south = sorted((r for r in rooms if r.door[1] < (ring.y0 + ring.y1) / 2),
                   key=lambda r: r.door[0])

    def visit(room: Room, lane: float) -> list[tuple[float, float]]:
        x, y = room.door
        inward = 1.6 if room.centre[1] > y else -1.6      # the room lies beyond its door
        return [(x, lane), (x, y + inward), (x, lane)]

    pts: list[tuple[float, float]] = [(start_x, lane_n)]
    for room in (r for r in north if r.door[0] <= start_x):
        pts += visit(room, lane_n)
    pts += [(lane_w, lane_n), (lane_w, 11.0), (4.0, 11.0), (4.0, 18.5), (2.8, 19.2),
            (3.2, 8.0), (4.3, 6.0), (4.0, 3.5), (2.6, 4.0), (2.2, 8.0), (3.0, 11.0),
            (lane_w, 11.0), (lane_w, lane_s)]
    for room in south:
        pts += visit(room, lane_s)
    pts += [(lane_e, lane_s), (lane_e, lane_n)]
    for room in (r for r in north if r.door[0] > start_x):
        pts += visit(room, lane_n)
    pts.append((start_x, lane_n))
    return pts


def check_clearance(plan: FloorPlan, waypoints: list[tuple[float, float]],
                    clearance: float) -> None:
    """Raise ValueError if a route segment passes closer than ``clearance`` to an obstacle."""
    from scipy.ndimage import distance_transform_edt

    dist = distance_transform_edt(~plan.occupied) * plan.geometry.resolution
    for (x0, y0), (x1, y1) in zip(waypoints[:-1], waypoints[1:]):
        n = max(2, int(math.hypot(x1 - x0, y1 - y0) / (plan.geometry.resolution / 2)))
        xs, ys = np.linspace(x0, x1, n), np.linspace(y0, y1, n)
        rows, cols = plan.geometry.world_to_cell(xs, ys)
        inside = plan.geometry.contains(rows, cols)
        if not np.all(inside) or np.min(dist[rows, cols]) < clearance:
            raise ValueError(f'demo route segment ({x0:.2f}, {y0:.2f}) -> ({x1:.2f}, {y1:.2f}) '
                             f'passes within {np.min(dist[rows[inside], cols[inside]]):.2f} m '
                             'of an obstacle')


def simulate(plan: FloorPlan, duration: float, rng: np.random.Generator,
             config: DriveConfig = DriveConfig()) -> Trajectory:
    """Drive laps of :func:`route` for ``duration`` [s]; return true and odometry poses."""
    lap = route(plan)
    check_clearance(plan, lap, config.clearance)
    dt = 1.0 / config.rate_hz
    x, y = lap[0]
    theta = 0.0
    ox = oy = oth = 0.0
    times, true, odom, lin, ang = [], [], [], [], []
    t = 0.0
    targets = iter(())

    def record(v: float, w: float) -> None:
        times.append(t)
        true.append((x, y, theta))
        odom.append((ox, oy, oth))
        lin.append(v)
        ang.append(w)

    record(0.0, 0.0)
    while t < duration:
        try:
            tx, ty = next(targets)
        except StopIteration:
            targets = iter(lap[1:])
            continue
        goal_heading = math.atan2(ty - y, tx - x)
        distance = math.hypot(tx - x, ty - y)
        if distance < 1e-6:
            continue
        # turn on the spot, then drive straight; equal steps that end exactly on target
        turn = wrap_angle(goal_heading - theta)
        n_turn = math.ceil(abs(turn) / (config.turn_rate * dt))
        n_drive = math.ceil(distance / (config.speed * dt))
        phases = ((0.0, turn / n_turn if n_turn else 0.0, n_turn),
                  (distance / n_drive, 0.0, n_drive))
        for ds, dth, steps in phases:
            for _ in range(steps):
                # true motion (midpoint heading)
                x += ds * math.cos(theta + dth / 2)
                y += ds * math.sin(theta + dth / 2)
                theta = wrap_angle(theta + dth)
                # odometry: systematic scale/heading errors plus noise growing with motion
                ds_o = ds * (1.0 + config.odom_scale_error) + rng.normal(
                    0.0, config.odom_noise_distance * math.sqrt(ds))
                dth_o = dth + config.odom_heading_bias * ds + rng.normal(
                    0.0, config.odom_noise_heading * math.sqrt(ds + abs(dth)))
                ox += ds_o * math.cos(oth + dth_o / 2)
                oy += ds_o * math.sin(oth + dth_o / 2)
                oth = wrap_angle(oth + dth_o)
                t += dt
                record(ds / dt, dth / dt)
                if t >= duration:
                    break
            if t >= duration:
                break
    return Trajectory(np.array(times), np.array(true), np.array(odom), np.array(lin),
                      np.array(ang))
