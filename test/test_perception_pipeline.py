"""The categorizer pipeline, configuration and the classify/learn commands on a small random
network (no real weights exist here)."""

from __future__ import annotations

import csv
import io
from pathlib import Path

import cv2
import numpy as np
import pytest
from perception_fixtures import small_caffenet

from semantic_perception import cli
from semantic_perception.categorizer import PlaceCategorizer
from semantic_perception.common.config import ConfigError, ConfigNode
from semantic_perception.common.labels import load_label_set
from semantic_perception.forests import ForestParams, save_features, save_forest, train_forest
from semantic_perception.network import caffe_io, load_network
from semantic_perception.perception_config import load_perception_config, parse_perception_config

PLACES = '''
version: 1
default_domain: test
domains:
  test:
    classes:
      kitchen: {colour: [1, 2, 3], categories: {places205: [kitchen, kitchenette]}}
      office: {colour: [4, 5, 6], categories: {places205: [office]}}
      elevator: {colour: [7, 8, 9], forest: elevator}
      corridor: {colour: [9, 9, 9], prior: 0, categories: {places205: [corridor]}}
'''


def _images(folder: Path, n: int, level: int, seed: int) -> list[np.ndarray]:
    folder.mkdir(parents=True, exist_ok=True)
    rng = np.random.default_rng(seed)
    out = []
    for i in range(n):
        rgb = np.clip(rng.normal(level, 25, (96, 128, 3)), 0, 255).astype(np.uint8)
        cv2.imwrite(str(folder / f'{i:03d}.png'), rgb[:, :, ::-1])
        out.append(rgb)
    return out


@pytest.fixture(scope='module')
def world(tmp_path_factory):
    root = tmp_path_factory.mktemp('world')
    caffe_io.write_caffemodel(small_caffenet(205, seed=11), root / 'places205.caffemodel')
    (root / 'places.yaml').write_text(PLACES)
    dark = _images(root / 'dark', 10, 50, 1)
    bright = _images(root / 'bright', 10, 200, 2)
    model = load_network(root / 'places205.caffemodel')
    feats_dark = model.predict(dark).features
    feats_bright = model.predict(bright).features
    (root / 'classifiers').mkdir()
    for name, pos, neg in (('elevator', feats_bright, feats_dark),
                           ('garage', feats_dark, feats_bright)):
        save_forest(train_forest(name, pos, neg, ForestParams(n_trees=10)), root / 'classifiers')
    return {'root': root, 'model': model, 'dark': dark, 'bright': bright,
            'labels': load_label_set(root / 'places.yaml')}


def test_posterior_is_over_the_domain_classes_in_order(world):
    from semantic_perception.forests import ForestDirectory
    messages = []
    directory = ForestDirectory(world['root'] / 'classifiers', 32)
    directory.scan()
    cat = PlaceCategorizer(world['model'], world['labels'], stay_probability=0.9,
                           forests=directory.forests, log=messages.append)
    assert cat.labels == world['labels'].names == ('kitchen', 'office', 'elevator', 'corridor')
    assert any("'garage' is ignored" in m for m in messages)
    post = cat.process(world['bright'][0], 123, 'cam')
    assert post.labels == cat.labels and post.stamp_ns == 123 and post.frame_id == 'cam'
    assert post.probabilities[3] == 0.0  # prior 0: impossible
    # the published likelihood is eq. (2) over the domain classes
    out = world['model'].predict([world['bright'][0]])
    p_forest = directory.forests['elevator'].predict_proba(out.features[0])
    names = world['model'].names
    raw = np.array([out.prob[0, names.index('kitchen')] + out.prob[0, names.index('kitchenette')],
                    out.prob[0, names.index('office')], p_forest,
                    out.prob[0, names.index('corridor')]])
    np.testing.assert_allclose(post.likelihood, raw / raw.sum(), rtol=1e-6)
    # the learned class wins on its images, and loses on the others
    for rgb in world['bright'][1:6]:
        post = cat.process(rgb, 0, 'cam')
    assert post.map_label == 'elevator'
    for rgb in world['dark'][:8]:
        post = cat.process(rgb, 0, 'cam')
    assert post.map_label != 'elevator'


def test_forest_only_class_is_unobservable_until_its_forest_arrives(world):
    messages = []
    cat = PlaceCategorizer(world['model'], world['labels'], log=messages.append)
    assert any("'elevator' has no places205 categories" in m for m in messages)
    assert cat.process(world['bright'][0], 0).likelihood[2] == 0.0
    from semantic_perception.forests import load_forest
    cat.set_forests({'elevator': load_forest(world['root'] / 'classifiers' /
                                             'elevator.forest.npz')})
    assert cat.labels == world['labels'].names  # same list: the filter keeps its belief
    assert cat.process(world['bright'][0], 0).likelihood[2] > 0.1


