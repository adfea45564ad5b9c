"""The GPU strategies ``cuda`` and ``multi-cuda`` (paper section 5, Code 4), with numba.cuda.

Data movement
-------------
- ``__init__``: per device, the body as structure-of-arrays float32 rows (``vx, vy, vz, nx, ny,
  nz, ndotv`` and each vertex's joint) and the constants (per camera ``K [R|t]``, centre, focal
  length; Eq. 4's patch sides) go to the device once.
- :meth:`~mmocap.kernels.base.FitnessEvaluator.set_masks`: the frame's masks, bit-packed into
  ``(C, H, ceil(W / 32)) uint32`` (32x less to read than bytes when counting, and the same layout
  as the silhouettes, so that ``popc(m & f)`` counts 32 pixels at once), once per frame.
- per generation: the population's joint transforms go in (``P x 16 x 4 x 4`` float64, 2 KiB a
  pose, from page-locked memory on the evaluator's stream), one kernel launch, and one
  ``P x C x 8`` int32 record per (pose, camera) comes back with ``|M|`` and ``|M ∩ F|``. Scratch
  (bit-packed silhouettes, the records with their bounding boxes and tickets, the transforms) is
  allocated when the population first reaches a size and reused after; the kernel leaves it
  cleared, so nothing is reset between launches.

The kernel (:mod:`mmocap.kernels.cuda_kernels`) fuses Code 4's chi, projection and fitness stages
into one launch and reproduces the ``numpy`` reference's counts exactly; its docstring says how
(no fused multiply-adds; forward kinematics on the host, the rest of the projection parameters
on the device in the reference's float64 order).

``multi-cuda`` splits the population into contiguous chunks, one per visible GPU (section 5.4).
Each device has its own context, stream and copies of body and masks; chunks are launched on all
devices before any is waited for, and the counts are gathered in population order.

Expected speed (an estimate: no GPU was available when this was written)
------------------------------------------------------------------------
Setting: 27,393 vertices, 640x480, 7 cameras, 2 px patches, population 15 (100 generations make
a 1500-evaluation frame). Per (pose, camera) the kernel issues ~27k vertex iterations of ~90
instructions (~80k warp instructions, ~0.1 µs of an H100's issue rate), ~28k ``red.or`` atomics
(half the vertices face the camera, 2 patch rows each; ~0.2 µs at ~10^11 L2 atomics/s) and
counts ~2k words of the silhouette's bounding box: ~0.3 µs when the GPU is full, so a frame's
10,500 (pose, camera) pairs are ~3 ms of throughput. A generation of 15 poses has only 105 pairs
(2,835 blocks, ~7 waves at 3 resident blocks per SM with the kernel's 80 registers) and is bound by
each block's latencies (prologue, fence, ticket, the last block's count): ~20-30 µs, i.e.
~0.25 µs per (pose, camera), inside the <= 1 µs goal. The host side is the larger cost at this
size: forward kinematics (~2.5 µs a pose here), numba's launch (tens of µs; it grows with the
number of arguments, hence the packed ones), two copies and a synchronisation, the shared
``fitness_from_counts``: ~100-180 µs a generation, 10-18 ms a frame against the 15 ms goal.
``scripts/gpu_check.sh`` measures it; if the launch is the bottleneck, launching with the driver
API and prebuilt arguments or numba-cuda's cheaper launch are the next steps.
"""

from __future__ import annotations

import numpy as np
from numba import config, cuda

from mmocap.errors import MmocapError
from mmocap.kernels.base import FitnessEvaluator, Scene
from mmocap.kernels.cuda_kernels import (
    BODY_ROWS,
    BOX_EMPTY,
    CONSTANT_COLUMNS,
    MODEL,
    OVERLAP,
    ROW_MAX,
    ROW_MIN,
    VIEW_FIELDS,
    WORD_MAX,
    WORD_MIN,
    silhouette_counts,
)
from mmocap.skeleton import N_JOINTS, PARENTS, _forward_kinematics, validate_poses

CPU_STRATEGIES = ("numpy", "naive", "simd", "threads", "threads-simd")
"""What remains without a GPU (named in the error message)."""
MAX_GRID_Z = 65535  # CUDA's limit on gridDim.z, the pose axis of the launch


def cuda_available() -> tuple[bool, str]:
    """Whether the GPU strategies can run here, and why (not).

    Returns
    -------
    available : bool
    reason : str
        One line: the devices found, the simulator, or what is missing.
    """
    if config.ENABLE_CUDASIM:
        return True, "numba's CUDA simulator (NUMBA_ENABLE_CUDASIM=1)"
    try:
        if not cuda.is_available() or len(cuda.gpus) == 0:
            return False, "none was found"
        from numba.cuda.cudadrv import nvvm

        if not nvvm.is_available():
            return False, "a GPU was found but not the CUDA toolkit's NVVM compiler (set CUDA_HOME)"
        return True, f"{len(cuda.gpus)} GPU(s): {', '.join(device_names())}"
    except Exception as error:  # a broken driver raises many kinds; the user needs its first line
        return False, f"none was usable ({str(error).strip().splitlines()[0] if str(error).strip() else type(error).__name__})"


