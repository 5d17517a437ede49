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


def _detections(place='kitchen', n=3, seed=3):
    from object_boost.classifier import imagenet_categories
    from object_boost.detector import Detections
    rng = np.random.default_rng(seed)
    boxes = np.array([[1, 2, 30, 40], [5, 5, 9, 9], [0.5, 0, 64, 48.25]], float)[:n]
    before = rng.dirichlet(np.ones(1000), size=n)
    after = rng.dirichlet(np.ones(1000), size=n) if place else before   # as the detector does
    return Detections(boxes, np.array([0.5, np.nan, 0.1])[:n], before, after,
                      imagenet_categories(), place)


def test_detection2d_array_content():
    from std_msgs.msg import Header
    from vision_msgs.msg import Detection2DArray

    from object_boost.ros.conversions import detections_to_msgs
    from semantic_perception.ros.conversions import ns_to_stamp
    det = _detections()
    header = Header(stamp=ns_to_stamp(1_700_000_000_500_000_000), frame_id='cam')
    array, _ = detections_to_msgs(det, 5, header)
    assert isinstance(array, Detection2DArray) and array.header == header
    assert len(array.detections) == 3
    top = det.top(5)
    names = det.categories.names
    for i, (d, (x0, y0, x1, y1)) in enumerate(zip(array.detections, det.boxes)):
        assert d.header == header and d.id == ''
        assert (d.bbox.center.position.x, d.bbox.center.position.y) == ((x0 + x1) / 2,
                                                                        (y0 + y1) / 2)
        assert (d.bbox.size_x, d.bbox.size_y, d.bbox.center.theta) == (x1 - x0, y1 - y0, 0.0)
        # results: the top-k after the boost, best first, wnids and boosted probabilities
        assert [r.hypothesis.class_id for r in d.results] == [names[c] for c in top.after[i]]
        assert [r.hypothesis.score for r in d.results] == top.after_p[i].tolist()
        assert d.results[0].hypothesis.score == det.after[i].max()
        assert all(r.pose.pose.orientation.w == 1.0 for r in d.results)  # pose unused
    assert array.detections[0].results[0].hypothesis.class_id.startswith('n')
    # not boosted: the classifier's own top-k
    plain, boost = detections_to_msgs(_detections(place=None), 5, header)
    assert [r.hypothesis.class_id for r in plain.detections[0].results] == \
        [names[c] for c in _detections(place=None).top(5).before[0]]
    assert not boost.boosted and boost.place == ''


