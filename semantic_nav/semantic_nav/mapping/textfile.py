"""Line records of the text formats the mapping work reads (CARMEN logs, g2o/TORO graphs)."""

from __future__ import annotations

import gzip
import io
from collections.abc import Callable, Iterator
from pathlib import Path


def records(path: Path, encoding: str,
            error: Callable[[Path, int | None, str], Exception]
            ) -> Iterator[tuple[int, list[str]]]:
    """(line number, whitespace-split tokens) of every non-empty, non-``#`` line of a text
    file, gzipped when it ends in ``.gz``. Open/read/decode failures raise ``error(path,
    line or None, problem)``."""
    try:
        raw = gzip.open(path, 'rb') if path.suffix == '.gz' else open(path, 'rb')
    except OSError as exc:
        raise error(path, None, f'cannot open: {exc.strerror or exc}') from exc
    try:
        with io.TextIOWrapper(raw, encoding=encoding, errors='strict') as handle:
            for number, line in enumerate(handle, start=1):
                tokens = line.split()
                if tokens and not tokens[0].startswith('#'):
                    yield number, tokens
    except UnicodeDecodeError as exc:
        raise error(path, None, 'not a text file') from exc
    except (OSError, EOFError) as exc:  # gzip CRC errors, truncation
        raise error(path, None, f'cannot read: {exc}') from exc
