"""The numba CPU strategies: ``naive``, ``simd``, ``threads`` and ``threads-simd`` (paper section 4).

All four reproduce the ``numpy`` reference's ``|M|`` and ``|M ∩ F|`` exactly: the projection
follows the float32 rasterisation rule of ``docs/architecture.md`` term by term, and numba emits
no fused multiply-adds without ``fastmath`` (which is therefore never used here).

- ``naive`` (the paper's Code 1/2): per (pose, camera) clear a byte image, project every vertex
  with scalar code, write its patch byte by byte, then count over the whole image.
- ``simd``: each joint's vertices are split into clusters of similar normals
  (:func:`cluster_layout`); a cluster whose normal cone faces away from the camera is skipped
  whole (conservative cone culling). For the others a branch-free pass over the float32
  structure-of-arrays, which LLVM vectorises (``error_model="numpy"`` drops the division checks
  that would stop it), turns each vertex into one bit run (word, bit, length); a scalar pass ORs
  the runs into bit-packed rows of uint64 words. A patch is ``p`` rows of one run, so each vertex
  writes its run once, in the top row of its patch, in a run image per patch side; counting ORs
  ``p`` consecutive rows (a vertical dilation) and takes popcounts against the bit-packed
  foreground over the runs' bounding box only, then clears that box. Nothing clears or scans
  the whole image.
- ``threads`` / ``threads-simd``: the same on ``prange`` threads, each with its own scratch
  (allocated once per evaluator), taking (pose, camera) tasks from a shared atomic counter.

Counts do not depend on the order in which vertices are drawn (``|M|`` counts a union of
patches), so ``simd`` may reorder and cull vertices and still match the reference exactly.
"""

from __future__ import annotations

from typing import NamedTuple

import numba
import numpy as np
from numba import prange, types
from numba.core import cgutils
from numba.extending import intrinsic

from mmocap.errors import MmocapError
from mmocap.kernels.base import (
    MARGIN,
    MAX_PATCH,
    MIN_DEPTH,
    FitnessEvaluator,
    ProjectionParameters,
    Scene,
    StaticPart,
    pack_bits,
)
from mmocap.skeleton import N_JOINTS

# Run images keep PAD rows above row 0: a patch of side p <= MAX_PATCH whose top row is up to
# p - 1 rows above the image still reaches it. Runs are at most 64 bits long, hence the assert.
PAD = MAX_PATCH
assert MAX_PATCH <= 64
# Distinct patch sides in one (pose, camera): at most one per joint.
SLOTS = 16
# Clusters are padded to a multiple of LANES vertices (float32 lanes of a 256-bit vector), so
# that the vectorised loop never falls into its scalar remainder.
LANES = 8
# About this many vertices per cluster: fewer, larger clusters have wider normal cones and cull
# less; more, smaller ones cost a cone test and a loop start each, and more padding.
CLUSTER_SIZE = 64

_HALF = np.float32(0.5)
_BIG = 1 << 30
_LENGTH_UNIT = np.float32(65536.0)  # run codes: column + _LENGTH_UNIT * length
_ALL = np.uint64(0xFFFFFFFFFFFFFFFF)


@intrinsic
def _row_pointer(typingctx, array, row, start):
    """Address of ``array[row, start]`` of a 2-D array, as a typed pointer (no bounds checks)."""

    def codegen(context, builder, signature, args):
        array_type = signature.args[0]
        view = context.make_array(array_type)(context, builder, args[0])
        index = [context.cast(builder, value, kind, types.intp) for value, kind in zip(args[1:], signature.args[1:])]
        return cgutils.get_item_pointer2(context, builder, view.data, cgutils.unpack_tuple(builder, view.shape),
                                         cgutils.unpack_tuple(builder, view.strides), array_type.layout, index,
                                         wraparound=False)  # fmt: skip

    return types.CPointer(array.dtype)(array, row, start), codegen


@numba.njit(cache=True, error_model="numpy")
def _row(array, row, start, stop):
    """``array[row, start:stop]`` of a C-contiguous 2-D array as a view without a reference count.

    A slice holds a reference to its parent: an atomic increment and decrement per slice, which
    cost as much as a short vectorised loop. The view must not outlive ``array``.
    """
    return numba.carray(_row_pointer(array, row, start), stop - start)


@intrinsic
def _claim(typingctx, queue):
    """Atomically take the next task number from ``queue`` (1,) int64: returns it and adds 1.

    The threaded kernels hand out tasks this way rather than in fixed shares, so that a thread
    that runs late (a busy core) leaves its tasks to the others instead of holding them up.
    """

    def codegen(context, builder, signature, args):
        counter = context.make_array(signature.args[0])(context, builder, args[0]).data
        return builder.atomic_rmw("add", counter, context.get_constant(types.int64, 1), "monotonic")

    return types.int64(queue), codegen


@intrinsic
def _popcount(typingctx, x):
    """``llvm.ctpop.i64``: one POPCNT instruction on x86-64."""

    def codegen(context, builder, signature, args):
        return builder.ctpop(args[0])

    return types.uint64(types.uint64), codegen


# --------------------------------------------------------------------------------------------
# naive: scalar loops, byte image, whole-image clear and count.


