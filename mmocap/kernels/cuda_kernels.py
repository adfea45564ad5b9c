"""Device code of the ``cuda`` strategies: one fused numba.cuda kernel per generation.

:func:`silhouette_counts` does the paper's Code 4 stages 2-4 (chi matrices, vertex projection,
fitness reduction) in a single launch over a grid ``(B, C, P)`` of ``TB``-thread blocks, where the
B blocks of a (pose, camera) share its N vertices (``B = ceil(N / (TB * vertices_per_thread))``):

1. **Chi prologue.** Every block rebuilds the 16 chi matrices, camera-local centres and patch sides
   of its (pose, camera) from the host's forward-kinematics transforms, in float64, into shared
   memory: 256 short items (4 products, 3 sums each) spread over the block's threads. The
   redundancy (B blocks repeat it) costs far less than a separate launch at CMA-ES population
   sizes; several vertices per thread amortise it, and the block's fixed latencies below.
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
NVVM contracts ``a * b + c`` into a fused multiply-add by default even with ``fastmath=False``
(libNVVM's ``-fma=1``, which numba 0.68's ``cuda.jit`` does not expose), and a fused product
rounds once instead of twice, which moves boundary pixels. Every product here is therefore
``libdevice.fmul_rn`` / ``dmul_rn`` (PTX ``mul.rn``, which the compiler never fuses), the sums
keep the reference's left-to-right order, float32 constants are float32 globals, and division
and square root are the IEEE-rounded defaults (``div.rn``, ``sqrt.rn``).
``tests/test_kernels_cuda.py`` compiles the kernel to PTX and checks that it has no ``fma`` and
no float32-to-float64 promotion.

Forward kinematics stays on the host (``skeleton._forward_kinematics``, ~2.5 µs per pose here):
its sines and cosines come from the C library, libdevice's differ from them in the last bit for
some angles, and such a difference changes a float32-rounded chi entry once in ~10^8 entries:
rare, but a frame has millions. The rest of ``base._projection_parameters`` (about 60 % of the
host cost at 7 cameras) runs in the prologue (:func:`_joint_item` mirrors it line for line, so a
change there must be made here too; ``test_prologue_reproduces_projection_parameters_bit_for_bit``
fails until it is), in the same float64 operation order, rounded once to float32 as the reference
does. Under ``NUMBA_ENABLE_CUDASIM=1`` the products are plain NumPy float32/float64 products,
which round the same way, so the simulator checks the arithmetic and the PTX test the absence of
contraction.

Not tried for want of a GPU to measure on: a block per (pose, camera) keeping its whole
bit-packed silhouette in shared memory (38 KiB at 640x480, within the 48 KiB numba can ask for)
would trade the L2 atomics, fences and tickets for shared atomics and one block per view; it is
the first alternative to time if the atomics dominate.
"""

from __future__ import annotations

import math

import numpy as np
from numba import config, cuda, float32, int32

from mmocap.kernels.base import MARGIN, MAX_PATCH, MIN_DEPTH, PATCH_FILL
from mmocap.skeleton import N_JOINTS

if config.ENABLE_CUDASIM:

    @cuda.jit(device=True)
    def _mul(a, b):
        return a * b

    _mul_f64 = _mul
else:
    from numba.cuda import libdevice

    _mul = libdevice.fmul_rn
    _mul_f64 = libdevice.dmul_rn

HALF = np.float32(0.5)
# Items per joint in the prologue: 12 chi entries, 3 camera-local centre coordinates, 1 patch side.
ITEMS = 16
# Columns of the constants array: a camera row is K[R|t] row-major (12), centre (3), focal length
# (1); the last row holds the 16 joints' patch sides.
CONSTANT_COLUMNS = 16
# Rows of the body array: vx, vy, vz, nx, ny, nz, ndotv, joint (a small integer, exact in float32).
BODY_ROWS = 8
# Fields of a (pose, camera) record in the views array (int32; 8 keeps records 32-byte aligned).
ROW_MIN, ROW_MAX, WORD_MIN, WORD_MAX, TICKET, MODEL, OVERLAP = range(7)
VIEW_FIELDS = 8
FAR, NONE = 2**30, -1  # (min, max) start values of a bounding-box axis
BOX_EMPTY = (np.int32(FAR), np.int32(NONE))


# Builtin max/min do not compile for the CUDA target in numba 0.66-0.68 (numba issue #10753).
@cuda.jit(device=True)
def _larger(a, b):
    return a if a > b else b


@cuda.jit(device=True)
def _smaller(a, b):
    return a if a < b else b


