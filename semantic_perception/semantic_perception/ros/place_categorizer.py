"""Node ``place_categorizer``: camera images in, filtered place posterior out.

Subscribes  ``image`` (sensor_msgs/Image) or ``image/compressed`` (sensor_msgs/CompressedImage),
            depth-1 best-effort: only the newest image is ever waiting.
Publishes   ``place_posterior`` (semantic_nav_msgs/PlacePosterior, see docs/interfaces.md),
            ``place_label`` (std_msgs/String, MAP class),
            ``place_overlay`` (sensor_msgs/Image rgb8, only with ``publish_overlay``),
            ``/diagnostics`` (NodeHealth).
Service     ``~/reset`` (std_srvs/Trigger): restart the filter from the domain prior.

All work is done by :class:`semantic_perception.categorizer.PlaceCategorizer`; this adapter
converts messages, limits the rate, watches the classifier directory and accounts for errors.
"""

from __future__ import annotations

import dataclasses
import sys
import time

from rclpy.node import Node
from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import CompressedImage, Image
from std_msgs.msg import String
from std_srvs.srv import Trigger

from semantic_perception.categorizer import PlaceCategorizer, build_categorizer
from semantic_perception.common.config import ConfigError
from semantic_perception.common.posterior import PosteriorError
from semantic_perception.forests import ForestError
from semantic_perception.images import ImageError
from semantic_perception.likelihood import LikelihoodError
from semantic_perception.network.errors import ModelFileError
from semantic_perception.overlay import draw_overlay
from semantic_perception.perception_config import (
    ARCHITECTURES,
    MEAN_MODES,
    MODES,
    PRECISIONS,
    TRANSPORTS,
    PerceptionConfig,
    load_perception_config,
)
from semantic_perception.ros.conversions import (
    PLACE_POSTERIOR_MSG,
    image_to_msg,
    label_to_msg,
    posterior_to_msg,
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

NODE_NAME = 'place_categorizer'
IMAGE_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1,
                       reliability=ReliabilityPolicy.BEST_EFFORT)


_CONFIG_FILE = Param('config_file', '', 'perception.yaml holding the defaults of every other '
                     'parameter (empty: the shipped one)', read_only=True)


def node_params() -> list[Param]:
    """The node's parameters with the defaults of the shipped config/perception.yaml."""
    return [_CONFIG_FILE, *_params(load_perception_config())]


def _params(cfg: PerceptionConfig) -> list[Param]:
    n, c, nd = cfg.network, cfg.classifiers, cfg.node
    ro = {'read_only': True}
    return [
        Param('weights', n.weights, 'Network weights: Places205 .caffemodel or a PyTorch '
              'checkpoint such as alexnet_places365.pth.tar', **ro),
        Param('architecture', n.architecture, 'Weight format / network layout',
              choices=ARCHITECTURES, **ro),
        Param('prototxt', n.prototxt, 'Caffe deploy .prototxt (empty: from the .caffemodel)',
              **ro),
        Param('mean', n.mean, 'Caffe mean .binaryproto (empty: mean_values)', **ro),
        Param('mean_values', list(n.mean_values), 'Per-channel Caffe mean, BGR 0-255', **ro),
        Param('mean_mode', n.mean_mode, 'channel: per-channel mean of the mean image; image: '
              'subtract its central crop', choices=MEAN_MODES, **ro),
        Param('categories', n.categories, 'Category file (empty: shipped Places205/365 list)',
              **ro),
        Param('vocabulary', n.vocabulary, 'Category vocabulary of places.yaml (auto: detect '
              'places205/places365)', **ro),
        Param('device', n.device, 'Torch device: cpu, cuda or cuda:N', **ro),
        Param('precision', n.precision, 'float32 (exact), bfloat16 (faster, deviates; see '
              'docs/perception.md) or auto (bfloat16 where the CPU computes it natively)',
              choices=PRECISIONS, **ro),
        Param('threads', n.threads, 'Torch threads (0: all cores)', min=0, max=1024, **ro),
        Param('preprocessing_mode', cfg.mode, "auto (the weight family's reference recipe), "
              'places365_csail, torchvision, caffe, caffe_10crop, squeeze (the paper), '
              'center_crop or tiles', choices=MODES, **ro),
        Param('places_config', cfg.domain.places_config, 'Label-set YAML (empty: shipped '
              'places.yaml)', **ro),
        Param('domain', cfg.domain.domain, 'Domain of places.yaml (empty: its default_domain)',
              **ro),
        Param('classifier_dir', c.directory, 'Directory of one-vs-all forests '
              '(<name>.forest.npz), rescanned while running; empty: none', **ro),
        Param('classifier_poll_period_s', c.poll_period_s, 'Rescan period of classifier_dir '
              '[s]', min=0.1, max=3600.0, **ro),
        Param('append_unlisted_classifiers', c.append_unlisted, 'Append forests no class '
              'names as extra classes (changes the published label list)', **ro),
        Param('appended_prior', c.appended_prior, 'Prior weight of an appended class',
              min=0.0, max=1e6, **ro),
        Param('stay_probability', cfg.stay_probability, 'Filter: probability of staying in '
              'the same place class per processed frame', min=0.0, max=0.999999, **ro),
        Param('image_transport', nd.image_transport, 'raw: subscribe image; compressed: '
              'image/compressed', choices=TRANSPORTS, **ro),
        Param('max_rate_hz', nd.max_rate_hz, 'Process the newest image at most this often '
              '[Hz]; 0: every image as it arrives', min=0.0, max=1000.0, **ro),
        Param('reset_on_time_jump_s', nd.reset_on_time_jump_s, 'Reset the filter when image '
              'stamps go back by more than this [s] (bag loop, simulator reset); 0: never',
              min=0.0, max=1e6, **ro),
        Param('publish_overlay', nd.publish_overlay, 'Publish place_overlay with the top '
              'classes drawn on the image', **ro),
        Param('overlay_top_k', nd.overlay_top_k, 'Classes drawn on the overlay', min=1,
              max=20, **ro),
        Param('warm_up', True, 'At start-up, classify one synthetic 640x480 frame (the '
              'filter untouched): the first frame\'s preprocessing, forest queries and '
              'likelihood are not paid on the first camera frame (the network itself is warmed '
              'when it loads)', **ro),
    ]