@numba.njit(cache=True, error_model="numpy")
def _naive_draw(p, c, chi, cam, patch, soa, joint_start, joints, image, limits):
    """Set the patches of joints ``joints`` (K,) int64 of one (pose, camera) in ``image (H, W) uint8``."""
    height, width = image.shape
    vx, vy, vz, nx, ny, nz, ndotv = soa[0], soa[1], soa[2], soa[3], soa[4], soa[5], soa[6]
    u_max, v_max = limits[0], limits[1]
    for jj in range(joints.shape[0]):
        j = joints[jj]
        m = chi[p, c, j]
        cl = cam[p, c, j]
        side = patch[p, c, j]
        first = (side - 1) // 2
        for k in range(joint_start[j], joint_start[j + 1]):
            if not ((nx[k] * cl[0] + ny[k] * cl[1]) + nz[k] * cl[2]) > ndotv[k]:
                continue
            w = ((m[8] * vx[k] + m[9] * vy[k]) + m[10] * vz[k]) + m[11]
            if not w > MIN_DEPTH:
                continue
            u = (((m[0] * vx[k] + m[1] * vy[k]) + m[2] * vz[k]) + m[3]) / w
            v = (((m[4] * vx[k] + m[5] * vy[k]) + m[6] * vz[k]) + m[7]) / w
            if not (u > -MARGIN and u < u_max and v > -MARGIN and v < v_max):
                continue
            c0 = int(np.floor(u + _HALF)) - first
            r0 = int(np.floor(v + _HALF)) - first
            for r in range(max(r0, 0), min(r0 + side, height)):
                for col in range(max(c0, 0), min(c0 + side, width)):
                    image[r, col] = 1


@numba.njit(cache=True, error_model="numpy")
def _naive_task(p, c, chi, cam, patch, soa, joint_start, joints, mask, base, image, limits):
    """|M| and |M xor F| of one (pose, camera): ``image (H, W) uint8`` starts as ``base`` (the
    static joints' silhouette, or zeros), gets the patches of ``joints``, and is counted whole."""
    height, width = image.shape
    image[:, :] = base
    _naive_draw(p, c, chi, cam, patch, soa, joint_start, joints, image, limits)
    model = 0
    xor = 0
    for r in range(height):
        for col in range(width):
            model += image[r, col]
            xor += image[r, col] ^ mask[r, col]
    return model, xor


@numba.njit(cache=True, error_model="numpy")
def _naive_base(chi, cam, patch, soa, joint_start, joints, limits, base):
    """The silhouettes of joints ``joints`` of pose 0 in every camera, into ``base (C, H, W) uint8``."""
    for c in range(base.shape[0]):
        base[c] = 0
        _naive_draw(0, c, chi, cam, patch, soa, joint_start, joints, base[c], limits)


@numba.njit(cache=True, error_model="numpy")
def _naive_counts(chi, cam, patch, soa, joint_start, joints, masks, base, foreground, limits, image, model, overlap):
    for p in range(chi.shape[0]):
        for c in range(chi.shape[1]):
            m, x = _naive_task(p, c, chi, cam, patch, soa, joint_start, joints, masks[c], base[c], image, limits)
            model[p, c] = m
            # |M xor F| = |M| + |F| - 2 |M ∩ F|.
            overlap[p, c] = (m + foreground[c] - x) // 2


@numba.njit(cache=True, error_model="numpy", parallel=True)
def _threads_counts(chi, cam, patch, soa, joint_start, joints, masks, base, foreground, limits, images, queue, model, overlap):
    n_cameras = chi.shape[1]
    n_tasks = chi.shape[0] * n_cameras
    for chunk in prange(min(images.shape[0], n_tasks)):
        while True:
            task = _claim(queue)
            if task >= n_tasks:
                break
            p, c = task // n_cameras, task % n_cameras
            m, x = _naive_task(p, c, chi, cam, patch, soa, joint_start, joints, masks[c], base[c], images[chunk], limits)
            model[p, c] = m
            overlap[p, c] = (m + foreground[c] - x) // 2


# --------------------------------------------------------------------------------------------
# simd: cone culling, vectorised projection into runs, bit-packed run images, popcount over the box.


