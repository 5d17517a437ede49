"""NYU inputs: label PNGs (folder, .tgz), the pixel-count table and the full labelled .mat
(MATLAB v7.3 / HDF5), each on small files generated here in the real layouts."""

from __future__ import annotations

import tarfile

import cv2
import h5py
import numpy as np
import pytest

from object_boost.build import BuildInputs, build_prior_table
from object_boost.cli import main
from object_boost.nyu import (
    NyuDataError,
    accumulate,
    pixel_counts_from_pngs,
    pixel_counts_from_tsv,
    read_labelled_mat,
)
from object_boost.priors import load_prior_table

WASHBASIN, COFFEE_MUG, CUP = 'n04553703', 'n03063599', 'n07930864'


def _label_images(seed=0, count=4, shape=(12, 16)):
    rng = np.random.default_rng(seed)
    images = {}
    for index in range(1, count + 1):
        img = np.zeros(shape, np.uint8)
        for cls in rng.choice(np.arange(1, 41), size=5, replace=False):
            y, x = rng.integers(0, shape[0] - 3), rng.integers(0, shape[1] - 3)
            img[y:y + 3, x:x + 4] = cls
        images[index * 7] = img  # image indices need not be contiguous
    return images


def _write_pngs(folder, images):
    folder.mkdir()
    for index, img in images.items():
        assert cv2.imwrite(str(folder / f'new_nyu_class40_{index:04d}.png'), img)
    return folder


def _write_scene_table(path, scenes):
    lines = ['image_index_1based\tscene_type\tsplit']
    lines += [f'{i}\t{s}\ttest' for i, s in scenes.items()]
    path.write_text('\n'.join(lines) + '\n', encoding='utf-8')
    return path


def _write_pixel_tsv(path, images, scenes, names):
    header = ['image_index_1based', 'scene_type', 'split', 'unlabeled_0']
    header += [f'{k}_{n.replace(" ", "_")}' for k, n in enumerate(names, start=1)]
    lines = ['\t'.join(header)]
    for index, img in images.items():
        counts = np.bincount(img.ravel(), minlength=41)
        lines.append('\t'.join([str(index), scenes[index], 'test'] + [str(c) for c in counts]))
    path.write_text('\n'.join(lines) + '\n', encoding='utf-8')
    return path


def test_png_folder_tgz_and_pixel_table_agree(tmp_path):
    images = _label_images()
    folder = _write_pngs(tmp_path / 'pngs', images)
    archive = tmp_path / 'labels.tgz'
    with tarfile.open(archive, 'w:gz') as tar:
        tar.add(folder, arcname='test_labels_40')
    expected = {i: np.bincount(img.ravel(), minlength=41) for i, img in images.items()}
    for source in (folder, archive):
        got = pixel_counts_from_pngs(source, 40)
        assert sorted(got) == sorted(expected)
        for i in expected:
            np.testing.assert_array_equal(got[i], expected[i])

    # The whole build from PNGs equals the build from the pixel-count table.
    from object_boost.nyu import read_class40_names
    names = read_class40_names(BuildInputs().class40_names)
    scenes = {i: ('kitchen' if n % 2 else 'bedroom') for n, i in enumerate(images)}
    scene_table = _write_scene_table(tmp_path / 'scenes.tsv', scenes)
    tsv = _write_pixel_tsv(tmp_path / 'counts.tsv', images, scenes, names)
    from_png = build_prior_table(BuildInputs(scene_table=scene_table, labels40=folder)).table
    from_tsv = build_prior_table(BuildInputs(scene_table=scene_table, pixel_counts=tsv)).table
    np.testing.assert_array_equal(from_png.values, from_tsv.values)
    np.testing.assert_array_equal(from_png.images, from_tsv.images)
    assert int(from_png.images.sum()) == len(images)


