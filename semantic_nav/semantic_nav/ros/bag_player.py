"""Node ``bag_player`` and console script ``semantic_nav_bag_play``: play a rosbag2 into a ROS
graph with ``/clock``, as ``ros2 bag play --clock`` does (rosbag2_py is not a wheel).

The recorded CDR bytes are published unchanged, at ``rate`` × the recording's pace, with
``/clock`` following the log times; ``/tf_static`` (and any topic named in ``latched``) is
published reliable + transient local, so nodes that start late still get the static
transforms. A topic can be remapped (``--remap /place_posterior:=/place_likelihood``) or
converted on the way (``convert``: the node-mode replay turns recorded ``JointState``
posteriors into ``PlacePosterior``)::

    semantic_nav_bag_play my_run/ --rate 2 --topics /scan /tf /tf_static
"""

from __future__ import annotations

import argparse
import sys
import time
from collections import Counter
from collections.abc import Callable, Iterable, Mapping
from pathlib import Path

import rclpy
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from rosgraph_msgs.msg import Clock

from semantic_perception.ros.conversions import ns_to_stamp

#: Topics played latched (reliable, transient local) unless told otherwise.
LATCHED_TOPICS = ('/tf_static',)
_LATCHED_QOS = QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE,
                          durability=DurabilityPolicy.TRANSIENT_LOCAL)
_STREAM_QOS = QoSProfile(depth=200, reliability=ReliabilityPolicy.RELIABLE)
_CLASSES: dict[str, type] = {}


def message_class(msgtype: str) -> type:
    """The rclpy message class of a ROS 2 type name (``pkg/msg/Name``)."""
    if msgtype not in _CLASSES:
        package, _, name = msgtype.split('/')
        try:
            module = __import__(f'{package}.msg', fromlist=[name])
            _CLASSES[msgtype] = getattr(module, name)
        except (ImportError, AttributeError) as exc:
            raise ValueError(f'no Python message package for {msgtype} in this environment '
                             f'({exc})') from exc
    return _CLASSES[msgtype]


def _normal(topic: str) -> str:
    return '/' + topic.lstrip('/')


class BagPlayer(Node):
    """Publishes the messages of ``topics`` (bag topic → output topic) of an open rosbags
    ``reader`` at ``rate`` × real time, with ``/clock`` from their log times (unless
    ``clock`` is false). ``convert`` maps a bag topic to ``(message class, fn(raw CDR bytes,
    bag msgtype) -> message)`` for topics that change type on the way. ``done`` turns true
    after the last message, and ``/clock`` then stands still (nodes that check the age of their
data see a recording that ended, not one that went silent); ``published`` counts messages per
bag topic."""

    def __init__(self, reader, topics: Mapping[str, str], rate: float = 1.0,
                 period_s: float = 0.01, clock: bool = True,
                 latched: Iterable[str] = LATCHED_TOPICS,
                 convert: Mapping[str, tuple[type, Callable]] | None = None, **kwargs):
        super().__init__('bag_player', **kwargs)
        if not rate > 0:
            raise ValueError(f'rate must be > 0, got {rate}')
        self.rate = rate
        self.published: Counter[str] = Counter()
        latched = {_normal(t) for t in latched}
        convert = {_normal(k): v for k, v in (convert or {}).items()}
        by_topic = {_normal(c.topic): c for c in reader.connections}
        missing = sorted(_normal(t) for t in topics if _normal(t) not in by_topic)
        if missing:
            raise ValueError(f'the bag has no topic {", ".join(missing)} (it has '
                             f'{", ".join(sorted(by_topic))})')
        self._outputs = {}
        for topic, out in topics.items():
            topic = _normal(topic)
            msgtype = by_topic[topic].msgtype
            cls, fn = convert.get(topic, (message_class(msgtype), None))
            qos = _LATCHED_QOS if _normal(out) in latched or topic in latched else _STREAM_QOS
            self._outputs[topic] = (self.create_publisher(cls, out, qos), fn, msgtype)
        self._clock_pub = self.create_publisher(Clock, '/clock', 10) if clock else None
        connections = [c for c in reader.connections if _normal(c.topic) in self._outputs]
        self._messages = reader.messages(connections=connections)
        self._pending = next(self._messages, None)
        self.start_ns = int(self._pending[1]) if self._pending is not None else 0
        self._sim_ns = self.start_ns
        # the wall clock starts at the first tick, not now: nodes built after the player (and
        # their start-up warm-ups) would otherwise have the recording jump ahead by the time
        # they took, published in one burst that overflows the subscribers' queues
        self._wall_last: float | None = None
        self.done = self._pending is None
        self.create_timer(period_s, self._tick)

    @property
    def sim_ns(self) -> int:
        """The recording time played so far [ns]."""
        return self._sim_ns

    def _tick(self) -> None:
        now = time.monotonic()
        if not self.done and self._wall_last is not None:
            # at the end the clock stands still (the recording is over)
            self._sim_ns += int((now - self._wall_last) * self.rate * 1e9)
        self._wall_last = now
        if self._clock_pub is not None:
            # the clock first: a node that gets a message then reads its clock sees it is due
            self._clock_pub.publish(Clock(clock=ns_to_stamp(self._sim_ns)))
        while self._pending is not None and self._pending[1] <= self._sim_ns:
            conn, _, raw = self._pending
            topic = _normal(conn.topic)
            publisher, fn, msgtype = self._outputs[topic]
            publisher.publish(bytes(raw) if fn is None else fn(bytes(raw), msgtype))
            self.published[topic] += 1
            self._pending = next(self._messages, None)
        if self._pending is None:
            self.done = True      # the clock stays where it is: never back (tf would reset)


