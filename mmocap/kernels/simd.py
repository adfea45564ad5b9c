"""The SIMD numba strategies ``simd`` and ``threads-simd`` (paper section 4).

Both reproduce the ``numpy`` reference's ``|M|`` and ``|M ∩ F|`` exactly: the projection
follows the float32 rasterisation rule of ``docs/architecture.md`` term by term, and numba emits
no fused multiply-adds without ``fastmath`` (which is therefore never used here).

Each joint's vertices are split into clusters of similar normals
(:func:`~mmocap.kernels.clusters.cluster_layout`); a cluster whose normal cone faces away from
the camera is skipped whole (conservative cone culling). For the others a branch-free pass over
the float32 structure-of-arrays, which LLVM vectorises (``error_model="numpy"`` drops the
division checks that would stop it), turns each vertex into one bit run (word, bit, length); a
scalar pass ORs the runs into bit-packed rows of uint64 words. A patch is ``p`` rows of one run,
so each vertex writes its run once, in the top row of its patch, in a run image per patch side;
counting ORs ``p`` consecutive rows (a vertical dilation) and takes popcounts against the
bit-packed foreground over the runs' bounding box only, then clears that box
(:func:`_count_and_clear`, shared by the candidates' counts and the static base). Nothing clears
or scans the whole image. ``threads-simd`` runs the same tasks on ``prange`` threads, each with
its own scratch (allocated once per evaluator), taking (pose, camera) tasks from a shared
atomic counter.

Counts do not depend on the order in which vertices are drawn (``|M|`` counts a union of
patches), so the kernels may reorder and cull vertices and still match the reference exactly.

The kernels take their inputs grouped in NamedTuples (numba passes them as structs): the
body's :class:`~mmocap.kernels.clusters.Layout`, :class:`Candidates` (the projection parameters
and the joints to draw), :class:`Targets` (foreground, base silhouette and its counts),
:class:`Image` (the geometry) and :class:`Scratch` (one thread's buffers). Arrays the threads
share are read through :func:`~mmocap.kernels.bits.row_view` views, never slices: an ordinary
view of a shared array costs two atomic operations on a cache line that all threads write.
"""

from __future__ import annotations

from typing import NamedTuple

import numba
import numpy as np
from numba import prange

from mmocap.errors import MmocapError
from mmocap.kernels.base import (
    MAX_PATCH,
    MIN_DEPTH,
    CpuEvaluator,
    ProjectionParameters,
    StaticPart,
    pack_bits,
    row_words,
)
from mmocap.kernels.bits import claim, popcount, row_view
from mmocap.kernels.clusters import CLUSTER_SIZE, LANES, cluster_layout, cull_clusters
from mmocap.skeleton import N_JOINTS

# Run images keep PAD rows above row 0: a patch of side p <= MAX_PATCH whose top row is up to
# p - 1 rows above the image still reaches it. Runs are at most 64 bits long, hence the assert.
PAD = MAX_PATCH
assert MAX_PATCH <= 64
# Distinct patch sides in one (pose, camera): at most one per joint.
SLOTS = 16
# What _count_and_clear does with the base silhouette of the static joints.
NO_BASE, BEYOND_BASE, INTO_BASE = 0, 1, 2

_HALF = np.float32(0.5)
_BIG = 1 << 30
_LENGTH_UNIT = np.float32(65536.0)  # run codes: column + _LENGTH_UNIT * length
_ALL = np.uint64(0xFFFFFFFFFFFFFFFF)


class Candidates(NamedTuple):
    """The projection parameters of T tasks (pose, camera) and the joints to draw.

    Attributes
    ----------
    joints : (K,) int64
        The joints to draw (all 16, the moving ones, or the static ones).
    chi : (T * 16, 12) float32
    cam : (T * 16, 3) float32
        Row ``16 t + j`` holds joint j of task t (task ``t`` = pose ``t // C``, camera ``t % C``).
    patch : (T, 16) int32
    """

    joints: np.ndarray
    chi: np.ndarray
    cam: np.ndarray
    patch: np.ndarray


class Targets(NamedTuple):
    """What the drawn runs are counted against.

    Attributes
    ----------
    fg : (C, H * stride) uint64
        The bit-packed foregrounds.
    base : (C, H * stride) uint64
        The bit-packed silhouette of the static joints (the joints not drawn).
    base_counts : (C, 2) int64
        Its |M| and |M ∩ F|.
    has_base : bool
        Whether ``base`` is in use: the counts are then the base's plus those of the drawn pixels
        outside it, which lie in the runs' box.
    """

    fg: np.ndarray
    base: np.ndarray
    base_counts: np.ndarray
    has_base: bool


class Image(NamedTuple):
    """Image geometry: ``height`` rows of ``width`` pixels, ``stride = ceil(width / 64)`` words a row."""

    height: int
    width: int
    stride: int


