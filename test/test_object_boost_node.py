"""Node ``object_booster`` through the real middleware and its messages."""

from __future__ import annotations

import numpy as np
import pytest
from conftest import spin_until
from object_boost_fakes import (
    COFFEE_MUG,
    KITCHEN_CONFUSIONS,
    MICROWAVE,
    REFRIGERATOR,
    FakeClassifier,
    make_scene,
)

pytestmark = pytest.mark.ros


def _image_msg(rgb, stamp_ns=0, encoding='rgb8', frame='camera'):
    from sensor_msgs.msg import Image

    from semantic_perception.ros.conversions import ns_to_stamp
    msg = Image()
    msg.header.stamp = ns_to_stamp(stamp_ns)
    msg.header.frame_id = frame
    msg.height, msg.width = rgb.shape[:2]
    msg.encoding = encoding
    data = rgb[:, :, ::-1] if encoding == 'bgr8' else rgb
    msg.step = msg.width * 3
    msg.data = np.ascontiguousarray(data).tobytes()
    return msg


# -- conversions (no middleware) --------------------------------------------------------------

def test_node_uses_the_shared_image_converter():
    """The node decodes images with semantic_perception.ros.conversions (every encoding is
    tested there); bgr8 and rgb8 give the same pixels, and an annotated image round-trips."""
    from semantic_perception.ros.conversions import image_to_msg, rgb8_from_msg
    rgb = np.random.default_rng(0).integers(0, 255, (4, 5, 3), dtype=np.uint8)
    np.testing.assert_array_equal(rgb8_from_msg(_image_msg(rgb)), rgb)
    np.testing.assert_array_equal(rgb8_from_msg(_image_msg(rgb, encoding='bgr8')), rgb)
    back = image_to_msg(rgb, 'rgb8', 5, 'cam')
    assert back.encoding == 'rgb8' and back.step == 15
    np.testing.assert_array_equal(rgb8_from_msg(back), rgb)


def test_detections_message_round_trip():
    from std_msgs.msg import Header

    from object_boost.classifier import imagenet_categories
    from object_boost.detector import Detections
    from object_boost.ros.conversions import (
        DetectionMessageError,
        detections_from_msg,
        detections_to_msg,
    )
    rng = np.random.default_rng(3)
    before = rng.dirichlet(np.ones(1000), size=3)
    after = rng.dirichlet(np.ones(1000), size=3)
    boxes = np.array([[1, 2, 30, 40], [5, 5, 9, 9], [0, 0, 64, 48]], float)
    det = Detections(boxes, np.array([0.5, np.nan, 0.1]), before, after,
                     imagenet_categories(), 'kitchen')
    msg = detections_to_msg(det, 5, Header(frame_id='cam'))
    assert msg.width == 3 and msg.height == 1 and msg.point_step % 4 == 0
    assert [f.name for f in msg.fields][:5] == ['x0', 'y0', 'x1', 'y1', 'proposal_score']
    rec = detections_from_msg(msg)
    np.testing.assert_array_equal(np.stack([rec['x0'], rec['y0'], rec['x1'], rec['y1']], 1),
                                  boxes)
    top = det.top(5)
    np.testing.assert_array_equal(rec['class_before'], top.before)
    np.testing.assert_array_equal(rec['class_after'], top.after)
    np.testing.assert_allclose(rec['score_after'], top.after_p, rtol=1e-6)
    assert rec['boosted'].tolist() == [1, 1, 1] and np.isnan(rec['proposal_score'][1])
    one = detections_from_msg(detections_to_msg(det, 1, Header()))
    assert one['class_after'].tolist() == top.after[:, 0].tolist()
    empty = detections_to_msg(Detections(np.zeros((0, 4)), np.zeros(0), np.zeros((0, 1000)),
                                         np.zeros((0, 1000)), imagenet_categories()), 5,
                              Header())
    assert empty.width == 0 and len(detections_from_msg(empty)) == 0
    msg.data = msg.data[:-4]
    with pytest.raises(DetectionMessageError, match='data bytes'):
        detections_from_msg(msg)


# -- the node ---------------------------------------------------------------------------------

def test_node_refuses_to_start_without_weights(ros_context, capsys):
    from object_boost.classifier import ClassifierUnavailable
    from object_boost.ros.object_booster import ObjectBoosterNode, main
    with pytest.raises(ClassifierUnavailable, match='no object classifier weights configured'):
        ObjectBoosterNode(context=ros_context)
    with pytest.raises(SystemExit) as stop:
        main(['--ros-args', '-r', '__node:=object_booster_nostart'])
    assert stop.value.code == 1
    assert 'object_booster: cannot start: no object classifier weights' in \
        capsys.readouterr().err


