"""The semantic-perception CLI (argument parsing only; the work is in the core)."""

from __future__ import annotations

from semantic_perception.cli import main


def test_labels_prints_the_table(capsys):
    assert main(['labels', '--domain', 'campus']) == 0
    out = capsys.readouterr().out
    assert '13 classes' in out and 'botanical_garden' in out and '0.077' in out


def test_labels_list(capsys):
    assert main(['labels', '--list']) == 0
    assert capsys.readouterr().out.split() == ['office', 'campus']


def test_bad_config_is_a_clear_error(tmp_path, capsys):
    bad = tmp_path / 'places.yaml'
    bad.write_text('version: 1\ndomains: {}\n')
    assert main(['labels', '--config', str(bad)]) == 2
    err = capsys.readouterr().err
    assert 'semantic-perception: error:' in err and 'domains' in err and 'no domains' in err
