"""The ``cuda`` and ``multi-cuda`` strategies: what is theirs alone (the contract every strategy
passes, exact counts included, is ``tests/test_kernels_contract.py``).

numba reads ``NUMBA_ENABLE_CUDASIM`` once, when it is first imported, and other test modules import
numba first, so the device cases of this module run in one of two ways:

- normally (no GPU): :func:`test_device_cases_in_the_simulator` runs this very file again in a
  subprocess with ``NUMBA_ENABLE_CUDASIM=1``, where the device cases run on tiny scenes;
- on a GPU machine, ``MMOCAP_REAL_GPU=1 pytest tests/test_kernels_cuda.py`` runs them in-process on
  the real device, plus a full-size scene and the stress test (``scripts/gpu_check.sh`` does this).

The host cases (no-GPU error, chunking, kernel constants and variants, error messages, PTX without
fused multiply-adds) run in the ordinary process. Failures of the device or toolkit are injected
by making the launch raise numba's own CUDA error types: that tests our handling of them, not the
device.
"""

from __future__ import annotations

import ast
import os
import types
from pathlib import Path

import numpy as np
import pytest
from helpers.kernels import ON_DEVICE, REAL_GPU, SIMULATED, assert_counts_equal_reference, clipping_scene, run_in_simulator
from numba import cuda
from scenes import population, tiny_scene

from mmocap import skeleton
from mmocap.errors import MmocapError
from mmocap.kernels import base, cuda_kernels, make_evaluator
from mmocap.kernels import cuda as cuda_module
from mmocap.kernels.cuda import (
    CudaEvaluator,
    MultiCudaEvaluator,
    cuda_available,
    device_error_message,
    device_names,
    scratch_problems,
    split_population,
)
from mmocap.kernels.cuda_kernels import KernelVariant

# Small blocks for the tiny scenes, so that a (pose, camera) has several and the last-block ticket
# is exercised (the defaults would give one block); the full-size case uses the defaults.
OPTIONS = {"threads_per_block": 64, "vertices_per_thread": 2}


pytestmark = pytest.mark.cuda
device = pytest.mark.skipif(not ON_DEVICE, reason="device case: runs in the simulator subprocess or with MMOCAP_REAL_GPU=1")


def _assert_matches_reference(evaluator, body, cameras, masks, poses):
    """The evaluator's counts equal the reference's; returns them, ``(P, C) int64`` each."""
    return assert_counts_equal_reference(evaluator.name, body, cameras, masks, poses, evaluator=evaluator)


# --------------------------------------------------------------------------------------------
# Host cases (the simulator subprocess repeats the two pure ones; they are cheap).


@pytest.mark.slow
@pytest.mark.skipif(ON_DEVICE, reason="this is the run the subprocess makes, or a real GPU runs the cases in-process")
def test_device_cases_in_the_simulator():
    run_in_simulator(Path(__file__).name)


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
@pytest.mark.parametrize("variant", ["baseline", "int32-index,one-fence,shared-tile"])
def test_kernel_compiles_to_ptx_without_fused_multiply_adds(monkeypatch, variant):
    """The exactness argument of cuda_kernels, checked on the code NVVM emits for an H100."""
    from numba import typeof
    from numba import types as nb_types
    from numba.cuda import dispatcher
    from numba.cuda.cudadrv import nvvm

    if not nvvm.is_available():
        pytest.skip("no CUDA toolkit NVVM to compile with")
    # Device functions ask the current device for its compute capability; there is none here.
    monkeypatch.setattr(dispatcher, "get_current_device", lambda: types.SimpleNamespace(compute_capability=(9, 0)))
    f32, i32, u32 = np.float32, np.int32, np.uint32
    params = cuda_kernels.Parameters(np.zeros((2, 2, 16, 12), f32), np.zeros((2, 2, 16, 3), f32), np.zeros((2, 2, 16), i32))
    args = (params, np.zeros((8, 10), f32), 40, np.zeros((2, 30, 2), u32), np.zeros((2, 2, 30, 2), u32), np.zeros((2, 2, 8), i32))
    signature = nb_types.void(*[typeof(a) for a in args])
    kernel = cuda_kernels.build_kernel(KernelVariant.parse(variant))
    ptx, _ = cuda.compile_ptx(kernel.py_func, signature, cc=(9, 0))
    instructions = [line.split()[0] for line in ptx.splitlines() if line.startswith("\t") and line.strip()]
    floats = [op for op in instructions if op.endswith((".f32", ".f64"))]
    assert not [op for op in floats if op.startswith(("fma", "mad"))], "a product was fused into an FMA"
    # ptxas may still fuse a plain mul.f32 with the add after it; mul.rn it never fuses.
    assert not [op for op in floats if op.startswith("mul") and ".rn" not in op], "a product without .rn"
    assert "mul.rn.f32" in instructions
    # float32 code stays float32: a promotion would show up as a float32 -> float64 conversion.
    assert not [op for op in instructions if op.startswith("cvt.f64.f32") or op.endswith(".f64")]
    assert "div.rn.f32" in instructions and not [op for op in floats if op.startswith("div") and ".rn" not in op]


