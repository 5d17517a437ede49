"""Atomic file writes: a reader sees the old file or the complete new one, never a torn one.

Write to a temporary file in the destination directory, flush and fsync it, rename it over
the destination (atomic on POSIX), then fsync the directory so the rename survives a crash.
:func:`atomic_directory` does the same for a directory, :func:`atomic_file_set` for a set of
files that must change together (generations behind one symlink).
"""

from __future__ import annotations

import contextlib
import fcntl
import os
import re
import shutil
import tempfile
from collections.abc import Iterator, Mapping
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


# -- sets of files ---------------------------------------------------------------------------
#
# One rename switches a whole set: every name a user opens, DIR/<name>, is a relative symlink
# DIR/<name> -> STORE/current/<file>, and STORE/current -> <generation> is the one pointer a
# save replaces (os.replace of a fresh symlink). A save writes generation STORE/<NNNNNN>/ in a
# private STORE/.partial-<NNNNNN>/, fsyncs it, renames it into place and only then moves the
# pointer; a kill at any point leaves the pointer on the old, complete generation.

POINTER = 'current'
_GENERATION = re.compile(r'[0-9]{6,}')
_PARTIAL = '.partial-'


class FileSetTarget:
    """Where one save of a file set writes its files (see :func:`atomic_file_set`)."""

    def __init__(self, directory: Path, prefix: str, private: bool):
        self.directory = directory
        #: ``directory`` as a path relative to the set's directory, with a trailing ``/`` ('' for
        #: a flat save): how a file read from the set's directory names a file of this save.
        self.prefix = prefix
        #: True for a private generation directory; False for a flat first save, whose files
        #: are written one by one, each atomically, and should be written manifest last.
        self.private = private

    def path(self, name: str) -> Path:
        """Where a writer of its own (that writes atomically) puts the file ``name``."""
        return self.directory / name

    def write_bytes(self, name: str, data: bytes) -> Path:
        path = self.path(name)
        if self.private:
            path.write_bytes(data)  # fsynced with the whole generation before it is published
        else:
            atomic_write_bytes(path, data)
        return path

    def write_text(self, name: str, text: str) -> Path:
        return self.write_bytes(name, text.encode('utf-8'))


@contextlib.contextmanager
def atomic_file_set(directory: str | os.PathLike, store: str, links: Mapping[str, str],
                    *, flat_first: bool = False) -> Iterator[FileSetTarget]:
    """Save a set of files that readers of ``directory`` see switch all at once.

    ``links`` maps each name in ``directory`` to the file of a generation it shows
    (``{'m.yaml': 'm.pinned.yaml', 'm.pgm': 'm.pgm', ...}``); ``store`` is the generation
    directory's name in ``directory``. Yields where to write the files. When the block ends
    cleanly the new generation is published with one rename and the superseded one is kept
    until the next save (a reader that resolved the old pointer just before can finish);
    when it raises, or the process dies, readers keep the old set. Each save first removes what
    interrupted or superseded saves left (:func:`remove_stale_file_set`).

    Every save, the first included, writes a generation, so a save killed at any point leaves
    either the old set or none (never some files of a set). ``flat_first=True`` saves a set
    with none of its names in ``directory`` yet as plain files instead, each written
    atomically: for outputs whose whole directory is published atomically anyway (a replay's
    output directory) or that a person copies around (plain files, no symlinks). The next save
    of a flat set moves it into a generation (hard links), then switches to the new one, so
    readers never see a mix. Saves of one directory are serialised with ``flock`` on it.
    """
    directory = Path(directory)
    directory.mkdir(parents=True, exist_ok=True)
    store_path = directory / store
    with _locked(directory):
        _remove_stale(directory, store, links, keep_previous=False)
        adopted = _adopt(directory, store, links)   # a flat set first becomes a generation
        if flat_first and not adopted and _current(store_path) is None \
                and not any(os.path.lexists(directory / name) for name in links):
            target = FileSetTarget(directory, '', private=False)
            try:
                yield target
            except BaseException:
                for name in links:  # nothing was there before this save
                    with contextlib.suppress(FileNotFoundError):
                        os.unlink(directory / name)
                raise
            return
        generation = _next_generation(store_path)
        partial = store_path / f'{_PARTIAL}{generation}'
        partial.mkdir(parents=True)
        try:
            yield FileSetTarget(partial, f'{store}/{generation}/', private=True)
        except BaseException:
            shutil.rmtree(partial, ignore_errors=True)
            if _current(store_path) is None:   # a failed first save leaves nothing
                with contextlib.suppress(OSError):
                    store_path.rmdir()
            raise
        _publish(directory, store, links, partial, generation)
        _remove_stale(directory, store, links, keep_previous=True)   # an adopted one's parent


def remove_stale_file_set(directory: str | os.PathLike, store: str, links: Mapping[str, str],
                          keep_previous: bool = True) -> None:
    """Remove what interrupted saves of the set left: temporary files of its names in
    ``directory``, partial and unpublished generations; superseded generations too, except the
    newest one when ``keep_previous``. Safe to call at any time (takes the save lock)."""
    directory = Path(directory)
    if directory.is_dir():
        with _locked(directory):
            _remove_stale(directory, store, links, keep_previous)


