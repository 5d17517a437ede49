"""Node ``object_booster``: object proposals classified by an ImageNet AlexNet and re-weighted
by the object prior of the current place (paper eq. 6).

Subscribes ``image`` (sensor_msgs/Image) and ``place_posterior`` (semantic_nav_msgs/
PlacePosterior, see docs/interfaces.md); publishes ``detections`` (vision_msgs/Detection2DArray,
the boosted top-k per box), ``detections/boost`` (semantic_nav_msgs/BoostedDetectionArray, the
top-k before and after the boost; both in ``object_boost.ros.conversions``) and
``detections/image`` (sensor_msgs/Image, rgb8, boxes and labels drawn). Parameters are declared
with descriptors; their defaults come from ``config/object_boost.yaml``.

The classifier comes from :func:`object_boost.classifier.load_classifier` (the perception
package's AlexNet loaders): without configured weights the node refuses to start with a message
saying why. Tests inject a classifier through the constructor.
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

from rclpy.node import Node
from rclpy.qos import qos_profile_sensor_data
from semantic_nav_msgs.msg import BoostedDetectionArray
from sensor_msgs.msg import Image
from vision_msgs.msg import Detection2DArray

from object_boost.annotate import annotate
from object_boost.classifier import (
    DEVICES,
    FORMATS,
    IMAGENET_CLASSES,
    INFERENCE_MODES,
    PRECISIONS,
    PREPROCESSING_MODES,
    ClassifierError,
    ClassifierSpec,
    ClassifierUnavailable,
    ObjectClassifier,
    imagenet_categories,
    load_classifier,
)
from object_boost.config import load_object_boost_config
from object_boost.detector import ObjectBooster
from object_boost.priors import (
    MODES,
    MissingPriorError,
    PriorTableError,
    build_place_priors,
    load_prior_table,
)
from object_boost.proposals import ProposalError
from object_boost.ros.conversions import detections_to_msgs
from semantic_perception.categories import CategoryFileError
from semantic_perception.common.config import ConfigError
from semantic_perception.common.labels import load_label_set
from semantic_perception.common.posterior import PlacePosterior, PosteriorError
from semantic_perception.images import ImageError
from semantic_perception.ros.conversions import (
    PLACE_POSTERIOR_MSG,
    image_to_msg,
    posterior_from_msg,
    rgb8_from_msg,
    stamp_to_ns,
)
from semantic_perception.ros.node_tools import (
    NodeHealth,
    Param,
    declare_parameters,
    run_node,
    warm_up_failed,
)

NODE_NAME = 'object_booster'
#: Errors that mean "this configuration cannot run": the node refuses to start.
STARTUP_ERRORS = (ClassifierUnavailable, ClassifierError, ConfigError, PriorTableError,
                  MissingPriorError, CategoryFileError, FileNotFoundError, ValueError)


#: Input errors -> the NodeHealth kind they are counted under (the node keeps running).
_REJECTIONS = ((ImageError, 'bad_image'), (ProposalError, 'bad_image'),
               (PosteriorError, 'bad_posterior'), (MissingPriorError, 'missing_prior'),
               (ClassifierError, 'classifier'))


def _path(value: str) -> Path | None:
    return Path(value) if value else None


_FIRST_PARAMS = (
    Param('config_file', '', 'object_boost YAML; empty = the shipped config/object_boost.yaml',
          read_only=True),
    Param('places_file', '', 'places YAML; empty = the shipped config/places.yaml',
          read_only=True),
    Param('domain', '', "place domain; empty = places.yaml's default_domain", read_only=True),
)


def node_params() -> list[Param]:
    """The node's parameters with the defaults of the shipped config/object_boost.yaml."""
    return [*_FIRST_PARAMS, *_config_params(load_object_boost_config())]


