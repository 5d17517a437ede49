"""Soak: the nodes fed a long mixed stream of valid and malformed messages through their
callbacks (what the executor would call), RSS sampled.

A valid drive (the synthetic corridor loop: odometry on /tf, scans, place likelihoods) is
interleaved with garbage of every subscribed kind — NaN/inf/huge numbers, wrong lengths,
unknown labels and frames, stamps anywhere, time going back, adversarial goal strings — into
``semantic_mapper``, ``place_filter`` and ``semantic_planner`` for ``--seconds`` (default 120;
``--quick`` 20). Figures: messages survived, callbacks that raised (crashes; the target is
0), RSS at the start and its growth over the run [MB], and whether the mapper still maps
(keyframes at the end). The planner gets goals without a map here (its map comes from the
mapper's topics, which are not spun): the goal parser and rejection paths are soaked.
"""

from __future__ import annotations

import math
import resource
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).parent))
from benchlib import Bench

OFFICE = ('office', 'corridor', 'kitchen', 'conference_room', 'lobby')


def _rss_mb() -> float:
    with open('/proc/self/statm') as f:
        return int(f.read().split()[1]) * resource.getpagesize() / 1e6


def _stamp(ns: int):
    from builtin_interfaces.msg import Time
    ns = int(ns) % 2**63
    return Time(sec=min(ns // 10**9, 2**31 - 1), nanosec=ns % 10**9)


def _garbage_number(rng) -> float:
    return float(rng.choice([math.nan, math.inf, -math.inf, 1e308, -1e300, 0.0, 1e-320,
                             rng.normal(0, 1e6), rng.normal(0, 1)]))


class _Garbage:
    """Malformed messages of every kind the nodes subscribe to."""

    def __init__(self, rng: np.random.Generator):
        self.rng = rng

    def posterior(self):
        from semantic_perception.ros.conversions import PLACE_POSTERIOR_MSG
        r = self.rng
        names = [str(n) for n in r.choice([*OFFICE, 'sauna', ''], size=r.integers(0, 8))]
        msg = PLACE_POSTERIOR_MSG(labels=names)
        msg.header.stamp = _stamp(r.integers(0, 2**62))
        n = int(r.choice([len(names), r.integers(0, 9)]))
        msg.posterior = [_garbage_number(r) if r.random() < 0.5 else float(r.random())
                         for _ in range(n)]
        return msg

    def scan(self):
        from sensor_msgs.msg import LaserScan
        r = self.rng
        msg = LaserScan()
        msg.header.stamp = _stamp(r.integers(0, 2**62))
        msg.header.frame_id = str(r.choice(['laser', '', 'x']))
        msg.angle_min, msg.angle_max = _garbage_number(r), _garbage_number(r)
        msg.angle_increment = _garbage_number(r)
        msg.range_min, msg.range_max = _garbage_number(r), _garbage_number(r)
        msg.ranges = [_garbage_number(r) for _ in range(int(r.integers(0, 400)))]
        return msg

    def odometry(self):
        from nav_msgs.msg import Odometry
        r = self.rng
        msg = Odometry()
        msg.header.stamp = _stamp(r.integers(0, 2**62))
        msg.header.frame_id = 'odom'
        p = msg.pose.pose
        p.position.x, p.position.y = _garbage_number(r), _garbage_number(r)
        p.orientation.z, p.orientation.w = _garbage_number(r), _garbage_number(r)
        return msg

    def tf(self):
        from tf2_msgs.msg import TFMessage

        from semantic_nav.geometry import Pose2D
        from semantic_nav.ros.tf_io import pose2d_transform_msg
        r = self.rng
        frames = ['map', 'odom', 'base_link', 'laser', 'x', '']
        out = []
        for _ in range(int(r.integers(1, 4))):
            t = pose2d_transform_msg('odom', 'base_link', 0, Pose2D())
            t.header.frame_id, t.child_frame_id = str(r.choice(frames)), str(r.choice(frames))
            t.header.stamp = _stamp(r.integers(0, 2**62))
            t.transform.translation.x = _garbage_number(r)
            t.transform.rotation.w = _garbage_number(r)
            out.append(t)
        return TFMessage(transforms=out)

    def goal(self):
        from std_msgs.msg import String
        r = self.rng
        n = int(r.integers(0, 3000))
        return String(data=str(r.choice(['kitchen', 'sauna', '1,2', 'nan,1', '1e999,0',
                                         '1' * n + ',' + '1' * n + 'x', '-' * n])))


def soak(seconds: float, seed: int = 0) -> dict:
    import rclpy
    from rclpy.context import Context
    from rclpy.parameter import Parameter
    from std_msgs.msg import String
    from tf2_msgs.msg import TFMessage

    from semantic_nav.geometry import Pose2D
    from semantic_nav.mapping import synthetic as syn
    from semantic_nav.ros.mapping_conversions import scan_to_msg
    from semantic_nav.ros.planner_node import SemanticPlannerNode
    from semantic_nav.ros.semantic_mapper import SemanticMapperNode
    from semantic_nav.ros.tf_io import pose2d_transform_msg
    from semantic_perception.ros.conversions import PLACE_POSTERIOR_MSG
    from semantic_perception.ros.place_filter import PlaceFilterNode

    rng = np.random.default_rng(seed)
    garbage = _Garbage(rng)
    context = Context()
    rclpy.init(context=context, domain_id=99)
    office = [Parameter('domain', value='office')]
    mapper = SemanticMapperNode(context=context, parameter_overrides=[
        *office, Parameter('laser_mount_source', value='config'),
        Parameter('publish_tf', value=False)])
    place_filter = PlaceFilterNode(context=context, parameter_overrides=office)
    planner = SemanticPlannerNode(context=context, parameter_overrides=[
        *office, Parameter('force_profile', value='night')])
    nodes = (mapper, place_filter, planner)
    world = syn.corridor_loop_world()
    # a live robot: each frame is stamped with the wall clock (the nodes' clock here), and the
    # path moves 2 mm a frame so the speed stays plausible at the rate this loop runs
    path = syn.loop_path(laps=1.0, step=0.002)
    crashes: list[str] = []
    survived = 0

    def call(fn, msg) -> None:
        nonlocal survived
        try:
            fn(msg)
            survived += 1
        except Exception as exc:  # the figure: every callback that raised
            crashes.append(f'{getattr(fn, "__qualname__", fn)}: {type(exc).__name__}: '
                           f'{exc}'[:200])

    rss_start = _rss_mb()
    rss_peak = rss_start
    start = time.monotonic()
    # garbage stamps fall before the drive's (old data) or far after the clock (refused)
    t_ns, lap, i = time.time_ns(), 0, 0
    try:
        while time.monotonic() - start < seconds:
            pose = Pose2D(*path[i % len(path)])
            t_ns = max(t_ns + 1_000_000, time.time_ns())
            call(lambda m: mapper.tf_listener._on_message(m, False), TFMessage(transforms=[
                pose2d_transform_msg('odom', 'base_link', t_ns, pose)]))
            call(mapper._on_scan, scan_to_msg(syn.simulate_scan(world, pose, t_ns, beams=90,
                                                                range_max=15.0)))
            likelihood = PLACE_POSTERIOR_MSG(labels=list(OFFICE),
                                             posterior=[0.1, 0.6, 0.1, 0.1, 0.1])
            likelihood.header.stamp = _stamp(t_ns)
            call(place_filter._on_likelihood, likelihood)
            for _ in range(int(rng.integers(1, 6))):       # garbage between valid frames
                kind = rng.integers(0, 6)
                if kind == 0:
                    call(mapper._on_scan, garbage.scan())
                elif kind == 1:
                    call(mapper._on_odom, garbage.odometry())
                elif kind == 2:
                    call(mapper._on_posterior, garbage.posterior())
                elif kind == 3:
                    call(lambda m: mapper.tf_listener._on_message(m, False), garbage.tf())
                elif kind == 4:
                    call(place_filter._on_likelihood, garbage.posterior())
                else:
                    call(planner._on_semantic_goal, garbage.goal())
            i += 1
            if i % len(path) == 0:
                lap += 1
            if i % 50 == 0:
                rss_peak = max(rss_peak, _rss_mb())
        mapper.publish_map(force=True)
        keyframes = mapper.mapper.num_keyframes
        call(planner._on_semantic_goal, String(data='1,1'))
        del lap
    finally:
        for node in nodes:
            node.destroy_node()
        context.try_shutdown()
    return {'seconds': time.monotonic() - start, 'survived': survived, 'crashes': crashes,
            'rss_start_mb': rss_start, 'rss_growth_mb': max(rss_peak, _rss_mb()) - rss_start,
            'keyframes': keyframes, 'frames': i}


def main() -> int:
    bench = Bench('soak', __doc__)
    seconds = 20.0 if bench.quick else 120.0
    figures = soak(seconds)
    bench.add('messages survived', figures['survived'], 'messages',
              note=f'{figures["frames"]} valid frames with garbage between them, '
              f'{figures["seconds"]:.0f} s')
    bench.add('callbacks that raised (crashes)', len(figures['crashes']), 'count',
              target='<= 0', note='; '.join(figures['crashes'][:3]))
    bench.add('RSS at the start', figures['rss_start_mb'], 'MB')
    bench.add('RSS growth over the run', figures['rss_growth_mb'], 'MB',
              note=f'the mapper holds {figures["keyframes"]} keyframes at the end (it '
              'still maps)')
    return bench.report()


if __name__ == '__main__':
    sys.exit(main())