def test_kernel_constants_are_the_ones_of_base_and_skeleton():
    """numba's on-disk cache does not see constants imported from other modules: the kernel keeps its own."""
    assert cuda_kernels.MIN_DEPTH == base.MIN_DEPTH and cuda_kernels.MIN_DEPTH.dtype == base.MIN_DEPTH.dtype
    assert cuda_kernels.MARGIN == base.MARGIN and cuda_kernels.MARGIN.dtype == base.MARGIN.dtype
    assert cuda_kernels.N_JOINTS == skeleton.N_JOINTS
    source = ast.parse(Path(cuda_kernels.__file__).read_text())
    imported = {node.module for node in ast.walk(source) if isinstance(node, ast.ImportFrom)}
    assert {name for name in imported if name and name.startswith("mmocap")} == {"mmocap.errors"}


@pytest.mark.skipif(SIMULATED, reason="the simulator caches nothing")
def test_each_cached_variant_has_its_own_cache_key():
    """numba keys the on-disk cache on the kernel's closure: the variants must not load each other."""
    codegen = types.SimpleNamespace(magic_tuple=lambda: ("nvptx64-nvidia-cuda", (9, 0), ""))
    labels = ("baseline", "int32-index", "one-fence", "shared-tile", "int32-index,one-fence,shared-tile")
    keys = {cuda_kernels.build_kernel(KernelVariant.parse(label))._cache._index_key((), codegen) for label in labels}
    assert len(keys) == len(labels)
    # The register cap is a jit option, which the key does not see: that kernel is not cached.
    assert type(cuda_kernels.build_kernel(KernelVariant.parse("registers-64"))._cache).__name__ == "NullCache"


@pytest.mark.skipif(SIMULATED, reason="the simulator does not warn")
def test_small_grids_launch_without_numba_occupancy_warnings():
    """numba warns about grids under 128 blocks; the warm-up and small populations need them."""
    from numba.core.errors import NumbaPerformanceWarning

    kernel = cuda_kernels.build_kernel(KernelVariant())
    with pytest.warns(NumbaPerformanceWarning, match="Grid size 1 will likely result in GPU under-utilization"):
        kernel[(1, 1, 1), 64, 0, 0]
    assert cuda_module._configured(kernel, ((1, 1, 1), 64, 0, 0)).griddim == (1, 1, 1)  # warnings are errors here


def test_variants_parse_and_name_themselves():
    variant = KernelVariant.parse("one-fence, int32-index,registers-64")
    assert variant == KernelVariant(int32_index=True, one_fence=True, max_registers=64)
    assert KernelVariant.parse(variant.label) == variant
    assert KernelVariant.parse("") == KernelVariant.parse("baseline") == KernelVariant()
    for bad in ("fast", "registers-8", "registers-x"):
        with pytest.raises(MmocapError, match="variant: unknown kernel variant"):
            KernelVariant.parse(bad)
    with pytest.raises(MmocapError, match="shared-tile needs 81920 bytes"):
        cuda_kernels.tile_bytes(KernelVariant(shared_tile=True), 1024, 20)


