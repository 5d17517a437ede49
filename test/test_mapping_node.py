"""The semantic_mapper node through the real middleware: LaserScan + Odometry + posterior
messages in, the map topics out, services, and bad input counted while the node keeps going."""

from __future__ import annotations

import math

import numpy as np
import pytest
from conftest import spin_until
from mapping_helpers import synthetic_drive

from semantic_nav.geometry import Pose2D
from semantic_nav.mapping import synthetic as syn
from semantic_perception.common.labels import load_label_set

pytestmark = pytest.mark.ros

OFFICE = load_label_set(domain='office')


def test_node_builds_a_map_from_messages(ros_context, tmp_path):
    from geometry_msgs.msg import PoseWithCovarianceStamped, TransformStamped
    from nav_msgs.msg import OccupancyGrid, Odometry, Path
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.node import Node
    from rclpy.parameter import Parameter
    from sensor_msgs.msg import LaserScan
    from std_srvs.srv import Empty, Trigger
    from visualization_msgs.msg import MarkerArray

    from semantic_nav.ros.conversions import (
        LATCHED_QOS,
        pose2d_from_msg,
        semantic_map_from_msgs,
    )
    from semantic_nav.ros.mapping_conversions import odometry_to_msg, scan_to_msg
    from semantic_nav.ros.semantic_mapper import SemanticMapperNode
    from semantic_nav.semantic_map import MapLabels
    from semantic_perception.common.posterior import PlacePosterior
    from semantic_perception.ros.conversions import (
        PLACE_POSTERIOR_MSG,
        posterior_to_msg,
        stamp_to_ns,
    )

    node = SemanticMapperNode(context=ros_context, parameter_overrides=[
        Parameter('domain', value='office'), Parameter('publish_period', value=0.2),
        Parameter('save_path', value=str(tmp_path / 'saved' / 'office'))])
    robot = Node('robot', context=ros_context)
    scan_pub = robot.create_publisher(LaserScan, 'scan', 50)
    odom_pub = robot.create_publisher(Odometry, 'odom', 50)
    post_pub = robot.create_publisher(PLACE_POSTERIOR_MSG, 'place_posterior', 50)
    grids: dict[str, OccupancyGrid] = {}
    markers: list[MarkerArray] = []
    paths: list[Path] = []
    robot.create_subscription(OccupancyGrid, 'semantic_map/occupancy',
                              lambda m: grids.__setitem__('occupancy', m), LATCHED_QOS)
    for name in OFFICE.names:
        robot.create_subscription(OccupancyGrid, f'semantic_map/layer/{name}',
                                  lambda m, n=name: grids.__setitem__(n, m), LATCHED_QOS)
    robot.create_subscription(MarkerArray, 'semantic_map/labels', markers.append, LATCHED_QOS)
    robot.create_subscription(Path, 'semantic_map/trajectory', paths.append, LATCHED_QOS)
    robot_poses: list[PoseWithCovarianceStamped] = []
    corrections: list[TransformStamped] = []
    robot.create_subscription(PoseWithCovarianceStamped, 'semantic_map/robot_pose',
                              robot_poses.append, 10)
    robot.create_subscription(TransformStamped, 'semantic_map/map_to_odom', corrections.append,
                              10)
    save = robot.create_client(Trigger, 'semantic_mapper/save_map')
    clear = robot.create_client(Empty, 'semantic_mapper/clear')

    executor = SingleThreadedExecutor(context=ros_context)
    executor.add_node(node)
    executor.add_node(robot)
    world = syn.corridor_loop_world()
    path = syn.loop_path(laps=0.15, step=0.1)
    try:
        assert spin_until(executor, lambda: scan_pub.get_subscription_count() > 0
                          and post_pub.get_subscription_count() > 0)
        for i, t, pose, scan, posterior in synthetic_drive(world, path, OFFICE.names):
            odom_pub.publish(odometry_to_msg(t, pose))
            scan_pub.publish(scan_to_msg(scan))
            post_pub.publish(posterior_to_msg(posterior))
            # the scan topic is best effort (sensor QoS): let each scan arrive before the next
            spin_until(executor, lambda n=i: node.health.counts['scan'] > n
                       and node.health.counts['posterior'] > n, timeout_s=2.0)
        # bad input: mismatched intensities, a NaN-only scan, a posterior of other classes
        bad = scan_to_msg(syn.simulate_scan(world, Pose2D(*path[-1]), 10**10, beams=180))
        bad.intensities = [1.0, 2.0]
        scan_pub.publish(bad)
        nan_scan = scan_to_msg(syn.simulate_scan(world, Pose2D(*path[-1]), 10**10 + 1,
                                               beams=180))
        nan_scan.ranges = [math.nan] * 180
        scan_pub.publish(nan_scan)
        executor.spin_once(timeout_sec=0.05)
        odom_pub.publish(odometry_to_msg(10**10 + 2, Pose2D(*path[-1])))
        post_pub.publish(posterior_to_msg(PlacePosterior(10**10, 'camera', ('a', 'b'),
                                                         np.array([0.5, 0.5]))))

        def mapped() -> bool:
            used = node.mapper.stats.accepted
            return (used['posterior_integrated'] + used['posterior_skipped_stationary']
                    > 0.8 * len(path) and used['posterior_integrated'] > 0.3 * len(path)
                    and node.health.rejected['scan_malformed'] >= 1
                    and node.health.rejected['posterior_labels'] >= 1
                    and node.health.rejected['scan_no_valid_beams'] >= 1)
        assert spin_until(executor, mapped, timeout_s=20.0), (
            len(path), node.mapper.stats, dict(node.health.counts), dict(node.health.rejected))
        assert spin_until(executor, lambda: 'occupancy' in grids and len(grids) == 1 + len(
            OFFICE) and markers and paths and grids['occupancy'].info.width > 0 and
            node._published_version == node.mapper.map_version and
            len(paths[-1].poses) == node.mapper.num_keyframes, timeout_s=10.0)
        # the jump from the drive's last scan to the bad ones (10 s) is counted as lost scans
        lost = round((10**10 - len(path) * 100_000_000) / 100_000_000) - 1
        assert lost <= node.health.rejected['scan_missed'] < lost + 5
        smap = semantic_map_from_msgs(grids['occupancy'], {n: grids[n] for n in OFFICE.names},
                                      MapLabels.from_label_set(OFFICE))
        labels = smap.label_map()
        corridor = OFFICE.index('corridor')
        assert np.count_nonzero(labels == corridor) > 500        # the bottom leg is corridor
        assert np.count_nonzero(smap.occupancy_state() == 100) > 100
        cubes = {m.text: len(m.points) for m in markers[-1].markers if m.points}
        assert cubes.get('corridor', 0) == np.count_nonzero(labels == corridor)
        # the map-frame robot pose (what the planner needs without a localizer) and map -> odom
        core = node.mapper.robot_pose()
        assert spin_until(executor, lambda: robot_poses and stamp_to_ns(
            robot_poses[-1].header.stamp) == core.stamp_ns and corrections)
        sent = robot_poses[-1]
        assert sent.header.frame_id == 'map' and len(robot_poses) > 0.8 * len(path)
        assert pose2d_from_msg(sent.pose.pose).as_array() == pytest.approx(
            core.pose.as_array(), abs=1e-9)
        cov = np.array(sent.pose.covariance).reshape(6, 6)
        assert cov[np.ix_([0, 1, 5], [0, 1, 5])] == pytest.approx(core.covariance)
        assert cov[0, 0] > 0 and cov[2, 2] == cov[3, 3] == cov[4, 4] == 0.0   # as AMCL
        tf = corrections[-1]
        assert (tf.header.frame_id, tf.child_frame_id) == ('map', 'odom')
        assert (tf.transform.translation.x, tf.transform.translation.y) == pytest.approx(
            (core.map_from_odom.x, core.map_from_odom.y), abs=1e-9)
        # save through the service
        assert save.wait_for_service(timeout_sec=5.0)
        future = save.call_async(Trigger.Request())
        assert spin_until(executor, future.done)
        assert future.result().success, future.result().message
        assert (tmp_path / 'saved' / 'office.semantic.yaml').is_file()
        assert (tmp_path / 'saved' / 'office.labels.png').is_file()
        # clear: an empty map is published at once
        grids.clear()
        future = clear.call_async(Empty.Request())
        assert spin_until(executor, lambda: future.done() and 'occupancy' in grids)
        assert not any(v >= 0 for v in grids['occupancy'].data)
    finally:
        executor.shutdown()
        node.destroy_node()
        robot.destroy_node()


