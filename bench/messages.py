"""Message conversion cost: every node converts each posterior once at its boundary; and how
the nodes of one process are best spun.

Figures: PlacePosterior encode and decode of a 220-class posterior [us], the in-process
publish -> callback latency through the real middleware [ms], and a semantic_mapper fed a
drive (odometry + 180-beam scan + posterior per frame, the next frame sent when the mapper
took the last) in one process spun three ways: one SingleThreadedExecutor per node in its own
thread (``semantic_nav_stack``'s NodeThreads), one rclpy MultiThreadedExecutor for all nodes
(the baseline), and one SingleThreadedExecutor for all [frames/s].

tf figures: ``TransformBuffer.lookup_transform`` through a 4-frame chain (bench/tf_lookup.py)
[us]; and a semantic_mapper on a robot that publishes only scan + ``/tf`` (odometry as
odom -> base_link), spun as in ``semantic_nav_stack``, broadcasting map -> odom at its
default rate (20 Hz; and at 50 Hz, without a target) while it maps and, every 100 scans,
re-renders its whole map ten times in a row inside its scan callback (a long re-render, as
after a loop closure on a large map): the broadcast rate, its jitter (standard deviation of
the intervals between broadcasts, sender side, in % of the period), the longest interval
(overall and during re-renders) [ms], and the latency from publishing a scan to the first
map -> odom message on ``/tf`` received after the mapper integrated it [ms]. Each broadcast
scenario runs in a fresh process, as a node just started; the baseline is the same mapper
without its start-up warm-up and with Python's 5 ms switch interval (``warm_up: false``,
``gil_switch_interval: 0.005``: the node before 2026-12-18).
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
    from sensor_msgs.msg import LaserScan

    from semantic_nav.ros.stack import NodeThreads, build_stack
    from semantic_perception.ros.conversions import PLACE_POSTERIOR_MSG

    context = Context()
    rclpy.init(context=context, domain_id=domain_id)
    from semantic_nav.geometry import Pose2D
    from semantic_nav.ros.tf_io import TfBroadcaster, pose2d_transform_msg

    nodes = build_stack(context, perception='none', domain='office')
    mapper = nodes[0]
    robot = Node('bench_robot', context=context)
    # the laser mount, as a robot publishes it (else the mapper waits for it at start-up)
    TfBroadcaster(robot, static=True).send([pose2d_transform_msg('base_link', 'laser', 0,
                                                                 Pose2D())])
    pubs = [robot.create_publisher(t, topic, 50) for t, topic in (
        (Odometry, 'odom'), (LaserScan, 'scan'), (PLACE_POSTERIOR_MSG, 'place_posterior'))]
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


def bench_tf(bench: Bench) -> None:
    from tf_lookup import CHAIN, measure_lookup

    lookup = measure_lookup(repeats=2000 if bench.quick else 20000)
    bench.add('tf lookup, 4-frame chain (median)', lookup['median_us'], 'us', target='<= 20',
              note=f'{CHAIN}, interpolated; p90 {lookup["p90_us"]:.1f} us')
    from semantic_nav.ros.semantic_mapper import PARAMS

    default_period = next(p.default for p in PARAMS if p.name == 'tf_publish_period')
    frames = 200 if bench.quick else 600
    # each scenario in a fresh process, as a node just started: its kernels not yet loaded
    cases = [(default_period, 'shipped', {}),
             (default_period, 'before', {'warm_up': False, 'gil_switch_interval': 0.005}),
             (0.02, 'shipped', {})]
    for i, (period, case, params) in enumerate(cases):
        figures = _broadcast_in_fresh_process(frames, 81 + i, period, params)
        period_ms = figures['period_s'] * 1e3
        rate = f'{1 / period:g} Hz'
        targets = case == 'shipped' and period == default_period
        if case == 'before':
            bench.add(f'  before: no warm-up, Python\'s 5 ms switch interval ({rate})',
                      figures['jitter_pct'], '%',
                      note=f'jitter; longest interval {figures["worst_gap_ms"]:.1f} ms; '
                      'baseline (warm_up: false, gil_switch_interval: 0.005)')
            continue
        bench.add(f'map -> odom broadcast rate ({rate})', figures['rate_hz'], 'Hz',
                  note=f'configured {rate}{" (the default)" if targets else ""}; '
                  f'{figures["rerenders"]} re-renders, the longest '
                  f'{figures["longest_rerender_s"]:.2f} s')
        bench.add('  jitter (std of intervals / period)', figures['jitter_pct'], '%',
                  target='<= 5' if targets else '',
                  note=f'{figures["broadcasts"]} broadcasts, sender side')
        bench.add('  longest interval', figures['worst_gap_ms'], 'ms',
                  note=f'period {period_ms:g} ms; during re-renders: '
                  f'{figures["worst_gap_rerender_ms"]:.1f} ms')
        bench.add('  scan -> map -> odom on /tf (median)', figures['latency_median_ms'], 'ms',
                  target='<= 50' if targets else '',
                  note=f'p90 {figures["latency_p90_ms"]:.1f} ms; {figures["scans"]} scans; '
                  'includes up to one broadcast period')
        if targets:
            bench.add('  start-up warm-up of that mapper (on configure)', figures['warm_up_s'],
                      's', note='a throwaway mapper maps a synthetic drive: kernels loaded '
                      'before the first scan')


_FRESH = """
import json, sys
sys.path.insert(0, {bench!r})
import messages
print(json.dumps(messages._map_to_odom_broadcast(**json.loads(sys.argv[1]))))
"""


def _broadcast_in_fresh_process(frames: int, domain_id: int, period_s: float,
                                mapper_params: dict) -> dict:
    """:func:`_map_to_odom_broadcast` in a new Python process (its figures as a dict)."""
    import json
    import subprocess

    args = json.dumps({'frames': frames, 'domain_id': domain_id, 'period_s': period_s,
                       'mapper_params': mapper_params})
    run = subprocess.run([sys.executable, '-c', _FRESH.format(bench=str(Path(__file__).parent)),
                          args], capture_output=True, text=True, timeout=900)
    if run.returncode != 0:
        raise RuntimeError(f'broadcast scenario failed:\n{run.stderr[-3000:]}')
    return json.loads(run.stdout.strip().splitlines()[-1])


def _map_to_odom_broadcast(frames: int, domain_id: int, period_s: float = 0.05,
                           rerender_every: int = 100, rerender_repeats: int = 10,
                           mapper_params: dict | None = None) -> dict:
    """Run the scan + /tf robot against a mapper (see the module docstring);
    ``mapper_params``: more parameters of the mapper node."""
    import bisect
    import threading

    import rclpy
    from rclpy.context import Context
    from rclpy.node import Node
    from rclpy.parameter import Parameter
    from sensor_msgs.msg import LaserScan
    from tf2_msgs.msg import TFMessage

    from semantic_nav.geometry import Pose2D
    from semantic_nav.mapping import synthetic as syn
    from semantic_nav.ros.mapping_conversions import scan_to_msg
    from semantic_nav.ros.semantic_mapper import SemanticMapperNode
    from semantic_nav.ros.stack import NodeThreads
    from semantic_nav.ros.tf_io import TF_QOS, TfBroadcaster, pose2d_transform_msg

    world = syn.corridor_loop_world()
    path = syn.loop_path(laps=2.0, step=0.1)[:frames]
    rng = np.random.default_rng(0)
    scans = [scan_to_msg(syn.simulate_scan(world, Pose2D(*p), (i + 1) * 100_000_000,
                                           beams=180, range_max=15.0, rng=rng))
             for i, p in enumerate(path)]
    context = Context()
    rclpy.init(context=context, domain_id=domain_id)
    mapper = SemanticMapperNode(context=context, parameter_overrides=[
        Parameter('domain', value='office'), Parameter('tf_publish_period', value=period_s),
        Parameter('laser_mount_source', value='config'),
        *(Parameter(k, value=v) for k, v in (mapper_params or {}).items())])
    robot = Node('bench_robot', context=context)
    listener = Node('bench_tf_listener', context=context)
    tf = TfBroadcaster(robot)
    scan_pub = robot.create_publisher(LaserScan, 'scan', 50)
    arrivals: list[float] = []
    listener.create_subscription(TFMessage, '/tf', lambda m: arrivals.append(
        time.perf_counter()) if any(t.child_frame_id == 'odom' for t in m.transforms)
        else None, TF_QOS)
    warm_up_s = mapper.warmed_up.seconds if mapper.warmed_up is not None else 0.0
    core = mapper.mapper
    processed: list[float] = []
    windows: list[tuple[float, float]] = []
    add_scan = core.add_scan

    def timed_add_scan(scan):
        add_scan(scan)
        if len(processed) % rerender_every == rerender_every - 1:
            start = time.perf_counter()
            for _ in range(rerender_repeats):
                core.rerender_all()
            windows.append((start, time.perf_counter()))
        processed.append(time.perf_counter())
        integrated.set()

    integrated = threading.Event()
    core.add_scan = timed_add_scan
    spinning = NodeThreads([mapper, robot, listener], context).start()
    sent: list[float] = []
    try:
        deadline = time.monotonic() + 10
        while scan_pub.get_subscription_count() == 0 and time.monotonic() < deadline:
            time.sleep(0.01)
        first_sent = mapper.map_to_odom_tf.sent
        for i, (p, scan) in enumerate(zip(path, scans)):
            t = (i + 1) * 100_000_000
            tf.send([pose2d_transform_msg('odom', 'base_link', t, Pose2D(*p))])
            tf.send([pose2d_transform_msg('odom', 'base_link', t + 50_000_000, Pose2D(*p))])
            sent.append(time.perf_counter())
            scan_pub.publish(scan)
            integrated.wait(5.0)
            integrated.clear()
        time.sleep(3 * period_s)
        broadcaster = mapper.map_to_odom_tf
        times = np.array(broadcaster.sent_at)[-(broadcaster.sent - first_sent):]
    finally:
        spinning.shutdown()
        for node in (mapper, robot, listener):
            node.destroy_node()
        context.try_shutdown()
    latencies = []
    for w, p in zip(sent, processed):
        k = bisect.bisect_left(arrivals, p)
        if k < len(arrivals):
            latencies.append(arrivals[k] - w)
    gaps = np.diff(times)
    # intervals between broadcasts that overlap a re-render
    during = [b - a for a, b in zip(times, times[1:])
              if any(a <= hi and b >= lo for lo, hi in windows)]
    return {'period_s': period_s, 'broadcasts': int(len(times)),
            'rate_hz': float(1.0 / gaps.mean()), 'jitter_pct': float(gaps.std() / period_s
                                                                     * 100),
            'worst_gap_ms': float(gaps.max() * 1e3),
            'worst_gap_rerender_ms': float(max(during, default=0.0) * 1e3),
            'rerenders': len(windows),
            'longest_rerender_s': float(max((b - a for a, b in windows), default=0.0)),
            'latency_median_ms': float(np.median(latencies) * 1e3),
            'latency_p90_ms': float(np.percentile(latencies, 90) * 1e3),
            'scans': len(processed), 'warm_up_s': float(warm_up_s)}


def main() -> int:
    bench = Bench('messages', __doc__)
    import rclpy
    from rclpy.context import Context
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.node import Node

    from semantic_perception.common.posterior import PlacePosterior
    from semantic_perception.ros.conversions import (
        PLACE_POSTERIOR_MSG,
        posterior_from_msg,
        posterior_to_msg,
    )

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
        b.create_subscription(PLACE_POSTERIOR_MSG, 'bench_posterior',
                              lambda _m: arrivals.append(time.perf_counter()), 10)
        pub = a.create_publisher(PLACE_POSTERIOR_MSG, 'bench_posterior', 10)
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
    bench_tf(bench)
    bench_executors(bench)
    return bench.report()


if __name__ == '__main__':
    sys.exit(main())
