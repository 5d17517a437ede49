"""The calling thread's torch CPU thread count, set without touching anyone else's.

``torch.set_num_threads(n)`` sets the calling thread's OpenMP team size and MKL thread count,
but it also stores ``n`` as the process-wide default that every thread which has not used
torch yet adopts at its first operation -- and keeps. Code that lowers the count for a moment
(one thread for a light layer, one per worker thread) would, through that default, leave a
thread that starts its torch work in the same moment (another node's executor thread, say) on
one thread for good.

:func:`set_local_threads` sets only the calling thread's values, through the OpenMP runtime
torch itself loaded (``omp_set_num_threads``: the nthreads ICV of the calling thread) and MKL's
``mkl_set_num_threads_local``; torch's own calls read the same values (``torch.get_num_threads``
is ``omp_get_max_threads``). Where that runtime cannot be found (not Linux, a torch without
OpenMP) it returns False and changes nothing; callers then keep torch's default.
"""

from __future__ import annotations

import ctypes
import functools
import os
from dataclasses import dataclass

import torch


@dataclass(frozen=True)
class _Runtime:
    omp_set_num_threads: object
    mkl_set_num_threads_local: object | None


def _loaded_libraries() -> list[str]:
    """Paths of the shared libraries mapped into this process (Linux), else []."""
    try:
        with open('/proc/self/maps', encoding='utf-8', errors='replace') as maps:
            paths = {line.split(maxsplit=5)[5].strip() for line in maps
                     if len(line.split(maxsplit=5)) == 6}
    except OSError:
        return []
    return sorted(p for p in paths if p.startswith('/') and '.so' in os.path.basename(p))


@functools.lru_cache(maxsize=1)
def _runtime() -> _Runtime | None:
    torch.get_num_threads()                    # makes torch load its OpenMP runtime
    torch_dir = os.path.dirname(torch.__file__)
    libraries = [p for p in _loaded_libraries() if p.startswith(torch_dir)]
    omp = next((p for p in libraries if os.path.basename(p).startswith(('libgomp', 'libiomp'))),
               None)
    if omp is None:
        return None
    try:
        set_omp = ctypes.CDLL(omp).omp_set_num_threads
        set_omp.argtypes, set_omp.restype = [ctypes.c_int], None
    except (OSError, AttributeError):
        return None
    set_mkl = None
    cpu = next((p for p in libraries if os.path.basename(p).startswith('libtorch_cpu')), None)
    if cpu is not None:
        try:
            # MKL, linked into torch: the C function behind mkl_set_num_threads_local (the
            # lower-case symbol is the Fortran entry point, which takes a pointer)
            set_mkl = ctypes.CDLL(cpu).MKL_Set_Num_Threads_Local
            set_mkl.argtypes, set_mkl.restype = [ctypes.c_int], ctypes.c_int
        except (OSError, AttributeError):
            set_mkl = None
    return _Runtime(set_omp, set_mkl)


def local_threads_supported() -> bool:
    """Whether :func:`set_local_threads` can work in this process."""
    return _runtime() is not None


def set_local_threads(count: int) -> bool:
    """Set the calling thread's torch CPU thread count (OpenMP team and MKL) to ``count``
    without changing torch's default for other threads; False (nothing changed) where the
    runtime is not reachable."""
    runtime = _runtime()
    if runtime is None or count < 1:
        return False
    torch.get_num_threads()   # torch's lazy per-thread set-up first, or it would undo ours
    runtime.omp_set_num_threads(int(count))
    if runtime.mkl_set_num_threads_local is not None:
        runtime.mkl_set_num_threads_local(int(count))
    return True