def test_append_unlisted_forests(world):
    from semantic_perception.forests import load_forest
    garage = load_forest(world['root'] / 'classifiers' / 'garage.forest.npz')
    cat = PlaceCategorizer(world['model'], world['labels'], forests={'garage': garage},
                           append_unlisted=True, appended_prior=2.0)
    assert cat.labels == world['labels'].names + ('garage',)
    assert cat.filter.prior[-1] == pytest.approx(2.0 / 5.0)


def test_forest_of_another_feature_size_is_refused(world):
    wide = train_forest('elevator', np.ones((3, 8)), np.zeros((3, 8)), ForestParams(n_trees=2))
    with pytest.raises(ValueError, match='expects 8-d features; the network gives 32-d'):
        PlaceCategorizer(world['model'], world['labels'], forests={'elevator': wide})


# -- configuration -------------------------------------------------------------------------
def test_shipped_perception_config():
    cfg = load_perception_config()
    assert cfg.mode == 'auto' and 0 < cfg.stay_probability < 1
    assert cfg.network.precision == 'float32'  # exact unless a faster mode is asked for
    assert cfg.network.architecture == 'auto' and cfg.node.image_transport == 'raw'


@pytest.mark.parametrize('data, match', [
    ({'filter': {'stay_probability': 1.0}}, r'filter.stay_probability: 1.0 is out of range'),
    ({'preprocessing': {'mode': 'letterbox'}}, "preprocessing.mode: 'letterbox' is not one of"),
    ({'network': {'weight': 'x'}}, 'network.weight: unknown key'),
    ({'node': {'max_rate_hz': -1}}, 'node.max_rate_hz'),
    ({'network': {'mean_values': [1, 2]}}, 'network.mean_values: expected 3 numbers'),
])
def test_bad_perception_config(data, match):
    with pytest.raises(ConfigError, match=match):
        parse_perception_config(ConfigNode({'version': 1, **data}, 'perception.yaml'))


# -- CLI -----------------------------------------------------------------------------------
def _run(capsys, *argv) -> tuple[int, str, str]:
    code = cli.main([str(a) for a in argv])
    out = capsys.readouterr()
    return code, out.out, out.err


def test_classify_folders_to_csv(world, capsys, tmp_path):
    root = world['root']
    (root / 'dark' / 'broken.png').write_bytes(b'not a png')
    try:
        code, out, err = _run(capsys, 'classify', root / 'dark', root / 'bright',
                              '--weights', root / 'places205.caffemodel',
                              '--places-config', root / 'places.yaml',
                              '--classifiers', root / 'classifiers', '--batch-size', 4,
                              '--features-out', tmp_path / 'f.npz')
    finally:
        (root / 'dark' / 'broken.png').unlink()
    assert code == 0
    rows = list(csv.DictReader(io.StringIO(out)))
    assert len(rows) == 21 and rows[0]['source'].endswith('dark/000.png')
    broken = [r for r in rows if r['source'].endswith('broken.png')]
    assert broken[0]['map_label'] == '' and 'not a readable image' in broken[0]['error']
    good = [r for r in rows if not r['error']]
    assert {r['map_label'] for r in good} <= {'kitchen', 'office', 'elevator'}
    assert {r['map_label'] for r in good if 'bright' in r['source']} == {'elevator'}
    assert "'garage' is ignored" in err and '21 frames (1 unusable)' in err
    from semantic_perception.forests import load_features
    feats, source = load_features(tmp_path / 'f.npz')
    assert feats.shape == (20, 32) and source.split(':')[2:4] == ['fc7', '32']


def test_classify_skips_a_broken_classifier_with_one_line(world, capsys, tmp_path):
    """A forest file whose metadata member is not .npy (it used to raise AttributeError and
    print a traceback): one line about it, the other forests still used, no traceback."""
    import shutil
    import zipfile
    root = world['root']
    classifiers = tmp_path / 'classifiers'
    shutil.copytree(root / 'classifiers', classifiers)
    broken = io.BytesIO()
    with zipfile.ZipFile(classifiers / 'garage.forest.npz') as src, \
            zipfile.ZipFile(broken, 'w') as dst:
        for info in src.infolist():
            data = b'{"no": "npy"}' if info.filename == 'metadata.npy' else src.read(info)
            dst.writestr(info.filename, data)
    (classifiers / 'garage.forest.npz').write_bytes(broken.getvalue())
    code, out, err = _run(capsys, 'classify', root / 'bright', '--weights',
                          root / 'places205.caffemodel', '--places-config',
                          root / 'places.yaml', '--classifiers', classifiers, '--quiet')
    assert code == 0 and 'Traceback' not in err
    about = [line for line in err.splitlines() if 'garage.forest.npz' in line]
    assert len(about) == 1 and "member 'metadata' is not in .npy format" in about[0]
    rows = list(csv.DictReader(io.StringIO(out)))
    assert {r['map_label'] for r in rows} == {'elevator'}  # the good forest is in use


