"""``config/object_boost.yaml`` -> frozen dataclasses, validated once.

Relative file paths in the file (``priors.table``, ``classifier.weights``, ...) are relative to
the directory of the YAML file; ``~`` is expanded; ``''`` means "not set" (or the shipped
default where there is one).
"""

from __future__ import annotations

import os
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path

from object_boost.classifier import (
    DEVICES,
    FORMATS,
    IMAGENET_CLASSES,
    INFERENCE_MODES,
    PRECISIONS,
    PREPROCESSING_MODES,
    ClassifierSpec,
)
from object_boost.priors import MODES, PlaceSceneMap
from object_boost.proposals import ProposalSettings
from semantic_perception.common.config import (
    ConfigError,
    ConfigNode,
    find_config,
    load_config_file,
)
from semantic_perception.common.labels import LabelSet

CONFIG_NAME = 'object_boost.yaml'
_SCENE_PATTERN = r'[A-Za-z0-9_]+'


@dataclass(frozen=True)
class PriorSettings:
    table: Path | None = None
    """Prior table file; None = the shipped NYU 40-class table."""
    default_probability: float = 1e-4
    """Prior of every non-occurring or unmapped ImageNet class, < 1/1000."""
    mode: str = 'map'
    """``map`` (eq. 6, MAP place) or ``soft`` (marginalised over the place posterior)."""


@dataclass(frozen=True)
class DetectionSettings:
    top_k: int = 5
    """Classes reported per box, before and after boosting."""
    context: float = 0.1
    """Margin added around each box before cropping, as a fraction of its width/height on
    each side (R-CNN's 16 px at a 227 px warp is about 0.07)."""
    dedup_iou: float = 0.9
    """Boxes are classified once per object: a box whose IoU with a better-scored one (an
    earlier one for boxes given without scores) exceeds this is merged into it (dropped; the
    better box stands for both). 1 = no merging."""


@dataclass(frozen=True)
class ObjectBoostConfig:
    priors: PriorSettings = field(default_factory=PriorSettings)
    places: Mapping[str, PlaceSceneMap] = field(default_factory=dict)
    """Domain name -> its place -> NYU scene mapping."""
    proposals: ProposalSettings = field(default_factory=ProposalSettings)
    classifier: ClassifierSpec = field(default_factory=ClassifierSpec)
    detections: DetectionSettings = field(default_factory=DetectionSettings)
    source: str = '<defaults>'

    def place_scenes(self, labels: LabelSet) -> PlaceSceneMap:
        """The place -> NYU scene mapping for ``labels``' domain, checked to cover exactly its
        classes (a place without a prior is a configuration error, not a silent default)."""
        mapping = self.places.get(labels.domain)
        if mapping is None:
            raise ConfigError(self.source, 'places',
                              f'no object-prior mapping for domain {labels.domain!r} of '
                              f'{labels.source} (mapped: {", ".join(self.places) or "none"})')
        missing = [n for n in labels.names if n not in mapping.scenes]
        if missing:
            raise ConfigError(self.source, mapping.key,
                              f'no NYU scene types for place(s) {", ".join(missing)} of domain '
                              f'{labels.domain!r}; map each to scene types, or [] for neutral')
        extra = [n for n in mapping.scenes if n not in labels.names]
        if extra:
            raise ConfigError(self.source, mapping.key,
                              f'place(s) {", ".join(extra)} are not classes of domain '
                              f'{labels.domain!r} ({", ".join(labels.names)})')
        ordered = {n: mapping.scenes[n] for n in labels.names}
        return PlaceSceneMap(mapping.domain, ordered, mapping.source, mapping.key)


def _path(node: ConfigNode, key: str, base: Path) -> Path | None:
    value = node.get_str(key, '')
    if not value:
        return None
    path = Path(os.path.expanduser(value))
    return path if path.is_absolute() else base / path


def _proposals(node: ConfigNode | None) -> ProposalSettings:
    d = ProposalSettings()
    if node is None:
        return d
    node.reject_unknown(('max_boxes', 'max_side', 'step', 'scale_ratio', 'min_box_area',
                         'max_aspect_ratio', 'beta', 'edge_min', 'kappa', 'gamma',
                         'candidates', 'refine', 'max_groups'))
    values = {
        'max_boxes': node.get_int('max_boxes', d.max_boxes, min=1, max=10000),
        'max_side': node.get_int('max_side', d.max_side, min=32, max=4096),
        'step': node.get_float('step', d.step, min=0.0, max=1.0, min_inclusive=False),
        'scale_ratio': node.get_float('scale_ratio', d.scale_ratio, min=1.0, max=4.0,
                                   min_inclusive=False),
        'min_box_area': node.get_float('min_box_area', d.min_box_area, min=0.0, max=1.0,
                                    min_inclusive=False, max_inclusive=False),
        'max_aspect_ratio': node.get_float('max_aspect_ratio', d.max_aspect_ratio, min=1.0),
        'beta': node.get_float('beta', d.beta, min=0.0, max=1.0, min_inclusive=False),
        'edge_min': node.get_float('edge_min', d.edge_min, min=0.0, max=1.0,
                                max_inclusive=False),
        'kappa': node.get_float('kappa', d.kappa, min=0.0),
        'gamma': node.get_float('gamma', d.gamma, min=0.0, min_inclusive=False),
        'candidates': node.get_int('candidates', d.candidates, min=1),
        'refine': node.get_int('refine', d.refine, min=1),
        'max_groups': node.get_int('max_groups', d.max_groups, min=1, max=1000000),
    }
    try:
        return ProposalSettings(**values)
    except ValueError as exc:
        raise node.error(str(exc)) from None