def test_boosted_detection_array_and_decoders():
    from std_msgs.msg import Header

    from object_boost.ros.conversions import (
        DetectionMessageError,
        boost_from_msg,
        detections_from_msg,
        detections_to_msgs,
    )
    det = _detections()
    array, boost = detections_to_msgs(det, 5, Header(frame_id='cam'))
    assert boost.boosted and boost.place == 'kitchen' and boost.header.frame_id == 'cam'
    top = det.top(5)
    names = np.array(det.categories.names, dtype=object)
    one = boost.detections[0]
    assert list(one.classes_before) == names[top.before[0]].tolist()
    np.testing.assert_allclose(one.scores_after, top.after_p[0], rtol=1e-6)   # float32
    assert one.bbox == array.detections[0].bbox
    decoded = boost_from_msg(boost)
    assert len(decoded) == 3 and decoded.frame_id == 'cam' and decoded.boosted
    np.testing.assert_allclose(decoded.boxes, det.boxes)
    np.testing.assert_array_equal(decoded.classes_before, names[top.before])
    np.testing.assert_array_equal(decoded.classes_after, names[top.after])
    np.testing.assert_allclose(decoded.scores_before, top.before_p, rtol=1e-6)
    assert decoded.proposal_scores[0] == np.float32(0.5) and np.isnan(decoded.proposal_scores[1])
    from_array = detections_from_msg(array)
    np.testing.assert_allclose(from_array.boxes, det.boxes)
    np.testing.assert_array_equal(from_array.classes_after, names[top.after])
    np.testing.assert_array_equal(from_array.scores_after, top.after_p)       # float64: exact
    assert from_array.classes_before is None and from_array.boosted is None
    # the soft prior is named "soft"; top-1 works; no boxes gives empty messages
    _, soft = detections_to_msgs(_detections(place='soft:kitchen'), 1, Header())
    assert soft.place == 'soft' and all(len(d.classes_after) == 1 for d in soft.detections)
    empty_array, empty_boost = detections_to_msgs(_detections(n=0), 5, Header())
    assert len(detections_from_msg(empty_array)) == 0 == len(boost_from_msg(empty_boost))
    boost.detections[1].scores_before = boost.detections[1].scores_before[:2]
    with pytest.raises(DetectionMessageError, match='detection 1: 5 classes but 2 scores'):
        boost_from_msg(boost)
    array.detections[2].results = array.detections[2].results[:3]
    with pytest.raises(DetectionMessageError, match=r'different numbers of classes \(\[3, 5\]\)'):
        detections_from_msg(array)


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
    from semantic_nav_msgs.msg import BoostedDetectionArray
    from sensor_msgs.msg import Image
    from vision_msgs.msg import Detection2DArray

    from object_boost.proposals import box_iou
    from object_boost.ros.conversions import boost_from_msg, detections_from_msg
    from object_boost.ros.object_booster import ObjectBoosterNode
    from semantic_perception.common.posterior import PlacePosterior
    from semantic_perception.ros.conversions import (
        PLACE_POSTERIOR_MSG,
        posterior_to_msg,
        stamp_to_ns,
    )

    fake = FakeClassifier(KITCHEN_CONFUSIONS)
    objects = [REFRIGERATOR, MICROWAVE, COFFEE_MUG]
    image, boxes = make_scene(7, width=320, height=240, count=3,
                              colours=[fake.palette[w] for w in objects])
    node = ObjectBoosterNode(classifier=fake, context=ros_context, parameter_overrides=[
        Parameter('domain', value='office'), Parameter('max_boxes', value=30),
        Parameter('max_posterior_age_s', value=1.0)])
    peer = Node('peer', context=ros_context)
    detections, boosts, annotated = [], [], []
    peer.create_subscription(Detection2DArray, 'detections', detections.append, 10)
    peer.create_subscription(BoostedDetectionArray, 'detections/boost', boosts.append, 10)
    peer.create_subscription(Image, 'detections/image', annotated.append, 10)
    image_pub = peer.create_publisher(Image, 'image', qos_profile_sensor_data)
    post_pub = peer.create_publisher(PLACE_POSTERIOR_MSG, 'place_posterior', 10)
    stamp = 1_700_000_000_000_000_000
    kitchen = PlacePosterior(stamp, 'camera', ('office', 'corridor', 'kitchen',
                                               'conference_room', 'lobby'),
                             np.array([0.1, 0.05, 0.75, 0.05, 0.05]))
    executor = SingleThreadedExecutor(context=ros_context)
    executor.add_node(node)
    executor.add_node(peer)
    try:
        # no posterior yet: published, but not boosted
        assert spin_until(executor, lambda: bool(detections) and bool(boosts),
                          each=lambda: image_pub.publish(_image_msg(image, stamp)))
        assert not boosts[-1].boosted and boosts[-1].place == ''
        assert len(boosts[-1].detections) == len(detections[-1].detections) > 0
        assert node.health.counts['unboosted_images'] >= 1

        assert spin_until(executor, lambda: node.health.counts['place_posterior'] > 0,
                          each=lambda: post_pub.publish(posterior_to_msg(kitchen)))
        boosted_stamp = stamp + 10**8  # images are told apart by their stamps

        def stamped(messages, stamp_ns):
            return next((m for m in messages if stamp_to_ns(m.header.stamp) == stamp_ns), None)

        def arrived(stamp_ns):
            return lambda: stamped(detections, stamp_ns) and stamped(boosts, stamp_ns)
        assert spin_until(executor, arrived(boosted_stamp), each=lambda: image_pub.publish(
            _image_msg(image, boosted_stamp, 'bgr8')))
        msg = stamped(detections, boosted_stamp)
        assert msg.header.frame_id == 'camera'
        assert all(d.header == msg.header for d in msg.detections)
        rec = detections_from_msg(msg)
        boost = boost_from_msg(stamped(boosts, boosted_stamp))
        assert 0 < len(rec) <= 30 and boost.boosted and boost.place == 'kitchen'
        np.testing.assert_array_equal(rec.boxes, boost.boxes)
        np.testing.assert_array_equal(rec.classes_after, boost.classes_after)
        for wnid, box in zip(objects, boxes):
            best = int(np.argmax(box_iou(box, rec.boxes)))
            assert box_iou(box, rec.boxes)[best] >= 0.7
            assert boost.classes_before[best, 0] == KITCHEN_CONFUSIONS[wnid][0]
            assert rec.classes_after[best, 0] == wnid          # the boosted class, as class_id
            assert rec.scores_after[best, 0] > boost.scores_before[best, 1]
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
        nan.posterior[0] = float('nan')
        assert spin_until(executor, lambda: node.health.rejected['bad_posterior'] > 0,
                          each=lambda: post_pub.publish(nan))
        # a posterior older than max_posterior_age_s is not applied
        late = stamp + 5 * 10**9
        assert spin_until(executor, arrived(late),
                          each=lambda: image_pub.publish(_image_msg(image, late)))
        assert not stamped(boosts, late).boosted
        assert node.health.counts['images'] >= 3
    finally:
        executor.shutdown()
        peer.destroy_node()
        node.destroy_node()


