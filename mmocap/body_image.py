"""The body's silhouette as each camera records it: the tracker's rasterisation, through the lens.

The kernels compare the body with undistorted masks on a pinhole canvas; the overlays, the visual
hull's tests and the plate-free background's tracked-body prior (:mod:`mmocap.plate`) need it in
the raw image instead, where the videos are.
"""

from __future__ import annotations

import numpy as np


def silhouettes(body, cameras, pose: np.ndarray, scene=None) -> np.ndarray:
    """The body's silhouette in the raw (distorted) image of each camera.

    Which vertices are drawn and how big their patches are come from the kernels' own
    :func:`mmocap.kernels.base.projection_parameters` (back-face test in float32 in the joint's
    frame, patch side of Eq. 4 as the tracker uses it); only the vertex positions are projected
    here, in float64 and through the lens distortion.

    Parameters
    ----------
    body : BodyModel
    cameras : list of Camera
        Their own image sizes.
    pose : (51,) float64
    scene : kernels.base.Scene, optional
        The kernels' scene of the body and these cameras on their canvas, if already built (it is
        per body and rig, not per frame).

    Returns
    -------
    (C, H, W) bool
        On the cameras' canvas (:attr:`mmocap.camera.CameraRig.canvas`): camera ``c``'s image is
        the top-left ``cameras[c].height x cameras[c].width`` of it.
    """
    from mmocap.camera import CameraRig
    from mmocap.kernels.base import MARGIN, Scene, projection_parameters

    scene = Scene.from_body(body, list(CameraRig(tuple(cameras)).on_canvas())) if scene is None else scene
    params = projection_parameters(pose[None], scene)
    world = body.vertices_world(pose)
    masks = np.zeros((len(cameras), scene.height, scene.width), dtype=bool)
    for c, camera in enumerate(cameras):
        ideal = camera.project(world, distort=False)
        raw = camera.project(world)
        for j in range(len(body.joint_start) - 1):
            block = slice(body.joint_start[j], body.joint_start[j + 1])
            eye = params.cam_local[0, c, j]
            facing = ((scene.nx[block] * eye[0] + scene.ny[block] * eye[1]) + scene.nz[block] * eye[2]) > scene.ndotv[block]
            u, v = ideal[block, 0], ideal[block, 1]
            # The margin test on the pinhole image (as the kernels do) also keeps far-off points
            # from folding back into view through the distortion polynomial.
            with np.errstate(invalid="ignore"):
                near = (u > -MARGIN) & (u < camera.width + MARGIN) & (v > -MARGIN) & (v < camera.height + MARGIN)
            points = raw[block][facing & near]
            side = int(params.patch[0, c, j])
            first = (side - 1) // 2
            cols = np.floor(points[:, 0] + 0.5).astype(np.int64) - first
            rows = np.floor(points[:, 1] + 0.5).astype(np.int64) - first
            for dr in range(side):
                for dc in range(side):
                    r, cc = rows + dr, cols + dc
                    inside = (r >= 0) & (r < camera.height) & (cc >= 0) & (cc < camera.width)
                    masks[c, r[inside], cc[inside]] = True
    return masks
