"""config/object_boost.yaml: shipped file, validation, coverage of the place domains."""

from __future__ import annotations

from pathlib import Path

import pytest
import yaml

from object_boost.classifier import ClassifierError, ClassifierSpec, load_classifier
from object_boost.config import load_object_boost_config
from object_boost.priors import build_place_priors, load_prior_table
from semantic_perception.common.config import ConfigError
from semantic_perception.common.labels import list_domains, load_label_set

REPO = Path(__file__).resolve().parents[1]
SHIPPED = REPO / 'config' / 'object_boost.yaml'


def test_shipped_config_parses_and_maps_every_place_of_every_domain():
    config = load_object_boost_config()
    assert Path(config.source).resolve() == SHIPPED.resolve()
    table = load_prior_table()
    from object_boost.classifier import imagenet_categories
    for domain in list_domains():
        labels = load_label_set(domain=domain)
        places = config.place_scenes(labels)
        assert tuple(places.scenes) == labels.names
        priors = build_place_priors(table, places, imagenet_categories().names,
                                    config.priors.default_probability)
        assert priors.matrix.shape == (len(labels), 1000)
    assert config.classifier.weights is None
    assert config.proposals.max_boxes == 100 and config.detections.top_k == 5


def _write(tmp_path, edit):
    data = yaml.safe_load(SHIPPED.read_text(encoding='utf-8'))
    edit(data)
    path = tmp_path / 'object_boost.yaml'
    path.write_text(yaml.safe_dump(data), encoding='utf-8')
    return path


@pytest.mark.parametrize('edit, problem', [
    (lambda d: d['priors'].update(default_probability=0.002), 'priors.default_probability'),
    (lambda d: d['priors'].update(mode='median'), "priors.mode: 'median' is not one of"),
    (lambda d: d['proposals'].update(max_boxes=0), 'proposals.max_boxes'),
    (lambda d: d['proposals'].update(refine=5), 'need candidates >= refine >= max_boxes'),
    (lambda d: d['classifier'].update(format='onnx'), 'classifier.format'),
    (lambda d: d['classifier'].update(mean='bright'), 'classifier: classifier mean must be'),
    (lambda d: d.update(detectors={}), 'unknown key'),
    (lambda d: d['places']['office'].update(kitchen='kitchen'), 'places.office.kitchen: '
                                                                'expected a list'),
])
def test_bad_values_name_the_key(tmp_path, edit, problem):
    with pytest.raises(ConfigError, match=problem):
        load_object_boost_config(_write(tmp_path, edit))


def test_a_place_without_prior_is_an_error(tmp_path):
    path = _write(tmp_path, lambda d: d['places']['office'].pop('lobby'))
    config = load_object_boost_config(path)
    with pytest.raises(ConfigError, match=r'places.office: no NYU scene types for place\(s\) '
                                          r'lobby'):
        config.place_scenes(load_label_set(domain='office'))
    path = _write(tmp_path, lambda d: d['places'].pop('campus'))
    with pytest.raises(ConfigError, match="no object-prior mapping for domain 'campus'"):
        load_object_boost_config(path).place_scenes(load_label_set(domain='campus'))
    path = _write(tmp_path, lambda d: d['places']['office'].update(garage=[]))
    with pytest.raises(ConfigError, match='garage are not classes of domain'):
        load_object_boost_config(path).place_scenes(load_label_set(domain='office'))


def test_relative_paths_are_relative_to_the_config_file(tmp_path):
    path = _write(tmp_path, lambda d: (d['priors'].update(table='tables/mine.json'),
                                       d['classifier'].update(weights='w/alexnet.pth',
                                                              mean='m/mean.binaryproto')))
    config = load_object_boost_config(path)
    assert config.priors.table == tmp_path / 'tables' / 'mine.json'
    assert config.classifier.weights == tmp_path / 'w' / 'alexnet.pth'
    assert config.classifier.mean == str(tmp_path / 'm' / 'mean.binaryproto')


def test_classifier_spec_guesses_the_format(tmp_path):
    """By extension, else by content, as the perception loader does."""
    assert ClassifierSpec(Path('alexnet-owt-7be5be79.pth')).resolved_format() == 'torchvision'
    assert ClassifierSpec(Path('bvlc_reference_caffenet.caffemodel')).resolved_format() == \
        'caffe'
    assert ClassifierSpec(Path('alexnet.pth.tar')).resolved_format() == 'torchvision'
    zipped = tmp_path / 'weights.bin'
    zipped.write_bytes(b'PK\x03\x04 a torch zip checkpoint')
    assert ClassifierSpec(zipped).resolved_format() == 'torchvision'
    with pytest.raises(ClassifierError, match='weights.bin: cannot read'):
        ClassifierSpec(tmp_path / 'missing' / 'weights.bin').resolved_format()
    assert ClassifierSpec(Path('x.bin'), format='caffe').resolved_format() == 'caffe'
    # the Python API with plain strings: the same Paths
    spec = ClassifierSpec(str(zipped), prototxt='deploy.prototxt')
    assert spec.weights == zipped and spec.prototxt == Path('deploy.prototxt')
    assert spec.resolved_format() == 'torchvision'
    assert ClassifierSpec(str(zipped), prototxt='', categories=' ').prototxt is None
    with pytest.raises(ClassifierError, match='missing.caffemodel: weights file not found'):
        load_classifier(ClassifierSpec(str(tmp_path / 'missing.caffemodel')))
