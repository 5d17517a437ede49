"""The replay's second mode: the real nodes in one process on an executor, fed by a bag player
that publishes ``/clock`` -- the node wiring on recorded data, without launch files.

``replay_with_nodes(bag, out, config)`` runs ``BagPlayer`` -> (``place_filter``) ->
``semantic_mapper`` -> ``semantic_planner`` with ``use_sim_time``. The player publishes the
bag's scan, odometry (when it has an odom topic), localizer poses, place posteriors (older
``sensor_msgs/JointState`` ones converted to ``semantic_nav_msgs/PlacePosterior``), ``/tf``
and ``/tf_static``, so a bag whose odometry is only on ``/tf`` works as on a robot (the mapper
takes odom -> base_link from ``/tf`` and the laser mount from ``/tf_static``). When the bag is
played it
calls ``semantic_mapper/save_map`` (map files in ``out``) and asks the planner for the
configured goal from where the robot is: the planner's ``pose`` is the mapper's
``semantic_map/robot_pose``, as on a robot without an external localizer. The nodes use a
private ROS domain so a replay never talks to (or publishes ``/clock`` into) a live system.
"""

from __future__ import annotations

import os
import time
from pathlib import Path

import rclpy
from geometry_msgs.msg import PoseWithCovarianceStamped
from nav_msgs.msg import Path as PathMsg
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter
from std_msgs.msg import String
from std_srvs.srv import Trigger

from semantic_nav.replay.bag_source import BagSource
from semantic_nav.replay.config import ReplayConfig
from semantic_nav.replay.pipeline import ReplayError
from semantic_nav.ros.bag_player import BagPlayer
from semantic_nav.ros.conversions import LATCHED_QOS, pose2d_from_msg
from semantic_nav.ros.mapping_conversions import ROBOT_POSE_TOPIC
from semantic_perception.common.atomic import atomic_directory


def _sim_time(**extra) -> list[Parameter]:
    return [Parameter('use_sim_time', value=True)] + [Parameter(k, value=v)
                                                        for k, v in extra.items()]


def _records_likelihoods(source: BagSource) -> bool:
    """Whether the recorded posteriors carry per-frame likelihoods."""
    from semantic_nav.replay import convert

    for _, _, msg in source.messages(['posterior']):
        try:
            return convert.posterior(msg).likelihood is not None
        except (convert.ConversionError, ValueError):
            return False
    return False


def _posterior_converter():
    """(PlacePosterior class, fn(raw CDR of a JointState, type) -> PlacePosterior) for the
    player; a JointState that is no posterior is published as an empty (rejected) one."""
    from rclpy.serialization import deserialize_message
    from sensor_msgs.msg import JointState

    from semantic_perception.common.posterior import PosteriorError
    from semantic_perception.ros.conversions import (
        PLACE_POSTERIOR_MSG,
        joint_state_to_posterior_msg,
    )

    def convert(raw: bytes, _msgtype: str):
        msg = deserialize_message(raw, JointState)
        try:
            return joint_state_to_posterior_msg(msg)
        except PosteriorError:
            out = PLACE_POSTERIOR_MSG()
            out.header = msg.header
            return out

    return PLACE_POSTERIOR_MSG, convert


def replay_with_nodes(bag: str | Path, out: str | Path, config: ReplayConfig,
                      rate: float = 4.0, domain_id: int | None = None,
                      settle_s: float = 3.0, timeout_s: float | None = None) -> str:
    """Play ``bag`` through the real nodes; returns a summary (see module docstring).

    ``out`` is replaced only by a complete run; ReplayError (with the summary) when the bag
    did not play to the end or the map could not be saved.
    """
    if not rate > 0:
        raise ReplayError(f'--rate must be > 0, got {rate}')
    out = Path(out)
    # ROS 2's safe domain range on Linux is 0-101; a private one per process
    domain = domain_id if domain_id is not None else int(os.environ.get(
        'SEMANTIC_NAV_REPLAY_DOMAIN', 55 + os.getpid() % 45))
    with atomic_directory(out) as partial:
        summary, ok = _play(bag, partial, config, rate, domain, settle_s, timeout_s)
    if not ok:
        raise ReplayError(summary.replace(str(partial), str(out)))
    return summary.replace(str(partial), str(out))