def _classifier(node: ConfigNode | None, base: Path) -> ClassifierSpec:
    if node is None:
        return ClassifierSpec()
    node.reject_unknown(('weights', 'format', 'prototxt', 'categories', 'mean', 'device',
                         'batch_size', 'precision', 'inference', 'preprocessing',
                         'trunk_sides'))
    d = ClassifierSpec()
    mean = node.get_str('mean', '')
    if mean.endswith('.binaryproto'):
        mean_path = Path(os.path.expanduser(mean))
        mean = str(mean_path if mean_path.is_absolute() else base / mean_path)
    try:
        return ClassifierSpec(
            weights=_path(node, 'weights', base),
            format=node.get_str('format', 'auto', choices=FORMATS),
            prototxt=_path(node, 'prototxt', base),
            categories=_path(node, 'categories', base),
            mean=mean,
            device=node.get_str('device', 'cpu', choices=DEVICES),
            batch_size=node.get_int('batch_size', d.batch_size, min=1, max=4096),
            precision=node.get_str('precision', d.precision, choices=PRECISIONS),
            inference=node.get_str('inference', d.inference, choices=INFERENCE_MODES),
            preprocessing=node.get_str('preprocessing', d.preprocessing,
                                       choices=PREPROCESSING_MODES),
            trunk_sides=tuple(int(v) for v in node.get_float_list(
                'trunk_sides', list(d.trunk_sides), min=32, max=4096)))
    except ValueError as exc:
        raise node.error(str(exc)) from None


def _places(node: ConfigNode) -> dict[str, PlaceSceneMap]:
    out = {}
    for domain, dom_node in node.items():
        dom_node.require_mapping()
        scenes = {}
        for place, scene_node in dom_node.items():
            if not isinstance(scene_node.value, list):
                raise scene_node.error('expected a list of NYU scene types ([] = neutral)')
            for item in scene_node.elements():
                if not isinstance(item.value, str) or not item.value:
                    raise item.error('expected an NYU scene type name')
            values = dom_node.get_str_list(place)
            scenes[place] = tuple(values)
        out[domain] = PlaceSceneMap(domain, scenes, node.source, dom_node.path)
    return out


def parse_object_boost_config(root: ConfigNode) -> ObjectBoostConfig:
    """Validate a loaded ``object_boost.yaml`` tree."""
    root.reject_unknown(('version', 'priors', 'places', 'proposals', 'classifier',
                         'detections'))
    if root.get_int('version', 1) != 1:
        raise root.error('unsupported version (this release reads version 1)', 'version')
    base = Path(root.source).parent
    pri = root.mapping('priors', required=False)
    priors = PriorSettings()
    if pri is not None:
        pri.reject_unknown(('table', 'default_probability', 'mode'))
        priors = PriorSettings(
            table=_path(pri, 'table', base),
            default_probability=pri.get_float(
                'default_probability', priors.default_probability, min=0.0,
                max=1.0 / IMAGENET_CLASSES, min_inclusive=False, max_inclusive=False),
            mode=pri.get_str('mode', priors.mode, choices=MODES))
    det = root.mapping('detections', required=False)
    detections = DetectionSettings()
    if det is not None:
        det.reject_unknown(('top_k', 'context', 'dedup_iou'))
        detections = DetectionSettings(
            top_k=det.get_int('top_k', detections.top_k, min=1, max=IMAGENET_CLASSES),
            context=det.get_float('context', detections.context, min=0.0, max=1.0),
            dedup_iou=det.get_float('dedup_iou', detections.dedup_iou, min=0.0, max=1.0,
                                    min_inclusive=False))
    return ObjectBoostConfig(
        priors=priors,
        places=_places(root.mapping('places')),
        proposals=_proposals(root.mapping('proposals', required=False)),
        classifier=_classifier(root.mapping('classifier', required=False), base),
        detections=detections,
        source=root.source)


def load_object_boost_config(path: str | os.PathLike | None = None) -> ObjectBoostConfig:
    """Load ``path`` (default: the shipped ``object_boost.yaml``, found like every config)."""
    path = Path(path) if path is not None else find_config(CONFIG_NAME)
    return parse_object_boost_config(load_config_file(path))
