"""The GPU strategies ``cuda`` and ``multi-cuda`` (paper section 5, Code 4), with numba.cuda.

Both implement the private part of :class:`~mmocap.kernels.base.FitnessEvaluator` only
(``_load_masks``, ``_load_packed`` and ``_counts``), so the base class's guards, pose validation, shared
projection parameters and sub-tree fallback (full renders after ``set_static``) serve them as
they serve the CPU strategies.

Data movement
-------------
- ``__init__``: per device, the body as structure-of-arrays float32 rows (``vx, vy, vz, nx, ny,
  nz, ndotv`` and each vertex's joint) goes to the device once; the kernel is compiled (or loaded
  from numba's cache) and launched once on a pose that draws nothing, so that an unusable GPU or
  toolkit fails here, with one line, instead of in the first generation.
- :meth:`~mmocap.kernels.base.FitnessEvaluator.set_masks`: the frame's masks, bit-packed into
  ``(C, H, ceil(W / 32)) uint32`` (32x less to read than bytes when counting, and the same layout
  as the silhouettes, so that ``popc(m & f)`` counts 32 pixels at once), once per frame;
  :meth:`~mmocap.kernels.base.FitnessEvaluator.set_packed_masks` uploads the mask cache's rows,
  which hold those very words, without repacking them.
- per generation: the base class's projection parameters go in as they are (chi, camera-local
  centres and patch sides: 7 KiB a pose at 7 cameras, on the evaluator's stream), one kernel
  launch, and one ``P x C x 8`` int32 record per (pose, camera) comes back with ``|M|`` and
  ``|M ∩ F|``. Scratch (bit-packed silhouettes, the records with their bounding boxes and
  tickets) is allocated when the population first reaches a size, after checking the device's
  free memory, and reused after; the kernel leaves it cleared, so nothing is reset between
  launches. The slices and the launch configuration of each population size are built once.

The kernel (:mod:`mmocap.kernels.cuda_kernels`) fuses Code 4's projection and fitness stages into
one launch and reproduces the ``numpy`` reference's counts exactly; its docstring says how (the
host's float32 parameters, no fused multiply-adds) and which variants it can be compiled as.

``multi-cuda`` splits the population into contiguous chunks, one per visible GPU (section 5.4).
Each device has its own context, stream and copies of body and masks; chunks are launched on all
devices before any is waited for, and the counts are gathered in population order.

Speed: not measured
-------------------
These strategies have never run on a real GPU: no session that wrote them had one. They are
checked for exact counts under numba's CUDA simulator (``NUMBA_ENABLE_CUDASIM=1``, tiny scenes)
and compiled to PTX for the absence of fused multiply-adds; how fast they are is unknown until
``scripts/gpu_check.sh`` runs on a machine with a GPU (it times the kernel and the host side).
What a launch does, at 27,393 vertices, 640x480, 7 cameras and 2 px patches: per (pose, camera)
~27k vertex iterations, ~28k ``red.or`` atomics (half the vertices face the camera, 2 patch rows
each) and a count over the ~2k words of the silhouette's bounding box. On the host,
``base.projection_parameters`` took 8.5 µs a pose at population 15 and 14 µs at 500 on the
2-core development machine under load (of which forward kinematics 2.5-3.5 µs); then come four
copies (three in, one out), the launch and a synchronisation.
"""

from __future__ import annotations

import functools
import warnings
from dataclasses import dataclass

import numpy as np
from numba import config, cuda
from numba.core.errors import NumbaPerformanceWarning

from mmocap.errors import MmocapError
from mmocap.kernels import CPU_STRATEGIES
from mmocap.kernels.base import FitnessEvaluator, ProjectionParameters, Scene, pack_bits, row_words
from mmocap.kernels.cuda_kernels import (
    BODY_ROWS,
    BOX_EMPTY,
    MODEL,
    N_JOINTS,
    OVERLAP,
    PARAM_COLUMNS,
    ROW_MAX,
    ROW_MIN,
    TICKET,
    VIEW_FIELDS,
    WORD_MAX,
    WORD_MIN,
    KernelVariant,
    Parameters,
    build_kernel,
    tile_bytes,
)

MAX_GRID_Z = 65535  # CUDA's limit on gridDim.z, the pose axis of the launch
MIB = 2**20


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
        return False, f"none was usable ({_first_line(error)})"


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


