"""Missing-message detection on a periodic stream (laser scans) from its stamps alone.

A sensor-data subscription drops messages silently when the node is busy (a re-render, a large
map publication) or the network loses them; the mapper never sees them, so nothing else could
count them. A laser publishes at a steady rate, so a gap of several periods between two
consecutive stamps means the scans in between were lost.
"""

from __future__ import annotations

from collections import deque

import numpy as np


class StreamGapMonitor:
    """Estimate how many messages of a periodic stream went missing.

    The nominal period is the median of the last ``window`` intervals (robust to the gaps
    themselves while they are rare); once ``min_intervals`` were seen, an interval longer than
    ``factor`` periods reports ``round(interval / period) - 1`` missing messages. Stamps that
    go backwards (a replayed bag restarted, a clock reset) restart the estimate.
    """

    def __init__(self, window: int = 50, min_intervals: int = 10, factor: float = 1.8):
        if window < min_intervals or min_intervals < 1 or factor <= 1.0:
            raise ValueError('need window >= min_intervals >= 1 and factor > 1')
        self._intervals: deque[int] = deque(maxlen=window)
        self._min = min_intervals
        self._factor = factor
        self._last: int | None = None
        self.missing = 0
        """Missing messages reported so far."""

    @property
    def period_ns(self) -> float | None:
        """The current nominal period [ns] (None until ``min_intervals`` were seen)."""
        if len(self._intervals) < self._min:
            return None
        return float(np.median(np.fromiter(self._intervals, np.int64)))

    def add(self, stamp_ns: int) -> int:
        """Feed the next stamp [ns]; returns the number of messages missing before it."""
        last, self._last = self._last, int(stamp_ns)
        if last is None:
            return 0
        interval = self._last - last
        if interval <= 0:
            if interval < 0:
                self._intervals.clear()
            return 0
        period = self.period_ns
        missing = 0
        if period is not None and interval > self._factor * period:
            missing = max(1, int(round(interval / period)) - 1)
            self.missing += missing
        # gaps enter the window too: the median ignores them while they are a minority, and
        # follows a real change of rate (a reconfigured laser) within window / 2 messages
        self._intervals.append(interval)
        return missing
