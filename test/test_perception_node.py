"""Node place_categorizer through the real middleware: Image in, posterior and label out, bad
images counted while the node keeps running, compressed transport, reset service."""

from __future__ import annotations

import cv2
import numpy as np
import pytest
from conftest import spin_until
from perception_fixtures import small_caffenet

from semantic_perception.common.labels import load_label_set
from semantic_perception.network import caffe_io

pytestmark = pytest.mark.ros


@pytest.fixture(scope='module')
def weights(tmp_path_factory):
    path = tmp_path_factory.mktemp('node') / 'places205.caffemodel'
    caffe_io.write_caffemodel(small_caffenet(205, seed=21), path)
    return path


def _setup(ros_context, weights, **params):
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.node import Node
    from rclpy.parameter import Parameter

    from semantic_perception.ros.place_categorizer import PlaceCategorizerNode

    overrides = [Parameter('weights', value=str(weights)), Parameter('domain', value='office'),
                 Parameter('max_rate_hz', value=0.0)]
    overrides += [Parameter(k, value=v) for k, v in params.items()]
    node = PlaceCategorizerNode(context=ros_context, parameter_overrides=overrides)
    peer = Node('camera', context=ros_context)
    executor = SingleThreadedExecutor(context=ros_context)
    executor.add_node(node)
    executor.add_node(peer)
    return node, peer, executor


def _image_msg(rgb: np.ndarray, stamp_s: int, encoding: str = 'rgb8'):
    from semantic_perception.ros.conversions import image_to_msg
    return image_to_msg(rgb, encoding, stamp_s * 1_000_000_000, 'camera_optical')


def test_image_in_posterior_out(ros_context, weights):
    from rclpy.qos import qos_profile_sensor_data
    from sensor_msgs.msg import Image
    from std_msgs.msg import String

    from semantic_perception.ros.conversions import PLACE_POSTERIOR_MSG, posterior_from_msg

    node, peer, executor = _setup(ros_context, weights, publish_overlay=True)
    posteriors, labels, overlays = [], [], []
    peer.create_subscription(PLACE_POSTERIOR_MSG, 'place_posterior',
                             lambda m: posteriors.append(posterior_from_msg(m)), 10)
    peer.create_subscription(String, 'place_label', lambda m: labels.append(m.data), 10)
    peer.create_subscription(Image, 'place_overlay', overlays.append, 10)
    pub = peer.create_publisher(Image, 'image', qos_profile_sensor_data)
    rgb = np.random.default_rng(0).integers(0, 256, (120, 160, 3), dtype=np.uint8)
    try:
        desc = node.describe_parameter('stay_probability')
        assert desc.description and desc.read_only
        assert desc.floating_point_range[0].to_value < 1.0
        assert 'squeeze' in node.describe_parameter('preprocessing_mode').additional_constraints
        assert spin_until(executor, lambda: posteriors and labels and overlays,
                          each=lambda: pub.publish(_image_msg(rgb, 5)))
        post = posteriors[-1]
        assert post.labels == load_label_set(domain='office').names
        assert post.stamp_ns == 5_000_000_000 and post.frame_id == 'camera_optical'
        assert post.likelihood is not None and labels[-1] == post.map_label
        assert (post.domain, post.source) == ('office', 'places205_caffenet')
        assert overlays[-1].encoding == 'rgb8' and overlays[-1].width == 160

        # a wrong encoding is counted and logged; the node keeps working
        bad = _image_msg(rgb, 6)
        bad.encoding = '32FC1'
        count = len(posteriors)
        assert spin_until(executor, lambda: node.health.rejected['image'] > 0,
                          each=lambda: pub.publish(bad))
        assert 'unsupported image encoding' in node.health.last_problem['image']
        short = _image_msg(rgb, 7)
        short.data = bytes(short.data)[:1000]
        assert spin_until(executor, lambda: node.health.rejected['image'] > 1,
                          each=lambda: pub.publish(short))
        assert 'data has 1000 bytes' in node.health.last_problem['image']
        grey = _image_msg(rgb[:, :, 0].copy(), 8, 'mono8')
        assert spin_until(executor,
                          lambda: any(p.stamp_ns == 8_000_000_000 for p in posteriors[count:]),
                          each=lambda: pub.publish(grey))
    finally:
        executor.shutdown()
        node.destroy_node()
        peer.destroy_node()


