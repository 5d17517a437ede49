"""The CLIs' one progress bar (semantic_perception.common.progress, on tqdm): drawn on a
terminal with rate and ETA, silent in pipes and CI, never on stdout."""

from __future__ import annotations

import io
from pathlib import Path

import pytest

from semantic_perception.common.progress import ENV, Progress, progress_enabled


class Terminal(io.StringIO):
    def isatty(self) -> bool:
        return True


@pytest.fixture(autouse=True)
def no_override(monkeypatch):
    monkeypatch.delenv(ENV, raising=False)


def test_a_pipe_gets_nothing_but_the_count_is_kept():
    pipe = io.StringIO()
    with Progress(10, 'replay', stream=pipe) as bar:
        for _ in range(10):
            bar.update(1)
    assert pipe.getvalue() == '' and bar.count == 10 and not bar.enabled


def test_a_terminal_gets_a_bar_with_rate_and_eta():
    tty = Terminal()
    with Progress(200, 'mapping', stream=tty, unit='scan') as bar:
        for _ in range(200):
            bar.update(1)
        bar.set_postfix('chi2 1.5')
    text = tty.getvalue()
    assert bar.enabled and 'mapping' in text and '200/200' in text and '100%' in text
    assert 'scan/s' in text            # rate
    assert '<' in text                 # tqdm's elapsed<remaining (the ETA)


def test_unknown_total_is_a_counter():
    tty = Terminal()
    with Progress(None, 'crops', stream=tty) as bar:
        bar.update(7)
    assert '7' in tty.getvalue() and '%' not in tty.getvalue()


def test_environment_override_and_explicit_off(monkeypatch):
    tty, pipe = Terminal(), io.StringIO()
    assert progress_enabled(tty) and not progress_enabled(pipe)
    monkeypatch.setenv(ENV, '0')
    assert not progress_enabled(tty)
    monkeypatch.setenv(ENV, '1')
    assert progress_enabled(pipe)
    assert not progress_enabled(tty, enabled=False)   # --quiet wins over the environment


def test_optimize_graph_draws_on_stderr_and_stdout_is_the_same(monkeypatch, capsys):
    from semantic_nav.cli import main

    graph = str(Path(__file__).parent / 'data' / 'pose-graphs' / 'w100.graph')
    assert main(['optimize-graph', graph]) == 0
    quiet = capsys.readouterr()
    assert 'Gauss-Newton:' not in quiet.err          # pytest's capture is not a terminal
    monkeypatch.setenv(ENV, '1')
    assert main(['optimize-graph', graph]) == 0
    shown = capsys.readouterr()
    assert 'Gauss-Newton:' in shown.err and 'chi2' in shown.err
    strip = [line for line in shown.out.splitlines() if 'iterations,' not in line]  # timing
    assert strip == [line for line in quiet.out.splitlines() if 'iterations,' not in line]
