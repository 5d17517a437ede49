"""Missing scans detected from the stamps of a periodic stream."""

from __future__ import annotations

import numpy as np
import pytest

from semantic_nav.mapping.gaps import StreamGapMonitor

PERIOD = 25_000_000  # a 40 Hz laser


def _stamps(n: int, jitter: float = 0.05, seed: int = 0) -> np.ndarray:
    rng = np.random.default_rng(seed)
    return np.arange(n) * PERIOD + rng.normal(0, jitter * PERIOD, n).astype(np.int64)


def test_counts_the_scans_a_gap_lost_despite_jitter():
    monitor = StreamGapMonitor()
    dropped = set(range(100, 107)) | {200, 301, 302}          # 10 scans lost
    reported = [monitor.add(int(t)) for i, t in enumerate(_stamps(400)) if i not in dropped]
    assert monitor.missing == 10 and sum(reported) == 10
    assert sorted(r for r in reported if r) == [1, 2, 7]
    assert monitor.period_ns() == pytest.approx(PERIOD, rel=0.05)


def test_sustained_loss_is_counted_from_the_stamps_or_the_stated_period():
    # half of the scans lost at random (a node busy half the time): the low quantile of the
    # intervals still shows the laser's period
    rng = np.random.default_rng(1)
    kept = rng.random(2000) < 0.5
    kept[:12] = True
    monitor = StreamGapMonitor()
    for t, keep in zip(_stamps(2000, seed=2), kept):
        if keep:
            monitor.add(int(t))
    last_kept = int(np.flatnonzero(kept)[-1])
    lost = last_kept + 1 - int(kept.sum())
    # a 2-period gap shortened by 5 % jitter on both stamps can pass for 1.8 periods
    assert lost * 0.99 <= monitor.missing <= lost
    # every other scan lost from the start looks like a 20 Hz laser from the stamps alone;
    # LaserScan.scan_time (the stated period) tells
    blind, told = StreamGapMonitor(), StreamGapMonitor()
    for t in _stamps(400, seed=3)[::2]:
        blind.add(int(t))
        told.add(int(t), period_hint_ns=PERIOD)
    assert blind.missing == 0 and told.missing == 199
    # a stated period the stamps contradict (scans come faster than it says) is ignored
    wrong = StreamGapMonitor()
    for t in _stamps(400, seed=4):
        wrong.add(int(t), period_hint_ns=4 * PERIOD)
    assert wrong.missing == 0


def test_no_report_before_the_period_is_known_nor_across_restarts():
    monitor = StreamGapMonitor(min_intervals=10)
    for i in range(5):
        assert monitor.add(i * PERIOD) == 0
    assert monitor.add(50 * PERIOD) == 0          # period not known yet
    assert monitor.period_ns() is None
    base = 10**12
    for i in range(20):
        monitor.add(base + i * PERIOD)            # 1000 s later: a restart, not 40,000 lost
    assert monitor.missing == 0 and monitor.restarts == 1
    assert monitor.add(base + 19 * PERIOD + 4 * PERIOD) == 3
    assert monitor.add(0) == 0                    # stamps went backwards: start again
    assert monitor.period_ns() is None and monitor.restarts == 2


def test_follows_a_change_of_rate():
    monitor = StreamGapMonitor(window=20, min_intervals=5)
    t = 0
    for _ in range(30):
        t += PERIOD
        monitor.add(t)
    reports = []
    for _ in range(40):                           # the laser now runs at half the rate
        t += 2 * PERIOD
        reports.append(monitor.add(t))
    assert 0 < sum(reports) <= 16 and not any(reports[-20:])
    with pytest.raises(ValueError):
        StreamGapMonitor(window=3, min_intervals=5)
