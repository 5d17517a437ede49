"""The ``object-boost`` command line (detect and evaluate need weights; see their tests)."""

from __future__ import annotations

import subprocess
import sys

import cv2
import numpy as np
import pytest

from object_boost.cli import detections_json, format_detections, main


def test_priors_build_check_reproduces_the_shipped_table(capsys):
    assert main(['priors', 'build', '--check']) == 0
    assert 'identical to' in capsys.readouterr().out


def test_priors_build_check_detects_a_change(tmp_path, capsys):
    assert main(['priors', 'build', '--statistic', 'pixels', '--check']) == 1
    assert 'DIFFERS' in capsys.readouterr().out
    out = tmp_path / 'pixels.json'
    assert main(['priors', 'build', '--statistic', 'pixels', '--out', str(out)]) == 0
    assert '"statistic": "pixels"' in out.read_text(encoding='utf-8')


def test_priors_show_scenes_and_places(capsys):
    assert main(['priors', 'show', '--scene', 'kitchen', 'bedroom', '--top', '4']) == 0
    text = capsys.readouterr().out
    assert 'kitchen (106 labelled images)' in text
    assert 'NYU:      cabinet 93%, counter 87%, sink 49%' in text
    assert 'bed 81%' in text and 'washbasin' in text
    assert main(['priors', 'show', '--domain', 'office', '--markdown']) == 0
    text = capsys.readouterr().out
    assert text.startswith('| place | NYU scene types |')
    assert '| corridor | - | neutral (uniform, 0.0010 each) |' in text
    assert '| kitchen | kitchen, office_kitchen | washbasin' in text


def test_priors_show_errors(capsys):
    assert main(['priors', 'show', '--scene', 'garage']) == 2
    assert "unknown NYU scene type 'garage'" in capsys.readouterr().err
    assert main(['priors', 'show', '--domain', 'office', '--default-probability', '0.01']) == 2
    assert 'default probability must be in' in capsys.readouterr().err


def test_priors_mapping(capsys):
    assert main(['priors', 'mapping', 'sink', 'otherprop', 'wall']) == 0
    text = capsys.readouterr().out
    assert 'sink: 1 ImageNet classes from 1 NYU name(s)\n  sink: washbasin' in text
    assert '  cup: coffee mug, cup' in text
    assert 'wall: (no ImageNet class)' in text


@pytest.fixture
def image_file(tmp_path):
    path = tmp_path / 'kitchen.png'
    image = np.full((120, 160, 3), 90, np.uint8)
    image[30:90, 40:120] = (200, 30, 30)
    cv2.imwrite(str(path), image)
    return path


def test_detect_needs_weights_and_says_which(image_file, tmp_path, capsys):
    assert main(['detect', str(image_file), '--place', 'kitchen']) == 2
    err = capsys.readouterr().err
    assert 'no object classifier weights configured' in err and '--weights' in err
    weights = tmp_path / 'alexnet-owt-7be5be79.pth'
    weights.write_bytes(b'\0')
    assert main(['detect', str(image_file), '--place', 'kitchen', '--weights',
                 str(weights)]) == 2
    assert 'alexnet-owt-7be5be79.pth: refused by the restricted' in capsys.readouterr().err
    # a place without a prior fails before any weights are touched
    assert main(['detect', str(image_file), '--place', 'garage', '--weights',
                 str(weights)]) == 2
    assert "no object prior for place 'garage'" in capsys.readouterr().err


def test_detection_output_formats():
    from object_boost_fakes import KITCHEN_CONFUSIONS, REFRIGERATOR, FakeClassifier

    from object_boost.classifier import imagenet_categories
    from object_boost.config import load_object_boost_config
    from object_boost.detector import ObjectBooster
    from object_boost.priors import build_place_priors, load_prior_table
    from semantic_perception.common.labels import load_label_set
    config = load_object_boost_config()
    priors = build_place_priors(load_prior_table(),
                                config.place_scenes(load_label_set(domain='office')),
                                imagenet_categories().names, 1e-4)
    fake = FakeClassifier(KITCHEN_CONFUSIONS)
    image = np.zeros((60, 80, 3), np.uint8)
    image[10:50, 10:70] = fake.palette[REFRIGERATOR]
    result = ObjectBooster(fake, priors).detect(image, place='kitchen',
                                                boxes=[[10, 10, 70, 50]])
    text = format_detections(result, 3)
    assert text.splitlines()[0] == '1 boxes; prior: kitchen'
    assert 'before: sports car 0.450  refrigerator 0.300' in text
    assert 'after : refrigerator' in text
    data = detections_json(result, 2)
    assert data['boxes'][0]['after'][0]['wnid'] == REFRIGERATOR
    assert data['boxes'][0]['proposal_score'] is None


def test_console_script_is_installed():
    exe = __import__('pathlib').Path(sys.executable).with_name('object-boost')
    out = subprocess.run([str(exe), '--help'], capture_output=True, text=True, check=True)
    assert 'priors' in out.stdout and 'detect' in out.stdout and 'evaluate' in out.stdout