class Scratch(NamedTuple):
    """One thread's buffers (rows of the evaluator's arrays), all-zero runs on entry and exit of a task.

    Attributes
    ----------
    runs : (SLOTS * (H + PAD) * stride + LANES,) uint64
        SLOTS run images, one per patch side in use, then LANES spare words never read.
    spare : (V,) float32
        The spare word a rejected vertex writes to (shared by the threads, read only).
    word, code : (V,) int32
        Per vertex of a joint: its run's word and ``column + 65536 * length``.
    away : (K,) bool
        Per cluster of a joint: culled.
    slots : (5 * SLOTS,) int64
        Per patch side in use: the side, then its box (min and max patch top row, min and max word).
    """

    runs: np.ndarray
    spare: np.ndarray
    word: np.ndarray
    code: np.ndarray
    away: np.ndarray
    slots: np.ndarray


@numba.njit(cache=True, error_model="numpy")
def _own_scratch(scratch, chunk):
    """Row ``chunk`` of every per-thread scratch array, as reference-count-free views."""
    runs, word, code, away, slots = scratch.runs, scratch.word, scratch.code, scratch.away, scratch.slots
    return Scratch(row_view(runs, chunk, 0, runs.shape[1]), scratch.spare, row_view(word, chunk, 0, word.shape[1]),
                   row_view(code, chunk, 0, code.shape[1]), row_view(away, chunk, 0, away.shape[1]),
                   row_view(slots, chunk, 0, slots.shape[1]))


@numba.njit(cache=True, error_model="numpy")
def _draw_runs(m, cl, side, soa, start, stop, image, base, scratch):
    """Draw the vertices ``start:stop`` of ``soa`` (one joint's) as bit runs into ``scratch.runs`` (uint64).

    Two passes. The first is branch-free float32 arithmetic on small integers (exact below
    2**24) and selects, so that LLVM vectorises it at full float32 width (numba would widen int32
    arithmetic to int64); it writes each vertex's ``word`` and ``code`` (int32 scratch,
    ``column + 65536 * length``: the run starts at bit ``column % 64`` and spills into the next
    word past bit 63). The second, scalar, ORs the runs in.

    ``m`` (12,) float32 is the joint's chi matrix, ``cl`` (3,) float32 the camera centre in its
    frame, ``side`` the patch side, ``image`` the :class:`Image` geometry. The run of a patch
    whose top row is ``r`` goes to word ``base + (r + PAD) * stride + column // 64`` of
    ``scratch.runs``. A rejected vertex ``i`` ORs a one-bit run into word ``scratch.spare[i]``
    (float32), one of LANES spare words past the run images that are never read: the write pass
    needs no branch, and rejected vertices in a row do not queue on one word.
    """
    height, width, stride = image.height, image.width, image.stride
    spare, word, code, runs = scratch.spare, scratch.word, scratch.code, scratch.runs
    vx, vy, vz = row_view(soa, 0, start, stop), row_view(soa, 1, start, stop), row_view(soa, 2, start, stop)
    nx, ny, nz = row_view(soa, 3, start, stop), row_view(soa, 4, start, stop), row_view(soa, 5, start, stop)
    ndotv = row_view(soa, 6, start, stop)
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
    is ``slots[at:at + 4]``: the range of patch top rows and of words, as in :class:`Scratch`.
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
def _simd_draw(t, candidates, layout, image, scratch):
    """Draw ``candidates.joints`` of task ``t`` as runs into ``scratch``; return the number of slots in use."""
    joints, chi, cam, patch = candidates.joints, candidates.chi, candidates.cam, candidates.patch
    joint_cluster, cluster_start, corners = layout.joint_cluster, layout.cluster_start, layout.corners
    slots, away = scratch.slots, scratch.away
    height, width = image.height, image.width
    image_words = (height + PAD) * image.stride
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
        m = row_view(chi, 16 * t + j, 0, 12)
        if not _joint_box(m, row_view(corners, j, 0, 24), side, height, width, slots, 5 * s + 1):
            continue
        cl = row_view(cam, 16 * t + j, 0, 3)
        k, last = joint_cluster[j], joint_cluster[j + 1]
        cull_clusters(layout.cones, k, last, cl, away)
        # Project maximal runs of consecutive clusters that are not culled, in one loop each.
        while k < last:
            first = k
            while k < last and not away[k - joint_cluster[j]]:
                k += 1
            start, stop = cluster_start[first], cluster_start[k]
            k += 1  # past the culled cluster that ended the range
            if start < stop:
                _draw_runs(m, cl, side, layout.soa, start, stop, image, s * image_words, scratch)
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
def _count_and_clear(scratch, n_slots, image, mask, base, mode):
    """|M| and |M ∩ F| of the runs drawn into ``scratch``, counted over their box, which is then cleared.

    Each image row is covered by the runs of the rows ``side - 1`` above it to itself (a vertical
    dilation of each slot's run image); ``mask`` and ``base`` (H * stride,) uint64 are one
    camera's foreground and base silhouette. ``mode`` NO_BASE counts every drawn pixel,
    BEYOND_BASE only those ``base`` does not cover yet, INTO_BASE stores the drawn words into
    ``base`` (zero outside the box beforehand) as it counts them.
    """
    runs, slots = scratch.runs, scratch.slots
    stride = image.stride
    image_words = (image.height + PAD) * stride
    top, bottom, left, right = _runs_box(slots, n_slots, image.height)
    model = 0
    overlap = 0
    for r in range(top, bottom + 1):
        for wd in range(left, right + 1):
            acc = np.uint64(0)
            for s in range(n_slots):
                # Row r is covered by the runs of rows r - side + 1 .. r (a vertical dilation).
                at = s * image_words + (r + PAD) * stride + wd
                for k in range(slots[5 * s]):
                    acc |= runs[at - k * stride]
            if mode == BEYOND_BASE:
                acc &= ~base[r * stride + wd]  # only pixels the base does not cover yet
            elif mode == INTO_BASE:
                base[r * stride + wd] = acc
            model += popcount(acc)
            overlap += popcount(acc & mask[r * stride + wd])
    _clear_runs(runs, slots, n_slots, image_words, stride)
    return model, overlap