def config_from_parameters(base: PerceptionConfig, v: dict) -> PerceptionConfig:
    """The configuration with the node's parameter values applied."""
    network = dataclasses.replace(
        base.network, weights=v['weights'], architecture=v['architecture'],
        prototxt=v['prototxt'], mean=v['mean'], mean_values=tuple(v['mean_values']),
        mean_mode=v['mean_mode'], categories=v['categories'], vocabulary=v['vocabulary'],
        device=v['device'], precision=v['precision'], threads=v['threads'])
    return dataclasses.replace(
        base, network=network, mode=v['preprocessing_mode'],
        domain=dataclasses.replace(base.domain, places_config=v['places_config'],
                                   domain=v['domain']),
        classifiers=dataclasses.replace(
            base.classifiers, directory=v['classifier_dir'],
            poll_period_s=v['classifier_poll_period_s'],
            append_unlisted=v['append_unlisted_classifiers'],
            appended_prior=v['appended_prior']),
        stay_probability=v['stay_probability'],
        node=dataclasses.replace(
            base.node, image_transport=v['image_transport'], max_rate_hz=v['max_rate_hz'],
            reset_on_time_jump_s=v['reset_on_time_jump_s'],
            publish_overlay=v['publish_overlay'], overlay_top_k=v['overlay_top_k']))


