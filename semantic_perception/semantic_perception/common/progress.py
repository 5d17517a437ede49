"""A small text progress bar for long CLI jobs (replays, batch classification).

It writes to stderr only, so a command's stdout and output files stay byte-identical whether
or not a bar is shown. Disabled automatically when stderr is not a terminal.
"""

from __future__ import annotations

import sys
import time
from typing import TextIO


class Progress:
    """``with Progress(total, 'replay') as bar: bar.update(1)``; redraws at most 5 times/s."""

    def __init__(self, total: int | None, description: str = '', stream: TextIO | None = None,
                 enabled: bool | None = None, width: int = 30):
        self.total = total if total and total > 0 else None
        self.description = description
        self.stream = stream if stream is not None else sys.stderr
        if enabled is None:
            enabled = bool(getattr(self.stream, 'isatty', lambda: False)())
        self.enabled = enabled
        self.width = width
        self.count = 0
        self._start = time.monotonic()
        self._last_draw = 0.0

    def __enter__(self) -> Progress:
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def update(self, n: int = 1) -> None:
        self.count += n
        if self.enabled:
            now = time.monotonic()
            if now - self._last_draw >= 0.2:
                self._last_draw = now
                self._draw(now)

    def _draw(self, now: float) -> None:
        elapsed = now - self._start
        rate = self.count / elapsed if elapsed > 0 else 0.0
        if self.total:
            frac = min(self.count / self.total, 1.0)
            filled = int(frac * self.width)
            bar = '#' * filled + '-' * (self.width - filled)
            eta = (self.total - self.count) / rate if rate > 0 else float('nan')
            text = (f'\r{self.description} [{bar}] {self.count}/{self.total} '
                    f'{frac:5.1%} {rate:.0f}/s eta {eta:.0f}s ')
        else:
            text = f'\r{self.description} {self.count} {rate:.0f}/s '
        self.stream.write(text)
        self.stream.flush()

    def close(self) -> None:
        if self.enabled:
            self._draw(time.monotonic())
            self.stream.write('\n')
            self.stream.flush()