@numba.njit(cache=True, error_model="numpy")
def _simd_task(t, c, candidates, layout, targets, image, scratch):
    """|M| and |M ∩ F| of task ``t`` (a pose seen by camera ``c``), drawing only ``candidates.joints``.

    Arrays are read through scalars or :func:`~mmocap.kernels.bits.row_view` views: an ordinary
    view of an array that the threads share costs two atomic operations on a cache line that
    all of them write.
    """
    fg, base = targets.fg, targets.base
    mask = row_view(fg, c, 0, fg.shape[1])
    below = row_view(base, c, 0, base.shape[1])
    n_slots = _simd_draw(t, candidates, layout, image, scratch)
    if targets.has_base:
        model, overlap = _count_and_clear(scratch, n_slots, image, mask, below, BEYOND_BASE)
        return targets.base_counts[c, 0] + model, targets.base_counts[c, 1] + overlap
    return _count_and_clear(scratch, n_slots, image, mask, below, NO_BASE)


@numba.njit(cache=True, error_model="numpy")
def _simd_base(candidates, layout, targets, image, scratch):
    """Draw ``candidates.joints`` of the one pose of ``candidates`` into ``targets.base`` in every
    camera, with its |M| and |M ∩ F| into ``targets.base_counts``, in this thread (row 0 of the scratch)."""
    fg, base = targets.fg, targets.base
    own = _own_scratch(scratch, 0)
    for c in range(base.shape[0]):
        below = row_view(base, c, 0, base.shape[1])
        below[:] = 0
        n_slots = _simd_draw(c, candidates, layout, image, own)
        model, overlap = _count_and_clear(own, n_slots, image, row_view(fg, c, 0, fg.shape[1]), below, INTO_BASE)
        targets.base_counts[c, 0], targets.base_counts[c, 1] = model, overlap


@numba.njit(cache=True, error_model="numpy")
def _simd_counts(candidates, layout, targets, image, scratch, model, overlap):
    """Counts of every task into ``model``/``overlap`` (T,) int64, in this thread (row 0 of the scratch)."""
    n_cameras = targets.fg.shape[0]
    own = _own_scratch(scratch, 0)
    for t in range(candidates.patch.shape[0]):
        model[t], overlap[t] = _simd_task(t, t % n_cameras, candidates, layout, targets, image, own)


@numba.njit(cache=True, error_model="numpy", parallel=True)
def _threads_simd_counts(candidates, layout, targets, image, scratch, queue, model, overlap):
    """``_simd_counts`` on ``scratch.runs.shape[0]`` threads: each owns one row of every scratch
    array and takes tasks from ``queue`` (see :func:`~mmocap.kernels.bits.claim`) until none are left."""
    n_cameras = targets.fg.shape[0]
    n_tasks = candidates.patch.shape[0]
    for chunk in prange(min(scratch.runs.shape[0], n_tasks)):
        own = _own_scratch(scratch, chunk)
        while True:
            t = claim(queue)
            if t >= n_tasks:
                break
            model[t], overlap[t] = _simd_task(t, t % n_cameras, candidates, layout, targets, image, own)


# --------------------------------------------------------------------------------------------
# Evaluators.