def test_classify_errors_are_clear(world, capsys, tmp_path):
    code, _, err = _run(capsys, 'classify', world['root'] / 'dark')
    assert code == 2 and 'no weight file given' in err
    bad = tmp_path / 'bad.caffemodel'
    bad.write_bytes(b'\x00\x01garbage')
    code, _, err = _run(capsys, 'classify', world['root'] / 'dark', '--weights', bad)
    assert code == 2 and 'bad.caffemodel' in err
    code, _, err = _run(capsys, 'classify', tmp_path / 'nothing', '--weights', bad)
    assert code == 2 and 'no such file or folder' in err


def test_learn_from_image_folders_and_feature_files(world, capsys, tmp_path):
    root = world['root']
    code, out, _ = _run(capsys, 'learn', 'bright_room', '--positives', root / 'bright',
                        '--negatives', root / 'dark', '--weights', root / 'places205.caffemodel',
                        '--output-dir', tmp_path, '--trees', 20, '--held-out', 0.3, '-q')
    assert code == 0, out
    assert 'held-out (3 positives, 3 negatives): AUC' in out and 'training time' in out
    assert (tmp_path / 'bright_room.forest.npz').is_file()
    feats = world['model'].predict(world['dark']).features
    save_features(tmp_path / 'neg.npz', feats, [f'{i}' for i in range(len(feats))], 'x')
    pos = world['model'].predict(world['bright']).features
    save_features(tmp_path / 'pos.npz', pos, [f'{i}' for i in range(len(pos))], 'x')
    code, out, _ = _run(capsys, 'learn', 'lit', '--positives', tmp_path / 'pos.npz',
                        '--negatives-features', tmp_path / 'neg.npz', '--output-dir', tmp_path,
                        '--trees', 10, '--held-out', 0)
    assert code == 0 and 'saved' in out and 'held-out' not in out
    code, _, err = _run(capsys, 'learn', 'lit', '--positives', tmp_path / 'pos.npz',
                        '--output-dir', tmp_path)
    assert code == 2 and '--negatives' in err


def _write_bag(path: Path, frames: list[tuple[int, np.ndarray, str]]) -> None:
    from rosbags.rosbag2 import Writer
    from rosbags.typesys import Stores, get_typestore

    store = get_typestore(Stores.ROS2_JAZZY)
    Image = store.types['sensor_msgs/msg/Image']
    Header = store.types['std_msgs/msg/Header']
    Time = store.types['builtin_interfaces/msg/Time']
    with Writer(path, version=9) as writer:
        conn = writer.add_connection('/camera/image', Image.__msgtype__, typestore=store)
        other = writer.add_connection('/camera/depth', Image.__msgtype__, typestore=store)
        for sec, rgb, encoding in frames:
            msg = Image(Header(Time(sec, 0), 'camera'), rgb.shape[0], rgb.shape[1], encoding,
                        0, rgb.shape[1] * 3, rgb.reshape(-1).copy())
            raw = store.serialize_cdr(msg, Image.__msgtype__)
            writer.write(conn, sec * 1_000_000_000, raw)
        writer.write(other, 1, store.serialize_cdr(msg, Image.__msgtype__))


def test_classify_a_rosbag2_image_topic(world, capsys, tmp_path):
    bag = tmp_path / 'run'
    frames = [(10 + i, rgb, 'rgb8') for i, rgb in enumerate(world['bright'][:4])]
    frames.insert(2, (12, world['bright'][0], '32FC1'))
    _write_bag(bag, frames)
    root = world['root']
    args = ('classify', bag, '--weights', root / 'places205.caffemodel', '--places-config',
            root / 'places.yaml', '-q')
    code, _, err = _run(capsys, *args)
    assert code == 2 and '2 image topics' in err and '--topic' in err
    code, out, err = _run(capsys, *args, '--topic', '/camera/image', '-o', tmp_path / 'x.csv')
    assert code == 0 and out == ''
    rows = list(csv.DictReader(io.StringIO((tmp_path / 'x.csv').read_text())))
    assert [r['stamp_ns'] for r in rows] == [f'{s}000000000' for s in (10, 11, 12, 12, 13)]
    assert 'unsupported image encoding' in rows[2]['error'] and rows[2]['map_label'] == ''
    assert all(r['frame_id'] == 'camera' and r['map_label'] for i, r in enumerate(rows)
               if i != 2)