def device_names() -> list[str]:
    """Names of the visible CUDA devices (``["CUDA simulator"]`` under the simulator, ``[]`` without a GPU)."""
    if config.ENABLE_CUDASIM:
        return ["CUDA simulator"]
    try:
        if not cuda.is_available():
            return []
        names = [gpu.name for gpu in cuda.gpus]
    except Exception:  # same as cuda_available: no usable driver means no devices
        return []
    return [name.decode() if isinstance(name, bytes) else str(name) for name in names]


def split_population(n_poses: int, n_devices: int) -> list[tuple[int, int]]:
    """Contiguous ``(start, stop)`` chunks of a population, one per device, sizes differing by <= 1."""
    base, extra = divmod(n_poses, n_devices)
    chunks, start = [], 0
    for k in range(n_devices):  # plain Python: this runs every generation, NumPy would cost more
        stop = start + base + (k < extra)
        chunks.append((start, stop))
        start = stop
    return chunks


def pack_mask_bits(masks: np.ndarray) -> np.ndarray:
    """``(C, H, W) uint8`` 0/1 masks as ``(C, H, ceil(W / 32)) uint32``: column ``32 w + b`` is bit b of word w."""
    n_cameras, height, width = masks.shape
    words = -(-width // 32)
    padded = np.zeros((n_cameras, height, 32 * words), dtype=np.uint8)
    padded[:, :, :width] = masks
    packed = np.packbits(padded, axis=2, bitorder="little")
    return np.ascontiguousarray(packed.view("<u4"), dtype=np.uint32)


def scene_constants(scene: Scene) -> np.ndarray:
    """``(C + 1, 16) float64``: per camera ``K [R|t]`` row-major, centre, ``(fx + fy) / 2``; then the patch sides."""
    cameras = np.hstack([scene.projection.reshape(-1, 12), scene.centers, scene.focal[:, None]])
    constants = np.vstack([cameras, scene.patch_side[None, :]])
    assert constants.shape[1] == CONSTANT_COLUMNS == N_JOINTS
    return np.ascontiguousarray(constants)


def scene_body(scene: Scene) -> np.ndarray:
    """``(8, N) float32`` rows ``vx, vy, vz, nx, ny, nz, ndotv`` and the joint of each vertex."""
    joint = np.repeat(np.arange(N_JOINTS, dtype=np.float32), np.diff(scene.joint_start))
    body = np.stack([scene.vx, scene.vy, scene.vz, scene.nx, scene.ny, scene.nz, scene.ndotv, joint])
    assert body.shape[0] == BODY_ROWS
    return body


class _DeviceWorker:
    """One GPU's copy of the scene and its scratch buffers; evaluates chunks of a population.

    Parameters
    ----------
    device_id : int
        Index into ``numba.cuda.gpus``.
    scene : Scene
    threads_per_block, vertices_per_thread : int
    """

    def __init__(self, device_id: int, scene: Scene, threads_per_block: int, vertices_per_thread: int):
        self._gpu = cuda.gpus[device_id]
        self._scene = scene
        self._threads = threads_per_block
        self._blocks_per_view = -(-scene.n_vertices // (threads_per_block * vertices_per_thread))
        self._words = -(-scene.width // 32)
        self._capacity = 0
        with self._gpu:
            self._stream = cuda.stream()
            self._body = cuda.to_device(scene_body(scene), stream=self._stream)
            self._constants = cuda.to_device(scene_constants(scene), stream=self._stream)
            self._masks = cuda.device_array((scene.n_cameras, scene.height, self._words), dtype=np.uint32, stream=self._stream)
            self._stream.synchronize()

    def load_masks(self, bits: np.ndarray) -> None:
        """Copy ``(C, H, ceil(W / 32)) uint32`` foreground bits to the device."""
        with self._gpu:
            self._masks.copy_to_device(bits, stream=self._stream)
            self._stream.synchronize()

    def _reserve(self, n_poses: int) -> None:
        """Grow the per-pose buffers to ``n_poses`` (scratch starts cleared; the kernel keeps it so)."""
        if n_poses <= self._capacity:
            return
        if n_poses > MAX_GRID_Z:
            raise MmocapError(f"at most {MAX_GRID_Z} poses per device and call, got {n_poses}", source="poses")
        n_cameras, height = self._scene.n_cameras, self._scene.height
        silhouettes = np.zeros((n_poses, n_cameras, height, self._words), dtype=np.uint32)
        views = np.zeros((n_poses, n_cameras, VIEW_FIELDS), dtype=np.int32)
        views[..., [ROW_MIN, WORD_MIN]], views[..., [ROW_MAX, WORD_MAX]] = BOX_EMPTY
        with self._gpu:
            self._host_transforms = cuda.pinned_array((n_poses, N_JOINTS, 4, 4), dtype=np.float64)
            self._host_views = cuda.pinned_array(views.shape, dtype=np.int32)
            self._transforms = cuda.device_array(self._host_transforms.shape, dtype=np.float64, stream=self._stream)
            self._silhouettes = cuda.to_device(silhouettes, stream=self._stream)
            self._views = cuda.to_device(views, stream=self._stream)
            self._stream.synchronize()
        self._capacity = n_poses

    def submit(self, poses: np.ndarray) -> None:
        """Start evaluating ``poses (n, 51) float64`` (n >= 1) without waiting for the result."""
        n = poses.shape[0]
        self._reserve(n)
        scene = self._scene
        transforms = self._host_transforms[:n]
        _forward_kinematics(poses, scene.offsets, scene.frames, PARENTS, transforms)
        with self._gpu:
            self._transforms[:n].copy_to_device(transforms, stream=self._stream)
            grid = (self._blocks_per_view, scene.n_cameras, n)
            silhouette_counts[grid, self._threads, self._stream](
                self._transforms, self._constants, self._body, scene.width, self._masks, self._silhouettes, self._views
            )
            self._views[:n].copy_to_host(self._host_views[:n], stream=self._stream)

    def collect(self, n: int) -> tuple[np.ndarray, np.ndarray]:
        """Wait for the chunk submitted last; its ``|M|`` and ``|M ∩ F|``, ``(n, C) int32`` views valid until the next submit."""
        with self._gpu:
            self._stream.synchronize()
        return self._host_views[:n, :, MODEL], self._host_views[:n, :, OVERLAP]


class CudaEvaluator(FitnessEvaluator):
    """Fitness on one GPU: a fused numba.cuda kernel per generation.

    Parameters
    ----------
    body : BodyModel
    cameras : list of Camera
    threads_per_block : int, optional
        A multiple of 32, at most 1024 (256 as in the paper; small ones suit the simulator).
    vertices_per_thread : int, optional
        Vertices each thread projects (at most; the last block of a view may have fewer). More
        amortise each block's prologue, fence and ticket; fewer give more blocks to fill the GPU
        with. 4 gives 27 blocks per (pose, camera) at 27,393 vertices, ~2,800 blocks (~7 waves on
        an H100) at population 15.
    devices : sequence of int, optional
        Indices into ``numba.cuda.gpus``; the population is split across them in this order.
        The default is device 0 for ``cuda`` and every visible device for ``multi-cuda``. A device
        may be named twice (used by the tests to exercise the split on one GPU).

    Raises
    ------
    MmocapError
        When no usable GPU (or the simulator) is present, with one line saying so.
    """

    name = "cuda"

    def __init__(self, body, cameras, threads_per_block: int = 256, vertices_per_thread: int = 4, devices=None):
        available, reason = cuda_available()
        if not available:
            raise MmocapError(
                f"strategy {self.name!r} needs an NVIDIA GPU with a working CUDA driver; {reason} "
                f"(available: {', '.join(CPU_STRATEGIES)})"
            )
        if threads_per_block % 32 or not 32 <= threads_per_block <= 1024:
            raise MmocapError(f"must be a multiple of 32 within 32..1024, got {threads_per_block}", source="threads_per_block")
        if vertices_per_thread < 1:
            raise MmocapError(f"must be at least 1, got {vertices_per_thread}", source="vertices_per_thread")
        super().__init__(body, cameras)
        devices = self._default_devices() if devices is None else [int(d) for d in devices]
        if not devices or any(not 0 <= d < len(cuda.gpus) for d in devices):
            raise MmocapError(f"must be a non-empty list of indices below {len(cuda.gpus)}, got {devices}", source="devices")
        self.devices = tuple(devices)
        self._workers = [_DeviceWorker(d, self.scene, threads_per_block, vertices_per_thread) for d in devices]

    def _default_devices(self) -> list[int]:
        return [0]

    def _load_masks(self, masks: np.ndarray) -> None:
        bits = pack_mask_bits(masks)
        for worker in self._workers:
            worker.load_masks(bits)

    def counts(self, poses) -> tuple[np.ndarray, np.ndarray]:
        """``|M|`` and ``|M ∩ F|`` per (pose, camera), both ``(P, C) int64``."""
        if self.foreground is None:
            raise MmocapError("set_masks() must be called before evaluating poses", source=self.name)
        poses = validate_poses(poses)
        chunks = [(w, lo, hi) for w, (lo, hi) in zip(self._workers, split_population(len(poses), len(self._workers))) if hi > lo]
        # Launch every chunk before waiting for any, so that the devices run concurrently.
        for worker, lo, hi in chunks:
            worker.submit(poses[lo:hi])
        model = np.empty((len(poses), self.scene.n_cameras), dtype=np.int64)
        overlap = np.empty_like(model)
        for worker, lo, hi in chunks:
            model[lo:hi], overlap[lo:hi] = worker.collect(hi - lo)
        return model, overlap


class MultiCudaEvaluator(CudaEvaluator):
    """``cuda`` with the population split across all visible GPUs (paper section 5.4)."""

    name = "multi-cuda"

    def _default_devices(self) -> list[int]:
        return list(range(len(cuda.gpus)))
