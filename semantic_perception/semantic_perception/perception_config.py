"""``config/perception.yaml``: validated once into frozen dataclasses.

Node parameters and CLI options of the same names override single values
(:func:`dataclasses.replace` on the section).
"""

from __future__ import annotations

import os
from dataclasses import dataclass, field
from pathlib import Path

from semantic_perception.common.config import (
    ConfigError,
    ConfigNode,
    find_config,
    load_config_file,
)

# The choices of the network layer live here (this module does not import torch);
# semantic_perception.network re-exports them.
ARCHITECTURES = ('auto', 'caffe', 'torchvision_alexnet')
PRECISIONS = ('auto', 'float32', 'bfloat16')
#: ``auto`` = the weight family's reference recipe; then the reference recipes; then the
#: paper's ``squeeze`` and the project's variants (semantic_perception.network.preprocessing).
MODES = ('auto', 'places365_csail', 'torchvision', 'caffe', 'caffe_10crop', 'squeeze',
         'center_crop', 'tiles')
MEAN_MODES = ('channel', 'image')
TRANSPORTS = ('raw', 'compressed')


@dataclass(frozen=True)
class NetworkConfig:
    weights: str = ''
    architecture: str = 'auto'
    prototxt: str = ''
    mean: str = ''
    mean_values: tuple[float, ...] = (105.487823486, 113.741088867, 116.060394287)
    mean_mode: str = 'channel'
    categories: str = ''
    vocabulary: str = 'auto'
    device: str = 'cpu'
    precision: str = 'float32'
    threads: int = 0
    batch_size: int = 32


@dataclass(frozen=True)
class DomainConfig:
    places_config: str = ''
    domain: str = ''


@dataclass(frozen=True)
class ClassifierConfig:
    directory: str = ''
    poll_period_s: float = 2.0
    append_unlisted: bool = False
    appended_prior: float = 1.0


@dataclass(frozen=True)
class TrainingConfig:
    trees: int = 100
    max_depth: int = 0
    min_samples_leaf: int = 1
    negative_ratio: float = 10.0
    held_out: float = 0.2
    seed: int = 0


@dataclass(frozen=True)
class NodeConfig:
    image_transport: str = 'raw'
    max_rate_hz: float = 10.0
    reset_on_time_jump_s: float = 1.0
    publish_overlay: bool = False
    overlay_top_k: int = 3


@dataclass(frozen=True)
class PerceptionConfig:
    network: NetworkConfig = field(default_factory=NetworkConfig)
    mode: str = 'auto'
    domain: DomainConfig = field(default_factory=DomainConfig)
    classifiers: ClassifierConfig = field(default_factory=ClassifierConfig)
    training: TrainingConfig = field(default_factory=TrainingConfig)
    stay_probability: float = 0.95
    node: NodeConfig = field(default_factory=NodeConfig)
    source: str = '<defaults>'


def _network(node: ConfigNode) -> NetworkConfig:
    node.reject_unknown(NetworkConfig.__dataclass_fields__)
    d = NetworkConfig()
    return NetworkConfig(
        weights=node.get_str('weights', d.weights),
        architecture=node.get_str('architecture', d.architecture, choices=ARCHITECTURES),
        prototxt=node.get_str('prototxt', d.prototxt),
        mean=node.get_str('mean', d.mean),
        mean_values=tuple(node.get_float_list('mean_values', list(d.mean_values), length=3,
                                              min=-1000.0, max=1000.0)),
        mean_mode=node.get_str('mean_mode', d.mean_mode, choices=MEAN_MODES),
        categories=node.get_str('categories', d.categories),
        vocabulary=node.get_str('vocabulary', d.vocabulary, pattern=r'[a-z][a-z0-9_]*'),
        device=node.get_str('device', d.device, pattern=r'cpu|cuda(:\d+)?'),
        precision=node.get_str('precision', d.precision, choices=PRECISIONS),
        threads=node.get_int('threads', d.threads, min=0, max=1024),
        batch_size=node.get_int('batch_size', d.batch_size, min=1, max=4096),
    )