@contextlib.contextmanager
def _locked(directory: Path) -> Iterator[None]:
    fd = os.open(directory, os.O_RDONLY)
    try:
        with contextlib.suppress(OSError):  # no flock here (some network filesystems)
            fcntl.flock(fd, fcntl.LOCK_EX)
        yield
    finally:
        os.close(fd)   # releases the lock, as a killed process does


def _current(store_path: Path) -> str | None:
    try:
        target = os.readlink(store_path / POINTER)
    except OSError:
        return None
    if _GENERATION.fullmatch(target) and (store_path / target).is_dir():
        return target
    return None


def _generations(store_path: Path) -> list[str]:
    try:
        names = os.listdir(store_path)
    except OSError:
        return []
    return sorted((n for n in names if _GENERATION.fullmatch(n)), key=int)


def _next_generation(store_path: Path) -> str:
    existing = _generations(store_path)
    return f'{int(existing[-1]) + 1 if existing else 1:06d}'


def _is_ours(directory: Path, store: str, name: str, inner: str) -> bool:
    try:
        return os.readlink(directory / name) == f'{store}/{POINTER}/{inner}'
    except OSError:
        return False


def _temporary_names(links: Mapping[str, str]) -> re.Pattern:
    """Names of atomic_write's temporaries (``.<name>.<8 random>.tmp``) and of our link
    temporaries (``.<name>.link``) for the set's names."""
    names = '|'.join(re.escape(n) for n in links)
    return re.compile(rf'\.(?:{names})\.(?:[a-z0-9_]{{8}}\.tmp|link)')


def _remove_stale(directory: Path, store: str, links: Mapping[str, str],
                  keep_previous: bool) -> None:
    temporary = _temporary_names(links)
    for entry in os.scandir(directory):
        if temporary.fullmatch(entry.name):
            with contextlib.suppress(FileNotFoundError):
                os.unlink(entry.path)
    store_path = directory / store
    if not store_path.is_dir() or store_path.is_symlink():
        return
    current = _current(store_path)
    keep = set()
    if current is not None:
        keep = {POINTER, current}
        older = [g for g in _generations(store_path) if int(g) < int(current)]
        if keep_previous and older:
            keep.add(older[-1])
    for entry in os.scandir(store_path):
        if entry.name in keep:
            continue
        if entry.is_dir(follow_symlinks=False):
            shutil.rmtree(entry.path, ignore_errors=True)
        else:
            with contextlib.suppress(FileNotFoundError):
                os.unlink(entry.path)
    if current is None:
        with contextlib.suppress(OSError):
            store_path.rmdir()
    _fsync_directory(store_path if current is not None else directory)


def _adopt(directory: Path, store: str, links: Mapping[str, str]) -> bool:
    """Move names that are not (yet) our links — a flat set, files of an older release — into
    a generation of their own, unchanged (hard links), and replace them by links to it: every
    name shows the same bytes before and after. False if there was nothing to adopt."""
    foreign = [n for n in links if os.path.lexists(directory / n)
               and not _is_ours(directory, store, n, links[n])]
    if not foreign:
        return False
    store_path = directory / store
    current = _current(store_path)
    generation = _next_generation(store_path)
    partial = store_path / f'{_PARTIAL}{generation}'
    partial.mkdir(parents=True)
    for name, inner in links.items():
        source = directory / name if name in foreign else \
            store_path / current / inner if current is not None else None
        if source is None or not source.exists():
            continue
        try:
            os.link(source, partial / inner)
        except OSError:  # another filesystem, or no hard links here
            shutil.copyfile(source, partial / inner)
    _publish(directory, store, links, partial, generation)
    return True


def _publish(directory: Path, store: str, links: Mapping[str, str], partial: Path,
             generation: str) -> None:
    """Make ``partial`` generation ``generation`` and switch the set to it."""
    store_path = directory / store
    for entry in os.scandir(partial):
        fd = os.open(entry.path, os.O_RDONLY)
        try:
            os.fsync(fd)
        finally:
            os.close(fd)
    _fsync_directory(partial)
    final = store_path / generation
    os.rename(partial, final)
    _fsync_directory(store_path)
    # a name new to the set gets its link first: it dangles (the name is missing, as before)
    # until the pointer moves
    for name, inner in links.items():
        if (final / inner).exists() and not os.path.lexists(directory / name):
            _replace_with_symlink(directory / name, f'{store}/{POINTER}/{inner}')
    _fsync_directory(directory)
    _replace_with_symlink(store_path / POINTER, generation)   # the switch
    _fsync_directory(store_path)
    for name, inner in links.items():
        ours = _is_ours(directory, store, name, inner)
        if (final / inner).exists() and not ours:
            # a file being adopted: the generation holds the same bytes
            _replace_with_symlink(directory / name, f'{store}/{POINTER}/{inner}')
        elif not (final / inner).exists() and ours:   # a name the new set does not have
            os.unlink(directory / name)
    _fsync_directory(directory)


def _replace_with_symlink(path: Path, target: str) -> None:
    temporary = path.with_name(f'.{path.name}.link')
    with contextlib.suppress(FileNotFoundError):
        os.unlink(temporary)
    os.symlink(target, temporary)
    os.replace(temporary, path)
