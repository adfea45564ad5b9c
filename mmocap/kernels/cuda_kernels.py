"""Device code of the ``cuda`` strategies: one fused numba.cuda kernel per generation.

The kernel that :func:`build_kernel` returns does the paper's Code 4 stages 3-4 (vertex
projection, fitness reduction) in a single launch over a grid ``(B, C, P)`` of ``TB``-thread
blocks, where the B blocks of a (pose, camera) share its N vertices
(``B = ceil(N / (TB * vertices_per_thread))``):

1. **Parameters.** Every block copies its (pose, camera)'s chi matrices, camera-local centres and
   patch sides (``base.projection_parameters``'s output for its 16 joints) into shared memory.
2. **Vertex projection.** A thread per vertex and pass (coalesced structure-of-arrays reads),
   back-face culling, the patch ORed into a bit-packed ``(H, ceil(W / 32)) uint32`` silhouette
   with one ``atomic.or_`` per touched (row, word); the block also reduces the bounding box of the
   words it touched.
3. **Counting in the last block.** Each block fences its writes and takes a ticket of its
   (pose, camera); the block that draws the last ticket reads the silhouette's bounding box with
   ``atomic.exch(word, 0)`` -- read and clear in one pass, so no memset precedes the next
   generation, and atomics are coherent in L2 without relying on cache behaviour -- and counts
   ``popc(m)`` and ``popc(m & f)``. It resets the box and the ticket for the next launch.

Exactness against the NumPy reference
-------------------------------------
The parameters are the host's own float32 numbers, so the kernel's only arithmetic is the
projection of ``docs/architecture.md``'s rule, in float32. NVVM contracts ``a * b + c`` into a
fused multiply-add by default even with ``fastmath=False`` (libNVVM's ``-fma=1``, which numba
0.68's ``cuda.jit`` does not expose), and a fused product rounds once instead of twice, which
moves boundary pixels. Every product is therefore ``libdevice.fmul_rn`` (PTX ``mul.rn``, which
neither NVVM nor ptxas fuses), the sums keep the reference's left-to-right order, float32
constants are float32 globals, and division is the IEEE-rounded default (``div.rn``).
``tests/test_kernels_cuda.py`` compiles the kernel to PTX and checks that it has no ``fma``, no
product without ``.rn`` and no float32-to-float64 promotion. Under ``NUMBA_ENABLE_CUDASIM=1``
the products are plain NumPy float32 products, which round the same way, so the simulator
checks the arithmetic and the PTX test the absence of contraction.

Variants
--------
:class:`KernelVariant` selects, at compile time, the alternatives worth timing on a GPU; all of
them give the same counts (the tests check each one):

- ``int32-index``: index arithmetic in int32 instead of int64 (numba widens integer arithmetic
  to 64 bits; the casts let LLVM narrow it back): 56 registers instead of 80 on sm_90;
- ``one-fence``: one ``threadfence`` by the ticket-taking thread after the block's barrier
  instead of one per thread (PTX fences are cumulative: the barrier orders every thread's
  atomics before that fence, as cooperative groups' grid sync relies on);
- ``registers-N``: compile with at most N registers a thread, for more resident blocks;
- ``shared-tile``: OR patches into a per-block shared-memory copy of the silhouette, then flush
  the words of the block's box with one global atomic per non-zero word instead of one per
  patch word (the tile takes ``H * ceil(W / 32) * 4`` bytes, 38 KiB at 640x480).
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np
from numba import config, cuda, float32, int32, uint32

from mmocap.errors import MmocapError

if config.ENABLE_CUDASIM:

    @cuda.jit(device=True)
    def _mul(a, b):
        return a * b
else:
    from numba.cuda import libdevice

    _mul = libdevice.fmul_rn

# numba's on-disk cache is keyed on this file and the kernel's closure, not on what the kernel
# imports from other modules, so its constants are written here; tests/test_kernels_cuda.py
# checks that they equal base.MIN_DEPTH, base.MARGIN and skeleton.N_JOINTS.
MIN_DEPTH = np.float32(1e-3)
MARGIN = np.float32(64.0)
N_JOINTS = 16
HALF = np.float32(0.5)
# Columns of a joint's row of shared parameters: chi (12), then the camera-local centre (3).
PARAM_COLUMNS = 16
# Rows of the body array: vx, vy, vz, nx, ny, nz, ndotv, joint (a small integer, exact in float32).
BODY_ROWS = 8
# Fields of a (pose, camera) record in the views array (int32; 8 keeps records 32-byte aligned).
ROW_MIN, ROW_MAX, WORD_MIN, WORD_MAX, TICKET, MODEL, OVERLAP = range(7)
VIEW_FIELDS = 8
FAR, NONE = 2**30, -1  # (min, max) start values of a bounding-box axis
BOX_EMPTY = (np.int32(FAR), np.int32(NONE))
# Shared memory a block gets without the opt-in numba cannot make: the shared-tile variant's limit.
SHARED_BYTES = 48 * 1024


class Parameters(NamedTuple):
    """The population's projection parameters on the device, one kernel argument (numba passes a struct).

    Attributes
    ----------
    chi : (>=P, C, 16, 12) float32
    cam_local : (>=P, C, 16, 3) float32
    patch : (>=P, C, 16) int32
        ``base.projection_parameters``'s chi (row-major 3x4), camera-local centres and patch
        sides in pixels.
    """

    chi: object
    cam_local: object
    patch: object


@dataclass(frozen=True)
class KernelVariant:
    """Compile-time choices of the kernel (see the module docstring); the default is the baseline.

    Attributes
    ----------
    int32_index, one_fence, shared_tile : bool
    max_registers : int or None
        Register cap a thread (numba's ``max_registers``); None leaves it to the compiler.
    """

    int32_index: bool = False
    one_fence: bool = False
    shared_tile: bool = False
    max_registers: int | None = None

    @classmethod
    def parse(cls, text: str) -> "KernelVariant":
        """From ``"int32-index,one-fence,registers-64,shared-tile"`` (any subset; ``""`` or ``"baseline"`` for none)."""
        flags: dict = {}
        for name in (part.strip() for part in text.split(",")):
            cap = name.removeprefix("registers-")
            if name in ("", "baseline"):
                continue
            if name in ("int32-index", "one-fence", "shared-tile"):
                flags[name.replace("-", "_")] = True
            elif cap != name and cap.isdigit() and 16 <= int(cap) <= 255:
                flags["max_registers"] = int(cap)
            else:
                raise MmocapError(
                    f"unknown kernel variant {name!r}; combine int32-index, one-fence, shared-tile and registers-N (16..255)",
                    source="variant",
                )
        return cls(**flags)

    @property
    def label(self) -> str:
        """The name :meth:`parse` reads back (``"baseline"`` for the default)."""
        names = [name for name, on in (("int32-index", self.int32_index), ("one-fence", self.one_fence),
                                       ("shared-tile", self.shared_tile)) if on]
        if self.max_registers is not None:
            names.append(f"registers-{self.max_registers}")
        return ",".join(names) or "baseline"


# Builtin max/min do not compile for the CUDA target in numba 0.66-0.68 (numba issue #10753).
@cuda.jit(device=True)
def _larger(a, b):
    return a if a > b else b


@cuda.jit(device=True)
def _smaller(a, b):
    return a if a < b else b


@cuda.jit(device=True)
def _lower(box, k, value):
    """``box[k] = min(box[k], value)`` atomically, skipping the atomic when it cannot lower it.

    All threads of a block update the same four shared words, and same-address atomics
    serialise; a plain read first is safe because the value only ever decreases.
    """
    if value < box[k]:
        cuda.atomic.min(box, k, np.int32(value))


@cuda.jit(device=True)
def _raise(box, k, value):
    """``box[k] = max(box[k], value)`` atomically; see :func:`_lower`."""
    if value > box[k]:
        cuda.atomic.max(box, k, np.int32(value))


@functools.cache
def build_kernel(variant: KernelVariant = KernelVariant()):
    """The fused kernel of ``variant``, compiled on first launch and cached on disk (but with a register cap).

    The variant's choices are closure constants: numba prunes the branches they rule out, and
    its cache keys each compiled kernel on the closure's values.
    """
    index = np.int32 if variant.int32_index else np.int64
    zero, one, two, five, word_bits = index(0), index(1), index(2), index(5), index(32)
    far, none = index(FAR), index(NONE)
    int32_index, one_fence, shared_tile = variant.int32_index, variant.one_fence, variant.shared_tile
    all_bits = np.uint32(0xFFFFFFFF)

    @cuda.jit(device=True)
    def draw_vertex(body, i, chi, patch, height, width, silhouettes, tile, n_words, p, c):
        """Rasterise vertex ``i`` (the rule of ``docs/architecture.md``) into silhouette (p, c), or the tile.

        Returns the (row min, row max, word min, word max) it touched, or ``(FAR, NONE)`` twice.
        """
        j = np.int32(body[7, i])
        vx, vy, vz = body[0, i], body[1, i], body[2, i]
        facing = (_mul(body[3, i], chi[j, 12]) + _mul(body[4, i], chi[j, 13])) + _mul(body[5, i], chi[j, 14])
        if not facing > body[6, i]:
            return far, none, far, none
        w = ((_mul(chi[j, 8], vx) + _mul(chi[j, 9], vy)) + _mul(chi[j, 10], vz)) + chi[j, 11]
        if not w > MIN_DEPTH:
            return far, none, far, none
        u = (((_mul(chi[j, 0], vx) + _mul(chi[j, 1], vy)) + _mul(chi[j, 2], vz)) + chi[j, 3]) / w
        v = (((_mul(chi[j, 4], vx) + _mul(chi[j, 5], vy)) + _mul(chi[j, 6], vz)) + chi[j, 7]) / w
        if not (u > -MARGIN and u < np.float32(width) + MARGIN and v > -MARGIN and v < np.float32(height) + MARGIN):
            return far, none, far, none
        side = index(patch[j])
        first = index((side - one) // two)
        # math.floor returns a float on the CUDA target (an int on the CPU): convert explicitly.
        c0 = index(index(math.floor(u + HALF)) - first)
        r0 = index(index(math.floor(v + HALF)) - first)
        col_lo, col_hi = _larger(c0, zero), _smaller(index(c0 + side), width)
        row_lo, row_hi = _larger(r0, zero), _smaller(index(r0 + side), height)
        if col_lo >= col_hi or row_lo >= row_hi:
            return far, none, far, none
        word_lo, word_hi = index(col_lo >> five), index(index(col_hi - one) >> five)
        for row in range(row_lo, row_hi):
            for word in range(word_lo, index(word_hi + one)):
                bits = word_bits_of(col_lo, col_hi, word)
                if shared_tile:
                    cuda.atomic.or_(tile, index(index(row * n_words) + word), bits)
                else:
                    cuda.atomic.or_(silhouettes, (p, c, row, word), bits)
        return row_lo, index(row_hi - one), word_lo, word_hi

    @cuda.jit(device=True)
    def word_bits_of(col_lo, col_hi, word):
        """Bits of columns ``col_lo:col_hi`` that fall in word ``word``, as a uint32."""
        lo = _larger(index(col_lo - index(word_bits * word)), zero)
        hi = _smaller(index(col_hi - index(word_bits * word)), word_bits)
        if int32_index:
            # hi - lo is 1..32: shift a full word right by 0..31, which a uint32 can hold.
            return np.uint32((all_bits >> np.uint32(word_bits - (hi - lo))) << np.uint32(lo))
        # int64 arithmetic: hi - lo can be 32, which a uint32 shift could not hold.
        return np.uint32(((1 << (hi - lo)) - 1) << lo)

    @cuda.jit(device=True)
    def count_and_clear(masks, silhouettes, views, p, c, view_box, totals):
        """Last block of (p, c): ``|M|`` and ``|M ∩ F|`` over the bounding box, clearing as it reads."""
        tid = cuda.threadIdx.x
        if tid == 0:
            # Read and reset in one atomic each, so the next launch starts from an empty box.
            view_box[0] = cuda.atomic.exch(views, (p, c, ROW_MIN), BOX_EMPTY[0])
            view_box[1] = cuda.atomic.exch(views, (p, c, ROW_MAX), BOX_EMPTY[1])
            view_box[2] = cuda.atomic.exch(views, (p, c, WORD_MIN), BOX_EMPTY[0])
            view_box[3] = cuda.atomic.exch(views, (p, c, WORD_MAX), BOX_EMPTY[1])
            totals[0] = 0
            totals[1] = 0
        cuda.syncthreads()
        n_rows = index(view_box[1] - view_box[0] + 1)
        n_words = index(view_box[3] - view_box[2] + 1)
        model = zero
        overlap = zero
        if n_rows > 0:
            for k in range(index(tid), index(n_rows * n_words), index(cuda.blockDim.x)):
                row = index(view_box[0] + index(k // n_words))
                word = index(view_box[2] + index(k % n_words))
                m = cuda.atomic.exch(silhouettes, (p, c, row, word), np.uint32(0))
                model = index(model + cuda.popc(m))
                overlap = index(overlap + cuda.popc(np.uint32(m & masks[c, row, word])))
        if model > 0:  # most threads of a small box have nothing to add to the shared totals
            cuda.atomic.add(totals, 0, np.int32(model))
            cuda.atomic.add(totals, 1, np.int32(overlap))

    def silhouette_counts(params, body, width, masks, silhouettes, views):
        """Counts of every (pose, camera) of a population, in one launch.

        Grid ``(B, C, P)``, blocks of ``TB`` threads: ``blockIdx.y`` = camera, ``blockIdx.z`` =
        pose, and the B blocks of a (pose, camera) split its vertices into spans of whole blocks.
        The shared-tile variant needs ``H * ceil(W / 32) * 4`` bytes of dynamic shared memory.

        Parameters
        ----------
        params : Parameters
            The population's chi, camera-local centres and patch sides.
        body : (8, N) float32
            Rows ``vx, vy, vz, nx, ny, nz, ndotv`` and the joint of each vertex.
        width : int
            Image width W in pixels (the height is ``masks.shape[1]``).
        masks : (C, H, ceil(W / 32)) uint32
            Foreground bits: bit b of word w is column ``32 * w + b``.
        silhouettes : (>=P, C, H, ceil(W / 32)) uint32
            All zero on entry, all zero again on exit.
        views : (>=P, C, 8) int32
            One record per (pose, camera): its silhouette's bounding box (``ROW_MIN``,
            ``ROW_MAX``, ``WORD_MIN``, ``WORD_MAX``, empty on entry and on exit), the blocks'
            ``TICKET`` counter (0 on entry and on exit) and the outputs ``MODEL`` = ``|M|`` and
            ``OVERLAP`` = ``|M ∩ F|``. Packed into one array because numba's launch cost grows
            with the number of arguments.
        """
        chi_in, cam_in, patch_in = params.chi, params.cam_local, params.patch
        c = cuda.blockIdx.y
        p = cuda.blockIdx.z
        tid = cuda.threadIdx.x
        chi = cuda.shared.array((N_JOINTS, PARAM_COLUMNS), float32)
        patch = cuda.shared.array(N_JOINTS, int32)
        block_box = cuda.shared.array(4, int32)
        view_box = cuda.shared.array(4, int32)
        totals = cuda.shared.array(2, int32)
        last = cuda.shared.array(1, int32)
        tile = cuda.shared.array(0, uint32)  # dynamic: empty unless the launch asks for the tile
        height, n_words, image_width = index(masks.shape[1]), index(masks.shape[2]), index(width)
        for item in range(tid, N_JOINTS * PARAM_COLUMNS, cuda.blockDim.x):
            j, q = item // PARAM_COLUMNS, item % PARAM_COLUMNS
            if q < 12:
                chi[j, q] = chi_in[p, c, j, q]
            elif q < 15:
                chi[j, q] = cam_in[p, c, j, q - 12]
            else:
                patch[j] = patch_in[p, c, j]
        if shared_tile:
            for k in range(index(tid), index(height * n_words), index(cuda.blockDim.x)):
                tile[k] = 0
        if tid == 0:
            block_box[0], block_box[1] = BOX_EMPTY
            block_box[2], block_box[3] = BOX_EMPTY
        cuda.syncthreads()
        # Each block takes a contiguous span of vertices, a multiple of its size, so that every
        # pass of the loop reads consecutive vertices with consecutive threads (coalesced).
        n_vertices = index(body.shape[1])
        per_block = index(-(-n_vertices // index(cuda.gridDim.x)))
        span = index(index(-(-per_block // index(cuda.blockDim.x))) * index(cuda.blockDim.x))
        start = index(index(cuda.blockIdx.x) * span)
        stop = _smaller(index(start + span), n_vertices)
        row_min, row_max, word_min, word_max = far, none, far, none
        for i in range(index(start + tid), stop, index(cuda.blockDim.x)):
            r0, r1, w0, w1 = draw_vertex(body, i, chi, patch, height, image_width, silhouettes, tile, n_words, p, c)
            row_min, row_max = _smaller(row_min, r0), _larger(row_max, r1)
            word_min, word_max = _smaller(word_min, w0), _larger(word_max, w1)
        # One box update per thread, not per vertex.
        if row_max >= 0:
            _lower(block_box, 0, row_min)
            _raise(block_box, 1, row_max)
            _lower(block_box, 2, word_min)
            _raise(block_box, 3, word_max)
        if shared_tile:
            cuda.syncthreads()  # the tile and the block's box are complete
            box_rows = index(block_box[1] - block_box[0] + 1)
            box_words = index(block_box[3] - block_box[2] + 1)
            if box_rows > 0:
                for k in range(index(tid), index(box_rows * box_words), index(cuda.blockDim.x)):
                    row = index(block_box[0] + index(k // box_words))
                    word = index(block_box[2] + index(k % box_words))
                    bits = tile[index(row * n_words) + word]
                    if bits != 0:
                        cuda.atomic.or_(silhouettes, (p, c, row, word), bits)
        if not one_fence:
            # Every thread fences its own ORs before the block's ticket announces them.
            cuda.threadfence()
        cuda.syncthreads()
        if tid == 0:
            if block_box[1] >= 0:
                cuda.atomic.min(views, (p, c, ROW_MIN), block_box[0])
                cuda.atomic.max(views, (p, c, ROW_MAX), block_box[1])
                cuda.atomic.min(views, (p, c, WORD_MIN), block_box[2])
                cuda.atomic.max(views, (p, c, WORD_MAX), block_box[3])
            cuda.threadfence()
            last[0] = cuda.atomic.add(views, (p, c, TICKET), 1) == cuda.gridDim.x - 1
            cuda.threadfence()
        cuda.syncthreads()
        if last[0] == 0:
            return
        if tid == 0:
            views[p, c, TICKET] = 0
        count_and_clear(masks, silhouettes, views, p, c, view_box, totals)
        cuda.syncthreads()
        if tid == 0:
            views[p, c, MODEL] = totals[0]
            views[p, c, OVERLAP] = totals[1]

    if variant.max_registers is None:
        return cuda.jit(cache=True)(silhouette_counts)
    # numba's cache key has the closure but not the jit options: a capped kernel would load the
    # uncapped one from disk, so it is not cached. (The simulator has no registers to cap.)
    options = {} if config.ENABLE_CUDASIM else {"max_registers": variant.max_registers}
    return cuda.jit(cache=False, **options)(silhouette_counts)


def tile_bytes(variant: KernelVariant, height: int, words: int) -> int:
    """Dynamic shared memory a launch of ``variant`` needs: the tile, or 0."""
    if not variant.shared_tile:
        return 0
    size = height * words * 4
    if size > SHARED_BYTES:
        raise MmocapError(
            f"shared-tile needs {size} bytes of shared memory for a {height}-row image, more than {SHARED_BYTES}",
            source="variant",
        )
    return size
