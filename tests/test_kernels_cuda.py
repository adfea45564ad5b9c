"""The ``cuda`` and ``multi-cuda`` strategies against the NumPy reference.

numba reads ``NUMBA_ENABLE_CUDASIM`` once, when it is first imported, and other test modules import
numba first, so the device cases of this module run in one of two ways:

- normally (no GPU): :func:`test_device_cases_in_the_simulator` runs this very file again in a
  subprocess with ``NUMBA_ENABLE_CUDASIM=1``, where the device cases run on tiny scenes;
- on a GPU machine, ``MMOCAP_REAL_GPU=1 pytest tests/test_kernels_cuda.py`` runs them in-process on
  the real device, plus a full-size scene (``scripts/gpu_check.sh`` does this).

The host cases (no-GPU error, chunking, mask packing, PTX without fused multiply-adds) run in the
ordinary process.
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
from numba import cuda, float32, int32
from scenes import tiny_scene

from mmocap.errors import MmocapError
from mmocap.kernels import cuda_kernels, make_evaluator
from mmocap.kernels.base import MAX_PATCH, Scene, projection_parameters
from mmocap.kernels.cuda import (
    CudaEvaluator,
    MultiCudaEvaluator,
    cuda_available,
    device_names,
    pack_mask_bits,
    scene_constants,
    split_population,
)
from mmocap.skeleton import PARENTS, _forward_kinematics

SIMULATED = os.environ.get("NUMBA_ENABLE_CUDASIM") == "1"
REAL_GPU = os.environ.get("MMOCAP_REAL_GPU") == "1"
ON_DEVICE = SIMULATED or REAL_GPU
# Small blocks for the tiny scenes, so that a (pose, camera) has several and the last-block ticket
# is exercised (the defaults would give one block); the full-size case uses the defaults.
OPTIONS = {"threads_per_block": 64, "vertices_per_thread": 2}
THREADS = OPTIONS["threads_per_block"]

if SIMULATED:
    # The simulator's block manager busy-polls its threads; a shorter GIL switch interval than
    # the default 5 ms lets the simulated threads run about 1.5x faster.
    sys.setswitchinterval(0.001)

pytestmark = pytest.mark.cuda
device = pytest.mark.skipif(not ON_DEVICE, reason="device case: runs in the simulator subprocess or with MMOCAP_REAL_GPU=1")


def _reference_counts(body, cameras, masks, poses):
    evaluator = make_evaluator("numpy", body, cameras)
    evaluator.set_masks(masks)
    return evaluator.counts(poses)


def _assert_matches_reference(evaluator, body, cameras, masks, poses):
    model, overlap = evaluator.counts(poses)
    ref_model, ref_overlap = _reference_counts(body, cameras, masks, poses)
    assert model.dtype == np.int64 and overlap.dtype == np.int64
    np.testing.assert_array_equal(model, ref_model)
    np.testing.assert_array_equal(overlap, ref_overlap)
    return model, overlap


# --------------------------------------------------------------------------------------------
# Host cases (the simulator subprocess repeats the two pure ones; they are cheap).


@pytest.mark.slow
@pytest.mark.skipif(ON_DEVICE, reason="this is the run the subprocess makes, or a real GPU runs the cases in-process")
def test_device_cases_in_the_simulator():
    env = dict(os.environ, NUMBA_ENABLE_CUDASIM="1")
    env.pop("MMOCAP_REAL_GPU", None)
    command = [sys.executable, "-m", "pytest", "-q", "-x", "-p", "no:cacheprovider", str(Path(__file__))]
    result = subprocess.run(command, cwd=Path(__file__).parent.parent, env=env, capture_output=True, text=True, timeout=900)
    assert result.returncode == 0, result.stdout[-6000:] + result.stderr[-3000:]
    assert " passed" in result.stdout and "failed" not in result.stdout


@pytest.mark.skipif(SIMULATED, reason="the simulator stands in for a GPU")
def test_without_a_gpu_the_strategies_fail_with_one_line():
    available, _ = cuda_available()
    if available:
        pytest.skip("a usable GPU is present")
    assert device_names() == []
    body, cameras, _, _ = tiny_scene(500, 40, 30, n_cameras=1, n_poses=1)
    for name in ("cuda", "multi-cuda"):
        with pytest.raises(MmocapError) as caught:
            make_evaluator(name, body, cameras)
        assert str(caught.value) == (
            f"strategy '{name}' needs an NVIDIA GPU with a working CUDA driver; none was found "
            "(available: numpy, naive, simd, threads, threads-simd)"
        )
        assert caught.value.__cause__ is None and caught.value.__context__ is None


@pytest.mark.skipif(SIMULATED, reason="the simulator compiles nothing")
def test_kernel_compiles_to_ptx_without_fused_multiply_adds(monkeypatch):
    """The exactness argument of cuda_kernels, checked on the code NVVM emits for an H100."""
    from numba import cuda, typeof
    from numba import types as nb_types
    from numba.cuda import dispatcher
    from numba.cuda.cudadrv import nvvm

    from mmocap.kernels import cuda_kernels

    if not nvvm.is_available():
        pytest.skip("no CUDA toolkit NVVM to compile with")
    # Device functions ask the current device for its compute capability; there is none here.
    monkeypatch.setattr(dispatcher, "get_current_device", lambda: types.SimpleNamespace(compute_capability=(9, 0)))
    f64, f32, i32, u32 = np.float64, np.float32, np.int32, np.uint32
    args = (
        np.zeros((2, 16, 4, 4), f64), np.zeros((3, 16), f64), np.zeros((8, 10), f32), 40,
        np.zeros((2, 30, 2), u32), np.zeros((2, 2, 30, 2), u32), np.zeros((2, 2, 8), i32),
    )  # fmt: skip
    signature = nb_types.void(*[typeof(a) for a in args])
    ptx, _ = cuda.compile_ptx(cuda_kernels.silhouette_counts.py_func, signature, cc=(9, 0))
    instructions = [line.split()[0] for line in ptx.splitlines() if line.startswith("\t") and line.strip()]
    assert not [op for op in instructions if op.startswith("fma")], "a product was fused into an FMA"
    assert "mul.rn.f32" in instructions and "mul.rn.f64" in instructions
    # float32 code stays float32: a promotion would show up as a float32 -> float64 conversion.
    assert "cvt.f64.f32" not in instructions
    assert "div.rn.f32" in instructions and "sqrt.rn.f64" in instructions


def test_split_population_gives_contiguous_balanced_chunks():
    assert split_population(10, 3) == [(0, 4), (4, 7), (7, 10)]
    assert split_population(2, 3) == [(0, 1), (1, 2), (2, 2)]
    assert split_population(0, 2) == [(0, 0), (0, 0)]
    assert split_population(15, 1) == [(0, 15)]


def test_mask_bits_pack_columns_into_little_endian_words():
    rng = np.random.default_rng(0)
    masks = (rng.random((2, 5, 70)) < 0.4).astype(np.uint8)
    bits = pack_mask_bits(masks)
    assert bits.shape == (2, 5, 3) and bits.dtype == np.uint32
    columns = np.arange(96)
    unpacked = (bits[:, :, columns // 32] >> (columns % 32).astype(np.uint32)) & 1
    np.testing.assert_array_equal(unpacked[:, :, :70], masks)
    assert not unpacked[:, :, 70:].any()


# --------------------------------------------------------------------------------------------
# Device cases (simulator subprocess, or a real GPU).


# At module level: the simulator swaps in its fake ``cuda`` module through kernels' globals.
@cuda.jit
def _prologue_kernel(transforms, constants, chi_out, patch_out):
    """Grid (C, P): the fused kernel's chi/cam_local/patch prologue, written out."""
    c, p = cuda.blockIdx.x, cuda.blockIdx.y
    chi = cuda.shared.array((16, 16), float32)
    patch = cuda.shared.array(16, int32)
    for item in range(cuda.threadIdx.x, 256, cuda.blockDim.x):
        cuda_kernels._joint_item(transforms, constants, p, c, item // 16, item % 16, chi, patch)
    cuda.syncthreads()
    for item in range(cuda.threadIdx.x, 256, cuda.blockDim.x):
        chi_out[p, c, item // 16, item % 16] = chi[item // 16, item % 16]
    if cuda.threadIdx.x < 16:
        patch_out[p, c, cuda.threadIdx.x] = patch[cuda.threadIdx.x]


def _clipping_scene():
    """Big patches spanning several words, a pose half out of the image, camera 0 inside the body.

    With the camera at the Root pivot, vertices lie behind it, at its centre and just in front
    (projecting far outside the margin, or with the largest patch side).
    """
    body, cameras, masks, poses = tiny_scene(500, 40, 30, n_cameras=2, n_poses=3, seed=2)
    body = dataclasses.replace(body, patch_side=body.patch_side * 12)
    cam = cameras[0]
    poses[1, 0] += 1.2  # sideways: the body straddles the image border of camera 0
    poses[2, :3] = cam.center
    return body, cameras, masks, poses


@device
def test_prologue_reproduces_projection_parameters_bit_for_bit():
    """The kernel's chi/cam_local/patch prologue against base.projection_parameters."""
    body, cameras, _, poses = _clipping_scene()
    scene = Scene.from_body(body, cameras)
    transforms = np.empty((len(poses), 16, 4, 4))
    _forward_kinematics(poses, scene.offsets, scene.frames, PARENTS, transforms)
    chi = cuda.device_array((len(poses), len(cameras), 16, 16), dtype=np.float32)
    patch = cuda.device_array((len(poses), len(cameras), 16), dtype=np.int32)
    args = [cuda.to_device(a) for a in (transforms, scene_constants(scene))]
    _prologue_kernel[(len(cameras), len(poses)), THREADS](*args, chi, patch)
    expected = projection_parameters(poses, scene)
    chi = chi.copy_to_host()
    np.testing.assert_array_equal(chi[..., :12].view(np.uint32), expected.chi.view(np.uint32))
    np.testing.assert_array_equal(chi[..., 12:15].view(np.uint32), expected.cam_local.view(np.uint32))
    np.testing.assert_array_equal(patch.copy_to_host(), expected.patch)
    assert expected.patch.max() == MAX_PATCH, "the scene should reach the patch side's cap"


@device
@pytest.mark.parametrize(
    "make_scene, vertices_per_thread",
    [
        (lambda: tiny_scene(500, 40, 30, n_cameras=2, n_poses=3, seed=0), None),
        (lambda: tiny_scene(500, 80, 60, n_cameras=1, n_poses=2, seed=1), 3),  # uneven spans
        (_clipping_scene, None),
    ],
    ids=["two-cameras", "wide-image", "big-patches-camera-inside"],
)
def test_counts_equal_the_reference(make_scene, vertices_per_thread):
    body, cameras, masks, poses = make_scene()
    options = dict(OPTIONS) if vertices_per_thread is None else dict(OPTIONS, vertices_per_thread=vertices_per_thread)
    evaluator = make_evaluator("cuda", body, cameras, **options)
    evaluator.set_masks(masks)
    _assert_matches_reference(evaluator, body, cameras, masks, poses)


@device
def test_masks_reload_between_frames_and_buffers_clear_between_generations():
    body, cameras, masks, poses = tiny_scene(500, 40, 30, n_cameras=2, n_poses=2, seed=3)
    evaluator = make_evaluator("cuda", body, cameras, **OPTIONS)
    evaluator.set_masks(masks)
    _assert_matches_reference(evaluator, body, cameras, masks, poses)
    next_frame = np.roll(masks, 3, axis=2) ^ (np.random.default_rng(4).random(masks.shape) < 0.1)
    evaluator.set_masks(next_frame)
    first = _assert_matches_reference(evaluator, body, cameras, next_frame, poses)
    np.testing.assert_array_equal(evaluator.counts(poses), first)
    ref = make_evaluator("numpy", body, cameras)
    ref.set_masks(next_frame)
    np.testing.assert_array_equal(evaluator.evaluate(poses), ref.evaluate(poses))


@device
def test_population_can_grow_and_shrink():
    body, cameras, masks, poses = tiny_scene(500, 40, 30, n_cameras=1, n_poses=4, seed=5)
    evaluator = make_evaluator("cuda", body, cameras, **OPTIONS)
    evaluator.set_masks(masks)
    for n in (1, 4, 2):
        _assert_matches_reference(evaluator, body, cameras, masks, poses[:n])


@device
def test_multi_cuda_splits_the_population_and_equals_cuda():
    body, cameras, masks, poses = tiny_scene(500, 40, 30, n_cameras=1, n_poses=3, seed=6)
    single = make_evaluator("cuda", body, cameras, **OPTIONS)
    single.set_masks(masks)
    expected = _assert_matches_reference(single, body, cameras, masks, poses)
    # One real device named several times exercises the split and the gather order; with three
    # "devices" and two poses one chunk is empty.
    for devices, n in (([0, 0], 3), ([0, 0, 0], 2)):
        multi = make_evaluator("multi-cuda", body, cameras, **OPTIONS, devices=devices)
        multi.set_masks(masks)
        model, overlap = multi.counts(poses[:n])
        np.testing.assert_array_equal(model, expected[0][:n])
        np.testing.assert_array_equal(overlap, expected[1][:n])


@device
def test_options_and_call_order_are_checked():
    from numba import cuda

    body, cameras, _, poses = tiny_scene(500, 40, 30, n_cameras=1, n_poses=1)
    assert make_evaluator("multi-cuda", body, cameras).devices == tuple(range(len(cuda.gpus)))
    assert isinstance(make_evaluator("multi-cuda", body, cameras), MultiCudaEvaluator)
    with pytest.raises(MmocapError, match="threads_per_block"):
        CudaEvaluator(body, cameras, threads_per_block=48)
    with pytest.raises(MmocapError, match="vertices_per_thread"):
        CudaEvaluator(body, cameras, vertices_per_thread=0)
    with pytest.raises(MmocapError, match="devices"):
        CudaEvaluator(body, cameras, devices=[len(cuda.gpus)])
    with pytest.raises(MmocapError, match="set_masks"):
        CudaEvaluator(body, cameras).counts(poses)
    assert len(device_names()) == len(cuda.gpus)


@pytest.mark.skipif(not REAL_GPU, reason="full size is too slow for the simulator")
def test_full_size_counts_equal_the_reference():
    body, cameras, masks, poses = tiny_scene(27393, 640, 480, n_cameras=7, n_poses=12, seed=7)
    for name in ("cuda", "multi-cuda"):
        evaluator = make_evaluator(name, body, cameras)
        evaluator.set_masks(masks)
        _assert_matches_reference(evaluator, body, cameras, masks, poses)