def test_node_publishes_boosted_detections_and_survives_bad_input(ros_context):
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.node import Node
    from rclpy.parameter import Parameter
    from rclpy.qos import qos_profile_sensor_data
    from sensor_msgs.msg import Image, JointState, PointCloud2

    from object_boost.classifier import imagenet_categories
    from object_boost.proposals import box_iou
    from object_boost.ros.conversions import detections_from_msg
    from object_boost.ros.object_booster import ObjectBoosterNode
    from semantic_perception.common.posterior import PlacePosterior
    from semantic_perception.ros.conversions import posterior_to_msg, stamp_to_ns

    fake = FakeClassifier(KITCHEN_CONFUSIONS)
    objects = [REFRIGERATOR, MICROWAVE, COFFEE_MUG]
    image, boxes = make_scene(7, width=320, height=240, count=3,
                              colours=[fake.palette[w] for w in objects])
    node = ObjectBoosterNode(classifier=fake, context=ros_context, parameter_overrides=[
        Parameter('domain', value='office'), Parameter('max_boxes', value=30),
        Parameter('max_posterior_age_s', value=1.0)])
    peer = Node('peer', context=ros_context)
    detections, annotated = [], []
    peer.create_subscription(PointCloud2, 'detections', detections.append, 10)
    peer.create_subscription(Image, 'detections/image', annotated.append, 10)
    image_pub = peer.create_publisher(Image, 'image', qos_profile_sensor_data)
    post_pub = peer.create_publisher(JointState, 'place_posterior', 10)
    stamp = 1_700_000_000_000_000_000
    kitchen = PlacePosterior(stamp, 'camera', ('office', 'corridor', 'kitchen',
                                               'conference_room', 'lobby'),
                             np.array([0.1, 0.05, 0.75, 0.05, 0.05]))
    executor = SingleThreadedExecutor(context=ros_context)
    executor.add_node(node)
    executor.add_node(peer)
    try:
        # no posterior yet: published, but not boosted
        assert spin_until(executor, lambda: bool(detections),
                          each=lambda: image_pub.publish(_image_msg(image, stamp)))
        assert detections_from_msg(detections[-1])['boosted'].tolist() == \
            [0] * detections[-1].width
        assert node.health.counts['unboosted_images'] >= 1

        assert spin_until(executor, lambda: node.health.counts['place_posterior'] > 0,
                          each=lambda: post_pub.publish(posterior_to_msg(kitchen)))
        boosted_stamp = stamp + 10**8  # images are told apart by their stamps

        def arrived(stamp_ns):
            return lambda: any(stamp_to_ns(m.header.stamp) == stamp_ns for m in detections)
        assert spin_until(executor, arrived(boosted_stamp), each=lambda: image_pub.publish(
            _image_msg(image, boosted_stamp, 'bgr8')))
        msg = next(m for m in detections if stamp_to_ns(m.header.stamp) == boosted_stamp)
        assert msg.header.frame_id == 'camera'
        rec = detections_from_msg(msg)
        assert 0 < len(rec) <= 30 and rec['boosted'].all()
        cats = imagenet_categories()
        found = np.stack([rec['x0'], rec['y0'], rec['x1'], rec['y1']], 1).astype(float)
        for wnid, box in zip(objects, boxes):
            best = int(np.argmax(box_iou(box, found)))
            assert box_iou(box, found)[best] >= 0.7
            assert cats.names[rec['class_before'][best, 0]] == KITCHEN_CONFUSIONS[wnid][0]
            assert cats.names[rec['class_after'][best, 0]] == wnid
        assert spin_until(executor, lambda: bool(annotated))
        assert (annotated[-1].height, annotated[-1].width) == (240, 320)

        # bad input is rejected and counted; the node keeps working
        bad = _image_msg(image, stamp)
        bad.encoding = '32FC1'
        assert spin_until(executor, lambda: node.health.rejected['bad_image'] > 0,
                          each=lambda: image_pub.publish(bad))
        garage = posterior_to_msg(PlacePosterior(stamp, 'camera', ('kitchen', 'garage'),
                                                 np.array([0.5, 0.5])))
        assert spin_until(executor, lambda: node.health.rejected['missing_prior'] > 0,
                          each=lambda: post_pub.publish(garage))
        nan = posterior_to_msg(kitchen)
        nan.position[0] = float('nan')
        assert spin_until(executor, lambda: node.health.rejected['bad_posterior'] > 0,
                          each=lambda: post_pub.publish(nan))
        # a posterior older than max_posterior_age_s is not applied
        late = stamp + 5 * 10**9
        assert spin_until(executor, arrived(late),
                          each=lambda: image_pub.publish(_image_msg(image, late)))
        msg = next(m for m in detections if stamp_to_ns(m.header.stamp) == late)
        assert not detections_from_msg(msg)['boosted'].any()
        assert node.health.counts['images'] >= 3
    finally:
        executor.shutdown()
        peer.destroy_node()
        node.destroy_node()
