"""Atomic writes never leave a torn or partial file."""

from __future__ import annotations

import pytest

from semantic_perception.common.atomic import atomic_write, atomic_write_bytes, atomic_write_text


def test_replaces_file_completely(tmp_path):
    path = tmp_path / 'map.yaml'
    atomic_write_text(path, 'old\n')
    atomic_write_bytes(path, b'new\n')
    assert path.read_bytes() == b'new\n'
    assert [p.name for p in tmp_path.iterdir()] == ['map.yaml']


def test_failure_keeps_old_file_and_leaves_no_temp(tmp_path):
    path = tmp_path / 'layers.npz'
    atomic_write_bytes(path, b'saved')
    with pytest.raises(RuntimeError), atomic_write(path) as handle:
        handle.write(b'half of a new fi')
        raise RuntimeError('disk pulled')
    assert path.read_bytes() == b'saved'
    assert [p.name for p in tmp_path.iterdir()] == ['layers.npz']


def test_creates_parent_directories(tmp_path):
    path = tmp_path / 'a' / 'b' / 'c.txt'
    atomic_write_text(path, 'x')
    assert path.read_text() == 'x'