@pytest.mark.skipif(SIMULATED, reason="needs numba's real CUDA error types")
def test_toolkit_and_driver_errors_read_as_one_line():
    from numba.cuda.cudadrv.driver import CudaAPIError
    from numba.cuda.cudadrv.error import NvvmSupportError

    old_gpu = NvvmSupportError("GPU compute capability 3.5 is not supported(requires >=5.0)")
    assert device_error_message(old_gpu) == (
        "GPU compute capability 3.5 is not supported(requires >=5.0): this CUDA toolkit cannot build code for this GPU "
        "(install one that supports it)"
    )
    new_ptx = CudaAPIError(222, "Call to cuModuleLoadDataEx results in CUDA_ERROR_UNSUPPORTED_PTX_VERSION")
    assert "newer than the NVIDIA driver" in device_error_message(new_ptx)
    assert "newer than the NVIDIA driver" in device_error_message(RuntimeError("ptxas fatal: Unsupported .version 8.8"))
    assert "out of device memory" in device_error_message(CudaAPIError(2, "CUDA_ERROR_OUT_OF_MEMORY"))
    assert device_error_message(CudaAPIError(999, "first line\nsecond line")) == "[999] first line"


def test_split_population_gives_contiguous_balanced_chunks():
    assert split_population(10, 3) == [(0, 4), (4, 7), (7, 10)]
    assert split_population(2, 3) == [(0, 1), (1, 2), (2, 2)]
    assert split_population(0, 2) == [(0, 0), (0, 0)]
    assert split_population(15, 1) == [(0, 15)]


# --------------------------------------------------------------------------------------------
# Device cases (simulator subprocess, or a real GPU).


@device
@pytest.mark.parametrize(
    "make_scene, vertices_per_thread",
    [
        (lambda: tiny_scene(500, 40, 30, n_cameras=2, n_poses=3, seed=0), None),
        (lambda: tiny_scene(500, 80, 60, n_cameras=1, n_poses=2, seed=1), 3),  # uneven spans
        (clipping_scene, None),
    ],
    ids=["two-cameras", "wide-image", "big-patches-camera-inside"],
)
def test_counts_equal_the_reference_for_several_blocks_a_view_and_uneven_spans(make_scene, vertices_per_thread):
    body, cameras, masks, poses = make_scene()
    options = dict(OPTIONS) if vertices_per_thread is None else dict(OPTIONS, vertices_per_thread=vertices_per_thread)
    evaluator = make_evaluator("cuda", body, cameras, **options)
    evaluator.set_masks(masks)
    _assert_matches_reference(evaluator, body, cameras, masks, poses)


def _assert_scratch_clean(evaluator):
    for worker in evaluator._workers:
        assert scratch_problems(*worker.scratch()) == [], worker.name


@device
def test_population_can_grow_and_shrink_and_scratch_is_left_clean():
    body, cameras, masks, poses = tiny_scene(500, 40, 30, n_cameras=1, n_poses=3, seed=5)
    evaluator = make_evaluator("cuda", body, cameras, **OPTIONS)
    evaluator.set_masks(masks)
    for n in (1, 3, 2):
        _assert_matches_reference(evaluator, body, cameras, masks, poses[:n])
    _assert_scratch_clean(evaluator)
    # Each population size keeps its slices and launch configuration once built.
    plans = dict(evaluator._workers[0]._plans)
    evaluator.counts(poses[:2])
    assert evaluator._workers[0]._plans[2] is plans[2] and sorted(plans) == [2, 3]


@device
@pytest.mark.parametrize("variant", ["int32-index,one-fence", "shared-tile,registers-64"])
def test_kernel_variants_give_the_reference_counts(variant):
    body, cameras, masks, poses = clipping_scene()
    cameras, masks = cameras[:1], masks[:1]  # the camera that clips and sits inside the body
    evaluator = make_evaluator("cuda", body, cameras, **OPTIONS, variant=variant)
    evaluator.set_masks(masks)
    _assert_matches_reference(evaluator, body, cameras, masks, poses)
    _assert_scratch_clean(evaluator)


