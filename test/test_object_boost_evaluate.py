"""Top-1/top-5 before and after boosting on generated crops whose confusions are known."""

from __future__ import annotations

import cv2
import numpy as np
import pytest
from object_boost_fakes import (
    COFFEE_MUG,
    DISHWASHER,
    FOUR_POSTER,
    KITCHEN_CONFUSIONS,
    MICROWAVE,
    PILLOW,
    REFRIGERATOR,
    TIGER,
    WASHBASIN,
    FakeClassifier,
    office_priors,
)

from object_boost.classifier import classify_crops, imagenet_categories
from object_boost.cli import main
from object_boost.evaluate import (
    DatasetError,
    evaluate,
    find_crops,
    label_index,
    load_scores,
    read_image,
    save_scores,
)
from semantic_perception.common.labels import load_label_set

CONFUSIONS = {**KITCHEN_CONFUSIONS,
              # a lobby object confused with a kitchen object: a kitchen prior would hurt it
              PILLOW: (WASHBASIN, 0.30, 0.45),
              FOUR_POSTER: (TIGER, 0.30, 0.45)}


def _dataset(root, fake, layout):
    """layout: place -> {folder name: (wnid, number of crops)}"""
    for place, labels in layout.items():
        for folder, (wnid, count) in labels.items():
            d = root / place / folder
            d.mkdir(parents=True)
            for i in range(count):
                crop = fake.crop(wnid, size=(30 + i, 24 + 2 * i), seed=i)
                assert cv2.imwrite(str(d / f'{i:03d}.png'), crop[:, :, ::-1])
    return root


LAYOUT = {
    'kitchen': {'refrigerator': (REFRIGERATOR, 3), MICROWAVE: (MICROWAVE, 2),
                'coffee_mug': (COFFEE_MUG, 4), 'washbasin': (WASHBASIN, 2),
                'dishwasher': (DISHWASHER, 2)},
    'lobby': {'pillow': (PILLOW, 3)},
    'corridor': {'four-poster': (FOUR_POSTER, 2)},
}


@pytest.fixture(scope='module')
def priors():
    return office_priors()


@pytest.fixture
def dataset(tmp_path):
    fake = FakeClassifier(CONFUSIONS)
    return fake, _dataset(tmp_path / 'crops', fake, LAYOUT)


def test_boosting_raises_accuracy_where_the_prior_is_informative(dataset, priors):
    fake, root = dataset
    cats = imagenet_categories()
    crops = find_crops(root, cats, load_label_set(domain='office').names)
    assert len(crops) == 18
    probs = classify_crops(fake, [read_image(c.path) for c in crops])
    result = evaluate(crops, probs, priors, k=5)
    kitchen = result.per_place['kitchen']
    # every kitchen object is confused with an out-of-place class by the classifier ...
    assert (kitchen.top1_before, kitchen.topk_before) == (0.0, 1.0)
    # ... and the kitchen prior puts each one first
    assert (kitchen.top1_after, kitchen.topk_after) == (1.0, 1.0)
    # the lobby prior favours pillows over washbasins as well
    assert result.per_place['lobby'].top1_after == 1.0
    # a neutral place (corridor) changes nothing
    corridor = result.per_place['corridor']
    assert corridor.top1_before == corridor.top1_after == 0.0
    assert result.overall.count == 18
    assert result.overall.top1_after == pytest.approx(16 / 18)
    assert result.per_label[cats.index(COFFEE_MUG)].count == 4


def test_the_wrong_place_does_not_help(dataset, priors):
    fake, root = dataset
    cats = imagenet_categories()
    crops = [c for c in find_crops(root, cats) if c.place == 'kitchen']
    relabelled = [type(c)(c.path, c.relative, c.label, 'lobby') for c in crops]
    probs = classify_crops(fake, [read_image(c.path) for c in crops])
    assert evaluate(relabelled, probs, priors).overall.top1_after < 1.0


def test_label_folders_may_be_wnids_or_names():
    cats = imagenet_categories()
    assert label_index('n03063599', cats) == label_index('coffee_mug', cats)
    assert label_index('Coffee_Mug', cats) == cats.index('n03063599')
    with pytest.raises(DatasetError, match="'crane' is ambiguous"):
        label_index('crane', cats)
    with pytest.raises(DatasetError, match='neither a wnid'):
        label_index('spaceship', cats)


def test_dataset_errors(tmp_path):
    cats = imagenet_categories()
    with pytest.raises(DatasetError, match='not a folder'):
        find_crops(tmp_path / 'nope', cats)
    (tmp_path / 'empty').mkdir()
    with pytest.raises(DatasetError, match='no crops found'):
        find_crops(tmp_path / 'empty', cats)
    (tmp_path / 'd' / 'garage' / 'n03063599').mkdir(parents=True)
    with pytest.raises(DatasetError, match="'garage' is not a place"):
        find_crops(tmp_path / 'd', cats, ['kitchen'])
    bad = tmp_path / 'bad.png'
    bad.write_bytes(b'not an image')
    with pytest.raises(DatasetError, match='not a readable image'):
        read_image(bad)


def test_scores_file_round_trip_and_checks(dataset, tmp_path):
    fake, root = dataset
    cats = imagenet_categories()
    crops = find_crops(root, cats)
    probs = classify_crops(fake, [read_image(c.path) for c in crops])
    path = tmp_path / 'scores.npz'
    save_scores(path, [c.relative for c in crops][::-1], probs[::-1], cats)
    np.testing.assert_allclose(load_scores(path, crops, cats), probs, atol=1e-7)
    save_scores(path, [c.relative for c in crops[1:]], probs[1:], cats)
    with pytest.raises(DatasetError, match='no scores for 1 crop'):
        load_scores(path, crops, cats)
    (tmp_path / 'junk.npz').write_bytes(b'junk')
    with pytest.raises(DatasetError, match='not a scores file'):
        load_scores(tmp_path / 'junk.npz', crops, cats)
    bad = probs.copy()
    bad[0] *= 2
    save_scores(path, [c.relative for c in crops], bad, cats)
    with pytest.raises(DatasetError, match='row 0 sums to 2'):
        load_scores(path, crops, cats)


def test_evaluate_cli_with_a_scores_file(dataset, tmp_path, capsys):
    fake, root = dataset
    cats = imagenet_categories()
    crops = find_crops(root, cats)
    probs = classify_crops(fake, [read_image(c.path) for c in crops])
    scores = tmp_path / 'scores.npz'
    save_scores(scores, [c.relative for c in crops], probs, cats)
    out = tmp_path / 'eval.json'
    assert main(['evaluate', str(root), '--scores', str(scores), '--domain', 'office',
                 '--json', str(out)]) == 0
    text = capsys.readouterr().out
    assert '18 crops' in text
    kitchen = next(line for line in text.splitlines() if line.strip().startswith('kitchen'))
    assert kitchen.split()[1:] == ['13', '0.0%', '100.0%', '100.0%', '100.0%']
    import json
    data = json.loads(out.read_text(encoding='utf-8'))
    assert data['per_place']['kitchen']['top1_after'] == 1.0


def test_evaluate_cli_without_weights_says_so(dataset, capsys):
    _, root = dataset
    assert main(['evaluate', str(root), '--domain', 'office']) == 2
    assert 'no object classifier weights configured' in capsys.readouterr().err