def test_refused_matches_appear_on_diagnostics_by_gate(ros_context):
    """A featureless corridor makes every sequential match degenerate: the node publishes the
    mapper's count under ``match_refused/sequential/degenerate`` on /diagnostics, as a
    counter beside the processed inputs (not as rejected input)."""
    from diagnostic_msgs.msg import DiagnosticArray
    from nav_msgs.msg import Odometry
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.node import Node
    from rclpy.parameter import Parameter
    from sensor_msgs.msg import LaserScan

    from semantic_nav.ros.mapping_conversions import odometry_to_msg, scan_to_msg
    from semantic_nav.ros.semantic_mapper import SemanticMapperNode

    node = SemanticMapperNode(context=ros_context, parameter_overrides=[
        Parameter('domain', value='office'), Parameter('rooms', value=False),
        Parameter('laser_mount_source', value='config')])
    robot = Node('robot', context=ros_context)
    scan_pub = robot.create_publisher(LaserScan, 'scan', 50)
    odom_pub = robot.create_publisher(Odometry, 'odom', 50)
    diagnostics: list[DiagnosticArray] = []
    robot.create_subscription(DiagnosticArray, '/diagnostics', diagnostics.append, 10)
    executor = SingleThreadedExecutor(context=ros_context)
    executor.add_node(node)
    executor.add_node(robot)
    corridor = syn.World(np.array([[-100, -1, 100, -1], [-100, 1, 100, 1]], float))

    def reported() -> dict[str, str]:
        """The newest /diagnostics values of the mapper node."""
        for array in reversed(diagnostics):
            for status in array.status:
                if status.name.endswith('semantic_mapper'):
                    return {kv.key: kv.value for kv in status.values}
        return {}

    try:
        assert spin_until(executor, lambda: scan_pub.get_subscription_count() > 0
                          and odom_pub.get_subscription_count() > 0)
        steps = 6
        for i in range(steps):
            t = (i + 1) * 1_000_000_000
            pose = Pose2D(0.6 * i, 0.0, 0.0)
            odom_pub.publish(odometry_to_msg(t, pose))
            scan_pub.publish(scan_to_msg(syn.simulate_scan(corridor, pose, t, beams=360,
                                                           range_max=15.0)))
            odom_pub.publish(odometry_to_msg(t + 500_000_000, pose))
            spin_until(executor, lambda n=i: node.health.counts['scan'] > n, timeout_s=2.0)
        assert spin_until(executor, lambda: node.mapper.num_keyframes == steps)
        refused = node.mapper.stats.match_refused
        assert refused['sequential/degenerate'] == steps - 1
        assert spin_until(executor, lambda: reported().get(
            'match_refused/sequential/degenerate') == str(steps - 1), timeout_s=10.0), reported()
        values = reported()
        assert {k for k in values if k.startswith('match_refused/')} == {
            f'match_refused/{gate}' for gate in refused}
        assert values['rejected/total'] == '0'       # refused matches are not rejected input
    finally:
        executor.shutdown()
        node.destroy_node()
        robot.destroy_node()