@cuda.jit(device=True)
def _joint_item(transforms, constants, p, c, j, q, chi, patch):
    """Prologue item ``q`` of joint ``j``: one entry of ``base._projection_parameters``'s output."""
    if q < 12:
        r = q // 4
        k = q % 4
        # Same order as the reference: ((P0 g0 + P1 g1) + P2 g2) + P3 g3.
        value = _mul_f64(constants[c, 4 * r], transforms[p, j, 0, k]) + _mul_f64(constants[c, 4 * r + 1], transforms[p, j, 1, k])
        value = value + _mul_f64(constants[c, 4 * r + 2], transforms[p, j, 2, k])
        value = value + _mul_f64(constants[c, 4 * r + 3], transforms[p, j, 3, k])
        chi[j, q] = np.float32(value)
        return
    d0 = constants[c, 12] - transforms[p, j, 0, 3]
    d1 = constants[c, 13] - transforms[p, j, 1, 3]
    d2 = constants[c, 14] - transforms[p, j, 2, 3]
    if q < 15:
        k = q - 12
        value = _mul_f64(transforms[p, j, 0, k], d0) + _mul_f64(transforms[p, j, 1, k], d1)
        chi[j, q] = np.float32(value + _mul_f64(transforms[p, j, 2, k], d2))
        return
    distance = math.sqrt((_mul_f64(d0, d0) + _mul_f64(d1, d1)) + _mul_f64(d2, d2))
    patch_side = constants[constants.shape[0] - 1, j]
    side = math.ceil(_mul_f64(_mul_f64(constants[c, 15], PATCH_FILL), patch_side) / _larger(distance, 1e-6))
    patch[j] = np.int32(_larger(1, _smaller(side, MAX_PATCH)))


@cuda.jit(device=True)
def _project_vertex(body, i, chi, patch, height, width, silhouettes, p, c):
    """Rasterise vertex ``i`` (the rule of ``docs/architecture.md``) into silhouette (p, c).

    Returns the (row min, row max, word min, word max) it touched, or ``BOX_EMPTY`` twice.
    """
    j = np.int32(body[7, i])
    vx, vy, vz = body[0, i], body[1, i], body[2, i]
    facing = (_mul(body[3, i], chi[j, 12]) + _mul(body[4, i], chi[j, 13])) + _mul(body[5, i], chi[j, 14])
    if not facing > body[6, i]:
        return FAR, NONE, FAR, NONE
    w = ((_mul(chi[j, 8], vx) + _mul(chi[j, 9], vy)) + _mul(chi[j, 10], vz)) + chi[j, 11]
    if not w > MIN_DEPTH:
        return FAR, NONE, FAR, NONE
    u = (((_mul(chi[j, 0], vx) + _mul(chi[j, 1], vy)) + _mul(chi[j, 2], vz)) + chi[j, 3]) / w
    v = (((_mul(chi[j, 4], vx) + _mul(chi[j, 5], vy)) + _mul(chi[j, 6], vz)) + chi[j, 7]) / w
    if not (u > -MARGIN and u < np.float32(width) + MARGIN and v > -MARGIN and v < np.float32(height) + MARGIN):
        return FAR, NONE, FAR, NONE
    side = patch[j]
    first = (side - 1) // 2
    # math.floor returns a float on the CUDA target (an int on the CPU): convert explicitly.
    c0 = np.int64(math.floor(u + HALF)) - first
    r0 = np.int64(math.floor(v + HALF)) - first
    col_lo, col_hi = _larger(c0, 0), _smaller(c0 + side, width)
    row_lo, row_hi = _larger(r0, 0), _smaller(r0 + side, height)
    if col_lo >= col_hi or row_lo >= row_hi:
        return FAR, NONE, FAR, NONE
    word_lo, word_hi = col_lo >> 5, (col_hi - 1) >> 5
    for row in range(row_lo, row_hi):
        for word in range(word_lo, word_hi + 1):
            lo = _larger(col_lo - 32 * word, 0)
            hi = _smaller(col_hi - 32 * word, 32)
            # int64 arithmetic: hi - lo can be 32, which a uint32 shift could not hold.
            bits = ((1 << (hi - lo)) - 1) << lo
            cuda.atomic.or_(silhouettes, (p, c, row, word), np.uint32(bits))
    return row_lo, row_hi - 1, word_lo, word_hi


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


