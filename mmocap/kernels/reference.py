"""The ``numpy`` strategy: the slow, obviously correct oracle every other strategy is tested against.

For each (pose, camera) it renders the model silhouette into a full boolean image, one vectorised
step per joint block, and XORs the whole image with the foreground mask, as the paper's naive
version does; with a static part set it ORs the moving joints' render over the static joints'
base image. The float32 arithmetic follows the rasterisation rule of ``docs/architecture.md``
term by term, so that the numba and CUDA strategies can reproduce its counts exactly.
"""

from __future__ import annotations

import numpy as np

from mmocap.kernels.base import MARGIN, MIN_DEPTH, FitnessEvaluator, ProjectionParameters, Scene, StaticPart

_HALF = np.float32(0.5)


def project_block(m: np.ndarray, c: np.ndarray, scene: Scene, start: int, stop: int):
    """Pixel centres of the visible vertices ``start:stop`` of one joint block.

    Parameters
    ----------
    m : (12,) float32
        The block's chi matrix, row-major.
    c : (3,) float32
        The camera centre in the joint's local frame.
    scene : Scene
    start, stop : int
        The block's vertex range.

    Returns
    -------
    rows, cols : (K,) int64
        ``floor(v + 0.5)`` and ``floor(u + 0.5)`` of the vertices that face the camera, lie in
        front of it and project within the margin of the image.
    """
    vx, vy, vz = scene.vx[start:stop], scene.vy[start:stop], scene.vz[start:stop]
    facing = ((scene.nx[start:stop] * c[0] + scene.ny[start:stop] * c[1]) + scene.nz[start:stop] * c[2]) > scene.ndotv[start:stop]
    x = ((m[0] * vx + m[1] * vy) + m[2] * vz) + m[3]
    y = ((m[4] * vx + m[5] * vy) + m[6] * vz) + m[7]
    w = ((m[8] * vx + m[9] * vy) + m[10] * vz) + m[11]
    keep = facing & (w > MIN_DEPTH)
    with np.errstate(divide="ignore", invalid="ignore"):
        u = x / w
        v = y / w
    keep &= (u > -MARGIN) & (u < np.float32(scene.width) + MARGIN)
    keep &= (v > -MARGIN) & (v < np.float32(scene.height) + MARGIN)
    cols = np.floor(u[keep] + _HALF).astype(np.int64)
    rows = np.floor(v[keep] + _HALF).astype(np.int64)
    return rows, cols


def render_silhouette(params: ProjectionParameters, scene: Scene, pose: int, camera: int, joints=None) -> np.ndarray:
    """The model silhouette of one (pose, camera) as an ``(H, W) bool`` image.

    ``joints`` (iterable of int) limits it to those joints' patches; all joints when omitted.
    """
    image = np.zeros((scene.height, scene.width), dtype=bool)
    for joint in range(scene.joint_start.shape[0] - 1) if joints is None else joints:
        start, stop = scene.joint_start[joint], scene.joint_start[joint + 1]
        if start == stop:
            continue
        rows, cols = project_block(params.chi[pose, camera, joint], params.cam_local[pose, camera, joint], scene, start, stop)
        side = int(params.patch[pose, camera, joint])
        first = (side - 1) // 2
        for dr in range(side):
            r = rows + (dr - first)
            for dc in range(side):
                cc = cols + (dc - first)
                inside = (r >= 0) & (r < scene.height) & (cc >= 0) & (cc < scene.width)
                image[r[inside], cc[inside]] = True
    return image


class NumpyEvaluator(FitnessEvaluator):
    """Plain NumPy: full-image render and full-image XOR per (pose, camera); sub-tree rendering
    ORs the moving joints over a base image of the static ones."""

    name = "numpy"

    def _load_masks(self, masks: np.ndarray) -> None:
        self._masks = masks.astype(bool)

    def _load_static(self, params: ProjectionParameters, static: StaticPart) -> None:
        self._base = [render_silhouette(params, self.scene, 0, c, static.static_joints) for c in range(self.scene.n_cameras)]

    def _counts(self, params: ProjectionParameters):
        return self._render_counts(params, None)

    def _counts_moving(self, params: ProjectionParameters, static: StaticPart):
        return self._render_counts(params, static)

    def _render_counts(self, params: ProjectionParameters, static: StaticPart | None):
        n_poses, n_cameras = params.patch.shape[:2]
        model = np.zeros((n_poses, n_cameras), dtype=np.int64)
        overlap = np.zeros((n_poses, n_cameras), dtype=np.int64)
        for p in range(n_poses):
            for c in range(n_cameras):
                if static is None:
                    silhouette = render_silhouette(params, self.scene, p, c)
                else:
                    silhouette = self._base[c] | render_silhouette(params, self.scene, p, c, static.moving_joints)
                model[p, c] = np.count_nonzero(silhouette)
                # |M xor F| = |M| + |F| - 2 |M ∩ F|.
                xor = np.count_nonzero(silhouette ^ self._masks[c])
                overlap[p, c] = (model[p, c] + self.foreground[c] - xor) // 2
        return model, overlap