@numba.njit(cache=True, error_model="numpy")
def _draw_runs(m, cl, side, soa, start, stop, height, width, stride, base, spare, word, code, runs):
    """Draw the vertices ``start:stop`` of ``soa`` (one joint's) as bit runs into ``runs`` (uint64).

    Two passes. The first is branch-free float32 arithmetic on small integers (exact below
    2**24) and selects, so that LLVM vectorises it at full float32 width (numba would widen int32
    arithmetic to int64); it writes each vertex's ``word`` and ``code`` (int32 scratch,
    ``column + 65536 * length``: the run starts at bit ``column % 64`` and spills into the next
    word past bit 63). The second, scalar, ORs the runs in.

    ``m`` (12,) float32 is the joint's chi matrix, ``cl`` (3,) float32 the camera centre in its
    frame, ``side`` the patch side. The run of a patch whose top row is ``r`` goes to word
    ``base + (r + PAD) * stride + column // 64``. A rejected vertex ``i`` ORs a one-bit run into
    word ``spare[i]`` (float32), one of LANES spare words past the run images that are never
    read: the write pass needs no branch, and rejected vertices in a row do not queue on one word.
    """
    vx, vy, vz = _row(soa, 0, start, stop), _row(soa, 1, start, stop), _row(soa, 2, start, stop)
    nx, ny, nz = _row(soa, 3, start, stop), _row(soa, 4, start, stop), _row(soa, 5, start, stop)
    ndotv = _row(soa, 6, start, stop)
    m0, m1, m2, m3, m4, m5, m6, m7 = m[0], m[1], m[2], m[3], m[4], m[5], m[6], m[7]
    m8, m9, m10, m11 = m[8], m[9], m[10], m[11]
    c0, c1, c2 = cl[0], cl[1], cl[2]
    f_side = np.float32(side)
    f_first = np.float32((side - 1) // 2)
    f_width, f_height = np.float32(width), np.float32(height)
    f_stride = np.float32(stride)
    f_base = np.float32(base) + np.float32(PAD) * f_stride
    zero, inv_word = np.float32(0.0), np.float32(1.0 / 64.0)
    n = vx.shape[0]
    for i in range(n):
        a, b, d = vx[i], vy[i], vz[i]
        facing = ((nx[i] * c0 + ny[i] * c1) + nz[i] * c2) > ndotv[i]
        x = ((m0 * a + m1 * b) + m2 * d) + m3
        y = ((m4 * a + m5 * b) + m6 * d) + m7
        w = ((m8 * a + m9 * b) + m10 * d) + m11
        u = x / w
        v = y / w
        # The rule's margin test is implied by the clipping below (a patch of side <= MAX_PATCH
        # around a centre beyond the margin misses the image), and w > MIN_DEPTH keeps u and v
        # finite, so it is left out. Rejected lanes may carry inf/NaN: every value is selected
        # before it is converted.
        col0 = np.floor(u + _HALF) - f_first
        row0 = np.floor(v + _HALF) - f_first
        lo = col0 if col0 > zero else zero
        hi = col0 + f_side
        hi = hi if hi < f_width else f_width
        ok = facing & (w > MIN_DEPTH) & (lo < hi) & (row0 > -f_side) & (row0 < f_height)
        word[i] = np.int32((f_base + row0 * f_stride) + np.floor(lo * inv_word) if ok else spare[i])
        code[i] = np.int32(lo + _LENGTH_UNIT * (hi - lo) if ok else _LENGTH_UNIT)
    # Unsigned indices: numba adds no negative-index wraparound for them.
    for i in range(n):
        f = np.uint64(code[i])
        j = np.uint64(word[i])
        bit = f & np.uint64(63)
        length = f >> np.uint64(16)  # 1..64
        # Shifts rather than a table of masks: the load ports are this loop's bottleneck.
        runs[j] |= (_ALL >> (np.uint64(64) - length)) << bit
        if bit + length > np.uint64(64):  # rare for small patches: a run straddling two words
            runs[j + np.uint64(1)] |= _ALL >> (np.uint64(128) - bit - length)


@numba.njit(cache=True, error_model="numpy")
def _joint_box(m, corners, side, height, width, slots, at):
    """Grow a slot's box to hold every run one joint can write; False if none can reach the image.

    ``corners`` (24,) float64 are the 8 corners (x, y, z) of the joint's vertex bounding box in
    its local frame. In front of the camera the projection of a box lies within the hull of its
    corners' projections; 2 pixels of slack cover the float32 rounding of the per-vertex
    projection. With a corner behind the camera (or at it) the box is the whole image. The box
    is ``slots[at:at + 4]``: the range of patch top rows and of words, as in ``_simd_task``.
    """
    u_lo, u_hi, v_lo, v_hi = np.inf, -np.inf, np.inf, -np.inf
    for k in range(8):
        a, b, d = corners[3 * k], corners[3 * k + 1], corners[3 * k + 2]
        w = np.float64(m[8]) * a + np.float64(m[9]) * b + np.float64(m[10]) * d + np.float64(m[11])
        if not w > 1e-6:
            u_lo, u_hi, v_lo, v_hi = -np.inf, np.inf, -np.inf, np.inf
            break
        u = (np.float64(m[0]) * a + np.float64(m[1]) * b + np.float64(m[2]) * d + np.float64(m[3])) / w
        v = (np.float64(m[4]) * a + np.float64(m[5]) * b + np.float64(m[6]) * d + np.float64(m[7])) / w
        u_lo, u_hi, v_lo, v_hi = min(u_lo, u), max(u_hi, u), min(v_lo, v), max(v_hi, v)
    first = (side - 1) // 2
    # Patch top rows and left columns, clipped to where a patch still touches the image.
    top = max(v_lo - first - 2.0, 1.0 - side)
    bottom = min(v_hi - first + 2.0, height - 1.0)
    left = max(u_lo - first - 2.0, 0.0)
    right = min(u_hi - first + side + 2.0, width - 1.0)
    if top > bottom or left > right:
        return False
    slots[at] = min(slots[at], np.int64(np.floor(top)))
    slots[at + 1] = max(slots[at + 1], np.int64(np.ceil(bottom)))
    slots[at + 2] = min(slots[at + 2], np.int64(left) // 64)
    slots[at + 3] = max(slots[at + 3], np.int64(right) // 64)
    return True


@numba.njit(cache=True, error_model="numpy")
def _cull_clusters(cones, k0, k1, cl, away):
    """Flag the clusters ``k0:k1`` none of whose vertices can face a camera at ``cl`` (3,) float32.

    ``cones`` (9, K) float64, per cluster: centre ``o`` (3), unit axis ``a`` (3), ``cos θ``,
    ``sin θ`` of the normals' half-angle, and ``ρ'``. For a unit normal within θ of ``a``,
    ``max n·d = |d| cos(φ - θ) = (a·d) cos θ + |a × d| sin θ`` with ``d = c - o``; a vertex at
    ``v`` within ``ρ`` of ``o`` faces the camera only if ``n·(c - v) > 0``, and
    ``n·(c - v) <= n·d + |n| ρ``. ``ρ'`` folds in the normals' float32 lengths and a margin
    that covers the float32 rounding of the per-vertex test. ``away`` (>= k1 - k0,) bool, out.
    A simple loop over structure-of-arrays rows: it vectorises like ``_draw_runs``.
    """
    ox, oy, oz = _row(cones, 0, k0, k1), _row(cones, 1, k0, k1), _row(cones, 2, k0, k1)
    ax, ay, az = _row(cones, 3, k0, k1), _row(cones, 4, k0, k1), _row(cones, 5, k0, k1)
    cos_t, sin_t, rho = _row(cones, 6, k0, k1), _row(cones, 7, k0, k1), _row(cones, 8, k0, k1)
    c0, c1, c2 = np.float64(cl[0]), np.float64(cl[1]), np.float64(cl[2])
    for i in range(ox.shape[0]):
        d0, d1, d2 = c0 - ox[i], c1 - oy[i], c2 - oz[i]
        along = ax[i] * d0 + ay[i] * d1 + az[i] * d2
        dd = d0 * d0 + d1 * d1 + d2 * d2
        rest = dd - along * along
        across = np.sqrt(rest if rest > 0.0 else 0.0)
        away[i] = along * cos_t[i] + across * sin_t[i] + rho[i] + 1e-6 * np.sqrt(dd) < 0.0


@numba.njit(cache=True, error_model="numpy")
def _simd_draw(t, joints, chi, cam, patch, soa, joint_cluster, cluster_start, cones, corners, spare,
               height, width, stride, runs, word, code, away, slots):  # fmt: skip
    """Draw joints ``joints`` (K,) int64 of task ``t`` as runs; return the number of slots in use.

    Arguments as for :func:`_simd_task`.
    """
    image_words = (height + PAD) * stride
    n_slots = 0
    for jj in range(joints.shape[0]):
        j = joints[jj]
        if joint_cluster[j] == joint_cluster[j + 1]:
            continue
        side = patch[t, j]
        s = 0
        while s < n_slots and slots[5 * s] != side:
            s += 1
        if s == n_slots:
            slots[5 * s] = side
            slots[5 * s + 1], slots[5 * s + 2], slots[5 * s + 3], slots[5 * s + 4] = _BIG, -_BIG, _BIG, -1
            n_slots += 1
        m = _row(chi, 16 * t + j, 0, 12)
        if not _joint_box(m, _row(corners, j, 0, 24), side, height, width, slots, 5 * s + 1):
            continue
        cl = _row(cam, 16 * t + j, 0, 3)
        k, last = joint_cluster[j], joint_cluster[j + 1]
        _cull_clusters(cones, k, last, cl, away)
        # Project maximal runs of consecutive clusters that are not culled, in one loop each.
        while k < last:
            first = k
            while k < last and not away[k - joint_cluster[j]]:
                k += 1
            start, stop = cluster_start[first], cluster_start[k]
            k += 1  # past the culled cluster that ended the range
            if start < stop:
                _draw_runs(m, cl, side, soa, start, stop, height, width, stride, s * image_words, spare,
                           word, code, runs)  # fmt: skip
    return n_slots


@numba.njit(cache=True, error_model="numpy")
def _runs_box(slots, n_slots, height):
    """The union of the slots' patch boxes, in image rows and words: (top, bottom, left, right)."""
    top, bottom, left, right = _BIG, -1, _BIG, -1
    for s in range(n_slots):
        if slots[5 * s + 4] >= 0:
            top = min(top, slots[5 * s + 1])
            bottom = max(bottom, slots[5 * s + 2] + slots[5 * s] - 1)
            left = min(left, slots[5 * s + 3])
            right = max(right, slots[5 * s + 4])
    return max(top, 0), min(bottom, height - 1), left, right


@numba.njit(cache=True, error_model="numpy")
def _clear_runs(runs, slots, n_slots, image_words, stride):
    """Zero the run words of every slot's box, leaving ``runs`` all-zero for the next task."""
    for s in range(n_slots):
        if slots[5 * s + 4] >= 0:
            for row in range(slots[5 * s + 1] + PAD, slots[5 * s + 2] + PAD + 1):
                at = s * image_words + row * stride
                for wd in range(slots[5 * s + 3], slots[5 * s + 4] + 1):
                    runs[at + wd] = 0


@numba.njit(cache=True, error_model="numpy")
def _simd_task(t, c, joints, chi, cam, patch, soa, joint_cluster, cluster_start, cones, corners, spare, fg,
               base, base_counts, has_base, height, width, stride, runs, word, code, away, slots):  # fmt: skip
    """|M| and |M ∩ F| of task ``t`` (a pose seen by camera ``c``), drawing only ``joints``.

    Arrays are read through scalars or :func:`_row` views: an ordinary view of an array that the
    threads share costs two atomic operations on a cache line that all of them write.
    ``joints`` (K,) int64 are the joints to draw; ``chi`` (T * 16, 12) and ``cam`` (T * 16, 3)
    float32 hold row ``16 t + j`` for joint j; ``patch`` (T, 16) int32; ``soa`` .. ``corners``
    are :class:`Layout`'s; ``fg`` (C, H * stride) uint64 the bit-packed foregrounds. With
    ``has_base``, ``base`` (C, H * stride) uint64 is the bit-packed silhouette of the joints not
    drawn and ``base_counts`` (C, 2) int64 its |M| and |M ∩ F|: the counts are the base's plus
    those of the drawn pixels outside the base, which lie in the runs' box. ``runs`` holds SLOTS
    run images of ``(H + PAD) * stride`` words (all-zero on entry and exit) then LANES spare
    words; ``word``, ``code``, ``away`` are scratch; ``slots`` (SLOTS * 5,) int64 holds, per
    patch side in use, the side and its box (min and max patch top row, min and max word).
    """
    image_words = (height + PAD) * stride
    mask = _row(fg, c, 0, fg.shape[1])
    n_slots = _simd_draw(t, joints, chi, cam, patch, soa, joint_cluster, cluster_start, cones, corners, spare,
                         height, width, stride, runs, word, code, away, slots)  # fmt: skip
    top, bottom, left, right = _runs_box(slots, n_slots, height)
    model = 0
    overlap = 0
    below = _row(base, c, 0, base.shape[1])
    if has_base:
        model, overlap = base_counts[c, 0], base_counts[c, 1]
    for r in range(top, bottom + 1):
        for wd in range(left, right + 1):
            acc = np.uint64(0)
            for s in range(n_slots):
                # Row r is covered by the runs of rows r - side + 1 .. r (a vertical dilation).
                at = s * image_words + (r + PAD) * stride + wd
                for k in range(slots[5 * s]):
                    acc |= runs[at - k * stride]
            if has_base:
                acc &= ~below[r * stride + wd]  # only pixels the base does not cover yet
            model += _popcount(acc)
            overlap += _popcount(acc & mask[r * stride + wd])
    _clear_runs(runs, slots, n_slots, image_words, stride)
    return model, overlap


@numba.njit(cache=True, error_model="numpy")
def _simd_base(joints, chi, cam, patch, soa, joint_cluster, cluster_start, cones, corners, spare, fg,
               height, width, stride, runs, word, code, away, slots, base, base_counts):  # fmt: skip
    """Draw ``joints`` of the one pose of ``chi`` into ``base`` (C, H * stride) uint64 in every
    camera, with its |M| and |M ∩ F| into ``base_counts`` (C, 2); scratch as for :func:`_simd_task`."""
    image_words = (height + PAD) * stride
    for c in range(base.shape[0]):
        image = _row(base, c, 0, base.shape[1])
        mask = _row(fg, c, 0, fg.shape[1])
        image[:] = 0
        n_slots = _simd_draw(c, joints, chi, cam, patch, soa, joint_cluster, cluster_start, cones, corners, spare,
                             height, width, stride, runs, word, code, away, slots)  # fmt: skip
        top, bottom, left, right = _runs_box(slots, n_slots, height)
        model = 0
        overlap = 0
        for r in range(top, bottom + 1):
            for wd in range(left, right + 1):
                acc = np.uint64(0)
                for s in range(n_slots):
                    at = s * image_words + (r + PAD) * stride + wd
                    for k in range(slots[5 * s]):
                        acc |= runs[at - k * stride]
                image[r * stride + wd] = acc
                model += _popcount(acc)
                overlap += _popcount(acc & mask[r * stride + wd])
        base_counts[c, 0], base_counts[c, 1] = model, overlap
        _clear_runs(runs, slots, n_slots, image_words, stride)


@numba.njit(cache=True, error_model="numpy")
def _simd_counts(joints, chi, cam, patch, soa, joint_cluster, cluster_start, cones, corners, spare, fg, base,
                 base_counts, has_base, n_cameras, height, width, stride, runs, word, code, away, slots, model,
                 overlap):  # fmt: skip
    """Counts of every task into ``model``/``overlap`` (T,) int64, in this thread (row 0 of the scratch)."""
    for t in range(patch.shape[0]):
        model[t], overlap[t] = _simd_task(
            t, t % n_cameras, joints, chi, cam, patch, soa, joint_cluster, cluster_start, cones, corners, spare, fg,
            base, base_counts, has_base, height, width, stride, _row(runs, 0, 0, runs.shape[1]),
            _row(word, 0, 0, word.shape[1]), _row(code, 0, 0, code.shape[1]), _row(away, 0, 0, away.shape[1]),
            _row(slots, 0, 0, slots.shape[1]))  # fmt: skip


@numba.njit(cache=True, error_model="numpy", parallel=True)
def _threads_simd_counts(joints, chi, cam, patch, soa, joint_cluster, cluster_start, cones, corners, spare, fg,
                         base, base_counts, has_base, n_cameras, height, width, stride, runs, word, code, away,
                         slots, queue, model, overlap):  # fmt: skip
    """``_simd_counts`` on ``runs.shape[0]`` threads: each owns one row of every scratch array
    and takes tasks from ``queue`` (see :func:`_claim`) until none are left."""
    n_tasks = patch.shape[0]
    for chunk in prange(min(runs.shape[0], n_tasks)):
        own_runs, own_slots = _row(runs, chunk, 0, runs.shape[1]), _row(slots, chunk, 0, slots.shape[1])
        own_word, own_code = _row(word, chunk, 0, word.shape[1]), _row(code, chunk, 0, code.shape[1])
        own_away = _row(away, chunk, 0, away.shape[1])
        while True:
            t = _claim(queue)
            if t >= n_tasks:
                break
            model[t], overlap[t] = _simd_task(
                t, t % n_cameras, joints, chi, cam, patch, soa, joint_cluster, cluster_start, cones, corners,
                spare, fg, base, base_counts, has_base, height, width, stride, own_runs, own_word, own_code,
                own_away, own_slots)  # fmt: skip


# --------------------------------------------------------------------------------------------
# Layout and evaluators.


def _fibonacci_sphere(n: int) -> np.ndarray:
    """``n`` roughly evenly spread unit vectors, ``(n, 3) float64``."""
    i = np.arange(n) + 0.5
    z = 1.0 - 2.0 * i / n
    phi = np.pi * (3.0 - np.sqrt(5.0)) * i
    r = np.sqrt(1.0 - z * z)
    return np.stack([r * np.cos(phi), r * np.sin(phi), z], axis=1)


def _normal_clusters(unit: np.ndarray, k: int) -> tuple[np.ndarray, np.ndarray]:
    """Split unit normals ``(n, 3)`` into ``k`` groups: ``(k, 3)`` centres and ``(n,)`` labels.

    Spherical k-means (Lloyd) seeded with an even spread of directions: tighter cones than the
    seeds alone cull about 5 % more vertices.
    """
    directions = _fibonacci_sphere(k)
    label = np.argmax(unit @ directions.T, axis=1)
    for _ in range(10):
        sums = np.zeros_like(directions)
        np.add.at(sums, label, unit)
        length = np.linalg.norm(sums, axis=1)
        directions = np.where(length[:, None] > 0, sums / np.maximum(length, 1e-30)[:, None], directions)
        label = np.argmax(unit @ directions.T, axis=1)
    return directions, label


def _sweep_order(unit: np.ndarray, label: np.ndarray, directions: np.ndarray) -> np.ndarray:
    """The used direction bins of one joint, in an order that keeps culled clusters together.

    A camera culls the clusters whose normals lie in a cap facing away from it. Most of a limb's
    or the torso's normals are perpendicular to its long axis (the normals' least-spread
    direction), and a cap meets that circle of normals in one arc: sorting the bins by azimuth
    around the axis, in bands of elevation, keeps each camera's culled and kept clusters in a
    few long runs, so ``_simd_task`` starts few vectorised loops.
    """
    axis = np.linalg.eigh(unit.T @ unit)[1][:, 0]
    helper = np.eye(3)[np.argmin(np.abs(axis))]
    e1 = np.cross(axis, helper)
    e1 /= np.linalg.norm(e1)
    e2 = np.cross(axis, e1)
    used = np.unique(label)
    d = directions[used]
    band = np.floor((np.arcsin(np.clip(d @ axis, -1, 1)) + np.pi / 2) / (np.pi / 4))
    return used[np.lexsort((np.arctan2(d @ e2, d @ e1), band))]


class Layout(NamedTuple):
    """The ``simd`` kernels' view of a body: vertices reordered into clusters of similar normals.

    Attributes
    ----------
    soa : (7, M) float32
        Rows vx, vy, vz, nx, ny, nz, ndotv; clusters contiguous, joints in order.
    joint_cluster : (17,) int64
        Clusters of joint j are ``joint_cluster[j]:joint_cluster[j + 1]``.
    cluster_start : (K + 1,) int64
        Vertices of cluster k are ``cluster_start[k]:cluster_start[k + 1]`` of ``soa``; each
        cluster is padded to a multiple of LANES with vertices that never face the camera
        (zero normal, ``ndotv = +inf``).
    cones : (9, K) float64
        Per cluster the bound read by ``_cull_clusters``: centre, axis, cos θ, sin θ, ρ'.
    corners : (16, 24) float64
        The 8 corners (x, y, z) of each joint's vertex bounding box (local frame), for ``_joint_box``.
    """

    soa: np.ndarray
    joint_cluster: np.ndarray
    cluster_start: np.ndarray
    cones: np.ndarray
    corners: np.ndarray


def cluster_layout(scene: Scene, cluster_size: int = CLUSTER_SIZE) -> Layout:
    """Reorder each joint's vertices into clusters of similar normals, for cone culling.

    Each joint's unit normals are split into ``ceil(n_j / cluster_size)`` groups
    (:func:`_normal_clusters`); a cluster's cone bounds its normals and a sphere its positions.
    """
    rows = [scene.vx, scene.vy, scene.vz, scene.nx, scene.ny, scene.nz, scene.ndotv]
    columns, cones, sizes, joint_cluster = [], [], [], [0]
    corners = np.zeros((N_JOINTS, 24))
    for j in range(N_JOINTS):
        start, stop = scene.joint_start[j], scene.joint_start[j + 1]
        if stop > start:
            normals = np.stack([scene.nx[start:stop], scene.ny[start:stop], scene.nz[start:stop]], axis=1).astype(np.float64)
            points = np.stack([scene.vx[start:stop], scene.vy[start:stop], scene.vz[start:stop]], axis=1).astype(np.float64)
            length = np.linalg.norm(normals, axis=1)
            unit = normals / np.maximum(length, 1e-30)[:, None]
            directions, label = _normal_clusters(unit, -(-(stop - start) // cluster_size))
            low, high = points.min(axis=0), points.max(axis=0)
            corners[j] = np.where(np.array([[(k >> axis) & 1 for axis in range(3)] for k in range(8)]), high, low).ravel()
            for b in _sweep_order(unit, label, directions):
                members = np.flatnonzero(label == b)
                axis = unit[members].sum(axis=0)
                axis /= max(np.linalg.norm(axis), 1e-30)
                cos_t = float(np.clip((unit[members] @ axis).min(), -1.0, 1.0))
                center = (points[members].min(axis=0) + points[members].max(axis=0)) / 2
                rho = np.linalg.norm(points[members] - center, axis=1).max()
                if cos_t <= 1e-6 or length[members].min() < 0.5:
                    # A cone of 90 degrees or more (or degenerate normals) never culls.
                    cone = [*center, 0.0, 0.0, 0.0, 0.0, 0.0, np.inf]
                else:
                    # Unit-length bound scaled for the float32 normals: n·d <= min|n| * (unit bound)
                    # when that is negative, and |n| ρ <= max|n| ρ; 1 mm covers float32 rounding.
                    shrink = length[members].min()
                    cone = [*center, *axis, cos_t * shrink, np.sqrt(1 - cos_t**2) * shrink,
                            rho * length[members].max() + 1e-3]  # fmt: skip
                padded = -(-len(members) // LANES) * LANES
                block = np.zeros((7, padded), dtype=np.float32)
                block[6] = np.inf
                block[:, : len(members)] = np.stack([row[start:stop][members] for row in rows])
                columns.append(block)
                cones.append(cone)
                sizes.append(padded)
        joint_cluster.append(len(cones))
    return Layout(soa=np.ascontiguousarray(np.concatenate(columns, axis=1)),
                  joint_cluster=np.array(joint_cluster, dtype=np.int64),
                  cluster_start=np.concatenate([[0], np.cumsum(sizes)]).astype(np.int64),
                  cones=np.ascontiguousarray(np.array(cones, dtype=np.float64).reshape(-1, 9).T), corners=corners)  # fmt: skip


class _CpuEvaluator(FitnessEvaluator):
    """Shared set-up of the numba strategies: the number of scratch buffers."""

    threaded = False

    def __init__(self, body, cameras):
        super().__init__(body, cameras)
        # One scratch buffer per possible thread (NUMBA_NUM_THREADS bounds get_num_threads()),
        # allocated once and reused by every call.
        self._n_scratch = numba.config.NUMBA_NUM_THREADS if self.threaded else 1

    def _n_chunks(self) -> int:
        return min(numba.get_num_threads(), self._n_scratch) if self.threaded else 1


class NaiveEvaluator(_CpuEvaluator):
    """``naive``: one thread, scalar loops, byte image cleared and counted whole (paper Code 1/2).

    Sub-tree rendering starts each image as a copy of the static joints' silhouette instead of
    clearing it, then draws only the moving joints; the image is still counted whole.
    """

    name = "naive"

    def __init__(self, body, cameras):
        super().__init__(body, cameras)
        s = self.scene
        self._soa = np.stack([s.vx, s.vy, s.vz, s.nx, s.ny, s.nz, s.ndotv])
        self._limits = np.array([np.float32(s.width) + MARGIN, np.float32(s.height) + MARGIN], dtype=np.float32)
        self._images = np.zeros((self._n_scratch, s.height, s.width), dtype=np.uint8)
        self._all_joints = np.arange(N_JOINTS, dtype=np.int64)
        self._empty = np.zeros((s.n_cameras, s.height, s.width), dtype=np.uint8)
        self._base = np.zeros_like(self._empty)

    def _load_masks(self, masks: np.ndarray) -> None:
        self._masks = masks

    def _load_static(self, params: ProjectionParameters, static: StaticPart) -> None:
        _naive_base(params.chi, params.cam_local, params.patch, self._soa, self.scene.joint_start, static.static_joints,
                    self._limits, self._base)  # fmt: skip

    def _counts(self, params: ProjectionParameters):
        return self._draw_counts(params, self._all_joints, self._empty)

    def _counts_moving(self, params: ProjectionParameters, static: StaticPart):
        return self._draw_counts(params, static.moving_joints, self._base)

    def _draw_counts(self, params: ProjectionParameters, joints: np.ndarray, base: np.ndarray):
        model, overlap = (np.empty(params.patch.shape[:2], dtype=np.int64) for _ in range(2))
        args = (params.chi, params.cam_local, params.patch, self._soa, self.scene.joint_start, joints, self._masks,
                base, self.foreground, self._limits)  # fmt: skip
        if self.threaded:
            _threads_counts(*args, self._images[: self._n_chunks()], np.zeros(1, dtype=np.int64), model, overlap)
        else:
            _naive_counts(*args, self._images[0], model, overlap)
        return model, overlap


class ThreadsEvaluator(NaiveEvaluator):
    """``threads``: ``naive`` with ``prange`` over chunks of the (pose, camera) tasks."""

    name = "threads"
    threaded = True


class SimdEvaluator(_CpuEvaluator):
    """``simd``: one thread, cone culling, vectorised projection, bit-packed runs, popcount over the box.

    Sub-tree rendering draws the static joints once into a bit-packed base image with its counts;
    each candidate then draws only the moving joints' runs and counts, over their box, the pixels
    the base does not cover yet.

    Parameters
    ----------
    body, cameras
        As for :class:`~mmocap.kernels.base.FitnessEvaluator`.
    cluster_size : int
        Target vertices per normal cluster (:func:`cluster_layout`); one larger than the
        biggest joint turns cone culling off (``scripts/bench_kernels.py`` measures that).
    """

    name = "simd"

    def __init__(self, body, cameras, cluster_size: int = CLUSTER_SIZE):
        super().__init__(body, cameras)
        if isinstance(cluster_size, bool) or not isinstance(cluster_size, int | np.integer) or cluster_size < 1:
            raise MmocapError(f"must be a positive int, got {cluster_size!r}", source="cluster_size")
        scene, n = self.scene, self._n_scratch
        self._layout = cluster_layout(scene, int(cluster_size))
        stride = -(-scene.width // 64)
        words = SLOTS * (scene.height + PAD) * stride
        if words + LANES > 1 << 24:  # word indices are computed in float32
            raise MmocapError(f"image {scene.width}x{scene.height} is too large for the simd strategies", source="cameras")
        self._runs = np.zeros((n, words + LANES), dtype=np.uint64)
        joint_cluster, cluster_start = self._layout.joint_cluster, self._layout.cluster_start
        longest = max(int(np.diff(cluster_start[joint_cluster]).max()), 1)  # the most vertices of one joint
        self._spare = (words + np.arange(longest) % LANES).astype(np.float32)
        self._word = np.zeros((n, longest), dtype=np.int32)
        self._code = np.zeros((n, longest), dtype=np.int32)
        self._away = np.zeros((n, max(int(np.diff(joint_cluster).max()), 1)), dtype=np.bool_)
        self._slots = np.zeros((n, 5 * SLOTS), dtype=np.int64)
        self._all_joints = np.arange(N_JOINTS, dtype=np.int64)
        self._base = np.zeros((scene.n_cameras, scene.height * stride), dtype=np.uint64)
        self._base_counts = np.zeros((scene.n_cameras, 2), dtype=np.int64)

    def _load_masks(self, masks: np.ndarray) -> None:
        packed = pack_bits(masks)
        self._fg = packed.reshape(packed.shape[0], -1)

    def _load_packed(self, rows: np.ndarray) -> None:
        # The rows are pack_bits' uint64 words as bytes: viewed, copied only if misaligned.
        words = np.require(rows.view("<u8"), dtype=np.uint64, requirements=["C", "A"])
        self._fg = words.reshape(words.shape[0], -1)

    def _layout_args(self):
        layout = self._layout
        return (layout.soa, layout.joint_cluster, layout.cluster_start, layout.cones, layout.corners, self._spare, self._fg)

    def _load_static(self, params: ProjectionParameters, static: StaticPart) -> None:
        scene = self.scene
        _simd_base(static.static_joints, params.chi.reshape(-1, 12), params.cam_local.reshape(-1, 3),
                   params.patch.reshape(-1, N_JOINTS), *self._layout_args(), scene.height, scene.width,
                   -(-scene.width // 64), self._runs[0], self._word[0], self._code[0], self._away[0], self._slots[0],
                   self._base, self._base_counts)  # fmt: skip

    def _counts(self, params: ProjectionParameters):
        return self._draw_counts(params, self._all_joints, False)

    def _counts_moving(self, params: ProjectionParameters, static: StaticPart):
        return self._draw_counts(params, static.moving_joints, True)

    def _draw_counts(self, params: ProjectionParameters, joints: np.ndarray, has_base: bool):
        n_poses, n_cameras = params.patch.shape[:2]
        model, overlap = (np.empty(n_poses * n_cameras, dtype=np.int64) for _ in range(2))
        k = self._n_chunks()
        scene = self.scene
        args = (joints, params.chi.reshape(-1, 12), params.cam_local.reshape(-1, 3), params.patch.reshape(-1, N_JOINTS),
                *self._layout_args(), self._base, self._base_counts, has_base, n_cameras, scene.height, scene.width,
                -(-scene.width // 64), self._runs[:k], self._word[:k], self._code[:k], self._away[:k],
                self._slots[:k])  # fmt: skip
        if self.threaded:
            _threads_simd_counts(*args, np.zeros(1, dtype=np.int64), model, overlap)
        else:
            _simd_counts(*args, model, overlap)
        return model.reshape(n_poses, n_cameras), overlap.reshape(n_poses, n_cameras)


class ThreadsSimdEvaluator(SimdEvaluator):
    """``threads-simd``: ``simd`` with ``prange`` over chunks of the (pose, camera) tasks."""

    name = "threads-simd"
    threaded = True