@cuda.jit(device=True)
def _count_and_clear(masks, silhouettes, views, p, c, view_box, totals):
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
    n_rows = view_box[1] - view_box[0] + 1
    n_words = view_box[3] - view_box[2] + 1
    model = 0
    overlap = 0
    if n_rows > 0:
        for k in range(tid, n_rows * n_words, cuda.blockDim.x):
            row = view_box[0] + k // n_words
            word = view_box[2] + k % n_words
            m = cuda.atomic.exch(silhouettes, (p, c, row, word), np.uint32(0))
            model += cuda.popc(m)
            overlap += cuda.popc(m & masks[c, row, word])
    if model > 0:  # most threads of a small box have nothing to add to the shared totals
        cuda.atomic.add(totals, 0, np.int32(model))
        cuda.atomic.add(totals, 1, np.int32(overlap))


@cuda.jit(cache=True)
def silhouette_counts(transforms, constants, body, width, masks, silhouettes, views):
    """Counts of every (pose, camera) of a population, in one launch.

    Grid ``(B, C, P)``, blocks of ``TB`` threads: ``blockIdx.y`` = camera, ``blockIdx.z`` = pose,
    and the B blocks of a (pose, camera) split its vertices into spans of whole blocks.

    Parameters
    ----------
    transforms : (>=P, 16, 4, 4) float64
        Joint world transforms ``G_j`` from ``skeleton._forward_kinematics``.
    constants : (C + 1, 16) float64
        Row c < C, camera c: ``K [R|t]`` row-major, centre (3), ``(fx + fy) / 2``. Row C: Eq. 4's
        ``l_r`` of each joint, metres.
    body : (8, N) float32
        Rows ``vx, vy, vz, nx, ny, nz, ndotv`` and the joint of each vertex.
    width : int
        Image width W in pixels (the height is ``masks.shape[1]``).
    masks : (C, H, ceil(W / 32)) uint32
        Foreground bits: bit b of word w is column ``32 * w + b``.
    silhouettes : (>=P, C, H, ceil(W / 32)) uint32
        All zero on entry, all zero again on exit.
    views : (>=P, C, 8) int32
        One record per (pose, camera): its silhouette's bounding box (``ROW_MIN``, ``ROW_MAX``,
        ``WORD_MIN``, ``WORD_MAX``, empty on entry and on exit), the blocks' ``TICKET`` counter
        (0 on entry and on exit) and the outputs ``MODEL`` = ``|M|`` and ``OVERLAP`` = ``|M ∩ F|``.
        Packed into one array because numba's launch cost grows with the number of arguments.
    """
    c = cuda.blockIdx.y
    p = cuda.blockIdx.z
    tid = cuda.threadIdx.x
    chi = cuda.shared.array((N_JOINTS, ITEMS), float32)
    patch = cuda.shared.array(N_JOINTS, int32)
    block_box = cuda.shared.array(4, int32)
    view_box = cuda.shared.array(4, int32)
    totals = cuda.shared.array(2, int32)
    last = cuda.shared.array(1, int32)
    for item in range(tid, N_JOINTS * ITEMS, cuda.blockDim.x):
        _joint_item(transforms, constants, p, c, item // ITEMS, item % ITEMS, chi, patch)
    if tid == 0:
        block_box[0], block_box[1] = BOX_EMPTY
        block_box[2], block_box[3] = BOX_EMPTY
    cuda.syncthreads()
    # Each block takes a contiguous span of vertices, a multiple of its size, so that every pass
    # of the loop reads consecutive vertices with consecutive threads (coalesced).
    n_vertices = body.shape[1]
    per_block = -(-n_vertices // cuda.gridDim.x)
    span = -(-per_block // cuda.blockDim.x) * cuda.blockDim.x
    stop = _smaller(cuda.blockIdx.x * span + span, n_vertices)
    row_min, row_max, word_min, word_max = FAR, NONE, FAR, NONE
    for i in range(cuda.blockIdx.x * span + tid, stop, cuda.blockDim.x):
        r0, r1, w0, w1 = _project_vertex(body, i, chi, patch, masks.shape[1], width, silhouettes, p, c)
        row_min, row_max = _smaller(row_min, r0), _larger(row_max, r1)
        word_min, word_max = _smaller(word_min, w0), _larger(word_max, w1)
    # One box update per thread, not per vertex.
    if row_max >= 0:
        _lower(block_box, 0, row_min)
        _raise(block_box, 1, row_max)
        _lower(block_box, 2, word_min)
        _raise(block_box, 3, word_max)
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
    _count_and_clear(masks, silhouettes, views, p, c, view_box, totals)
    cuda.syncthreads()
    if tid == 0:
        views[p, c, MODEL] = totals[0]
        views[p, c, OVERLAP] = totals[1]