def parse_perception_config(root: ConfigNode) -> PerceptionConfig:
    """Validate a parsed ``perception.yaml`` (every key optional; unknown keys rejected)."""
    root.require_mapping()
    root.reject_unknown(('version', 'network', 'preprocessing', 'domain', 'classifiers',
                         'training', 'filter', 'node'))
    version = root.get_int('version', 1)
    if version != 1:
        raise root.error(f'unsupported version {version} (this release reads version 1)',
                         'version')
    empty = ConfigNode({}, root.source)

    def section(key: str) -> ConfigNode:
        node = root.mapping(key, required=False)
        return node if node is not None else empty

    pre = section('preprocessing')
    pre.reject_unknown(('mode',))
    dom = section('domain')
    dom.reject_unknown(DomainConfig.__dataclass_fields__)
    cls = section('classifiers')
    cls.reject_unknown(ClassifierConfig.__dataclass_fields__)
    tr = section('training')
    tr.reject_unknown(TrainingConfig.__dataclass_fields__)
    flt = section('filter')
    flt.reject_unknown(('stay_probability',))
    nd = section('node')
    nd.reject_unknown(NodeConfig.__dataclass_fields__)
    dc, tc, nc = ClassifierConfig(), TrainingConfig(), NodeConfig()
    return PerceptionConfig(
        network=_network(section('network')),
        mode=pre.get_str('mode', 'auto', choices=MODES),
        domain=DomainConfig(places_config=dom.get_str('places_config', ''),
                            domain=dom.get_str('domain', '')),
        classifiers=ClassifierConfig(
            directory=cls.get_str('directory', dc.directory),
            poll_period_s=cls.get_float('poll_period_s', dc.poll_period_s, min=0.1, max=3600),
            append_unlisted=cls.get_bool('append_unlisted', dc.append_unlisted),
            appended_prior=cls.get_float('appended_prior', dc.appended_prior, min=0.0,
                                         max=1e6)),
        training=TrainingConfig(
            trees=tr.get_int('trees', tc.trees, min=1, max=10000),
            max_depth=tr.get_int('max_depth', tc.max_depth, min=0, max=1000),
            min_samples_leaf=tr.get_int('min_samples_leaf', tc.min_samples_leaf, min=1,
                                        max=100000),
            negative_ratio=tr.get_float('negative_ratio', tc.negative_ratio, min=0.01,
                                        max=1e6),
            held_out=tr.get_float('held_out', tc.held_out, min=0.0, max=0.9),
            seed=tr.get_int('seed', tc.seed, min=0, max=2**31 - 1)),
        stay_probability=flt.get_float('stay_probability', 0.95, min=0.0, max=1.0,
                                       max_inclusive=False),
        node=NodeConfig(
            image_transport=nd.get_str('image_transport', nc.image_transport,
                                       choices=TRANSPORTS),
            max_rate_hz=nd.get_float('max_rate_hz', nc.max_rate_hz, min=0.0, max=1000.0),
            reset_on_time_jump_s=nd.get_float('reset_on_time_jump_s', nc.reset_on_time_jump_s,
                                              min=0.0, max=1e6),
            publish_overlay=nd.get_bool('publish_overlay', nc.publish_overlay),
            overlay_top_k=nd.get_int('overlay_top_k', nc.overlay_top_k, min=1, max=20)),
        source=root.source,
    )


def load_perception_config(path: str | os.PathLike | None = None) -> PerceptionConfig:
    """Load ``path`` (default: the shipped ``perception.yaml``); ConfigError on problems."""
    path = Path(path) if path is not None else find_config('perception.yaml')
    return parse_perception_config(load_config_file(path))


__all__ = ['ClassifierConfig', 'ConfigError', 'DomainConfig', 'NetworkConfig', 'NodeConfig',
           'PerceptionConfig', 'TrainingConfig', 'load_perception_config',
           'parse_perception_config']