class SimdEvaluator(CpuEvaluator):
    """``simd``: one thread, cone culling, vectorised projection, bit-packed runs, popcount over the box.

    Sub-tree rendering draws the static joints once into a bit-packed base image with its counts;
    each candidate then draws only the moving joints' runs and counts, over their box, the pixels
    the base does not cover yet.

    Parameters
    ----------
    body, cameras
        As for :class:`~mmocap.kernels.base.FitnessEvaluator`.
    cluster_size : int
        Target vertices per normal cluster (:func:`~mmocap.kernels.clusters.cluster_layout`); one
        larger than the biggest joint turns cone culling off (``scripts/bench_kernels.py``
        measures that).

    Attributes
    ----------
    layout : Layout
        The body's vertices in clusters, as the kernels read them.
    """

    name = "simd"

    def __init__(self, body, cameras, cluster_size: int = CLUSTER_SIZE):
        super().__init__(body, cameras)
        if isinstance(cluster_size, bool) or not isinstance(cluster_size, int | np.integer) or cluster_size < 1:
            raise MmocapError(f"must be a positive int, got {cluster_size!r}", source="cluster_size")
        scene, n = self.scene, self.n_scratch
        self.layout = cluster_layout(scene, int(cluster_size))
        self._image = Image(scene.height, scene.width, row_words(scene.width))
        words = SLOTS * (scene.height + PAD) * self._image.stride
        if words + LANES > 1 << 24:  # word indices are computed in float32
            raise MmocapError(f"image {scene.width}x{scene.height} is too large for the simd strategies", source="cameras")
        joint_cluster, cluster_start = self.layout.joint_cluster, self.layout.cluster_start
        longest = max(int(np.diff(cluster_start[joint_cluster]).max()), 1)  # the most vertices of one joint
        self._scratch = Scratch(
            runs=np.zeros((n, words + LANES), dtype=np.uint64),
            spare=(words + np.arange(longest) % LANES).astype(np.float32),
            word=np.zeros((n, longest), dtype=np.int32),
            code=np.zeros((n, longest), dtype=np.int32),
            away=np.zeros((n, max(int(np.diff(joint_cluster).max()), 1)), dtype=np.bool_),
            slots=np.zeros((n, 5 * SLOTS), dtype=np.int64),
        )
        self._all_joints = np.arange(N_JOINTS, dtype=np.int64)
        self._base = np.zeros((scene.n_cameras, scene.height * self._image.stride), dtype=np.uint64)
        self._base_counts = np.zeros((scene.n_cameras, 2), dtype=np.int64)

    def _load_masks(self, masks: np.ndarray) -> None:
        packed = pack_bits(masks)
        self._fg = packed.reshape(packed.shape[0], -1)

    def _load_packed(self, rows: np.ndarray) -> None:
        # The rows are pack_bits' uint64 words as bytes: viewed, copied only if misaligned.
        words = np.require(rows.view("<u8"), dtype=np.uint64, requirements=["C", "A"])
        self._fg = words.reshape(words.shape[0], -1)

    def _targets(self, has_base: bool) -> Targets:
        return Targets(self._fg, self._base, self._base_counts, has_base)

    def _load_static(self, params: ProjectionParameters, static: StaticPart) -> None:
        candidates = Candidates(static.static_joints, params.chi.reshape(-1, 12), params.cam_local.reshape(-1, 3),
                                params.patch.reshape(-1, N_JOINTS))
        _simd_base(candidates, self.layout, self._targets(False), self._image, self._scratch)

    def _counts(self, params: ProjectionParameters):
        return self._draw_counts(params, self._all_joints, False)

    def _counts_moving(self, params: ProjectionParameters, static: StaticPart):
        return self._draw_counts(params, static.moving_joints, True)

    def _draw_counts(self, params: ProjectionParameters, joints: np.ndarray, has_base: bool):
        n_poses, n_cameras = params.patch.shape[:2]
        model, overlap = (np.empty(n_poses * n_cameras, dtype=np.int64) for _ in range(2))
        k = self.n_chunks()
        candidates = Candidates(joints, params.chi.reshape(-1, 12), params.cam_local.reshape(-1, 3),
                                params.patch.reshape(-1, N_JOINTS))
        s = self._scratch
        scratch = Scratch(s.runs[:k], s.spare, s.word[:k], s.code[:k], s.away[:k], s.slots[:k])
        if self.threaded:
            _threads_simd_counts(candidates, self.layout, self._targets(has_base), self._image, scratch,
                                 np.zeros(1, dtype=np.int64), model, overlap)
        else:
            _simd_counts(candidates, self.layout, self._targets(has_base), self._image, scratch, model, overlap)
        return model.reshape(n_poses, n_cameras), overlap.reshape(n_poses, n_cameras)


class ThreadsSimdEvaluator(SimdEvaluator):
    """``threads-simd``: ``simd`` with ``prange`` over chunks of the (pose, camera) tasks."""

    name = "threads-simd"
    threaded = True
