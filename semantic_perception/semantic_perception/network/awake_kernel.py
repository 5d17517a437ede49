"""The compiled loop of :class:`semantic_perception.network.awake.CoreKeeper`'s helpers.

``serve(fd, flag, buf)`` blocks in ``read(fd, buf, 1)`` without the interpreter lock; for
each byte read it spins while ``flag[0] > 0`` (an acquire load per turn, so the compiler can
neither hoist nor drop it; ``PAUSE`` on x86 so a hyperthread sibling keeps its execution
units); it returns the number of turns spun when it reads a byte with ``flag[0] < 0``, at
end of file, or after a read error other than an interrupted call.
"""

from __future__ import annotations

import os
import platform

import numba
import numpy as np
from llvmlite import ir
from numba import types
from numba.core import cgutils
from numba.extending import intrinsic

_X86 = platform.machine().lower() in ('x86_64', 'amd64', 'i686', 'x86')


@intrinsic
def _load_acquire(typingctx, flag):
    """flag[0] of a 1-D int64 array, as an atomic acquire load."""
    def codegen(context, builder, signature, args):
        array = context.make_array(signature.args[0])(context, builder, args[0])
        return builder.load_atomic(array.data, 'acquire', 8)
    return types.int64(flag), codegen


@intrinsic
def _cpu_relax(typingctx):
    """The spin-wait hint (x86 ``PAUSE``); nothing elsewhere."""
    def codegen(context, builder, signature, args):
        if _X86:
            pause = cgutils.get_or_insert_function(
                builder.module, ir.FunctionType(ir.VoidType(), []), 'llvm.x86.sse2.pause')
            builder.call(pause, [])
        return context.get_dummy_value()
    return types.void(), codegen


@intrinsic
def _read_byte(typingctx, fd, buf):
    """libc ``read(fd, buf, 1)`` (the symbol of the running process), without the GIL."""
    def codegen(context, builder, signature, args):
        i32, i64, byte_ptr = ir.IntType(32), ir.IntType(64), ir.IntType(8).as_pointer()
        read = cgutils.get_or_insert_function(
            builder.module, ir.FunctionType(i64, [i32, byte_ptr, i64]), 'read')
        array = context.make_array(signature.args[1])(context, builder, args[1])
        data = builder.bitcast(array.data, byte_ptr)
        return builder.call(read, [builder.trunc(args[0], i32), data, ir.Constant(i64, 1)])
    return types.int64(fd, buf), codegen


@numba.njit(nogil=True, cache=True)
def serve(fd, flag, buf):
    spins = 0
    failures = 0
    while True:
        got = _read_byte(fd, buf)
        state = _load_acquire(flag)
        if state < 0 or got == 0:
            return spins
        if got < 0:
            # EINTR (a signal delivered to this thread) is retried; a descriptor that keeps
            # failing ends the helper
            failures += 1
            if failures > 1000:
                return spins
            continue
        failures = 0
        while _load_acquire(flag) > 0:
            _cpu_relax()
            spins += 1


def load() -> None:
    """Compile ``serve`` (or load it from numba's cache) now, without spinning: with a byte
    already in the pipe and the exit flag set, the call returns at once."""
    read, write = os.pipe()
    try:
        os.write(write, b'\0')
        serve(read, np.full(1, -1, dtype=np.int64), np.zeros(1, dtype=np.uint8))
    finally:
        os.close(read)
        os.close(write)
