"""Atomics and a spin barrier for numba, so a team of threads can run many time steps inside one
parallel region (``stepping.advance_team``).

numba has no atomics of its own; these intrinsics emit LLVM's ``atomicrmw``, ``cmpxchg`` and
atomic load/store on an element of an int64 array (LLVM Language Reference, "Atomic Memory
Ordering Constraints"). Acquire/release ordering also orders the plain loads and stores around
them, which is what makes the data written before a barrier visible after it.

The barrier is the centralised generation-counting barrier (Mellor-Crummey & Scott 1991,
"Algorithms for scalable synchronization on shared-memory multiprocessors", section 3.1, sense
replaced by a generation count). Waiting spins, and after ``SPINS`` polls also calls
``sched_yield`` on every poll, so a thread that shares its core with another job gives the core
away instead of burning its time slice.
"""

from __future__ import annotations

import ctypes
import ctypes.util

import llvmlite.binding as llvm
from llvmlite import ir
from numba import njit, types
from numba.core import cgutils
from numba.extending import intrinsic

# polls before a waiting thread starts yielding its core (~10-50 microseconds of spinning)
SPINS = 20_000
# yields before the team start-up handshake gives up (the threads did not all start)
START_YIELDS = 200_000
ABORTED = 1 << 40

# sched_yield from the C library, by address, so the cached machine code finds it on reload
_libc = ctypes.CDLL(ctypes.util.find_library("c") or None)
llvm.add_symbol("sched_yield", ctypes.cast(_libc.sched_yield, ctypes.c_void_p).value)


def _element_pointer(context, builder, sig, args):
    arrty = sig.args[0]
    ary = context.make_array(arrty)(context, builder, args[0])
    idx = context.cast(builder, args[1], sig.args[1], types.intp)
    return cgutils.get_item_pointer(context, builder, arrty, ary, [idx])


@intrinsic
def atomic_add(typingctx, arr, idx, val):
    """``arr[idx] += val`` atomically (sequentially consistent); returns the old value."""
    sig = types.int64(arr, idx, types.int64)

    def codegen(context, builder, sig, args):
        ptr = _element_pointer(context, builder, sig, args)
        v = context.cast(builder, args[2], sig.args[2], types.int64)
        return builder.atomic_rmw("add", ptr, v, "seq_cst")

    return sig, codegen


@intrinsic
def atomic_cas(typingctx, arr, idx, expected, new):
    """If ``arr[idx] == expected`` set it to ``new``; returns whether it did (seq_cst)."""
    sig = types.boolean(arr, idx, types.int64, types.int64)

    def codegen(context, builder, sig, args):
        ptr = _element_pointer(context, builder, sig, args)
        res = builder.cmpxchg(ptr, args[2], args[3], "seq_cst", "seq_cst")
        return builder.extract_value(res, 1)

    return sig, codegen


@intrinsic
def atomic_load(typingctx, arr, idx):
    """``arr[idx]`` with acquire ordering."""
    sig = types.int64(arr, idx)

    def codegen(context, builder, sig, args):
        ptr = _element_pointer(context, builder, sig, args)
        return builder.load_atomic(ptr, "acquire", 8)

    return sig, codegen


@intrinsic
def atomic_store(typingctx, arr, idx, val):
    """``arr[idx] = val`` with release ordering."""
    sig = types.void(arr, idx, types.int64)

    def codegen(context, builder, sig, args):
        ptr = _element_pointer(context, builder, sig, args)
        builder.store_atomic(args[2], ptr, "release", 8)
        return context.get_dummy_value()

    return sig, codegen


@intrinsic
def cpu_yield(typingctx):
    """``sched_yield()``: give the core to another runnable thread, if any."""
    sig = types.void()

    def codegen(context, builder, sig, args):
        fnty = ir.FunctionType(ir.IntType(32), [])
        fn = cgutils.get_or_insert_function(builder.module, fnty, "sched_yield")
        builder.call(fn, [])
        return context.get_dummy_value()

    return sig, codegen


# layout of the int64 ``sync`` array: counters on separate 64-byte cache lines
ARRIVED = 0
GENERATION = 8
PRESENT = 16
SYNC_SIZE = 24


def new_sync():
    import numpy as np

    return np.zeros(SYNC_SIZE, dtype=np.int64)


@njit(inline="always")
def barrier(sync, nth):
    """Wait until all ``nth`` threads of the team have arrived (no-op for one thread)."""
    if nth <= 1:
        return
    gen = atomic_load(sync, GENERATION)
    if atomic_add(sync, ARRIVED, 1) == nth - 1:
        atomic_store(sync, ARRIVED, 0)
        atomic_store(sync, GENERATION, gen + 1)
    else:
        polls = 0
        while atomic_load(sync, GENERATION) == gen:
            polls += 1
            if polls > SPINS:
                cpu_yield()


@njit(inline="always")
def team_start(sync, nth):
    """Start-up handshake of a team; returns False when the team must not run.

    A prange over ``nth`` iterations only runs them concurrently if the threading layer really
    started ``nth`` threads (OMP_DYNAMIC or a thread limit can give fewer, which would run the
    iterations one after another and deadlock the first barrier). Every thread announces itself;
    one that waits too long marks the team aborted with a compare-and-swap that can only succeed
    while somebody is still missing, so either all threads run or none does.
    """
    old = atomic_add(sync, PRESENT, 1)
    if old >= ABORTED:
        return False
    yields = 0
    polls = 0
    while True:
        cur = atomic_load(sync, PRESENT)
        if cur == nth:
            return True
        if cur >= ABORTED:
            return False
        polls += 1
        if polls > SPINS:
            cpu_yield()
            yields += 1
            if yields > START_YIELDS and atomic_cas(sync, PRESENT, cur, cur + ABORTED):
                return False