def _parse_remaps(items: list[str]) -> dict[str, str]:
    out = {}
    for item in items:
        source, sep, target = item.partition(':=')
        if not sep or not source or not target:
            raise ValueError(f'--remap {item!r}: expected FROM:=TO')
        out[_normal(source)] = target
    return out


def main(argv: list[str] | None = None) -> int:
    from semantic_nav.bag_messages import typestore

    argv = list(sys.argv if argv is None else argv)
    parser = argparse.ArgumentParser(
        prog='semantic_nav_bag_play', description='Play a rosbag2 (MCAP or sqlite3) with '
        '/clock from its log times (what `ros2 bag play --clock` does); ROS arguments after '
        '--ros-args.')
    parser.add_argument('bag', help='rosbag2 directory (or its metadata.yaml)')
    parser.add_argument('--rate', type=float, default=1.0, help='playback speed (default 1)')
    parser.add_argument('--topics', nargs='*', default=None,
                        help='bag topics to play (default: all but /clock)')
    parser.add_argument('--remap', nargs='*', default=[], metavar='FROM:=TO',
                        help='publish bag topic FROM on topic TO')
    parser.add_argument('--no-clock', action='store_true', help='do not publish /clock')
    args = parser.parse_args(rclpy.utilities.remove_ros_args(argv)[1:])
    from rosbags.highlevel import AnyReader, AnyReaderError

    from semantic_nav.replay.bag_source import _normalise

    try:
        remaps = _parse_remaps(args.remap)
        reader = AnyReader([_normalise(Path(args.bag))], default_typestore=typestore())
        reader.open()
    except (ValueError, AnyReaderError, FileNotFoundError) as exc:
        print(f'semantic_nav_bag_play: error: {exc}', file=sys.stderr)
        return 2
    rclpy.init(args=argv)
    node = None
    try:
        topics = args.topics if args.topics is not None else sorted(
            {c.topic for c in reader.connections if _normal(c.topic) != '/clock'})
        node = BagPlayer(reader, {t: remaps.get(_normal(t), t) for t in topics},
                         rate=args.rate, clock=not args.no_clock)
        executor = SingleThreadedExecutor()
        executor.add_node(node)
        while rclpy.ok() and not node.done:
            executor.spin_once(timeout_sec=0.05)
        node.get_logger().info(f'played {sum(node.published.values())} messages '
                               f'({dict(sorted(node.published.items()))})')
    except ValueError as exc:
        print(f'semantic_nav_bag_play: error: {exc}', file=sys.stderr)
        return 2
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        if node is not None:
            node.destroy_node()
        reader.close()
        rclpy.try_shutdown()
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