def _config_params(config) -> list[Param]:
    """The parameters whose defaults come from the object_boost config."""
    spec = config.classifier
    return [
        Param('prior_table', str(config.priors.table or ''),
              'object prior table; empty = the shipped NYU 40-class table', read_only=True),
        Param('default_probability', config.priors.default_probability,
              'prior of ImageNet classes absent from the place (< 1/1000)', min=1e-12,
              max=1.0 / IMAGENET_CLASSES * 0.999999, read_only=True),
        Param('mode', config.priors.mode, 'map: eq. (6) with the MAP place; soft: '
              'prior marginalised over the place posterior', choices=MODES),
        Param('weights', str(spec.weights or ''), 'ImageNet AlexNet weights: '
              'alexnet-owt-*.pth or bvlc_reference_caffenet.caffemodel', read_only=True),
        Param('format', spec.format, 'weights format', choices=FORMATS, read_only=True),
        Param('prototxt', str(spec.prototxt or ''), 'Caffe deploy .prototxt', read_only=True),
        Param('categories', str(spec.categories or ''), 'category file; empty = the '
              'shipped synset_words.txt', read_only=True),
        Param('mean', spec.mean, '"B,G,R" mean or .binaryproto; empty = the weights\' '
              'convention', read_only=True),
        Param('device', spec.device, 'cpu or cuda', choices=DEVICES, read_only=True),
        Param('batch_size', spec.batch_size, 'crops per forward pass', min=1, max=4096,
              read_only=True),
        Param('precision', spec.precision, 'float32 (exact), bfloat16, or auto (bfloat16 '
              'where the CPU computes it natively, else float32)', choices=PRECISIONS,
              read_only=True),
        Param('inference', spec.inference, 'exact: every box crop through the whole '
              'network; shared_trunk: conv trunk once per image (faster, approximate)',
              choices=INFERENCE_MODES, read_only=True),
        Param('preprocessing', spec.preprocessing, "per-crop recipe; auto = the weights' "
              'reference recipe', choices=PREPROCESSING_MODES, read_only=True),
        Param('max_boxes', config.proposals.max_boxes, 'proposals classified per image',
              min=1, max=10000, read_only=True),
        Param('top_k', config.detections.top_k, 'classes published per box, before '
              'and after boosting', min=1, max=IMAGENET_CLASSES, read_only=True),
        Param('max_posterior_age_s', 5.0, 'use a place posterior only if its stamp is '
              'within this of the image stamp [s]; 0 = any age', min=0.0, max=1e6),
        Param('annotated_boxes', 10, 'boxes drawn on detections/image; 0 = do not '
              'publish it', min=0, max=1000),
        Param('warm_up', True, 'at start-up, detect objects in one synthetic scene (about '
              'one frame\'s time): the first frame of a process loads the compiled kernels '
              'and is not paid on the first camera frame', read_only=True),
    ]


