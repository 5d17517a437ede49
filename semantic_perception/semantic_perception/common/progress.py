"""The one progress bar of every long CLI job (replays, map-carmen, carmen-to-bag,
optimize-graph, classify, the demo world), on tqdm.

It writes to stderr only, so a command's stdout and output files stay byte-identical whether
or not a bar is shown, and it is shown only when stderr is a terminal: CI logs and pipes stay
quiet. ``SEMANTIC_NAV_PROGRESS=0`` turns it off, ``=1`` forces it on (e.g. under ``script``).
tqdm (a well-kept library) draws rate, ETA and elapsed time and throttles its redraws.
"""

from __future__ import annotations

import os
import sys
from typing import TextIO

from tqdm import tqdm

ENV = 'SEMANTIC_NAV_PROGRESS'
"""Environment override: ``0`` never shows a bar, ``1`` always (when not disabled in code)."""


def progress_enabled(stream: TextIO, enabled: bool | None = None) -> bool:
    """Whether a bar is drawn on ``stream``: ``enabled`` if given (False wins over the
    environment), else the environment override, else whether ``stream`` is a terminal."""
    if enabled is False:
        return False
    override = os.environ.get(ENV, '').strip()
    if override in ('0', '1'):
        return override == '1'
    if enabled:
        return True
    isatty = getattr(stream, 'isatty', None)
    try:
        return bool(isatty()) if isatty is not None else False
    except (OSError, ValueError):   # a closed stream
        return False


class Progress:
    """``with Progress(total, 'replay', unit='msg') as bar: bar.update(1)``.

    ``total`` None or <= 0: a counter without percentage/ETA. ``enabled`` None: decided by
    :func:`progress_enabled`. ``count`` is kept whether or not a bar is drawn.
    """

    def __init__(self, total: int | float | None, description: str = '',
                 stream: TextIO | None = None, enabled: bool | None = None,
                 unit: str = 'it'):
        self.total = total if total and total > 0 else None
        self.description = description
        self.stream = stream if stream is not None else sys.stderr
        self.enabled = progress_enabled(self.stream, enabled)
        self.count = 0
        self._bar = None
        if self.enabled:
            self._bar = tqdm(total=self.total, desc=description, file=self.stream, unit=unit,
                             dynamic_ncols=True, mininterval=0.2, leave=True,
                             unit_scale=unit != 'it', smoothing=0.1)

    def __enter__(self) -> Progress:
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def update(self, n: int | float = 1) -> None:
        self.count += n
        if self._bar is not None:
            self._bar.update(n)

    def set_postfix(self, text: str) -> None:
        """A short status after the bar (e.g. the current error of an optimiser)."""
        if self._bar is not None:
            self._bar.set_postfix_str(text, refresh=False)

    def close(self) -> None:
        if self._bar is not None:
            self._bar.close()
            self._bar = None