def scene_body(scene: Scene) -> np.ndarray:
    """``(8, N) float32`` rows ``vx, vy, vz, nx, ny, nz, ndotv`` and the joint of each vertex."""
    joint = np.repeat(np.arange(N_JOINTS, dtype=np.float32), np.diff(scene.joint_start))
    body = np.stack([scene.vx, scene.vy, scene.vz, scene.nx, scene.ny, scene.nz, scene.ndotv, joint])
    assert body.shape[0] == BODY_ROWS
    return body


def _first_line(error: BaseException) -> str:
    text = str(error).strip()
    return text.splitlines()[0] if text else type(error).__name__


def _device_error_types() -> tuple[type, ...]:
    """numba's driver, toolkit and linker errors (the simulator defines fewer of them)."""
    from numba.cuda.cudadrv import driver, error

    names = ("CudaAPIError", "CudaDriverError", "CudaSupportError", "LinkerError", "NvvmError", "NvvmSupportError", "NvrtcError")
    return tuple({getattr(module, name) for module in (driver, error) for name in names if hasattr(module, name)})


def device_error_message(error: BaseException) -> str:
    """What a numba CUDA error means for the user, in one line (the error's first line, with a hint)."""
    text = str(error).lower()
    if "out_of_memory" in text:
        return "out of device memory (free some, or evaluate smaller populations)"
    if "unsupported_ptx_version" in text or ("ptx" in text and "unsupported" in text):
        return "the CUDA toolkit is newer than the NVIDIA driver (update the driver, or install an older toolkit)"
    if "no_binary_for_gpu" in text or ("compute capability" in text and "not supported" in text):
        return f"{_first_line(error)}: this CUDA toolkit cannot build code for this GPU (install one that supports it)"
    return _first_line(error)


def _launch_limits(kernel, args) -> tuple[int, int | None]:
    """The compiled kernel's largest launchable block and its registers a thread (None in the simulator).

    Compiles (or loads from numba's cache) the kernel for ``args`` on the current device, the very
    signature the launches use, so that the first launch does not compile again.
    """
    if config.ENABLE_CUDASIM:
        return 1024, None
    compiled = kernel.compile(tuple(kernel.typeof_pyval(arg) for arg in args))
    return compiled.max_threads_per_block, compiled.regs_per_thread


def _configured(kernel, configuration):
    """``kernel[configuration]``, without numba's warning for grids under 128 blocks.

    Small populations, scenes and the warm-up launch need small grids; the warning would print on
    every new population size (and fail the tests, where warnings are errors).
    """
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", NumbaPerformanceWarning)
        return kernel[configuration]


def _launch_simulated(kernel, configuration, *args) -> None:
    kernel[configuration](*args)


@dataclass(frozen=True)
class _Plan:
    """Everything a launch of one population size needs, built once per size."""

    launch: object  # the kernel configured with its grid, block, stream and shared memory
    chi: object  # device slices the population's parameters go to
    cam_local: object
    patch: object
    host_views: np.ndarray  # (n, C, 8) int32, page-locked
    views: object
    model: np.ndarray  # (n, C) int32 views into host_views
    overlap: np.ndarray