def test_configure_warms_up_a_throwaway_mapper(ros_context, monkeypatch):
    """``warm_up`` (default true) maps the synthetic drive on configure -- logged, with the
    node's own map still empty -- and lowers the interpreter's switch interval; a failing
    warm-up is logged as a warning and the node still starts; ``warm_up: false`` skips it."""
    import sys

    from rclpy.parameter import Parameter

    import semantic_nav.mapping.warm as warm
    from semantic_nav.ros.semantic_mapper import SemanticMapperNode

    runs, logged = [], []
    real = warm.warm_mapper

    def counted(*args, **kwargs):
        runs.append(args)
        return real(*args, **kwargs)

    monkeypatch.setattr(warm, 'warm_mapper', counted)
    before = sys.getswitchinterval()
    try:
        sys.setswitchinterval(0.005)
        node = SemanticMapperNode(context=ros_context, parameter_overrides=[
            Parameter('domain', value='office'), Parameter('rooms', value=True)])
        try:
            assert len(runs) == 1 and runs[0][2] is not None      # rooms warmed as well
            assert node.mapper.num_keyframes == 0       # the throwaway's map is not the node's
            assert node.warmed_up.scans > 0 and node.warmed_up.map is None   # nothing kept
            assert sys.getswitchinterval() == pytest.approx(0.001)
        finally:
            node.destroy_node()
        assert sys.getswitchinterval() == pytest.approx(0.005)    # restored
    finally:
        sys.setswitchinterval(before)

    def broken(*args, **kwargs):
        raise RuntimeError('no kernels here')

    from rclpy.impl.rcutils_logger import RcutilsLogger

    monkeypatch.setattr(warm, 'warm_mapper', broken)
    monkeypatch.setattr(RcutilsLogger, 'warning',
                        lambda self, message, **kwargs: logged.append(message))
    node = SemanticMapperNode(context=ros_context, parameter_overrides=[
        Parameter('domain', value='office'), Parameter('rooms', value=False)])
    try:
        assert node.active and node.mapper is not None
        assert any('warm-up failed (RuntimeError: no kernels here)' in m for m in logged)
    finally:
        node.destroy_node()

    monkeypatch.setattr(warm, 'warm_mapper', counted)
    node = SemanticMapperNode(context=ros_context, parameter_overrides=[
        Parameter('domain', value='office'), Parameter('warm_up', value=False)])
    try:
        assert len(runs) == 1 and node.active
    finally:
        node.destroy_node()


