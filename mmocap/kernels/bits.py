"""Low-level helpers of the numba CPU kernels: reference-count-free row views, a task counter, popcount.

They are numba intrinsics (LLVM IR written directly) or tiny ``njit`` functions around them,
callable only from other numba code:

- :func:`row_view` gives ``array[row, start:stop]`` of a C-contiguous 2-D array without the
  reference count of a slice (two atomic operations each, on a cache line every thread writes
  when the array is shared);
- :func:`claim` hands out task numbers from a shared counter, one atomic add each;
- :func:`popcount` counts the set bits of a ``uint64`` word in one ``POPCNT`` instruction.
"""

from __future__ import annotations

import numba
from numba import types
from numba.core import cgutils
from numba.extending import intrinsic


@intrinsic
def row_pointer(typingctx, array, row, start):
    """Address of ``array[row, start]`` of a 2-D array, as a typed pointer (no bounds checks)."""

    def codegen(context, builder, signature, args):
        array_type = signature.args[0]
        view = context.make_array(array_type)(context, builder, args[0])
        index = [context.cast(builder, value, kind, types.intp) for value, kind in zip(args[1:], signature.args[1:])]
        return cgutils.get_item_pointer2(context, builder, view.data, cgutils.unpack_tuple(builder, view.shape),
                                         cgutils.unpack_tuple(builder, view.strides), array_type.layout, index,
                                         wraparound=False)

    return types.CPointer(array.dtype)(array, row, start), codegen


@numba.njit(cache=True, error_model="numpy")
def row_view(array, row, start, stop):
    """``array[row, start:stop]`` of a C-contiguous 2-D array as a view without a reference count.

    A slice holds a reference to its parent: an atomic increment and decrement per slice, which
    cost as much as a short vectorised loop. The view must not outlive ``array``.
    """
    return numba.carray(row_pointer(array, row, start), stop - start)


@intrinsic
def claim(typingctx, queue):
    """Atomically take the next task number from ``queue`` (1,) int64: returns it and adds 1.

    The threaded kernels hand out tasks this way rather than in fixed shares, so that a thread
    that runs late (a busy core) leaves its tasks to the others instead of holding them up.
    """

    def codegen(context, builder, signature, args):
        counter = context.make_array(signature.args[0])(context, builder, args[0]).data
        return builder.atomic_rmw("add", counter, context.get_constant(types.int64, 1), "monotonic")

    return types.int64(queue), codegen


@intrinsic
def popcount(typingctx, x):
    """``llvm.ctpop.i64``: one POPCNT instruction on x86-64."""

    def codegen(context, builder, signature, args):
        return builder.ctpop(args[0])

    return types.uint64(types.uint64), codegen