class PlaceCategorizerNode(Node):
    """See the module docstring. ``**kwargs`` go to ``Node`` (tests pass ``context=`` and
    ``parameter_overrides=``)."""

    def __init__(self, **kwargs):
        super().__init__(NODE_NAME, **kwargs)
        config_file = declare_parameters(self, [_CONFIG_FILE])['config_file']
        base = load_perception_config(config_file or None)
        values = declare_parameters(self, _params(base))
        self.config = config_from_parameters(base, values)
        self.health = NodeHealth(self)
        log = self.get_logger()
        self.categorizer: PlaceCategorizer
        self.categorizer, self.classifiers = build_categorizer(
            self.config, log=log.warning, on_classifier_error=self._classifier_problem)
        log.info(self.categorizer.model.describe())
        log.info(f'domain {self.categorizer.label_set.domain!r}: '
                 f'{", ".join(self.categorizer.labels)}; forests: '
                 f'{", ".join(sorted(self.categorizer.forests)) or "none"}')
        self.colours = {c.name: tuple(int(x) for x in c.colour)
                        for c in self.categorizer.label_set.classes}
        self.warm_up_s: float | None = None
        if values['warm_up']:
            try:
                self.warm_up_s = self.categorizer.warm_up()
                log.info(f'warmed up in {self.warm_up_s:.2f} s (one synthetic frame)')
            except Exception as exc:  # the node still starts; its first frame is slower
                warm_up_failed(self, exc, 'the first frame will be slower')

        self.posterior_pub = self.create_publisher(PLACE_POSTERIOR_MSG, 'place_posterior', 10)
        self.label_pub = self.create_publisher(String, 'place_label', 10)
        self.overlay_pub = self.create_publisher(Image, 'place_overlay', 1) \
            if self.config.node.publish_overlay else None
        if self.config.node.image_transport == 'compressed':
            self.image_sub = self.create_subscription(CompressedImage, 'image/compressed',
                                                      self._on_image, IMAGE_QOS)
        else:
            self.image_sub = self.create_subscription(Image, 'image', self._on_image,
                                                      IMAGE_QOS)
        self.reset_srv = self.create_service(Trigger, '~/reset', self._on_reset)
        self._latest = None
        self._last_stamp_ns: int | None = None
        rate = self.config.node.max_rate_hz
        self._rate_timer = self.create_timer(1.0 / rate, self._process_latest) if rate > 0 \
            else None
        self._poll_timer = self.create_timer(self.config.classifiers.poll_period_s,
                                             self._poll_classifiers) \
            if self.classifiers is not None else None

    # -- callbacks -------------------------------------------------------------------------
    def _on_image(self, msg) -> None:
        if self._latest is not None:
            self.health.ok('superseded')  # a newer image replaced one not yet processed
        self._latest = msg
        if self._rate_timer is None:
            self._process_latest()

    def _process_latest(self) -> None:
        msg, self._latest = self._latest, None
        if msg is None:
            return
        try:
            self._process(msg)
        except Exception as exc:  # torch, OpenCV, memory: one image never stops the node
            self.health.unexpected('image', exc)

    def _process(self, msg) -> None:
        stamp_ns = stamp_to_ns(msg.header.stamp)
        if stamp_ns < 0:
            # a posterior needs a valid stamp; reject before the filter sees the frame
            self.health.reject('image', f'negative image stamp ({msg.header.stamp.sec} s)')
            return
        try:
            rgb = rgb8_from_msg(msg)
        except ImageError as exc:
            self.health.reject('image', str(exc))
            return
        jump = self.config.node.reset_on_time_jump_s
        if self._last_stamp_ns is not None and jump > 0 and \
                stamp_ns < self._last_stamp_ns - int(jump * 1e9):
            back_s = (self._last_stamp_ns - stamp_ns) / 1e9
            self.get_logger().info(f'image stamps went back by {back_s:.1f} s: filter reset')
            self.categorizer.reset()
        self._last_stamp_ns = stamp_ns
        try:
            posterior = self.categorizer.process(rgb, stamp_ns, msg.header.frame_id)
        except (ForestError, PosteriorError, ValueError) as exc:
            self.health.reject('inference', str(exc))
            return
        if posterior.likelihood is None:
            self.health.reject('no_evidence', 'no probability on any class of the domain; '
                               'posterior predicted only')
        self.posterior_pub.publish(posterior_to_msg(posterior))
        self.label_pub.publish(label_to_msg(posterior.map_label))
        if self.overlay_pub is not None:
            overlay = draw_overlay(rgb, posterior, self.colours, self.config.node.overlay_top_k)
            self.overlay_pub.publish(image_to_msg(overlay, 'rgb8', stamp_ns,
                                                  msg.header.frame_id))
        self.health.ok('image')

    def _poll_classifiers(self) -> None:
        try:
            self._rescan_classifiers()
        except Exception as exc:  # a broken file in the directory must not stop the node
            self.health.unexpected('classifier', exc)

    def _classifier_problem(self, problem: str) -> None:
        """One warning per broken classifier file (a file is reported again only once it
        changes), counted in the diagnostics as ``rejected/classifier``."""
        self.get_logger().warning(f'classifier skipped: {problem}')
        self.health.count_rejected('classifier', problem)

    def _rescan_classifiers(self) -> None:
        scan = self.classifiers.scan()
        for problem in scan.errors:
            self._classifier_problem(problem)
        if not scan.changed:
            return
        try:
            self.categorizer.set_forests(self.classifiers.forests)
        except (ValueError, LikelihoodError) as exc:
            self.health.reject('classifier', str(exc))
            return
        in_use = ', '.join(sorted(self.categorizer.forests)) or 'none'
        self.get_logger().info(
            f'classifiers: added {list(scan.added)}, updated {list(scan.updated)}, removed '
            f'{list(scan.removed)}; in use: {in_use}')

    def _on_reset(self, request, response):
        self.categorizer.reset()
        response.success = True
        response.message = 'filter reset to the domain prior'
        return response


def main(args=None) -> None:
    started = time.monotonic()
    try:
        run_node(PlaceCategorizerNode, args)
    except (ModelFileError, ConfigError, ForestError, LikelihoodError, ValueError) as exc:
        print(f'{NODE_NAME}: cannot start after {time.monotonic() - started:.1f} s: {exc}',
              file=sys.stderr)
        sys.exit(1)


__all__ = ['PlaceCategorizerNode', 'config_from_parameters', 'main']