class _FailingKernel:
    """Stands in for the compiled kernel: every launch raises ``error`` (a numba CUDA error)."""

    def __init__(self, error):
        self.error = error

    def __getitem__(self, launch_configuration):
        def launch(*args):
            raise self.error

        return launch


def _cuda_api_error(code, name):
    from numba.cuda.cudadrv.driver import CudaAPIError

    return CudaAPIError(code, f"Call to cuLaunchKernel results in {name}")


@device
def test_a_gpu_that_cannot_run_the_kernel_fails_when_the_evaluator_is_built(monkeypatch):
    body, cameras, _, _ = tiny_scene(500, 40, 30, n_cameras=1, n_poses=1)
    monkeypatch.setattr(cuda_module, "_launch_limits", lambda kernel, args: (1024, None))
    error = _cuda_api_error(222, "CUDA_ERROR_UNSUPPORTED_PTX_VERSION")
    monkeypatch.setattr(cuda_module, "build_kernel", lambda variant: _FailingKernel(error))
    with pytest.raises(MmocapError) as caught:
        CudaEvaluator(body, cameras, **OPTIONS)
    message = str(caught.value)
    assert message.startswith("cuda: GPU 0 (") and "\n" not in message
    assert message.endswith("cannot run the kernel: the CUDA toolkit is newer than the NVIDIA driver "
                            "(update the driver, or install an older toolkit)")


@device
def test_block_size_is_capped_by_what_the_compiled_kernel_can_launch(monkeypatch):
    body, cameras, masks, poses = tiny_scene(500, 40, 30, n_cameras=1, n_poses=1)
    # What the driver reports for the baseline's 80 registers a thread: 25 warps of 2,560 registers.
    monkeypatch.setattr(cuda_module, "_launch_limits", lambda kernel, args: (800, 80))
    with pytest.raises(MmocapError) as caught:
        CudaEvaluator(body, cameras, threads_per_block=832)
    assert str(caught.value).startswith("threads_per_block: must be at most 800 on GPU 0 (")
    assert str(caught.value).endswith("where the kernel uses 80 registers a thread and a block has 65,536; got 832")
    CudaEvaluator(body, cameras, threads_per_block=64)


@device
def test_out_of_device_memory_is_one_line(monkeypatch):
    body, cameras, masks, poses = tiny_scene(500, 40, 30, n_cameras=1, n_poses=3)
    evaluator = make_evaluator("cuda", body, cameras, **OPTIONS)
    evaluator.set_masks(masks)
    evaluator.counts(poses[:1])
    # Checked before growing: 3 poses of one 40x30 view need 3 * (30 * 2 * 4 + 32 + 1024) bytes.
    memory = types.SimpleNamespace(get_memory_info=lambda: (1000, 8 * 2**30))
    with monkeypatch.context() as patch:
        patch.setattr(cuda_module.cuda, "current_context", lambda: memory)
        message = r"^poses: 3 poses need 0 MiB of device memory on GPU 0 \(.*\), which has 0 MiB free$"
        with pytest.raises(MmocapError, match=message):
            evaluator.counts(poses)
    # Or the allocation itself fails.
    with monkeypatch.context() as patch:
        def device_array(*args, **kwargs):
            raise _cuda_api_error(2, "CUDA_ERROR_OUT_OF_MEMORY")

        patch.setattr(cuda_module.cuda, "device_array", device_array)
        with pytest.raises(MmocapError, match=r"^cuda: GPU 0 \(.*\) cannot run the kernel: out of device memory"):
            evaluator.counts(poses)
    # Afterwards the evaluator still works.
    _assert_matches_reference(evaluator, body, cameras, masks, poses)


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
    multi = make_evaluator("multi-cuda", body, cameras, **OPTIONS)
    assert multi.devices == tuple(range(len(cuda.gpus))) and isinstance(multi, MultiCudaEvaluator)
    with pytest.raises(MmocapError, match="threads_per_block"):
        CudaEvaluator(body, cameras, threads_per_block=48)
    with pytest.raises(MmocapError, match="vertices_per_thread"):
        CudaEvaluator(body, cameras, vertices_per_thread=0)
    with pytest.raises(MmocapError, match="devices"):
        CudaEvaluator(body, cameras, devices=[len(cuda.gpus)])
    with pytest.raises(MmocapError, match="variant"):
        CudaEvaluator(body, cameras, variant="fastest")
    with pytest.raises(MmocapError, match="set_masks"):
        CudaEvaluator(body, cameras, **OPTIONS).counts(poses)
    assert len(device_names()) == len(cuda.gpus)


