"""What the kernel tests share: the strategies to run, the comparison with the reference, scenes.

The strategies come from :data:`mmocap.kernels.REGISTRY`, so a new strategy is tested as soon as
it is registered. The GPU ones (``cuda``, ``multi-cuda``) run only on a device:

- in numba's CUDA simulator, which numba reads from ``NUMBA_ENABLE_CUDASIM`` once, when it is
  first imported: :func:`run_in_simulator` runs a test module again in a subprocess with it set,
  selecting its ``cuda``-marked cases; scenes there are shrunk (:func:`scene_for`), and the
  cases too slow for the simulator are skipped (:func:`skip_in_simulator`);
- on a real GPU with ``MMOCAP_REAL_GPU=1`` (``scripts/gpu_check.sh``), every case at full test size.
"""

from __future__ import annotations

import dataclasses
import os
import subprocess
import sys
import types
from pathlib import Path

import numpy as np
import pytest
from scenes import tiny_scene

from mmocap.camera import Camera
from mmocap.kernels import REGISTRY, make_evaluator
from mmocap.kernels.base import Scene, moving_closure, pack_bits, projection_parameters, static_parameters
from mmocap.kernels.reference import render_silhouette
from mmocap.skeleton import N_JOINTS

SIMULATED = os.environ.get("NUMBA_ENABLE_CUDASIM") == "1"
REAL_GPU = os.environ.get("MMOCAP_REAL_GPU") == "1"
ON_DEVICE = SIMULATED or REAL_GPU
ROOT = Path(__file__).resolve().parents[2]

if SIMULATED:
    # The simulator's block manager busy-polls its threads; a shorter GIL switch interval than
    # the default 5 ms lets the simulated threads run about 1.5x faster.
    sys.setswitchinterval(0.001)

ALL = tuple(REGISTRY)
"""Every registered strategy, the benchmark-only peer included."""
EXACT = tuple(name for name, info in REGISTRY.items() if not info.bench_only)
"""The strategies that must reproduce the reference's counts exactly (the tracker's)."""
FAST = tuple(name for name in EXACT if name != "numpy")
"""The exact strategies other than the reference itself."""
CPU = tuple(name for name, info in REGISTRY.items() if info.device == "cpu")

# The simulator runs one Python thread per GPU thread: small blocks of few vertices each, and
# scenes of one camera and two poses, keep a launch to a few blocks.
SIMULATOR_OPTIONS = {"threads_per_block": 32, "vertices_per_thread": 4}
SIMULATOR_SCENE = {"n_vertices": 500, "width": 40, "height": 30, "n_cameras": 1, "n_poses": 2}


def is_gpu(name: str) -> bool:
    return REGISTRY[name].device == "gpu"


def strategies(names) -> list:
    """``names`` as pytest params; the GPU ones marked ``cuda`` and ``slow`` and skipped unless on a device."""
    off_device = pytest.mark.skipif(
        not ON_DEVICE, reason="GPU strategy: runs in the CUDA simulator subprocess, or on a GPU with MMOCAP_REAL_GPU=1"
    )
    return [pytest.param(name, id=name, marks=[pytest.mark.cuda, pytest.mark.slow, off_device] if is_gpu(name) else [])
            for name in names]


def skip_in_simulator(name: str) -> None:
    """Skip this case for a GPU strategy in the simulator (too slow there; a real GPU runs it)."""
    if SIMULATED and is_gpu(name):
        pytest.skip("too slow for the CUDA simulator: runs on a GPU with MMOCAP_REAL_GPU=1")


def options(name: str) -> dict:
    """Constructor options of ``name`` for the tests: small blocks in the simulator; for
    ``multi-cuda`` on one device, that device twice, so that the population is really split."""
    if not is_gpu(name):
        return {}
    from numba import cuda

    chosen = dict(SIMULATOR_OPTIONS) if SIMULATED else {}
    if name == "multi-cuda" and len(cuda.gpus) == 1:
        chosen["devices"] = [0, 0]
    return chosen


def make(name: str, body, cameras, masks=None, **extra):
    """The evaluator of strategy ``name`` with the test options, given ``masks`` if any."""
    evaluator = make_evaluator(name, body, cameras, **{**options(name), **extra})
    if masks is not None:
        evaluator.set_masks(masks)
    return evaluator


def scene_for(name: str, *, seed: int, simulator: dict | None = None, **sizes):
    """``tests/scenes.tiny_scene(seed=seed, **sizes)``; for a GPU strategy in the simulator, with
    :data:`SIMULATOR_SCENE`'s sizes, then ``simulator``'s, instead."""
    if SIMULATED and is_gpu(name):
        sizes = {**sizes, **SIMULATOR_SCENE, **(simulator or {})}
    return tiny_scene(seed=seed, **sizes)


def reference_counts(body, cameras, masks, poses):
    """``|M|`` and ``|M ∩ F|`` of the ``numpy`` reference (full renders), both ``(P, C) int64``."""
    return make("numpy", body, cameras, masks).counts(poses)


def assert_counts_equal_reference(name, body, cameras, masks, poses, moving=None, evaluator=None):
    """Strategy ``name``'s counts (after ``set_static(poses[0], moving)`` when ``moving`` is given)
    are int64 and equal the reference's full renders; returns them, ``(model, overlap)``.

    ``evaluator`` is used instead of a new one of ``name`` when given (already holding ``masks``).
    """
    model, overlap = reference_counts(body, cameras, masks, poses)
    evaluator = make(name, body, cameras, masks) if evaluator is None else evaluator
    if moving is not None:
        evaluator.set_static(poses[0], moving)
    got_model, got_overlap = evaluator.counts(poses)
    assert got_model.dtype == np.int64 and got_overlap.dtype == np.int64
    np.testing.assert_array_equal(got_model, model, err_msg=f"{name}, moving {moving}: |M|")
    np.testing.assert_array_equal(got_overlap, overlap, err_msg=f"{name}, moving {moving}: |M and F|")
    return got_model, got_overlap


