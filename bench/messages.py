"""Message conversion cost: every node converts each posterior once at its boundary.

Figures: JointState encode and decode of a 220-class posterior [us], and the in-process
publish -> callback latency through the real middleware [ms].
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).parent))
from benchlib import Bench, time_call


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
    return bench.report()


if __name__ == '__main__':
    sys.exit(main())