def test_node_builds_the_chosen_default_classifier(ros_context, tmp_path):
    import torch
    from perception_fixtures import small_alexnet_state
    from rclpy.parameter import Parameter

    from object_boost.classifier import SharedTrunkClassifier
    from object_boost.ros.object_booster import ObjectBoosterNode
    weights = tmp_path / 'alexnet-owt-small.pth'
    torch.save(small_alexnet_state(1000, seed=2), weights)
    node = ObjectBoosterNode(context=ros_context, parameter_overrides=[
        Parameter('weights', value=str(weights)), Parameter('domain', value='office')])
    try:
        classifier = node._booster.classifier
        # exact per-crop, float32, the weights' reference recipe: the shipped default
        assert not isinstance(classifier, SharedTrunkClassifier)
        assert classifier.model.precision == 'float32' and classifier.recipe == 'torchvision'
        assert node.get_parameter('inference').value == 'exact'
    finally:
        node.destroy_node()
    node = ObjectBoosterNode(context=ros_context, parameter_overrides=[
        Parameter('weights', value=str(weights)), Parameter('domain', value='office'),
        Parameter('inference', value='shared_trunk')])
    try:
        assert isinstance(node._booster.classifier, SharedTrunkClassifier)
    finally:
        node.destroy_node()


def test_start_up_warm_up(ros_context, monkeypatch):
    """``warm_up`` (default true) detects objects in one synthetic scene at start-up (timed,
    its boxes classified); a failing warm-up does not stop the node; false skips it."""
    from rclpy.parameter import Parameter

    from object_boost.detector import ObjectBooster
    from object_boost.ros.object_booster import ObjectBoosterNode

    calls = []
    real = ObjectBooster.detect

    def counted(self, image, *args, **kwargs):
        calls.append(image.shape)
        return real(self, image, *args, **kwargs)

    monkeypatch.setattr(ObjectBooster, 'detect', counted)
    node = ObjectBoosterNode(classifier=FakeClassifier(KITCHEN_CONFUSIONS),
                             context=ros_context, parameter_overrides=[
                                 Parameter('domain', value='office'),
                                 Parameter('max_boxes', value=30)])
    try:
        assert calls == [(480, 640, 3)] and node.warm_up_s is not None and node.warm_up_s > 0
    finally:
        node.destroy_node()

    def broken(self, *args, **kwargs):
        raise RuntimeError('no kernels')

    monkeypatch.setattr(ObjectBooster, 'detect', broken)
    node = ObjectBoosterNode(classifier=FakeClassifier(KITCHEN_CONFUSIONS),
                             context=ros_context,
                             parameter_overrides=[Parameter('domain', value='office')])
    try:
        assert node.warm_up_s is None
    finally:
        node.destroy_node()
    calls.clear()
    monkeypatch.setattr(ObjectBooster, 'detect', counted)
    node = ObjectBoosterNode(classifier=FakeClassifier(KITCHEN_CONFUSIONS),
                             context=ros_context, parameter_overrides=[
                                 Parameter('domain', value='office'),
                                 Parameter('warm_up', value=False)])
    try:
        assert calls == [] and node.warm_up_s is None
    finally:
        node.destroy_node()
