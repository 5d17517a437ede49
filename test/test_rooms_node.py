"""semantic_mapper's room layer: segmented in its worker, published as RoomArray + markers,
saved with the map; the worker on its own; RoomArray round trips."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from conftest import spin_until
from mapping_helpers import synthetic_drive
from test_rooms_planning import _observations, _segmentation

from semantic_nav.mapping import synthetic as syn
from semantic_nav.planning.examples import office_floor_map
from semantic_nav.rooms.layer import build_room_layer
from semantic_nav.rooms.worker import RoomWorker, grid_offset
from semantic_perception.common.labels import load_label_set

OFFICE = load_label_set(domain='office')


def test_worker_segments_off_thread_and_keeps_ids_as_the_grid_grows():
    smap = office_floor_map()
    worker = RoomWorker()
    try:
        worker.submit(smap, None, 1)
        assert worker.idle(30.0)
        layer, version, snapshot = worker.take()
        assert version == 1 and snapshot is smap and worker.take() is None
        assert len(layer.rooms) >= 3 and layer.room_ids.shape == smap.geometry.shape
        ids = {r.id: r.anchor_cell for r in layer.rooms}
        # the same floor on a grid grown by 10 cells to the west and south: same ids
        g = smap.geometry
        grown = dataclasses.replace(g, origin_x=g.origin_x - 1.0, origin_y=g.origin_y - 1.0,
                                    width=g.width + 10, height=g.height + 10)
        assert grid_offset(g, grown) == (10, 10)
        pad = ((0, 0), (10, 0), (10, 0))
        bigger = dataclasses.replace(
            smap, geometry=grown, occupancy=np.pad(smap.occupancy, pad[1:]),
            occupancy_known=np.pad(smap.occupancy_known, pad[1:]),
            layers=np.pad(smap.layers, pad))
        worker.submit(bigger, None, 2)
        assert worker.idle(30.0)
        moved = worker.take().layer
        for r in moved.rooms:
            if r.id in ids:
                row, col = ids[r.id]
                assert moved.room_ids[row + 10, col + 10] == r.id
        assert {r.id for r in moved.rooms} == set(ids)
        # a failing request is reported and the worker goes on
        errors = []
        worker.on_error = errors.append
        from semantic_nav.rooms.labels import PlaceObservations

        wrong = PlaceObservations(np.zeros((1, 2)), np.full((1, 2), 0.5))   # 2 classes, not 5
        worker.submit(smap, wrong, 3)
        assert worker.idle(30.0)
        assert len(errors) == 1 and 'classes' in str(errors[0])
        assert worker.take() is None            # the failed request gave no result
        worker.submit(smap, None, 4)
        assert worker.idle(30.0) and worker.take().version == 4
    finally:
        worker.stop()
    assert grid_offset(g, dataclasses.replace(g, origin_x=0.05)) is None


@pytest.mark.ros
def test_room_array_round_trip():
    from semantic_nav.ros.mapping_conversions import (
        room_array_msg,
        room_layer_from_msg,
        room_markers,
    )

    smap = office_floor_map()
    seg = _segmentation(smap)
    layer = build_room_layer(smap, seg, _observations(smap, seg))
    msg = room_array_msg(layer, 123)
    back = room_layer_from_msg(msg)
    assert np.array_equal(back.room_ids, layer.room_ids)
    assert [(r.name, r.label, r.anchor_cell, r.doors) for r in back.rooms] == \
        [(r.name, r.label, r.anchor_cell, r.doors) for r in layer.rooms]
    assert back.doors[0].endpoints[0] == pytest.approx(layer.doors[0].endpoints[0])
    assert len(msg.rooms[1].outline.points) >= 4
    assert np.allclose(back.room('office_1').distribution,
                       layer.room('office_1').distribution, atol=1e-6)
    texts = [m.text for m in room_markers(layer, smap.labels.colours, 123).markers if m.text]
    assert texts == ['corridor_1 92 %', 'office_1 92 %', 'office_2 92 %', 'kitchen_1 92 %']
    from semantic_nav.ros.conversions import MessageError
    msg.cells = msg.cells[:-1]
    with pytest.raises(MessageError, match='cells'):
        room_layer_from_msg(msg)


@pytest.mark.ros
def test_mapper_node_publishes_and_saves_rooms(ros_context, tmp_path):
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.node import Node
    from rclpy.parameter import Parameter
    from semantic_nav_msgs.msg import RoomArray
    from sensor_msgs.msg import LaserScan
    from std_srvs.srv import Trigger
    from visualization_msgs.msg import MarkerArray

    from semantic_nav.ros.conversions import LATCHED_QOS
    from semantic_nav.ros.mapping_conversions import (
        odometry_to_msg,
        room_layer_from_msg,
        scan_to_msg,
    )
    from semantic_nav.ros.semantic_mapper import SemanticMapperNode
    from semantic_perception.ros.conversions import PLACE_POSTERIOR_MSG, posterior_to_msg

    node = SemanticMapperNode(context=ros_context, parameter_overrides=[
        Parameter('domain', value='office'), Parameter('publish_period', value=0.2),
        Parameter('rooms_period', value=0.2),
        Parameter('save_path', value=str(tmp_path / 'saved' / 'office'))])
    robot = Node('robot', context=ros_context)
    scan_pub = robot.create_publisher(LaserScan, 'scan', 50)
    from nav_msgs.msg import Odometry
    odom_pub = robot.create_publisher(Odometry, 'odom', 50)
    post_pub = robot.create_publisher(PLACE_POSTERIOR_MSG, 'place_posterior', 50)
    rooms: list[RoomArray] = []
    markers: list[MarkerArray] = []
    robot.create_subscription(RoomArray, 'semantic_map/rooms', rooms.append, LATCHED_QOS)
    robot.create_subscription(MarkerArray, 'semantic_map/rooms/markers', markers.append,
                              LATCHED_QOS)
    save = robot.create_client(Trigger, 'semantic_mapper/save_map')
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
            spin_until(executor, lambda n=i: node.health.counts['scan'] > n, timeout_s=2.0)
        assert spin_until(executor, lambda: rooms and markers and rooms[-1].rooms
                          and node._rooms_version == node.mapper.map_version
                          and not node.room_worker.busy, timeout_s=30.0)
        from semantic_perception.ros.conversions import stamp_to_ns

        def final_rooms_arrived() -> bool:
            worker = node.room_worker
            return (worker.idle(0.01) and worker.latest.version == node.mapper.map_version
                    and not node.publish_rooms() and bool(rooms)
                    and stamp_to_ns(rooms[-1].header.stamp) == worker.latest.map.stamp_ns)
        assert spin_until(executor, final_rooms_arrived, timeout_s=30.0)
        layer = room_layer_from_msg(rooms[-1])
        # MapMetaData carries the resolution as float32
        assert layer.geometry.same_grid(node.mapper.snapshot().geometry, tolerance=1e-6)
        assert layer.rooms and all(r.name for r in layer.rooms)
        assert any(r.label is not None for r in layer.rooms)
        assert any(m.type == m.TEXT_VIEW_FACING for m in markers[-1].markers)
        assert save.wait_for_service(timeout_sec=5.0)
        future = save.call_async(Trigger.Request())
        assert spin_until(executor, future.done, timeout_s=20.0)
        assert future.result().success, future.result().message
        from semantic_nav.rooms.files import load_room_layer
        saved = load_room_layer(tmp_path / 'saved' / 'office')
        assert saved is not None and [r.name for r in saved.rooms] == [
            r.name for r in node.room_worker.latest.layer.rooms]
    finally:
        executor.shutdown()
        node.destroy_node()
        robot.destroy_node()


@pytest.mark.ros
def test_planner_node_plans_to_rooms_of_the_room_topic(ros_context):
    from geometry_msgs.msg import PoseWithCovarianceStamped
    from nav_msgs.msg import OccupancyGrid, Path
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.node import Node
    from semantic_nav_msgs.msg import RoomArray
    from std_msgs.msg import String

    from semantic_nav.geometry import Pose2D
    from semantic_nav.planning.examples import START
    from semantic_nav.ros.conversions import (
        LATCHED_QOS,
        LAYER_TOPIC_PREFIX,
        OCCUPANCY_TOPIC,
        pose2d_to_msg,
        semantic_map_to_msgs,
    )
    from semantic_nav.ros.mapping_conversions import ROOMS_TOPIC, room_array_msg
    from semantic_nav.ros.planner_node import SemanticPlannerNode

    smap = office_floor_map()
    seg = _segmentation(smap)
    layer = build_room_layer(smap, seg, _observations(smap, seg))
    planner = SemanticPlannerNode(context=ros_context)
    tester = Node('room_goal_tester', context=ros_context)
    executor = SingleThreadedExecutor(context=ros_context)
    executor.add_node(planner)
    executor.add_node(tester)
    try:
        occupancy, layers = semantic_map_to_msgs(smap)
        occ_pub = tester.create_publisher(OccupancyGrid, OCCUPANCY_TOPIC, LATCHED_QOS)
        pubs = {n: tester.create_publisher(OccupancyGrid, LAYER_TOPIC_PREFIX + n, LATCHED_QOS)
                for n in layers}
        rooms_pub = tester.create_publisher(RoomArray, ROOMS_TOPIC, LATCHED_QOS)
        pose_pub = tester.create_publisher(PoseWithCovarianceStamped, 'pose', 10)
        goal_pub = tester.create_publisher(String, 'semantic_goal', 10)
        paths: list[Path] = []
        tester.create_subscription(Path, 'plan', paths.append, LATCHED_QOS)
        occ_pub.publish(occupancy)
        for name, pub in pubs.items():
            pub.publish(layers[name])
        rooms_pub.publish(room_array_msg(layer, smap.stamp_ns))
        assert spin_until(executor, lambda: planner.planner is not None
                          and planner.planner.rooms is not None, timeout_s=20.0)

        def send_pose():
            msg = PoseWithCovarianceStamped()
            msg.header.frame_id = 'map'
            msg.pose.pose = pose2d_to_msg(Pose2D(*START))
            pose_pub.publish(msg)

        assert spin_until(executor, lambda: planner.robot is not None, each=send_pose)
        assert spin_until(executor, lambda: planner.last_plan is not None
                          and planner.last_plan.goal_room == 'office_2',
                          each=lambda: goal_pub.publish(String(data='office_2')),
                          timeout_s=20.0)
        end = planner.last_plan.goal_cell
        assert end == layer.room('office_2').anchor_cell
        assert spin_until(executor, lambda: paths)
    finally:
        executor.shutdown()
        planner.destroy_node()
        tester.destroy_node()
