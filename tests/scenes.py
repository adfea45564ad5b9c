"""Tiny seeded scenes shared by the kernel tests: a few hundred vertices, small images.

Small enough for the CUDA simulator, real enough to exercise every code path: the real body
resampled to few vertices, a HumanEva-like rig scaled down, masks made from a reference
silhouette of a nearby pose plus noise blobs, and a population around that pose.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from mmocap import body as body_module
from mmocap import camera as camera_module
from mmocap.kernels.base import Scene, projection_parameters
from mmocap.kernels.reference import render_silhouette


def small_rig(width: int = 80, height: int = 60, n_cameras: int = 3):
    """The first ``n_cameras`` HumanEva-like cameras, intrinsics scaled to ``width`` x ``height``."""
    cameras = camera_module.humaneva_like_rig()[:n_cameras]
    small = []
    for cam in cameras:
        scale = np.diag([width / cam.width, height / cam.height, 1.0])
        small.append(dataclasses.replace(cam, K=scale @ cam.K, dist=np.zeros(5), width=width, height=height))
    return small


def population(body, n_poses: int, seed: int, spread: float = 0.15) -> np.ndarray:
    """``(n_poses, 51)`` poses scattered around the rest pose standing at the origin."""
    rng = np.random.default_rng(seed)
    poses = np.zeros((n_poses, 51))
    poses[:, :3] = body.rest_pivots[0] + rng.normal(scale=[0.05, 0.05, 0.02], size=(n_poses, 3))
    poses[:, 3:] = rng.normal(scale=spread, size=(n_poses, 48))
    return poses


def tiny_scene(n_vertices: int = 600, width: int = 80, height: int = 60, n_cameras: int = 3, n_poses: int = 5, seed: int = 0):
    """A seeded (body, cameras, masks, poses) tuple.

    masks : (C, H, W) uint8, the silhouette of a perturbed pose with random blobs added and removed.
    poses : (n_poses, 51) float64.
    """
    body = body_module.load_body(n_vertices, seed=seed)
    cameras = small_rig(width, height, n_cameras)
    rng = np.random.default_rng(seed + 1)
    truth = population(body, 1, seed + 2)
    scene = Scene.from_body(body, cameras)
    params = projection_parameters(truth, scene)
    masks = np.stack([render_silhouette(params, scene, 0, c) for c in range(n_cameras)]).astype(np.uint8)
    flip = rng.random(masks.shape) < 0.03
    masks ^= flip.astype(np.uint8)
    return body, cameras, masks, population(body, n_poses, seed + 3)
