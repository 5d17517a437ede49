"""Atomic file writes: a reader sees the old file or the complete new one, never a torn one.

Write to a temporary file in the destination directory, flush and fsync it, rename it over
the destination (atomic on POSIX), then fsync the directory so the rename survives a crash.
"""

from __future__ import annotations

import contextlib
import os
import shutil
import tempfile
from collections.abc import Iterator
from pathlib import Path
from typing import IO


@contextlib.contextmanager
def atomic_write(path: str | os.PathLike, mode: str = 'wb',
                 encoding: str | None = None) -> Iterator[IO]:
    """Open a temporary file that replaces ``path`` when the ``with`` block ends cleanly.

    If the block raises, the temporary file is removed and ``path`` is left untouched.
    """
    if mode not in ('wb', 'w'):
        raise ValueError(f"mode must be 'wb' or 'w', got {mode!r}")
    path = Path(path)
    directory = path.parent if str(path.parent) else Path('.')
    directory.mkdir(parents=True, exist_ok=True)
    fd, tmp_name = tempfile.mkstemp(prefix=f'.{path.name}.', suffix='.tmp', dir=directory)
    try:
        # mkstemp creates 0600; a saved map or report should be readable like any file
        try:
            os.fchmod(fd, os.stat(path).st_mode & 0o7777)
        except FileNotFoundError:
            os.fchmod(fd, 0o644)
        if mode == 'w':
            handle = os.fdopen(fd, 'w', encoding=encoding or 'utf-8', newline='')
        else:
            handle = os.fdopen(fd, 'wb')
        with handle:
            yield handle
            handle.flush()
            os.fsync(handle.fileno())
        os.replace(tmp_name, path)
    except BaseException:
        with contextlib.suppress(FileNotFoundError):
            os.unlink(tmp_name)
        raise
    _fsync_directory(directory)


def _fsync_directory(directory: Path) -> None:
    try:
        fd = os.open(directory, os.O_RDONLY)
    except OSError:
        return  # not supported on this platform / filesystem
    try:
        os.fsync(fd)
    except OSError:
        pass
    finally:
        os.close(fd)


def atomic_write_bytes(path: str | os.PathLike, data: bytes) -> None:
    """Replace ``path`` atomically with ``data``."""
    with atomic_write(path, 'wb') as handle:
        handle.write(data)


def atomic_write_text(path: str | os.PathLike, text: str) -> None:
    """Replace ``path`` atomically with UTF-8 ``text`` (newlines written as given)."""
    with atomic_write(path, 'w') as handle:
        handle.write(text)


@contextlib.contextmanager
def atomic_directory(path: str | os.PathLike, create: bool = True) -> Iterator[Path]:
    """Build a directory that replaces ``path`` only when the block ends cleanly.

    Yields ``<path>.partial`` (removed first if a crashed run left one; created unless
    ``create`` is False, for writers that insist on creating their directory). If the block
    raises, the partial directory is removed and ``path`` is left as it was; otherwise the old
    ``path`` is moved aside, the partial one renamed to it, and the old one removed. Nothing
    half-written ever sits at ``path``.
    """
    path = Path(path)
    partial = path.with_name(path.name + '.partial')
    if partial.exists():
        shutil.rmtree(partial)
    if create:
        partial.mkdir(parents=True)
    else:
        partial.parent.mkdir(parents=True, exist_ok=True)
    try:
        yield partial
    except BaseException:
        shutil.rmtree(partial, ignore_errors=True)
        raise
    # swap: the old directory is moved aside first and removed only once the new one is in place
    old = path.with_name(path.name + '.old')
    if old.exists():
        shutil.rmtree(old)
    if path.exists():
        path.rename(old)
    partial.rename(path)
    shutil.rmtree(old, ignore_errors=True)
