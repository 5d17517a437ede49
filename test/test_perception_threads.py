"""Thread counts set for the calling thread only (semantic_perception.network.threads)."""

from __future__ import annotations

import threading

import pytest
import torch

from semantic_perception.network.threads import local_threads_supported, set_local_threads

pytestmark = pytest.mark.skipif(not local_threads_supported(),
                                reason="torch's OpenMP runtime is not reachable here")


def _in_thread(fn):
    out = {}
    t = threading.Thread(target=lambda: out.update(value=fn()))
    t.start()
    t.join(30)
    return out['value']


def test_local_count_changes_neither_the_caller_nor_threads_started_meanwhile():
    before = torch.get_num_threads()
    torch.set_num_threads(2)
    try:
        holding, release = threading.Event(), threading.Event()
        seen = {}

        def worker():
            assert set_local_threads(1)
            seen['worker'] = torch.get_num_threads()
            a = torch.randn(300, 300)
            seen['worker mm'] = float(torch.mm(a, a).sum())  # MKL on its one thread
            holding.set()
            release.wait(30)
            seen['worker later'] = torch.get_num_threads()
        t = threading.Thread(target=worker)
        t.start()
        assert holding.wait(30)
        # a thread whose first torch call falls while the worker holds 1 gets the default
        # (torch.set_num_threads(1) in the worker would have given it 1, for good)
        assert _in_thread(torch.get_num_threads) == 2
        release.set()
        t.join(30)
        assert seen['worker'] == 1 and seen['worker later'] == 1
        assert torch.get_num_threads() == 2
    finally:
        torch.set_num_threads(before)


def test_bad_counts_change_nothing():
    before = torch.get_num_threads()
    assert not set_local_threads(0) and not set_local_threads(-2)
    assert torch.get_num_threads() == before
