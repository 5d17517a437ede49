"""Message conversion cost: every node converts each posterior once at its boundary; and how
the nodes of one process are best spun.

Figures: JointState encode and decode of a 220-class posterior [us], the in-process
publish -> callback latency through the real middleware [ms], and a semantic_mapper fed a
drive (odometry + 180-beam scan + posterior per frame, the next frame sent when the mapper
took the last) in one process spun three ways: one SingleThreadedExecutor per node in its own
thread (``semantic_nav_stack``'s NodeThreads), one rclpy MultiThreadedExecutor for all nodes
(the baseline), and one SingleThreadedExecutor for all [frames/s].
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).parent))
from benchlib import Bench, time_call


def _drive_frames(n: int):
    """(odometry, scan, posterior) messages of ``n`` frames along the synthetic corridor loop."""
    from semantic_nav.geometry import Pose2D
    from semantic_nav.mapping import synthetic as syn
    from semantic_nav.ros.mapping_conversions import odometry_to_msg, scan_to_msg
    from semantic_perception.common.labels import load_label_set
    from semantic_perception.ros.conversions import posterior_to_msg

    names = load_label_set(domain='office').names
    world = syn.corridor_loop_world()
    rng = np.random.default_rng(0)
    frames = []
    for i, p in enumerate(syn.loop_path(laps=1.0, step=0.1)[:n]):
        t = (i + 1) * 100_000_000
        pose = Pose2D(*p)
        scan = syn.simulate_scan(world, pose, t, beams=180, range_max=15.0, rng=rng)
        frames.append((odometry_to_msg(t, pose), scan_to_msg(scan), posterior_to_msg(
            syn.region_posterior(world, pose, names, t))))
    return frames


def _fed_mapper_rate(how: str, frames, domain_id: int) -> float:
    """Frames/s a semantic_mapper (plus planner) takes when spun ``how``."""
    import threading

    import rclpy
    from nav_msgs.msg import Odometry
    from rclpy.context import Context
    from rclpy.executors import MultiThreadedExecutor, SingleThreadedExecutor
    from rclpy.node import Node
    from sensor_msgs.msg import JointState, LaserScan

    from semantic_nav.ros.stack import NodeThreads, build_stack

    context = Context()
    rclpy.init(context=context, domain_id=domain_id)
    nodes = build_stack(context, perception='none', domain='office')
    mapper = nodes[0]
    robot = Node('bench_robot', context=context)
    pubs = [robot.create_publisher(t, topic, 50) for t, topic in (
        (Odometry, 'odom'), (LaserScan, 'scan'), (JointState, 'place_posterior'))]
    if how == 'per-node':
        spinning = NodeThreads([*nodes, robot], context).start()
        stop = spinning.shutdown
    else:
        executor = MultiThreadedExecutor(num_threads=3, context=context) \
            if how == 'multi' else SingleThreadedExecutor(context=context)
        for node in [*nodes, robot]:
            executor.add_node(node)
        thread = threading.Thread(target=executor.spin, daemon=True)
        thread.start()

        def stop():
            executor.shutdown(timeout_sec=5.0)
            thread.join(5.0)
    try:
        deadline = time.monotonic() + 10
        while any(p.get_subscription_count() == 0 for p in pubs) and \
                time.monotonic() < deadline:
            time.sleep(0.01)
        start = time.perf_counter()
        for i, messages in enumerate(frames):
            for pub, msg in zip(pubs, messages):
                pub.publish(msg)
            deadline = time.monotonic() + 2.0
            while not (mapper.health.counts['scan'] > i and mapper.health.counts['posterior']
                       > i) and time.monotonic() < deadline:
                time.sleep(0.001)
        return len(frames) / (time.perf_counter() - start)
    finally:
        stop()
        for node in [*nodes, robot]:
            node.destroy_node()
        context.try_shutdown()


def bench_executors(bench: Bench) -> None:
    frames = _drive_frames(40 if bench.quick else 120)
    rates = {how: _fed_mapper_rate(how, frames, 78 + i)
             for i, how in enumerate(('per-node', 'multi', 'single'))}
    note = f'{len(frames)} frames, mapper + planner, synthetic corridor loop'
    bench.add('mapper fed in one process, executor per node (semantic_nav_stack)',
              rates['per-node'], 'frames/s', note=note)
    bench.add('  baseline: one MultiThreadedExecutor (3 threads)', rates['multi'],
              'frames/s', note=f'executor per node is {rates["per-node"] / rates["multi"]:.1f}x')
    bench.add('  one SingleThreadedExecutor for all nodes', rates['single'], 'frames/s',
              note='no isolation: a busy node holds up the others')


def main() -> int:
    bench = Bench('messages', __doc__)
    import rclpy
    from rclpy.context import Context
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.node import Node
    from sensor_msgs.msg import JointState

    from semantic_perception.common.posterior import PlacePosterior
    from semantic_perception.ros.conversions import posterior_from_msg, posterior_to_msg

    rng = np.random.default_rng(0)
    k = 220
    p = rng.dirichlet(np.ones(k))
    post = PlacePosterior(123, 'camera', tuple(f'class_{i}' for i in range(k)), p, p)
    msg = posterior_to_msg(post)
    n = 200 if bench.quick else 2000
    bench.add('encode 220-class posterior', time_call(lambda: posterior_to_msg(post),
                                                      number=n) * 1e6, 'us')
    bench.add('decode 220-class posterior', time_call(lambda: posterior_from_msg(msg),
                                                      number=n) * 1e6, 'us')

    context = Context()
    rclpy.init(context=context, domain_id=77)
    try:
        a = Node('bench_pub', context=context)
        b = Node('bench_sub', context=context)
        arrivals: list[float] = []
        b.create_subscription(JointState, 'bench_posterior',
                              lambda _m: arrivals.append(time.perf_counter()), 10)
        pub = a.create_publisher(JointState, 'bench_posterior', 10)
        ex = SingleThreadedExecutor(context=context)
        ex.add_node(a)
        ex.add_node(b)
        deadline = time.monotonic() + 10
        while pub.get_subscription_count() == 0 and time.monotonic() < deadline:
            ex.spin_once(timeout_sec=0.05)
        latencies = []
        for _ in range(50 if bench.quick else 300):
            before = len(arrivals)
            sent = time.perf_counter()
            pub.publish(posterior_to_msg(post))
            while len(arrivals) == before:
                ex.spin_once(timeout_sec=0.1)
            latencies.append(arrivals[-1] - sent)
        bench.add('publish -> callback (same process)', float(np.median(latencies)) * 1e3, 'ms',
                  note='median; includes encode')
        ex.shutdown()
    finally:
        context.try_shutdown()
    bench_executors(bench)
    return bench.report()


if __name__ == '__main__':
    sys.exit(main())
