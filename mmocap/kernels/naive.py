"""The naive numba strategies ``naive`` and ``threads`` (the paper's Code 1/2 and its threaded form).

Per (pose, camera) a byte image starts cleared (or as a copy of the static joints' silhouette),
every vertex is projected with scalar code following the float32 rasterisation rule of
``docs/architecture.md`` term by term, its patch is written byte by byte, and the whole image is
counted against the foreground. numba emits no fused multiply-adds without ``fastmath`` (which is
therefore never used here), so the counts are the ``numpy`` reference's exactly. ``threads``
runs the same tasks on ``prange`` threads, each with its own image, taking (pose, camera) tasks
from a shared atomic counter.

The kernels take their inputs grouped in NamedTuples (numba passes them as structs):
:class:`NaiveBody` (the scene's vertices), :class:`Candidates` (the projection parameters and the
joints to draw) and :class:`Targets` (the masks, the base images and ``|F|``).
"""

from __future__ import annotations

from typing import NamedTuple

import numba
import numpy as np
from numba import prange

from mmocap.kernels.base import MARGIN, MIN_DEPTH, CpuEvaluator, ProjectionParameters, StaticPart
from mmocap.kernels.bits import claim
from mmocap.skeleton import N_JOINTS

_HALF = np.float32(0.5)


class NaiveBody(NamedTuple):
    """The naive kernels' view of the scene.

    Attributes
    ----------
    soa : (7, N) float32
        Rows vx, vy, vz, nx, ny, nz, ndotv (see ``BodyModel``), joints contiguous.
    joint_start : (17,) int64
        Vertices of joint j are ``joint_start[j]:joint_start[j + 1]``.
    limits : (2,) float32
        ``W + MARGIN`` and ``H + MARGIN``: the rule's upper bounds of u and v.
    """

    soa: np.ndarray
    joint_start: np.ndarray
    limits: np.ndarray


class Candidates(NamedTuple):
    """The projection parameters of a population and the joints to draw of each candidate.

    Attributes
    ----------
    chi : (P, C, 16, 12) float32
    cam : (P, C, 16, 3) float32
    patch : (P, C, 16) int32
        :class:`~mmocap.kernels.base.ProjectionParameters`' fields.
    joints : (K,) int64
        The joints whose patches are drawn (all 16, the moving ones, or the static ones).
    """

    chi: np.ndarray
    cam: np.ndarray
    patch: np.ndarray
    joints: np.ndarray


class Targets(NamedTuple):
    """What the drawn images are counted against.

    Attributes
    ----------
    masks : (C, H, W) uint8
        0/1 foreground masks.
    base : (C, H, W) uint8
        The image each task starts from: the static joints' silhouette, or zeros.
    foreground : (C,) int64
        ``|F|`` per camera.
    """

    masks: np.ndarray
    base: np.ndarray
    foreground: np.ndarray


@numba.njit(cache=True, error_model="numpy")
def _naive_draw(p, c, candidates, body, image):
    """Set the patches of ``candidates.joints`` of one (pose, camera) in ``image (H, W) uint8``."""
    height, width = image.shape
    chi, cam, patch, joints = candidates.chi, candidates.cam, candidates.patch, candidates.joints
    soa, joint_start = body.soa, body.joint_start
    vx, vy, vz, nx, ny, nz, ndotv = soa[0], soa[1], soa[2], soa[3], soa[4], soa[5], soa[6]
    u_max, v_max = body.limits[0], body.limits[1]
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
def _naive_task(p, c, candidates, body, targets, image):
    """|M| and |M xor F| of one (pose, camera): ``image (H, W) uint8`` starts as the camera's base
    image, gets the patches of ``candidates.joints``, and is counted whole."""
    height, width = image.shape
    mask = targets.masks[c]
    image[:, :] = targets.base[c]
    _naive_draw(p, c, candidates, body, image)
    model = 0
    xor = 0
    for r in range(height):
        for col in range(width):
            model += image[r, col]
            xor += image[r, col] ^ mask[r, col]
    return model, xor


