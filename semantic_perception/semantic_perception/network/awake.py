"""Keep this process's cores awake for the length of a forward pass, on virtual machines.

Why: torch's OpenMP threads sleep (``OMP_WAIT_POLICY=PASSIVE``, set by this package) while
they wait for each other, so that they never take a core from another process. On a virtual
machine a virtual CPU with nothing to run halts, and the host lends its physical core -- or
the hyperthread beside ours -- to another tenant until it is woken. A single-image pass
wakes and idles the second core at every layer, and the bench measured it: spinning OpenMP
threads (``ACTIVE``) ran the same pass about twice as fast, the one-thread layers included
(``bench/perception.py``, docs/perception.md). Spinning OpenMP threads are not an option
by default: they keep spinning between frames and wait for descheduled peers when other
processes share the cores.

:class:`CoreKeeper` runs one helper thread per core of the process's CPU set, pinned to that
core, at ``SCHED_IDLE`` priority: the kernel runs it only when nothing else wants the core,
so it never takes time from another thread or process. Between passes each helper is
blocked in ``read()`` on a pipe of its own (no CPU at all); ``with cores_awake(x):`` wakes
them, and they spin -- compiled code without the interpreter lock, a ``PAUSE`` in the loop --
until the last pass in flight ends. Float results are untouched (the helpers compute
nothing).

Policy (``network.keep_cores_awake``): ``auto`` (the default) keeps them awake under a
hypervisor (the ``hypervisor`` CPU flag) and not on bare metal, where a core wakes in
microseconds and the spinning would only cost power; ``always`` / ``never`` decide it.
Only a pass on the CPU with at least two torch threads, and at least as many as the CPU set
has cores (the OpenMP team then covers every core), engages them; without Linux'
``SCHED_IDLE``, pipes or numba the keeper reports itself unavailable and nothing changes.
"""

from __future__ import annotations

import atexit
import contextlib
import functools
import os
import platform
import sys
import threading
from collections.abc import Iterator

import numpy as np

from semantic_perception.perception_config import KEEP_AWAKE_MODES

_IDLE, _SPIN, _EXIT = 0, 1, -1


def on_hypervisor(cpuinfo: str = '/proc/cpuinfo') -> bool:
    """True when ``cpuinfo`` shows the ``hypervisor`` flag (a virtual machine)."""
    try:
        with open(cpuinfo, encoding='utf-8', errors='replace') as info:
            for line in info:
                if line.startswith('flags'):
                    return 'hypervisor' in line.split(':', 1)[1].split()
    except OSError:
        pass
    return False


def wanted(mode: str) -> bool:
    """Whether ``mode`` (one of :data:`KEEP_AWAKE_MODES`) asks for the keeper here."""
    if mode not in KEEP_AWAKE_MODES:
        raise ValueError(f'keep_cores_awake must be one of {", ".join(KEEP_AWAKE_MODES)}, '
                         f'got {mode!r}')
    if mode == 'auto':
        return _auto()
    return mode == 'always'


@functools.lru_cache(maxsize=1)
def _auto() -> bool:
    return on_hypervisor()


@functools.lru_cache(maxsize=1)
def _serve_kernel():
    """The helpers' loop, compiled (numba, cached on disk); raises ImportError without numba."""
    from semantic_perception.network import awake_kernel
    awake_kernel.load()
    return awake_kernel.serve