#: Message types the nodes subscribe to, per role (the launch-free replay takes more).
_NODE_TYPES = {'scan': ('sensor_msgs/msg/LaserScan',), 'odom': ('nav_msgs/msg/Odometry',),
               'pose': ('geometry_msgs/msg/PoseWithCovarianceStamped',),
               'posterior': ('semantic_nav_msgs/msg/PlacePosterior',
                             'sensor_msgs/msg/JointState'),
               'tf': ('tf2_msgs/msg/TFMessage',), 'tf_static': ('tf2_msgs/msg/TFMessage',)}


def _play(bag, out: Path, config: ReplayConfig, rate: float, domain: int, settle_s: float,
          timeout_s: float | None) -> tuple[str, bool]:
    from semantic_nav.ros.planner_node import SemanticPlannerNode
    from semantic_nav.ros.semantic_mapper import SemanticMapperNode
    from semantic_perception.ros.place_filter import PlaceFilterNode

    context = Context()
    rclpy.init(context=context, domain_id=domain)
    nodes: list[Node] = []
    executor = SingleThreadedExecutor(context=context)
    try:
        with BagSource(bag, config.topics) as source:
            if not source.reader.is2:
                raise ReplayError(f'{bag}: the node mode plays rosbag2 only; convert this ROS 1 '
                                  'bag with `rosbags-convert` (the launch-free replay reads it '
                                  'directly)')
            found = source.require(('scan',), ('odom', 'tf'))
            for role, info in found.items():
                if role in _NODE_TYPES and info.msgtype not in _NODE_TYPES[role]:
                    raise ReplayError(f'{info.topic} is {info.msgtype}; the {role} input of '
                                      f'the nodes takes {" or ".join(_NODE_TYPES[role])} (the '
                                      'launch-free replay, without --ros, reads it)')
            refilter = 'posterior' in found and config.refilter != 'never' and (
                config.refilter == 'always' or _records_likelihoods(source))
        with BagSource(bag, config.topics) as source:
            outputs = {'scan': 'scan', 'odom': 'odom', 'pose': 'pose', 'tf': '/tf',
                       'tf_static': '/tf_static',
                       'posterior': 'recorded/place_posterior' if refilter
                       else 'place_posterior'}
            topics = {found[role].topic: out for role, out in outputs.items() if role in found}
            convert = {found['posterior'].topic: _posterior_converter()} \
                if 'posterior' in found and \
                found['posterior'].msgtype == 'sensor_msgs/msg/JointState' else {}
            player = BagPlayer(source.reader, topics, rate, convert=convert, context=context)
            odometry_note = '' if 'odom' in found else \
                f'no odom topic: the mapper takes odometry from {found["tf"].topic}'
            nodes.append(player)
            domain_param = {'domain': config.domain} if config.domain else {}
            if refilter:
                nodes.append(PlaceFilterNode(
                    context=context, parameter_overrides=_sim_time(
                        stay_probability=config.stay_probability, **domain_param),
                    cli_args=['--ros-args', '-r', 'place_likelihood:=recorded/place_posterior']))
            mapper_params = {'save_path': str(out / config.map_name), **domain_param}
            if config.mapping_config:
                mapper_params['config_file'] = str(config.resolve(config.mapping_config))
            if 'odom' not in found:
                mapper_params['odom_source'] = 'tf'
            mapper = SemanticMapperNode(context=context,
                                        parameter_overrides=_sim_time(**mapper_params))
            planner_params = dict(domain_param, use_odom=False)
            if config.costs_config:
                planner_params['costs_file'] = str(config.resolve(config.costs_config))
            planner = SemanticPlannerNode(
                context=context, parameter_overrides=_sim_time(**planner_params),
                cli_args=['--ros-args', '-r', f'pose:={ROBOT_POSE_TOPIC}'])
            client = Node('replay_client', context=context)
            nodes += [mapper, planner, client]
            for node in nodes:
                executor.add_node(node)
            plans: list[PathMsg] = []
            labels: list[str] = []
            client.create_subscription(PathMsg, 'plan', plans.append, LATCHED_QOS)
            client.create_subscription(String, 'place_label', lambda m: labels.append(m.data),
                                       10)
            robot_poses: list[PoseWithCovarianceStamped] = []
            client.create_subscription(PoseWithCovarianceStamped, ROBOT_POSE_TOPIC,
                                       robot_poses.append, LATCHED_QOS)
            goal_pub = client.create_publisher(String, 'semantic_goal', 10)
            save = client.create_client(Trigger, 'semantic_mapper/save_map')

            wall_start = time.monotonic()
            limit = timeout_s if timeout_s is not None else \
                (source.end_ns - source.start_ns) / 1e9 / rate * 3 + 60
            while not player.done and time.monotonic() - wall_start < limit:
                executor.spin_once(timeout_sec=0.01)
            settle = time.monotonic() + settle_s
            while time.monotonic() < settle:
                executor.spin_once(timeout_sec=0.01)
            by_role = {role: player.published[found[role].topic] for role in outputs
                       if role in found}
            lines = [f'played {sum(player.published.values())} messages at {rate:g}x '
                     f'({dict(sorted(by_role.items()))}) in '
                     f'{time.monotonic() - wall_start:.1f} s on ROS domain {domain}']
            ok = player.done
            if not player.done:
                lines.append('the player did not finish within the time limit')
            if odometry_note:
                lines.append(odometry_note)
            if not save.wait_for_service(timeout_sec=5.0):
                raise RuntimeError('semantic_mapper/save_map did not come up')
            future = save.call_async(Trigger.Request())
            deadline = time.monotonic() + 60
            while not future.done() and time.monotonic() < deadline:
                executor.spin_once(timeout_sec=0.05)
            result = future.result()
            lines.append(f'semantic_mapper/save_map: {result.message if result else "no reply"}')
            ok = ok and result is not None and result.success
            lines.append(f'mapper health: {dict(sorted(mapper.health.counts.items()))}, '
                         f'rejected {dict(sorted(mapper.health.rejected.items()))}')
            got, sent = mapper.health.counts['scan'], by_role['scan']
            if got < sent:
                lines.append(f'the mapper processed {got} of {sent} scans: scans beyond its '
                             'scan_queue_depth are dropped while the node is busy (lower '
                             '--rate)')
            if labels:
                lines.append(f'place_label messages: {len(labels)} (last {labels[-1]!r})')
            if robot_poses and isinstance(config.plans.goal, str):
                start = pose2d_from_msg(robot_poses[-1].pose.pose)
                n_plans = len(plans)
                deadline = time.monotonic() + 20
                while len(plans) == n_plans and time.monotonic() < deadline:
                    goal_pub.publish(String(data=config.plans.goal))
                    for _ in range(20):
                        executor.spin_once(timeout_sec=0.01)
                if len(plans) > n_plans:
                    lines.append(f'semantic_planner answered semantic_goal '
                                 f'{config.plans.goal!r} with a plan of '
                                 f'{len(plans[-1].poses)} poses from the mapper\'s robot pose '
                                 f'({start.x:.2f}, {start.y:.2f})')
                else:
                    lines.append(f'semantic_planner gave no plan for {config.plans.goal!r} '
                                 '(see its log)')
            return '\n'.join(lines), ok
    finally:
        executor.shutdown()
        for node in nodes:
            node.destroy_node()
        context.try_shutdown()


def main(argv: list[str] | None = None) -> int:
    """``python -m semantic_nav.ros.replay_nodes BAG --out DIR`` (what ``semantic-nav replay
    --ros`` runs)."""
    import argparse
    import sys

    from semantic_nav.replay.bag_source import BagError
    from semantic_nav.replay.commands import add_topic_flags, topic_flags
    from semantic_nav.replay.config import load_replay_config, with_topics
    from semantic_perception.common.config import ConfigError

    parser = argparse.ArgumentParser(prog='semantic-nav replay --ros')
    parser.add_argument('bag')
    parser.add_argument('--out', required=True)
    parser.add_argument('--config')
    parser.add_argument('--rate', type=float, default=4.0)
    add_topic_flags(parser)
    args = parser.parse_args(argv)
    try:
        config = with_topics(load_replay_config(args.config), topic_flags(args))
        print(replay_with_nodes(args.bag, args.out, config, rate=args.rate))
    except (BagError, ReplayError, ConfigError, RuntimeError) as exc:
        print(f'semantic-nav replay --ros: error: {exc}', file=sys.stderr)
        return 2
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