@pytest.mark.parametrize('depth, expected', [(None, 15), (5, 5)])
def test_scans_wait_in_the_queue_while_the_node_is_busy(ros_context, depth, expected):
    """15 scans arrive while the executor does not spin (a loop closure, a re-render): with
    the default ``scan_queue_depth`` (20) the node maps all of them afterwards; with the
    sensor-data QoS's own depth of 5 it keeps only the newest 5."""
    from nav_msgs.msg import Odometry
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.node import Node
    from rclpy.parameter import Parameter
    from rclpy.qos import qos_profile_sensor_data
    from sensor_msgs.msg import LaserScan

    from semantic_nav.ros.mapping_conversions import odometry_to_msg, scan_to_msg
    from semantic_nav.ros.semantic_mapper import SemanticMapperNode

    overrides = [Parameter('domain', value='office'), Parameter('rooms', value=False),
                 Parameter('warm_up', value=False),
                 Parameter('laser_mount_source', value='config')]
    if depth is not None:
        overrides.append(Parameter('scan_queue_depth', value=depth))
    node = SemanticMapperNode(context=ros_context, parameter_overrides=overrides)
    robot = Node('robot', context=ros_context)
    # what a laser driver publishes with: sensor-data QoS
    scan_pub = robot.create_publisher(LaserScan, 'scan', qos_profile_sensor_data)
    odom_pub = robot.create_publisher(Odometry, 'odom', 50)
    executor = SingleThreadedExecutor(context=ros_context)
    executor.add_node(node)
    executor.add_node(robot)
    world = syn.corridor_loop_world()
    path = syn.loop_path(laps=0.15, step=0.1)[:15]
    try:
        assert spin_until(executor, lambda: scan_pub.get_subscription_count() > 0
                          and odom_pub.get_subscription_count() > 0)
        drive = list(synthetic_drive(world, path, OFFICE.names))
        for _, t, pose, _, _ in drive:
            odom_pub.publish(odometry_to_msg(t, pose))
        for _, _, _, scan, _ in drive:          # the executor is not spinning meanwhile
            scan_pub.publish(scan_to_msg(scan))
        spin_until(executor, lambda: node.health.counts['scan'] >= 15
                   and node.health.counts['odom'] >= 15, timeout_s=3.0)
        assert node.health.counts['scan'] == expected, dict(node.health.counts)
        assert node.health.counts['odom'] == 15
    finally:
        executor.shutdown()
        node.destroy_node()
        robot.destroy_node()