@pytest.mark.skipif(not REAL_GPU, reason="full size is too slow for the simulator")
def test_full_size_counts_equal_the_reference():
    body, cameras, masks, poses = tiny_scene(27393, 640, 480, n_cameras=7, n_poses=12, seed=7)
    for name in ("cuda", "multi-cuda"):
        evaluator = make_evaluator(name, body, cameras)
        evaluator.set_masks(masks)
        _assert_matches_reference(evaluator, body, cameras, masks, poses)


@pytest.mark.skipif(not REAL_GPU, reason="a stress test of the device's concurrency (the simulator runs one block at a time)")
def test_stress_generations_with_varying_populations_match_the_reference():
    """Hundreds of full-size generations, exact every time, and the scratch clean afterwards.

    ``threads-simd`` checks every generation (it is exact against the reference, see
    tests/test_kernels_contract.py) and the ``numpy`` reference itself every 25th; the masks change every
    25 generations, as frames do. The variant with one fence and the shared tile runs alongside.
    ``MMOCAP_STRESS_GENERATIONS`` (300) and ``MMOCAP_STRESS_SIZES``
    (comma-separated populations, drawn at random) tune it.
    """
    generations = int(os.environ.get("MMOCAP_STRESS_GENERATIONS", "300"))
    body, cameras, masks, _ = tiny_scene(27393, 640, 480, n_cameras=7, n_poses=1, seed=8)
    rng = np.random.default_rng(9)
    evaluators = {"cuda": make_evaluator("cuda", body, cameras)}
    # The variants that change the hand-over between blocks, which only a real GPU runs concurrently.
    variant = "int32-index,one-fence,shared-tile"
    evaluators[f"cuda {variant}"] = make_evaluator("cuda", body, cameras, variant=variant)
    if len(cuda.gpus) > 1:
        evaluators["multi-cuda"] = make_evaluator("multi-cuda", body, cameras)
    checker, reference = make_evaluator("threads-simd", body, cameras), make_evaluator("numpy", body, cameras)
    sizes = [int(s) for s in os.environ.get("MMOCAP_STRESS_SIZES", "1,2,7,15,20,33,64,100,500").split(",")]
    for generation in range(generations):
        if generation % 25 == 0:
            shifted = np.roll(masks, int(rng.integers(-20, 20)), axis=2) ^ (rng.random(masks.shape) < 0.01)
            frame = masks if generation == 0 else shifted
            for evaluator in (*evaluators.values(), checker, reference):
                evaluator.set_masks(frame)
        n = int(rng.choice(sizes))
        # Mostly near the body, sometimes far off (clipped or outside the image).
        poses = population(body, n, seed=int(rng.integers(2**31)), spread=float(rng.choice([0.05, 0.15, 0.4])))
        poses[:, :3] += rng.normal(scale=float(rng.choice([0.02, 0.5, 2.0])), size=(n, 3))
        expected = reference.counts(poses[:20]) if generation % 25 == 0 else None
        checked = checker.counts(poses)
        if expected is not None:
            np.testing.assert_array_equal(checked[0][:20], expected[0], err_msg=f"threads-simd, generation {generation}")
            np.testing.assert_array_equal(checked[1][:20], expected[1], err_msg=f"threads-simd, generation {generation}")
        for name, evaluator in evaluators.items():
            model, overlap = evaluator.counts(poses)
            np.testing.assert_array_equal(model, checked[0], err_msg=f"{name}, generation {generation}, {n} poses")
            np.testing.assert_array_equal(overlap, checked[1], err_msg=f"{name}, generation {generation}, {n} poses")
    for evaluator in evaluators.values():
        _assert_scratch_clean(evaluator)