def test_compressed_transport_and_reset_service(ros_context, weights):
    from rclpy.qos import qos_profile_sensor_data
    from sensor_msgs.msg import CompressedImage
    from std_srvs.srv import Trigger

    from semantic_perception.ros.conversions import PLACE_POSTERIOR_MSG, posterior_from_msg

    node, peer, executor = _setup(ros_context, weights, image_transport='compressed',
                                  max_rate_hz=50.0)
    posteriors = []
    peer.create_subscription(PLACE_POSTERIOR_MSG, 'place_posterior',
                             lambda m: posteriors.append(posterior_from_msg(m)), 10)
    pub = peer.create_publisher(CompressedImage, 'image/compressed', qos_profile_sensor_data)
    client = peer.create_client(Trigger, 'place_categorizer/reset')
    rgb = np.random.default_rng(1).integers(0, 256, (90, 120, 3), dtype=np.uint8)
    ok, jpeg = cv2.imencode('.jpg', rgb[:, :, ::-1])
    msg = CompressedImage(format='jpeg', data=jpeg.tobytes())
    msg.header.frame_id = 'cam'
    try:
        assert spin_until(executor, lambda: len(posteriors) >= 3, each=lambda: pub.publish(msg))
        assert not np.allclose(posteriors[-1].probabilities,
                               load_label_set(domain='office').prior)
        assert client.wait_for_service(timeout_sec=5.0)
        # let images still in flight be processed, so none updates the filter after the reset
        spin_until(executor, lambda: False, timeout_s=0.3)
        future = client.call_async(Trigger.Request())
        assert spin_until(executor, future.done)
        assert future.result().success
        np.testing.assert_allclose(node.categorizer.filter.posterior,
                                   load_label_set(domain='office').prior)
        garbage = CompressedImage(format='jpeg', data=b'\xff\xd8 not a jpeg')
        assert spin_until(executor, lambda: node.health.rejected['image'] > 0,
                          each=lambda: pub.publish(garbage))
    finally:
        executor.shutdown()
        node.destroy_node()
        peer.destroy_node()


def test_missing_weights_fail_at_start_with_a_clear_error(ros_context, tmp_path):
    from rclpy.parameter import Parameter

    from semantic_perception.network import ModelFileError
    from semantic_perception.ros.place_categorizer import PlaceCategorizerNode

    with pytest.raises(ModelFileError, match='no weight file given'):
        PlaceCategorizerNode(context=ros_context)
    with pytest.raises(ModelFileError, match='not found'):
        PlaceCategorizerNode(context=ros_context, parameter_overrides=[
            Parameter('weights', value=str(tmp_path / 'none.caffemodel'))])


def _broken_forest_bytes(good: bytes) -> bytes:
    """A forest file whose metadata member is not in .npy format."""
    import io
    import zipfile
    out = io.BytesIO()
    with zipfile.ZipFile(io.BytesIO(good)) as src, zipfile.ZipFile(out, 'w') as dst:
        for info in src.infolist():
            dst.writestr(info.filename,
                         b'garbage' if info.filename == 'metadata.npy' else src.read(info))
    return out.getvalue()


def test_broken_classifier_files_are_skipped_and_diagnosed(ros_context, weights, tmp_path):
    from semantic_perception.forests import (
        ForestParams,
        forest_to_bytes,
        save_forest,
        train_forest,
    )

    rng = np.random.default_rng(3)
    good = train_forest('elevator', rng.normal(1, 1, (20, 32)), rng.normal(0, 1, (40, 32)),
                        ForestParams(n_trees=3))
    save_forest(good, tmp_path)
    (tmp_path / 'broken.forest.npz').write_bytes(_broken_forest_bytes(forest_to_bytes(good)))
    node, peer, executor = _setup(ros_context, weights, classifier_dir=str(tmp_path),
                                  classifier_poll_period_s=0.1)
    try:
        # the node started, loaded the good forest and counted the broken one
        assert set(node.classifiers.forests) == {'elevator'}
        assert node.health.rejected['classifier'] == 1
        assert 'broken.forest.npz' in node.health.last_problem['classifier']
        values = {kv.key: kv.value for kv in node.health.status().values}
        assert values['rejected/classifier'] == '1'
        # a file broken while running is reported once, by the periodic rescan
        (tmp_path / 'cut.forest.npz').write_bytes(forest_to_bytes(good)[:50])
        assert spin_until(executor, lambda: node.health.rejected['classifier'] >= 2)
        assert 'cut.forest.npz' in node.health.last_problem['classifier']
        for _ in range(5):
            executor.spin_once(timeout_sec=0.1)
        assert node.health.rejected['classifier'] == 2
        assert set(node.classifiers.forests) == {'elevator'}
    finally:
        executor.shutdown()
        node.destroy_node()
        peer.destroy_node()


def test_start_up_warm_up_leaves_the_filter_alone(ros_context, weights, monkeypatch):
    """``warm_up`` (default true) classifies one synthetic frame at start-up: timed, the
    filter still at its prior; a failing warm-up does not stop the node; false skips it."""
    from semantic_perception.categorizer import PlaceCategorizer

    node, peer, executor = _setup(ros_context, weights)
    try:
        assert node.warm_up_s is not None and node.warm_up_s > 0
        warmed = node.categorizer.filter.posterior.copy()
        node.categorizer.reset()
        np.testing.assert_array_equal(warmed, node.categorizer.filter.posterior)
    finally:
        executor.shutdown()
        node.destroy_node()
        peer.destroy_node()

    def broken(self, *args, **kwargs):
        raise RuntimeError('no backend')

    monkeypatch.setattr(PlaceCategorizer, 'warm_up', broken)
    node, peer, executor = _setup(ros_context, weights)
    try:
        assert node.warm_up_s is None and node.categorizer is not None
    finally:
        executor.shutdown()
        node.destroy_node()
        peer.destroy_node()
    monkeypatch.undo()
    calls = []
    monkeypatch.setattr(PlaceCategorizer, 'warm_up', lambda self, *a: calls.append(1) or 0.1)
    node, peer, executor = _setup(ros_context, weights, warm_up=False)
    try:
        assert node.warm_up_s is None and calls == []
    finally:
        executor.shutdown()
        node.destroy_node()
        peer.destroy_node()