class ObjectBoosterNode(Node):
    """See the module docstring. ``classifier`` is for tests and embedding; the console
    script always builds it from the parameters."""

    def __init__(self, classifier: ObjectClassifier | None = None, **kwargs):
        super().__init__(NODE_NAME, **kwargs)
        first = declare_parameters(self, _FIRST_PARAMS)
        config = load_object_boost_config(first['config_file'] or None)
        values = declare_parameters(self, _config_params(config))
        self._mode = values['mode']
        self._top_k = values['top_k']
        self._max_age_ns = int(values['max_posterior_age_s'] * 1e9)
        self._annotated_boxes = values['annotated_boxes']
        labels = load_label_set(first['places_file'] or None, first['domain'] or None)
        table = load_prior_table(values['prior_table'] or None)
        priors = build_place_priors(table, config.place_scenes(labels),
                                    imagenet_categories().names,
                                    values['default_probability'])
        if classifier is None:
            classifier = load_classifier(ClassifierSpec(
                weights=_path(values['weights']), format=values['format'],
                prototxt=_path(values['prototxt']), categories=_path(values['categories']),
                mean=values['mean'], device=values['device'],
                batch_size=values['batch_size'], precision=values['precision'],
                inference=values['inference'], preprocessing=values['preprocessing'],
                trunk_sides=config.classifier.trunk_sides))  # config file only
        max_boxes = values['max_boxes']
        proposals = config.proposals.with_max_boxes(max_boxes)
        self._booster = ObjectBooster(classifier, priors, proposals, config.detections,
                                      values['batch_size'], self._mode)
        self._posterior: PlacePosterior | None = None
        self.health = NodeHealth(self)
        self._detections_pub = self.create_publisher(Detection2DArray, 'detections', 10)
        self._boost_pub = self.create_publisher(BoostedDetectionArray, 'detections/boost', 10)
        self._image_pub = self.create_publisher(Image, 'detections/image', 1)
        self.create_subscription(PLACE_POSTERIOR_MSG, 'place_posterior', self._on_posterior,
                                 10)
        self.create_subscription(Image, 'image', self._on_image, qos_profile_sensor_data)
        self.add_on_set_parameters_callback(self._on_set_parameters)
        self.warm_up_s: float | None = None
        if values['warm_up']:
            self._warm_up()
        self.get_logger().info(
            f'domain {labels.domain!r} ({len(labels)} places), prior table {table.source} '
            f'({table.level}), mode {self._mode}, up to {max_boxes} boxes per image')

    def _warm_up(self) -> None:
        """:meth:`ObjectBooster.warm_up`, its messages and annotation built once (not
        published); a failure is logged and the node starts anyway."""
        from std_msgs.msg import Header

        try:
            seconds, image, found = self._booster.warm_up()
            detections_to_msgs(found, self._top_k, Header(frame_id='camera'))
            if self._annotated_boxes > 0:
                annotate(image, found, self._annotated_boxes)
        except Exception as exc:
            warm_up_failed(self, exc, 'the first frame will be slower')
            return
        self.warm_up_s = seconds
        self.get_logger().info(f'warmed up in {seconds:.2f} s: {len(found)} boxes of a '
                               'synthetic scene')

    def _on_set_parameters(self, params):
        from rcl_interfaces.msg import SetParametersResult
        for p in params:
            if p.name == 'mode' and p.value not in MODES:
                return SetParametersResult(successful=False,
                                           reason=f'mode must be one of {", ".join(MODES)}')
        for p in params:
            if p.name == 'mode':
                self._mode = p.value
            elif p.name == 'max_posterior_age_s':
                self._max_age_ns = int(p.value * 1e9)
            elif p.name == 'annotated_boxes':
                self._annotated_boxes = int(p.value)
        return SetParametersResult(successful=True)

    def _reject(self, exc: Exception) -> None:
        kind = next(k for t, k in _REJECTIONS if isinstance(exc, t))
        self.health.reject(kind, str(exc))

    def _on_posterior(self, msg) -> None:
        try:
            posterior = posterior_from_msg(msg)
            self._booster.priors.prior(posterior.labels, posterior.probabilities, 'map')
        except (PosteriorError, MissingPriorError) as exc:
            self._reject(exc)
            return
        self._posterior = posterior
        self.health.ok('place_posterior')

    def _current_posterior(self, stamp_ns: int) -> PlacePosterior | None:
        post = self._posterior
        if post is None:
            return None
        if self._max_age_ns and abs(stamp_ns - post.stamp_ns) > self._max_age_ns:
            return None
        return post

    def _on_image(self, msg: Image) -> None:
        start = time.perf_counter()
        try:
            stamp_ns = stamp_to_ns(msg.header.stamp)
            if stamp_ns < 0:
                raise ImageError(f'negative image stamp ({msg.header.stamp.sec} s)')
            rgb = rgb8_from_msg(msg)
            posterior = self._current_posterior(stamp_ns)
            result = self._booster.detect(rgb, posterior=posterior, mode=self._mode)
            array, boost = detections_to_msgs(result, self._top_k, msg.header)
            self._detections_pub.publish(array)
            self._boost_pub.publish(boost)
            if self._annotated_boxes > 0:
                drawn = annotate(rgb, result, self._annotated_boxes)
                self._image_pub.publish(image_to_msg(drawn, 'rgb8', stamp_ns,
                                                     msg.header.frame_id))
        except tuple(t for t, _ in _REJECTIONS) as exc:
            self._reject(exc)
            return
        except Exception as exc:  # torch, OpenCV, memory: never stop the node for one image
            self.health.unexpected('image', exc)
            return
        self.health.ok('images')
        if not result.boosted:
            self.health.ok('unboosted_images')
        self.health.ok('boxes', len(result))
        if result.discarded:
            self.health.ok('discarded_boxes', result.discarded)
        self.get_logger().debug(f'{len(result)} boxes in {time.perf_counter() - start:.3f} s')


def main(args: list[str] | None = None) -> None:
    try:
        run_node(ObjectBoosterNode, args)
    except STARTUP_ERRORS as exc:
        print(f'{NODE_NAME}: cannot start: {exc}', file=sys.stderr)
        sys.exit(1)


if __name__ == '__main__':
    main()