def held(poses: np.ndarray, moving) -> np.ndarray:
    """``poses`` with every parameter that places a static joint copied from pose 0."""
    out = poses.copy()
    parameters = static_parameters(moving_closure(moving))
    out[:, parameters] = poses[0, parameters]
    return out


def packed_rows(masks: np.ndarray) -> np.ndarray:
    """``(C, H, W)`` 0/1 masks as the mask cache stores them: ``pack_bits``' 64-bit words as bytes."""
    return pack_bits(masks).view(np.uint8)


def zoom(cameras, factor: float):
    """The cameras with focal lengths scaled by ``factor`` about the principal point."""
    return [dataclasses.replace(cam, K=np.diag([factor, factor, 1.0]) @ cam.K
                                + np.array([[0, 0, (1 - factor) * cam.K[0, 2]], [0, 0, (1 - factor) * cam.K[1, 2]], [0, 0, 0]]))
            for cam in cameras]


def shift(cameras, shifts):
    """The cameras with their principal points moved by ``shifts`` (C, 2) pixels (du, dv)."""
    return [dataclasses.replace(cam, K=cam.K + np.array([[0, 0, du], [0, 0, dv], [0, 0, 0]]))
            for cam, (du, dv) in zip(cameras, shifts)]


def silhouettes(body, cameras, poses) -> np.ndarray:
    """Reference silhouettes, ``(P, C, H, W) bool``."""
    scene = Scene.from_body(body, cameras)
    params = projection_parameters(poses, scene)
    return np.array([[render_silhouette(params, scene, p, c) for c in range(len(cameras))] for p in range(len(poses))])


def clipping_scene(n_cameras: int = 2):
    """Big patches spanning several words, a pose half out of the image, camera 0 inside the body.

    With the camera at the Root pivot, vertices lie behind it, at its centre and just in front
    (projecting far outside the margin, or with the largest patch side). 500 vertices, 40x30.
    """
    body, cameras, masks, poses = tiny_scene(500, 40, 30, n_cameras=n_cameras, n_poses=3, seed=2)
    body = dataclasses.replace(body, patch_side=body.patch_side * 12)
    cam = cameras[0]
    poses[1, 0] += 1.2  # sideways: the body straddles the image border of camera 0
    poses[2, :3] = cam.center
    return body, cameras, masks, poses


# -- a one-vertex scene: one patch of known side at a known pixel ------------------------------

WIDTH, HEIGHT = 20, 16
FOCAL = 100.0
DEPTH = 2.0


def one_vertex_body(patch_pixels: float):
    """A body with one vertex, at the Root pivot, facing -Z; its patch side is ``ceil(patch_pixels)``.

    The side is ``ceil(f sqrt(2) l_r / d)`` (docs/architecture.md), so ``l_r`` is chosen to give
    ``patch_pixels`` at the camera distance ``DEPTH``.
    """
    zero = np.zeros(1, dtype=np.float32)
    patch_side = np.full(N_JOINTS, patch_pixels * DEPTH / (FOCAL * np.sqrt(2.0)))
    return types.SimpleNamespace(
        vx=zero, vy=zero, vz=zero, nx=zero, ny=zero, nz=np.full(1, -1.0, dtype=np.float32), ndotv=zero,
        joint_start=np.array([0] + [1] * N_JOINTS, dtype=np.int64),
        offsets=np.zeros((N_JOINTS, 3)), frames=np.broadcast_to(np.eye(3), (N_JOINTS, 3, 3)).copy(),
        patch_side=patch_side,
    )


def camera_at_origin(name="cam", yaw=0.0):
    """A pinhole at the world origin looking along +Z (turned by ``yaw`` about Y), principal point (0, 0)."""
    c, s = np.cos(yaw), np.sin(yaw)
    rotation = np.array([[c, 0.0, -s], [0.0, 1.0, 0.0], [s, 0.0, c]])
    K = np.array([[FOCAL, 0.0, 0.0], [0.0, FOCAL, 0.0], [0.0, 0.0, 1.0]])
    return Camera(name, K, np.zeros(5), rotation, np.zeros(3), WIDTH, HEIGHT)


def pose_at_pixel(row: float, col: float) -> np.ndarray:
    """The rest pose with the Root pivot (the vertex) projecting to pixel centre (row, col)."""
    pose = np.zeros(51)
    pose[:3] = [col * DEPTH / FOCAL, row * DEPTH / FOCAL, DEPTH]
    return pose


# -- the simulator subprocess ----------------------------------------------------------------


def run_in_simulator(test_file: str) -> str:
    """Run the ``cuda``-marked cases of ``test_file`` (under ``tests/``) with ``NUMBA_ENABLE_CUDASIM=1``
    in a subprocess; fail with its output unless they pass. Returns pytest's output."""
    env = dict(os.environ, NUMBA_ENABLE_CUDASIM="1")
    env.pop("MMOCAP_REAL_GPU", None)
    command = [sys.executable, "-m", "pytest", "-q", "-x", "-p", "no:cacheprovider", "-m", "cuda", f"tests/{test_file}"]
    result = subprocess.run(command, cwd=ROOT, env=env, capture_output=True, text=True, timeout=900)
    assert result.returncode == 0, result.stdout[-6000:] + result.stderr[-3000:]
    assert " passed" in result.stdout and "failed" not in result.stdout
    return result.stdout
