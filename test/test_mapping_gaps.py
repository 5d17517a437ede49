"""Missing scans detected from the stamps of a periodic stream."""

from __future__ import annotations

import numpy as np
import pytest

from semantic_nav.mapping.gaps import StreamGapMonitor

PERIOD = 25_000_000  # a 40 Hz laser


def test_counts_the_scans_a_gap_lost_despite_jitter():
    rng = np.random.default_rng(0)
    monitor = StreamGapMonitor()
    stamps = np.arange(400) * PERIOD + rng.normal(0, 0.05 * PERIOD, 400).astype(np.int64)
    dropped = set(range(100, 107)) | {200, 301, 302}          # 10 scans lost
    reported = [monitor.add(int(t)) for i, t in enumerate(stamps) if i not in dropped]
    assert monitor.missing == 10 and sum(reported) == 10
    assert sorted(r for r in reported if r) == [1, 2, 7]
    assert monitor.period_ns == pytest.approx(PERIOD, rel=0.05)


def test_no_report_before_the_period_is_known_nor_on_a_restart():
    monitor = StreamGapMonitor(min_intervals=10)
    for i in range(5):
        assert monitor.add(i * PERIOD) == 0
    assert monitor.add(50 * PERIOD) == 0          # period not known yet
    assert monitor.period_ns is None
    base = 10**12
    for i in range(20):
        monitor.add(base + i * PERIOD)
    assert monitor.add(0) == 0                    # stamps went backwards: start again
    assert monitor.period_ns is None and monitor.missing == 0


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
    assert 0 < sum(reports) <= 11 and not any(reports[-20:])
    with pytest.raises(ValueError):
        StreamGapMonitor(window=3, min_intervals=5)