@numba.njit(cache=True, error_model="numpy")
def _naive_base(candidates, body, base):
    """The silhouettes of ``candidates.joints`` of pose 0 in every camera, into ``base (C, H, W) uint8``."""
    for c in range(base.shape[0]):
        base[c] = 0
        _naive_draw(0, c, candidates, body, base[c])


@numba.njit(cache=True, error_model="numpy")
def _naive_counts(candidates, body, targets, image, model, overlap):
    """Counts of every (pose, camera) into ``model``/``overlap`` (P, C) int64, drawing in ``image (H, W) uint8``."""
    foreground = targets.foreground
    for p in range(candidates.chi.shape[0]):
        for c in range(candidates.chi.shape[1]):
            m, x = _naive_task(p, c, candidates, body, targets, image)
            model[p, c] = m
            # |M xor F| = |M| + |F| - 2 |M ∩ F|.
            overlap[p, c] = (m + foreground[c] - x) // 2


@numba.njit(cache=True, error_model="numpy", parallel=True)
def _threads_counts(candidates, body, targets, images, queue, model, overlap):
    """``_naive_counts`` on ``images.shape[0]`` threads, each drawing in its own image and taking
    (pose, camera) tasks from ``queue`` (see :func:`~mmocap.kernels.bits.claim`)."""
    foreground = targets.foreground
    n_cameras = candidates.chi.shape[1]
    n_tasks = candidates.chi.shape[0] * n_cameras
    for chunk in prange(min(images.shape[0], n_tasks)):
        while True:
            task = claim(queue)
            if task >= n_tasks:
                break
            p, c = task // n_cameras, task % n_cameras
            m, x = _naive_task(p, c, candidates, body, targets, images[chunk])
            model[p, c] = m
            overlap[p, c] = (m + foreground[c] - x) // 2


# --------------------------------------------------------------------------------------------
# Evaluators.


class NaiveEvaluator(CpuEvaluator):
    """``naive``: one thread, scalar loops, byte image cleared and counted whole (paper Code 1/2).

    Sub-tree rendering starts each image as a copy of the static joints' silhouette instead of
    clearing it, then draws only the moving joints; the image is still counted whole.
    """

    name = "naive"

    def __init__(self, body, cameras):
        super().__init__(body, cameras)
        s = self.scene
        self._body = NaiveBody(
            soa=np.stack([s.vx, s.vy, s.vz, s.nx, s.ny, s.nz, s.ndotv]),
            joint_start=s.joint_start,
            limits=np.array([np.float32(s.width) + MARGIN, np.float32(s.height) + MARGIN], dtype=np.float32),
        )
        self._images = np.zeros((self.n_scratch, s.height, s.width), dtype=np.uint8)
        self._all_joints = np.arange(N_JOINTS, dtype=np.int64)
        self._empty = np.zeros((s.n_cameras, s.height, s.width), dtype=np.uint8)
        self._base = np.zeros_like(self._empty)

    def _load_masks(self, masks: np.ndarray) -> None:
        self._masks = masks

    def _load_static(self, params: ProjectionParameters, static: StaticPart) -> None:
        _naive_base(Candidates(params.chi, params.cam_local, params.patch, static.static_joints), self._body, self._base)

    def _counts(self, params: ProjectionParameters):
        return self._draw_counts(params, self._all_joints, self._empty)

    def _counts_moving(self, params: ProjectionParameters, static: StaticPart):
        return self._draw_counts(params, static.moving_joints, self._base)

    def _draw_counts(self, params: ProjectionParameters, joints: np.ndarray, base: np.ndarray):
        model, overlap = (np.empty(params.patch.shape[:2], dtype=np.int64) for _ in range(2))
        candidates = Candidates(params.chi, params.cam_local, params.patch, joints)
        targets = Targets(self._masks, base, self.foreground)
        if self.threaded:
            _threads_counts(candidates, self._body, targets, self._images[: self.n_chunks()], np.zeros(1, dtype=np.int64),
                            model, overlap)
        else:
            _naive_counts(candidates, self._body, targets, self._images[0], model, overlap)
        return model, overlap


class ThreadsEvaluator(NaiveEvaluator):
    """``threads``: ``naive`` with ``prange`` over chunks of the (pose, camera) tasks."""

    name = "threads"
    threaded = True