def test_bad_png_inputs_are_named(tmp_path):
    folder = tmp_path / 'pngs'
    folder.mkdir()
    cv2.imwrite(str(folder / 'labels_0003.png'), np.full((4, 4), 41, np.uint8))
    with pytest.raises(NyuDataError, match='label value 41 > 40'):
        pixel_counts_from_pngs(folder, 40)
    (folder / 'labels_0003.png').unlink()
    cv2.imwrite(str(folder / 'no_index.png'), np.zeros((4, 4), np.uint8))
    with pytest.raises(NyuDataError, match='does not end in an image index'):
        pixel_counts_from_pngs(folder, 40)
    (folder / 'no_index.png').unlink()
    with pytest.raises(NyuDataError, match='no PNG label images'):
        pixel_counts_from_pngs(folder, 40)
    (tmp_path / 'broken.tgz').write_bytes(b'not a tar file')
    with pytest.raises(NyuDataError, match='not a readable folder or tar archive'):
        pixel_counts_from_pngs(tmp_path / 'broken.tgz', 40)


def test_pixel_table_errors(tmp_path):
    bad = tmp_path / 'counts.tsv'
    bad.write_text('image_index_1based\tunlabeled_0\t1_wall\n1\t3\tx\n', encoding='utf-8')
    with pytest.raises(NyuDataError, match='expected unlabeled_0 and 40 class columns'):
        pixel_counts_from_tsv(bad, 40)
    with pytest.raises(NyuDataError, match='1_wall is not an integer'):
        pixel_counts_from_tsv(bad, 1)


def test_accumulate_presence_and_pixels():
    counts = {1: np.array([5, 10, 0, 2]), 2: np.array([0, 1, 7, 0]), 3: np.array([1, 3, 3, 3])}
    scene = {1: 'a', 2: 'a', 3: 'b'}
    pres = accumulate(counts, scene, ('x', 'y', 'z'), ('a', 'b', 'c'), 'toy')
    np.testing.assert_array_equal(pres.counts, [[2, 1, 1], [1, 1, 1], [0, 0, 0]])
    np.testing.assert_array_equal(pres.images, [2, 1, 0])
    thresh = accumulate(counts, scene, ('x', 'y', 'z'), ('a', 'b', 'c'), 'toy', min_pixels=3)
    np.testing.assert_array_equal(thresh.counts, [[1, 1, 0], [1, 1, 1], [0, 0, 0]])
    pix = accumulate(counts, scene, ('x', 'y', 'z'), ('a', 'b', 'c'), 'toy', 'pixels')
    np.testing.assert_array_equal(pix.counts, [[11, 7, 2], [3, 3, 3], [0, 0, 0]])
    with pytest.raises(NyuDataError, match='image 3 has labels but no scene type'):
        accumulate(counts, {1: 'a', 2: 'a'}, ('x', 'y', 'z'), ('a',), 'toy')


# -- nyu_depth_v2_labeled.mat layout ----------------------------------------------------------

def write_labelled_mat(path, labels, names, scenes):
    """A MATLAB v7.3 file laid out like nyu_depth_v2_labeled.mat: ``labels`` stored as MATLAB
    stores an H x W x N uint16 array (HDF5 shape (N, W, H)), ``names`` and ``sceneTypes`` as
    cell columns of char arrays (object references into ``#refs#``)."""
    with h5py.File(path, 'w', userblock_size=512) as f:
        refs = f.create_group('#refs#')

        def cellstr(key, strings):
            out = np.empty((1, len(strings)), dtype=h5py.ref_dtype)
            for i, text in enumerate(strings):
                if text:
                    data = np.array([ord(c) for c in text], np.uint16).reshape(-1, 1)
                    item = refs.create_dataset(f'{key}_{i}', data=data)
                else:  # how MATLAB writes an empty char array
                    item = refs.create_dataset(f'{key}_{i}', data=np.zeros(2, np.uint64))
                    item.attrs['MATLAB_empty'] = np.uint8(1)
                item.attrs['MATLAB_class'] = np.bytes_('char')
                out[0, i] = item.ref
            ds = f.create_dataset(key, data=out)
            ds.attrs['MATLAB_class'] = np.bytes_('cell')

        ds = f.create_dataset('labels', data=np.ascontiguousarray(labels.transpose(0, 2, 1)))
        ds.attrs['MATLAB_class'] = np.bytes_('uint16')
        cellstr('names', names)
        cellstr('sceneTypes', scenes)
    header = b'MATLAB 7.3 MAT-file, Platform: GLNXA64, Created by: object_boost tests ' \
             b'HDF5 schema 1.00 .'
    with open(path, 'r+b') as handle:
        handle.write(header.ljust(116) + b'\0' * 8 + b'\x00\x02' + b'IM')
    return path