class _DeviceWorker:
    """One GPU's copy of the scene and its scratch buffers; evaluates chunks of a population.

    Parameters
    ----------
    device_id : int
        Index into ``numba.cuda.gpus``.
    scene : Scene
    threads_per_block, vertices_per_thread : int
    variant : KernelVariant

    Raises
    ------
    MmocapError
        When the device cannot compile, launch or hold the kernel (one line naming the device),
        or ``threads_per_block`` is more than the compiled kernel can launch.
    """

    def __init__(self, device_id: int, scene: Scene, threads_per_block: int, vertices_per_thread: int, variant: KernelVariant):
        self.device_id = device_id
        self._gpu = cuda.gpus[device_id]
        self._scene = scene
        self._threads = threads_per_block
        self._blocks_per_view = -(-scene.n_vertices // (threads_per_block * vertices_per_thread))
        self._words = row_words(scene.width, 32)
        self._kernel = build_kernel(variant)
        self._shared_bytes = tile_bytes(variant, scene.height, self._words)
        self._capacity = 0
        self._plans: dict[int, _Plan] = {}
        try:
            with self._gpu:
                self._stream = cuda.stream()
                self._body = cuda.to_device(scene_body(scene), stream=self._stream)
                masks = np.zeros((scene.n_cameras, scene.height, self._words), np.uint32)
                self._masks = cuda.to_device(masks, stream=self._stream)
                self._stream.synchronize()
            self._reserve(1)
            self._warm_up()
        except _device_error_types() as error:
            raise self.error(error) from error

    @property
    def name(self) -> str:
        """The device in words, e.g. ``GPU 0 (NVIDIA H100 80GB HBM3)``."""
        names = device_names()
        return f"GPU {self.device_id} ({names[self.device_id] if self.device_id < len(names) else '?'})"

    def error(self, error: BaseException) -> MmocapError:
        """A numba CUDA error of this device as the one-line user error."""
        return MmocapError(f"{self.name} cannot run the kernel: {device_error_message(error)}", source="cuda")

    def _warm_up(self) -> None:
        """Compile for this device, refuse a block it cannot launch, and launch once on a pose that draws nothing."""
        with self._gpu:
            args = (self._params, self._body, self._scene.width, self._masks, self._silhouettes, self._views)
            limit, registers = _launch_limits(self._kernel, args)
        if self._threads > limit:
            raise MmocapError(
                f"must be at most {limit} on {self.name}, where the kernel uses {registers} registers a thread "
                f"and a block has 65,536; got {self._threads}",
                source="threads_per_block",
            )
        # One block for pose 0 and camera 0 over a block's worth of zero vertices (same array types,
        # so the same compiled kernel): none faces the camera, nothing is drawn, and the record
        # (which starts at -1) must read 0, 0.
        n_cameras = self._scene.n_cameras
        with self._gpu:
            args = (args[0], cuda.to_device(np.zeros((BODY_ROWS, self._threads), np.float32), stream=self._stream), *args[2:])
            self._chi[:1].copy_to_device(np.zeros((1, n_cameras, N_JOINTS, 12), np.float32), stream=self._stream)
            self._cam_local[:1].copy_to_device(np.zeros((1, n_cameras, N_JOINTS, 3), np.float32), stream=self._stream)
            self._patch[:1].copy_to_device(np.ones((1, n_cameras, N_JOINTS), np.int32), stream=self._stream)
            _configured(self._kernel, ((1, 1, 1), self._threads, self._stream, self._shared_bytes))(*args)
            self._views[:1].copy_to_host(self._host_views[:1], stream=self._stream)
            self._stream.synchronize()
        counts = self._host_views[0, 0, [MODEL, OVERLAP]]
        if counts.any():
            raise MmocapError(f"{self.name} returned {counts.tolist()} for a test launch that draws nothing", source="cuda")

    def _scratch_bytes(self, n_poses: int) -> int:
        per_view = self._scene.height * self._words * 4 + VIEW_FIELDS * 4 + N_JOINTS * PARAM_COLUMNS * 4
        return n_poses * self._scene.n_cameras * per_view

    def _reserve(self, n_poses: int) -> None:
        """Grow the per-pose buffers to ``n_poses``, checking the device's free memory first."""
        if n_poses <= self._capacity:
            return
        if n_poses > MAX_GRID_Z:
            raise MmocapError(f"at most {MAX_GRID_Z} poses per device and call, got {n_poses}", source="poses")
        n_cameras, height = self._scene.n_cameras, self._scene.height
        need = self._scratch_bytes(n_poses)
        with self._gpu:
            free = cuda.current_context().get_memory_info()[0]
            # The current buffers are released before the new ones are made.
            if need > free + self._scratch_bytes(self._capacity):
                raise MmocapError(
                    f"{n_poses} poses need {need / MIB:.0f} MiB of device memory on {self.name}, which has "
                    f"{free / MIB:.0f} MiB free",
                    source="poses",
                )
            self._plans.clear()
            self._capacity = 0
            self._chi = self._cam_local = self._patch = self._params = self._silhouettes = self._views = None
            views = np.zeros((n_poses, n_cameras, VIEW_FIELDS), dtype=np.int32)
            views[..., [ROW_MIN, WORD_MIN]], views[..., [ROW_MAX, WORD_MAX]] = BOX_EMPTY
            views[..., [MODEL, OVERLAP]] = -1  # so that the warm-up can tell a launch that ran
            self._host_views = cuda.pinned_array(views.shape, dtype=np.int32)
            self._chi = cuda.device_array((n_poses, n_cameras, N_JOINTS, 12), dtype=np.float32, stream=self._stream)
            self._cam_local = cuda.device_array((n_poses, n_cameras, N_JOINTS, 3), dtype=np.float32, stream=self._stream)
            self._patch = cuda.device_array((n_poses, n_cameras, N_JOINTS), dtype=np.int32, stream=self._stream)
            # The launches take the whole buffers, whatever the population: one signature, one compiled kernel.
            self._params = Parameters(self._chi, self._cam_local, self._patch)
            silhouettes = np.zeros((n_poses, n_cameras, height, self._words), np.uint32)
            self._silhouettes = cuda.to_device(silhouettes, stream=self._stream)
            self._views = cuda.to_device(views, stream=self._stream)
            self._stream.synchronize()
        self._capacity = n_poses

    def _plan(self, n: int) -> _Plan:
        plan = self._plans.get(n)
        if plan is None:
            grid = (self._blocks_per_view, self._scene.n_cameras, n)
            host_views = self._host_views[:n]
            configuration = (grid, self._threads, self._stream, self._shared_bytes)
            if config.ENABLE_CUDASIM:  # the simulator's kernel keeps one configuration, the last one made
                launch = functools.partial(_launch_simulated, self._kernel, configuration)
            else:
                launch = _configured(self._kernel, configuration)
            plan = _Plan(
                launch=launch,
                chi=self._chi[:n], cam_local=self._cam_local[:n], patch=self._patch[:n],
                host_views=host_views, views=self._views[:n],
                model=host_views[:, :, MODEL], overlap=host_views[:, :, OVERLAP],
            )
            self._plans[n] = plan
        return plan

    def load_masks(self, bits: np.ndarray) -> None:
        """Copy ``(C, H, ceil(W / 32)) uint32`` foreground bits to the device."""
        with self._gpu:
            self._masks.copy_to_device(bits, stream=self._stream)
            self._stream.synchronize()

    def submit(self, chi: np.ndarray, cam_local: np.ndarray, patch: np.ndarray) -> None:
        """Start evaluating n >= 1 poses' parameters (C-contiguous ``ProjectionParameters`` fields) without waiting.

        The parameters are copied as they are (the driver stages pageable memory itself): packing
        them into one page-locked array first took 6.5 ms at population 500 and 7 cameras, five
        times a contiguous copy of chi (2-core machine under load).
        """
        n = chi.shape[0]
        self._reserve(n)
        plan = self._plan(n)
        with self._gpu:
            plan.chi.copy_to_device(chi, stream=self._stream)
            plan.cam_local.copy_to_device(cam_local, stream=self._stream)
            plan.patch.copy_to_device(patch, stream=self._stream)
            plan.launch(self._params, self._body, self._scene.width, self._masks, self._silhouettes, self._views)
            plan.views.copy_to_host(plan.host_views, stream=self._stream)

    def collect(self, n: int) -> tuple[np.ndarray, np.ndarray]:
        """Wait for the chunk submitted last; its ``|M|`` and ``|M ∩ F|``, ``(n, C) int32`` views valid until the next submit."""
        with self._gpu:
            self._stream.synchronize()
        plan = self._plans[n]
        return plan.model, plan.overlap

    def scratch(self) -> tuple[np.ndarray, np.ndarray]:
        """Host copies of the scratch the kernel must leave cleared.

        Returns
        -------
        silhouettes : (capacity, C, H, ceil(W / 32)) uint32
        views : (capacity, C, 8) int32
        """
        with self._gpu:
            return self._silhouettes.copy_to_host(), self._views.copy_to_host()


def scratch_problems(silhouettes: np.ndarray, views: np.ndarray) -> list[str]:
    """What a worker's scratch (see :meth:`_DeviceWorker.scratch`) holds that the kernel should have cleared."""
    problems = []
    if silhouettes.any():
        problems.append(f"{np.count_nonzero(silhouettes)} silhouette words are not zero")
    boxes = views[..., [ROW_MIN, ROW_MAX, WORD_MIN, WORD_MAX]]
    if (boxes != np.array([BOX_EMPTY[0], BOX_EMPTY[1], BOX_EMPTY[0], BOX_EMPTY[1]])).any():
        problems.append("a bounding box is not empty")
    if views[..., TICKET].any():
        problems.append("a ticket is not zero")
    return problems


class CudaEvaluator(FitnessEvaluator):
    """Fitness on one GPU: a fused numba.cuda kernel per generation.

    Sub-tree evaluation (:meth:`~mmocap.kernels.base.FitnessEvaluator.set_static`) falls back to
    the base class's full renders here: every joint of every candidate is rasterised, with the
    same counts as a sub-tree render.

    Parameters
    ----------
    body : BodyModel
    cameras : list of Camera
    threads_per_block : int, optional
        A multiple of 32, at most 1024 and at most what the compiled kernel can launch on each
        device (256 as in the paper; small ones suit the simulator).
    vertices_per_thread : int, optional
        Vertices each thread projects (at most; the last block of a view may have fewer). More
        amortise each block's prologue, fence and ticket; fewer give more blocks to fill the GPU
        with. 4 gives 27 blocks per (pose, camera) at 27,393 vertices, ~2,800 blocks at population
        15 with 7 cameras (the default is not tuned: no GPU has run it yet).
    devices : sequence of int, optional
        Indices into ``numba.cuda.gpus``; the population is split across them in this order.
        The default is device 0 for ``cuda`` and every visible device for ``multi-cuda``. A device
        may be named twice (used by the tests to exercise the split on one GPU).
    variant : str or KernelVariant, optional
        Kernel variant to time, e.g. ``"int32-index,one-fence"`` (see
        :class:`~mmocap.kernels.cuda_kernels.KernelVariant`); the baseline by default.

    Raises
    ------
    MmocapError
        When no usable GPU (or the simulator) is present, a device cannot compile, launch or hold
        the kernel, or an option is out of range, with one line saying so.
    """

    name = "cuda"

    def __init__(self, body, cameras, threads_per_block: int = 256, vertices_per_thread: int = 4, devices=None,
                 variant: str | KernelVariant = ""):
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
        self.variant = variant if isinstance(variant, KernelVariant) else KernelVariant.parse(variant)
        super().__init__(body, cameras)
        devices = self._default_devices() if devices is None else [int(d) for d in devices]
        if not devices or any(not 0 <= d < len(cuda.gpus) for d in devices):
            raise MmocapError(f"must be a non-empty list of indices below {len(cuda.gpus)}, got {devices}", source="devices")
        self.devices = tuple(devices)
        self._workers = [_DeviceWorker(d, self.scene, threads_per_block, vertices_per_thread, self.variant) for d in devices]

    def _default_devices(self) -> list[int]:
        return [0]

    def _load_masks(self, masks: np.ndarray) -> None:
        self._upload(pack_bits(masks, 32))

    def _load_packed(self, rows: np.ndarray) -> None:
        # The same bits as uint32 words (little-endian); rows hold whole 64-bit words, one
        # uint32 more than the kernel's ceil(W / 32) when that is odd, and then are copied once.
        words = rows.view("<u4").astype(np.uint32, copy=False)
        self._upload(np.ascontiguousarray(words[:, :, : row_words(self.scene.width, 32)]))

    def _upload(self, bits: np.ndarray) -> None:
        """Copy ``(C, H, ceil(W / 32)) uint32`` foreground bits to every device."""
        for worker in self._workers:
            try:
                worker.load_masks(bits)
            except _device_error_types() as error:
                raise worker.error(error) from error

    def _counts(self, params: ProjectionParameters) -> tuple[np.ndarray, np.ndarray]:
        n_poses = params.chi.shape[0]
        chunks = [(w, lo, hi) for w, (lo, hi) in zip(self._workers, split_population(n_poses, len(self._workers))) if hi > lo]
        model = np.empty((n_poses, self.scene.n_cameras), dtype=np.int64)
        overlap = np.empty_like(model)
        worker = None
        try:
            # Launch every chunk before waiting for any, so that the devices run concurrently.
            for worker, lo, hi in chunks:
                worker.submit(params.chi[lo:hi], params.cam_local[lo:hi], params.patch[lo:hi])
            for worker, lo, hi in chunks:
                model[lo:hi], overlap[lo:hi] = worker.collect(hi - lo)
        except _device_error_types() as error:
            raise worker.error(error) from error
        return model, overlap


class MultiCudaEvaluator(CudaEvaluator):
    """``cuda`` with the population split across all visible GPUs (paper section 5.4).

    Sub-tree evaluation (``set_static``) falls back to full renders, as for ``cuda``, with the
    same counts.
    """

    name = "multi-cuda"

    def _default_devices(self) -> list[int]:
        return list(range(len(cuda.gpus)))