class CoreKeeper:
    """One spinning-on-demand helper thread per core of ``cpus`` (see the module docstring).

    ``engage()`` / ``release()`` nest and may be called from any thread: the helpers spin
    while at least one engagement is open. ``close()`` ends the helpers.
    """

    def __init__(self, cpus: list[int]):
        self.cpus = list(cpus)
        serve = _serve_kernel()
        self._flag = np.zeros(1, dtype=np.int64)     # the helpers read it with acquire loads
        self._lock = threading.Lock()
        self._open = 0
        self._closed = False
        self._pipes: list[tuple[int, int]] = []
        self._threads: list[threading.Thread] = []
        self.spins = np.zeros(len(self.cpus), dtype=np.int64)   # per helper, for tests
        self._started = threading.Barrier(len(self.cpus) + 1)
        self._errors: list[BaseException] = []
        self.native_ids: list[int] = [0] * len(self.cpus)
        try:
            for index, cpu in enumerate(self.cpus):
                pipe = os.pipe()
                self._pipes.append(pipe)
                thread = threading.Thread(target=self._helper, args=(index, cpu, pipe[0], serve),
                                          name=f'core-keeper-{cpu}', daemon=True)
                self._threads.append(thread)
                thread.start()
            self._started.wait(timeout=10.0)
        except BaseException:
            self.close()
            raise
        if self._errors:
            self.close()
            raise OSError(f'core keeper helper failed: {self._errors[0]}')

    def _helper(self, index: int, cpu: int, fd: int, serve) -> None:
        try:
            tid = threading.get_native_id()
            self.native_ids[index] = tid
            os.sched_setaffinity(tid, {cpu})
            os.sched_setscheduler(tid, os.SCHED_IDLE, os.sched_param(0))
        except (OSError, AttributeError) as exc:
            self._errors.append(exc)
            self._started.wait(timeout=10.0)
            return
        self._started.wait(timeout=10.0)
        self.spins[index] = serve(fd, self._flag, np.zeros(1, dtype=np.uint8))

    def engage(self) -> None:
        with self._lock:
            if self._closed:
                return
            self._open += 1
            if self._open == 1:
                self._flag[0] = _SPIN
                for _, write in self._pipes:
                    os.write(write, b'\1')

    def release(self) -> None:
        with self._lock:
            if self._open == 0:
                return
            self._open -= 1
            if self._open == 0 and not self._closed:
                self._flag[0] = _IDLE

    def close(self, timeout: float = 1.0) -> None:
        with self._lock:
            if self._closed:
                return
            self._closed = True
            self._open = 0
            self._flag[0] = _EXIT
            for _, write in self._pipes:
                with contextlib.suppress(OSError):
                    os.write(write, b'\0')
        for thread in self._threads:
            thread.join(timeout)
        for read, write in self._pipes:
            for fd in (read, write):
                with contextlib.suppress(OSError):
                    os.close(fd)

    @property
    def spinning(self) -> bool:
        return self._open > 0


_keeper: CoreKeeper | None = None
_keeper_failed: str | None = None
_keeper_lock = threading.Lock()


def unavailable_reason() -> str | None:
    """Why this process cannot keep its cores awake (None: it can, or has not tried yet)."""
    return _keeper_failed


def _cpus() -> list[int]:
    try:
        return sorted(os.sched_getaffinity(0))
    except (AttributeError, OSError):
        return []


def process_keeper() -> CoreKeeper | None:
    """The process's :class:`CoreKeeper`, started at the first call; None where it cannot run
    (not Linux, no ``SCHED_IDLE``, one core, no numba: :func:`unavailable_reason`)."""
    global _keeper, _keeper_failed
    if _keeper is not None or _keeper_failed is not None:
        return _keeper
    with _keeper_lock:
        if _keeper is not None or _keeper_failed is not None:
            return _keeper
        cpus = _cpus()
        if not sys.platform.startswith('linux') or not hasattr(os, 'SCHED_IDLE'):
            _keeper_failed = f'needs Linux and SCHED_IDLE ({platform.system()})'
        elif len(cpus) < 2:
            _keeper_failed = f'{len(cpus)} core in the CPU set'
        else:
            try:
                _keeper = CoreKeeper(cpus)
            except (ImportError, OSError, RuntimeError, threading.BrokenBarrierError) as exc:
                _keeper_failed = f'{type(exc).__name__}: {exc}'
        return _keeper


@contextlib.contextmanager
def cores_awake(x, mode: str) -> Iterator[bool]:
    """Keep the cores awake while the body runs a forward pass on ``x``, if ``mode`` (see
    :data:`KEEP_AWAKE_MODES`) asks for it and the pass qualifies (module docstring); yields
    whether they are kept awake."""
    import torch

    keeper = None
    if wanted(mode) and x.device.type == 'cpu' and not torch.jit.is_tracing() and \
            not torch.jit.is_scripting():
        threads = torch.get_num_threads()
        if threads >= 2:
            keeper = process_keeper()
            if keeper is not None and threads < len(keeper.cpus):
                keeper = None
    if keeper is None:
        yield False
        return
    keeper.engage()
    try:
        yield True
    finally:
        keeper.release()


def _close_at_exit() -> None:
    if _keeper is not None:
        _keeper.close(timeout=0.2)


def _forget_in_child() -> None:
    """After fork(): the helper threads exist only in the parent; the child starts its own
    keeper if it needs one (the inherited pipe ends are closed, so the parent's helpers never
    read the child's bytes)."""
    global _keeper, _keeper_lock
    old, _keeper = _keeper, None
    _keeper_lock = threading.Lock()
    if old is not None:
        for read, write in old._pipes:
            for fd in (read, write):
                with contextlib.suppress(OSError):
                    os.close(fd)


atexit.register(_close_at_exit)
if hasattr(os, 'register_at_fork'):
    os.register_at_fork(after_in_child=_forget_in_child)