NAMES = ('bed', 'sink', 'cabinet', 'wall', 'cup', 'zzz unknown thing')


def _mat_labels():
    labels = np.zeros((3, 6, 8), np.uint16)  # 3 images of 6 x 8 (H x W)
    labels[0, :2, :] = 4       # wall
    labels[0, 3:, :3] = 1      # bed
    labels[1, :, :2] = 2       # sink
    labels[1, 4:, 4:] = 3      # cabinet
    labels[1, 0, 7] = 5        # one pixel of cup
    labels[2, 1:3, 1:3] = 2    # sink
    labels[2, 5, :] = 6        # unknown thing
    return labels


def test_mat_reader_and_894_name_priors(tmp_path):
    path = write_labelled_mat(tmp_path / 'nyu.mat', _mat_labels(), NAMES,
                              ('bedroom', 'kitchen', 'kitchen'))
    assert path.read_bytes()[:10] == b'MATLAB 7.3'
    data = read_labelled_mat(path)
    assert data.names == NAMES
    assert data.scenes == ('bedroom', 'kitchen', 'kitchen')
    np.testing.assert_array_equal(data.pixel_counts[2], [27, 0, 12, 8, 0, 1, 0])

    table = build_prior_table(BuildInputs(mat=path)).table
    assert table.level == 'nyu894' and table.classes == NAMES
    assert table.scenes == ('kitchen', 'bedroom')  # most images first
    np.testing.assert_array_equal(table.values, [[0, 2, 1, 0, 1, 1], [1, 0, 0, 1, 0, 0]])
    np.testing.assert_array_equal(table.images, [2, 1])
    # the mapping works per NYU name: ScanNet + WordNet, corrected by the exceptions
    assert table.mapping['sink'].members == {'sink': (WASHBASIN,)}
    assert set(table.mapping['cup'].imagenet) == {COFFEE_MUG, CUP}
    assert 'wall' not in table.mapping and 'zzz unknown thing' not in table.mapping
    assert table.provenance['command'].startswith('object-boost priors build --mat nyu.mat')


def test_cli_builds_and_shows_a_table_from_the_mat_file(tmp_path, capsys):
    path = write_labelled_mat(tmp_path / 'nyu.mat', _mat_labels(), NAMES,
                              ('bedroom', 'kitchen', 'kitchen'))
    out = tmp_path / 'priors894.json'
    assert main(['priors', 'build', '--mat', str(path), '--out', str(out)]) == 0
    assert load_prior_table(out).level == 'nyu894'
    assert main(['priors', 'build', '--mat', str(path), '--check', str(out)]) == 0
    assert 'identical' in capsys.readouterr().out
    assert main(['priors', 'show', '--table', str(out), '--scene', 'kitchen']) == 0
    text = capsys.readouterr().out
    assert 'sink 100%' in text and 'washbasin' in text


@pytest.mark.parametrize('breakage, problem', [
    ('no_names', "no 'names' dataset"),
    ('scene_count', '3 label images but 2 sceneTypes'),
    ('label_range', 'has label 9 but there are only 6 names'),
])
def test_mat_errors(tmp_path, breakage, problem):
    labels, names, scenes = _mat_labels(), NAMES, ('bedroom', 'kitchen', 'kitchen')
    if breakage == 'scene_count':
        scenes = scenes[:2]
    if breakage == 'label_range':
        labels[0, 0, 0] = 9
    path = write_labelled_mat(tmp_path / 'nyu.mat', labels, names, scenes)
    if breakage == 'no_names':
        with h5py.File(path, 'a') as f:
            del f['names']
    with pytest.raises(NyuDataError, match=problem):
        read_labelled_mat(path)


def test_mat_that_is_not_hdf5(tmp_path):
    path = tmp_path / 'old.mat'
    path.write_bytes(b'MATLAB 5.0 MAT-file' + b'\0' * 200)
    with pytest.raises(NyuDataError, match='not an HDF5'):
        read_labelled_mat(path)
    assert main(['priors', 'build', '--mat', str(path), '--out', str(tmp_path / 'x.json')]) == 2
