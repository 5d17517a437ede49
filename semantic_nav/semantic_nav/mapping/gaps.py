"""Missing-message detection on a periodic stream (laser scans) from its stamps alone.

A sensor-data subscription drops messages silently when the node is busy (a re-render, a large
map publication) or the network loses them; the mapper never sees them, so nothing else could
count them. A laser publishes at a steady rate, so a gap of several periods between two
consecutive stamps means the scans in between were lost.

The period comes from the sensor when it states one (``LaserScan.scan_time``) and the stamps
agree with it; otherwise it is estimated from the stamps as a low quantile of the recent
intervals, which still shows the true period while at least a quarter of the intervals are
gap-free. A steady loss of every other scan from the start, without ``scan_time``, looks
exactly like a laser at half the rate and cannot be told apart from the stamps.
"""

from __future__ import annotations

from collections import deque

import numpy as np

NS = 1_000_000_000


class StreamGapMonitor:
    """Estimate how many messages of a periodic stream went missing.

    ``add(stamp_ns, period_hint_ns)`` returns the number missing before that stamp: an
    interval longer than ``factor`` periods counts ``round(interval / period) - 1``. The period
    is ``period_hint_ns`` when given and no recent interval is shorter than 0.7 of it (a hint
    the stamps contradict is ignored), else the ``quantile`` of the last ``window`` intervals
    once ``min_intervals`` were seen. An interval longer than ``max_gap_s`` (a driver restart,
    a clock step) and stamps that go backwards (a replayed bag restarted) restart the estimate
    and count nothing; ``restarts`` counts them.
    """

    def __init__(self, window: int = 50, min_intervals: int = 10, factor: float = 1.8,
                 quantile: float = 0.25, max_gap_s: float = 10.0):
        if window < min_intervals or min_intervals < 1 or factor <= 1.0 or \
                not 0.0 <= quantile <= 1.0 or max_gap_s <= 0.0:
            raise ValueError('need window >= min_intervals >= 1, factor > 1, '
                             'quantile in [0, 1] and max_gap_s > 0')
        self._intervals: deque[int] = deque(maxlen=window)
        self._min = min_intervals
        self._factor = factor
        self._quantile = quantile
        self._max_gap_ns = int(max_gap_s * NS)
        self._last: int | None = None
        self.missing = 0
        """Missing messages reported so far."""
        self.restarts = 0
        """Long silences and backward stamps that restarted the estimate."""

    def period_ns(self, hint_ns: float | None = None) -> float | None:
        """The period [ns] the next interval is judged by (None while unknown)."""
        if hint_ns is not None and hint_ns > 0 and (
                not self._intervals or min(self._intervals) >= 0.7 * hint_ns):
            return float(hint_ns)
        if len(self._intervals) < self._min:
            return None
        return float(np.quantile(np.fromiter(self._intervals, np.int64), self._quantile))

    def reset(self) -> None:
        """Forget the stream (e.g. after the map was cleared)."""
        self._intervals.clear()
        self._last = None

    def add(self, stamp_ns: int, period_hint_ns: float | None = None) -> int:
        """Feed the next stamp [ns] (and the sensor's stated period, if any); returns the
        number of messages missing before it."""
        last, self._last = self._last, int(stamp_ns)
        if last is None:
            return 0
        interval = self._last - last
        if interval == 0:
            return 0
        if interval < 0 or interval > self._max_gap_ns:
            self._intervals.clear()
            self.restarts += 1
            return 0
        period = self.period_ns(period_hint_ns)
        missing = 0
        if period is not None and interval > self._factor * period:
            missing = max(1, int(round(interval / period)) - 1)
            self.missing += missing
        # gaps enter the window too: the low quantile ignores them while they are fewer than
        # three quarters, and follows a real change of rate within the window
        self._intervals.append(interval)
        return missing
