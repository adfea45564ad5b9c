"""The contract every fitness strategy implements, and the steps they all share.

A strategy is built once per sequence (:class:`FitnessEvaluator`), gets the frame's undistorted
foreground masks once per frame (:meth:`FitnessEvaluator.set_masks`, or
:meth:`FitnessEvaluator.set_packed_masks` for the mask cache's bit-packed rows) and then evaluates
whole populations of candidate poses (:meth:`FitnessEvaluator.evaluate`), one generation of
whichever optimiser the tracker runs (PSO by default). A search that moves only some joints
fixes the rest once (:meth:`FitnessEvaluator.set_static`): strategies that support sub-tree
rendering then rasterise only the moving joints over a base silhouette of the static ones, with
the counts of a full render. Every strategy starts from the same
:func:`projection_parameters` so that they all rasterise bit-identical silhouettes; the
rasterisation rule is written out in ``docs/architecture.md`` and in :mod:`mmocap.kernels.reference`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numba
import numpy as np

from mmocap.errors import MmocapError
from mmocap.skeleton import JOINTS, N_JOINTS, N_PARAMS, PARAM_NAMES, PARENTS, _forward_kinematics, joint_index, validate_poses

# A vertex is rasterised only if it lies in front of the camera (w > MIN_DEPTH, in metres since
# K's last row is (0, 0, 1)) and its centre projects within MARGIN pixels of the image, which
# also keeps the float-to-int conversion far from overflow.
MIN_DEPTH = np.float32(1e-3)
MARGIN = np.float32(64.0)

# Eq. 4's l_r = l_t / sqrt(2) gives each patch the area of one triangle, but each vertex of a
# mesh owns two triangles' worth of surface, so patches of side f l_r / d leave holes: a frontal
# view of the 27,393-vertex body at 4.5 m is only 70 % filled (42 % at 13,695). A side of
# l_t = sqrt(2) l_r, rounded up, fills 99.7 % / 98.8 % at 27,393 / 20,544 vertices (2 px) and
# all of it at 13,695 (3 px), the sizes docs/architecture.md gives for the paper's setting.
PATCH_FILL = float(np.sqrt(2.0))
MAX_PATCH = 64


@dataclass(frozen=True)
class Scene:
    """Body and camera arrays in the layout the kernels read.

    Attributes
    ----------
    vx, vy, vz, nx, ny, nz, ndotv : (N,) float32
        Vertices relative to their joint's pivot, normals, and ``n · v`` (see ``BodyModel``).
    joint_start : (17,) int64
        Vertices of joint j are ``joint_start[j]:joint_start[j + 1]``.
    offsets : (16, 3) float64
    frames : (16, 3, 3) float64
    patch_side : (16,) float64
        Eq. 4's ``l_r`` per joint, metres.
    projection : (C, 3, 4) float64
        ``K @ [R | t]`` per camera (pinhole: masks are undistorted beforehand).
    centers : (C, 3) float64
        Camera centres, world frame.
    focal : (C,) float64
        ``(fx + fy) / 2`` per camera.
    height, width : int
        Image size shared by all cameras.
    """

    vx: np.ndarray
    vy: np.ndarray
    vz: np.ndarray
    nx: np.ndarray
    ny: np.ndarray
    nz: np.ndarray
    ndotv: np.ndarray
    joint_start: np.ndarray
    offsets: np.ndarray
    frames: np.ndarray
    patch_side: np.ndarray
    projection: np.ndarray
    centers: np.ndarray
    focal: np.ndarray
    height: int
    width: int

    @property
    def n_cameras(self) -> int:
        return self.projection.shape[0]

    @property
    def n_vertices(self) -> int:
        return self.vx.shape[0]

    @classmethod
    def from_body(cls, body, cameras) -> "Scene":
        """Pack a ``BodyModel`` and a list of ``Camera`` (all of one image size) into a Scene."""
        if len(cameras) == 0:
            raise MmocapError("at least one camera is needed", source="cameras")
        sizes = {(cam.height, cam.width) for cam in cameras}
        if len(sizes) != 1:
            raise MmocapError(f"all cameras must share one image size, got {sorted(sizes)}", source="cameras")
        (height, width), = sizes

        def f32(a):
            return np.ascontiguousarray(a, dtype=np.float32)

        return cls(
            vx=f32(body.vx), vy=f32(body.vy), vz=f32(body.vz),
            nx=f32(body.nx), ny=f32(body.ny), nz=f32(body.nz), ndotv=f32(body.ndotv),
            joint_start=np.ascontiguousarray(body.joint_start, dtype=np.int64),
            offsets=np.ascontiguousarray(body.offsets, dtype=np.float64),
            frames=np.ascontiguousarray(body.frames, dtype=np.float64),
            patch_side=np.ascontiguousarray(body.patch_side, dtype=np.float64),
            projection=np.stack([cam.K @ np.hstack([cam.R, np.asarray(cam.t).reshape(3, 1)]) for cam in cameras]),
            centers=np.stack([np.asarray(cam.center, dtype=np.float64) for cam in cameras]),
            focal=np.array([(cam.K[0, 0] + cam.K[1, 1]) / 2 for cam in cameras]),
            height=int(height), width=int(width),
        )


@dataclass(frozen=True)
class ProjectionParameters:
    """Per (pose, camera, joint) inputs of the rasteriser.

    Attributes
    ----------
    chi : (P, C, 16, 12) float32
        Row-major 3x4 matrices ``K [R|t] G_j`` (the paper's chi_jc, Eq. 3).
    cam_local : (P, C, 16, 3) float32
        The camera centre in joint j's local frame, for back-face culling.
    patch : (P, C, 16) int32
        Patch side in pixels: Eq. 4 with the triangle side for the patch side (see PATCH_FILL).
    """

    chi: np.ndarray
    cam_local: np.ndarray
    patch: np.ndarray


@numba.njit(cache=True)
def _projection_parameters(transforms, projection, centers, focal, patch_side, joints, chi, cam_local, patch):
    """Fill chi, cam_local and patch for every pose, camera and joint of ``joints`` (K,) int64; see
    :func:`projection_parameters`."""
    n_poses = transforms.shape[0]
    n_cameras = projection.shape[0]
    for p in range(n_poses):
        for jj in range(joints.shape[0]):
            j = joints[jj]
            g = transforms[p, j]
            for c in range(n_cameras):
                for r in range(3):
                    for k in range(4):
                        chi[p, c, j, 4 * r + k] = (
                            projection[c, r, 0] * g[0, k] + projection[c, r, 1] * g[1, k]
                            + projection[c, r, 2] * g[2, k] + projection[c, r, 3] * g[3, k]
                        )
                d0 = centers[c, 0] - g[0, 3]
                d1 = centers[c, 1] - g[1, 3]
                d2 = centers[c, 2] - g[2, 3]
                for k in range(3):
                    # R_j^T (c - t_j): the camera centre seen from the joint's local frame.
                    cam_local[p, c, j, k] = g[0, k] * d0 + g[1, k] * d1 + g[2, k] * d2
                distance = np.sqrt(d0 * d0 + d1 * d1 + d2 * d2)
                side = np.ceil(focal[c] * PATCH_FILL * patch_side[j] / max(distance, 1e-6))
                patch[p, c, j] = max(1, min(side, MAX_PATCH))


_ALL_JOINTS = np.arange(N_JOINTS, dtype=np.int64)


def projection_parameters(poses, scene: Scene, joints: np.ndarray | None = None) -> ProjectionParameters:
    """Forward kinematics and the per-joint projection inputs for a population.

    Parameters
    ----------
    poses : (P, 51) float64
    scene : Scene
    joints : (K,) int64, optional
        Compute the inputs of these joints only (the moving joints of a sub-tree render, ~5x
        less host work for one limb); the other joints' entries are zero. All joints when
        omitted.

    Returns
    -------
    ProjectionParameters
        Computed in float64 and rounded once to float32, so that every strategy reads the
        very same numbers.
    """
    poses = validate_poses(poses)
    n_poses, n_cameras = poses.shape[0], scene.n_cameras
    transforms = np.empty((n_poses, N_JOINTS, 4, 4))
    _forward_kinematics(poses, scene.offsets, scene.frames, PARENTS, transforms)
    # The kernel computes in float64 and rounds each value once as it stores it.
    allocate = np.empty if joints is None else np.zeros
    chi = allocate((n_poses, n_cameras, N_JOINTS, 12), dtype=np.float32)
    cam_local = allocate((n_poses, n_cameras, N_JOINTS, 3), dtype=np.float32)
    patch = allocate((n_poses, n_cameras, N_JOINTS), dtype=np.int32)
    joints = _ALL_JOINTS if joints is None else np.asarray(joints, dtype=np.int64)
    _projection_parameters(transforms, scene.projection, scene.centers, scene.focal, scene.patch_side, joints, chi,
                           cam_local, patch)
    return ProjectionParameters(chi, cam_local, patch)


def camera_fitness(model: np.ndarray, overlap: np.ndarray, foreground: np.ndarray) -> np.ndarray:
    """Eq. 6 per (pose, camera) from the three integers.

    Parameters
    ----------
    model, overlap : (P, C) int64
        ``|M|`` and ``|M ∩ F|``.
    foreground : (C,) int64
        ``|F|``.

    Returns
    -------
    (P, C) float64
        ``(|M| - |M∩F|) / 2|M| + (|F| - |M∩F|) / 2|F|``; an empty denominator makes its term
        0.5, its worst value, so each stays in [0, 1].
    """
    model = np.asarray(model, dtype=np.float64)
    overlap = np.asarray(overlap, dtype=np.float64)
    foreground = np.asarray(foreground, dtype=np.float64)[None, :]
    with np.errstate(invalid="ignore", divide="ignore"):
        model_term = np.where(model > 0, (model - overlap) / (2 * model), 0.5)
        mask_term = np.where(foreground > 0, (foreground - overlap) / (2 * foreground), 0.5)
    return model_term + mask_term


def fitness_from_counts(model: np.ndarray, overlap: np.ndarray, foreground: np.ndarray) -> np.ndarray:
    """Eq. 7, ``(P,) float64``: the mean over cameras of :func:`camera_fitness` (same arguments)."""
    return camera_fitness(model, overlap, foreground).mean(axis=1)


def row_words(width: int, word_bits: int = 64) -> int:
    """Words of ``word_bits`` bits in one bit-packed row of ``width`` pixels: ``ceil(width / word_bits)``.

    64 for the CPU kernels' ``uint64`` rows and the mask cache, 32 for the GPU's ``uint32`` rows.
    """
    return -(-int(width) // int(word_bits))


def pack_bits(masks: np.ndarray, word_bits: int = 64) -> np.ndarray:
    """Bit-pack ``(C, H, W)`` 0/1 masks into rows of words, the layout every kernel counts in.

    Parameters
    ----------
    masks : (C, H, W) uint8 or bool
    word_bits : {64, 32}
        64 for the CPU kernels (``uint64`` words, one ``popcnt`` each), 32 for the GPU's
        (``uint32``, ``popc.b32``).

    Returns
    -------
    (C, H, ceil(W / word_bits)) uint64 or uint32
        Column ``x`` is bit ``x % word_bits`` of word ``x // word_bits`` (little-endian bit order);
        padding bits past ``W`` are 0. Viewed as bytes, both word sizes hold the same bits.
    """
    dtype = {64: np.uint64, 32: np.uint32}[word_bits]
    n_cameras, height, width = masks.shape
    words = row_words(width, word_bits)
    padded = np.zeros((n_cameras, height, words * word_bits), dtype=np.uint8)
    padded[:, :, :width] = masks
    packed = np.packbits(padded, axis=2, bitorder="little")
    return np.ascontiguousarray(packed).view(np.dtype(dtype).newbyteorder("<")).astype(dtype)


def validate_masks(masks, scene: Scene) -> np.ndarray:
    """Return ``masks`` as a C-contiguous ``(C, H, W) uint8`` 0/1 array, or raise naming it."""
    array = np.asarray(masks)
    expected = (scene.n_cameras, scene.height, scene.width)
    if array.shape != expected:
        raise MmocapError(f"must have shape (cameras, height, width) = {expected}, got {array.shape}", source="masks")
    if array.dtype != np.bool_ and not np.issubdtype(array.dtype, np.integer):
        raise MmocapError(f"must be bool or integer, got dtype {array.dtype}", source="masks")
    return np.ascontiguousarray(array != 0, dtype=np.uint8)


def packed_row_bytes(width: int) -> int:
    """Bytes of one bit-packed row of ``width`` pixels: whole 64-bit words, as :func:`pack_bits` makes."""
    return 8 * row_words(width)


def validate_packed_masks(rows, width: int, scene: Scene) -> np.ndarray:
    """Return bit-packed mask rows as a C-contiguous ``(C, H, row_bytes) uint8`` array, or raise naming ``masks``.

    Parameters
    ----------
    rows : (C, H, row_bytes) uint8
        :func:`pack_bits`' words as bytes (``row_bytes = 8 * ceil(W / 64)``), padding bits zero.
    width : int
        The pixels per row ``W``; must be the scene's.
    scene : Scene

    Only the padding bytes are read (none when ``W`` is a multiple of 64): a set padding bit
    would count as foreground.
    """
    array = np.asarray(rows)
    if isinstance(width, bool) or not isinstance(width, int | np.integer) or width != scene.width:
        raise MmocapError(f"rows must be {scene.width} pixels wide (the cameras'), got width {width!r}", source="masks")
    expected = (scene.n_cameras, scene.height, packed_row_bytes(scene.width))
    if array.shape != expected:
        raise MmocapError(f"packed rows must have shape (cameras, height, row bytes) = {expected}, got {array.shape}",
                          source="masks")
    if array.dtype != np.uint8:
        raise MmocapError(f"packed rows must be uint8, got dtype {array.dtype}", source="masks")
    array = np.ascontiguousarray(array)
    full = scene.width // 8
    padding = np.packbits(np.arange(expected[2] * 8) >= scene.width, bitorder="little")[full:]
    if (array[:, :, full:] & padding).any():
        raise MmocapError(f"packed rows have bits set past column {scene.width - 1} (padding must be 0)", source="masks")
    return array


def moving_closure(joints) -> np.ndarray:
    """The joints that move when ``joints`` do: them and all their descendants, ``(16,) bool``.

    ``joints`` are names of :data:`mmocap.skeleton.JOINTS` or indices into it.
    """
    moving = np.zeros(N_JOINTS, dtype=bool)
    for joint in joints:
        if isinstance(joint, str):
            index = joint_index(joint)
        elif isinstance(joint, int | np.integer) and not isinstance(joint, bool) and 0 <= joint < N_JOINTS:
            index = int(joint)
        else:
            raise MmocapError(f"not a joint name or index: {joint!r}", source="moving_joints")
        moving[index] = True
    # PARENTS lists every parent before its children, so one pass in order closes the set.
    for j in range(N_JOINTS):
        if PARENTS[j] >= 0 and moving[PARENTS[j]]:
            moving[j] = True
    return moving


def static_parameters(moving: np.ndarray) -> np.ndarray:
    """The pose parameters that place some static joint, ``(51,) bool``, for a closed ``moving`` (16,) bool.

    A static joint's transform depends on its own rotation and its ancestors' (all static, as the
    moving set is closed under descendants), and on the root translation.
    """
    static = np.zeros(N_PARAMS, dtype=bool)
    if not moving.all():
        static[:3] = True
        static[3:] = np.repeat(~moving, 3)
    return static


@dataclass(frozen=True)
class StaticPart:
    """The part of the body a search holds fixed (see :meth:`FitnessEvaluator.set_static`).

    Attributes
    ----------
    pose : (51,) float64
        The pose the static joints are rendered at.
    moving : (16,) bool
        Joints rasterised per candidate (closed under descendants).
    parameters : (51,) bool
        Parameters every candidate must share with ``pose``.
    """

    pose: np.ndarray
    moving: np.ndarray
    parameters: np.ndarray

    @property
    def moving_joints(self) -> np.ndarray:
        """Indices of the moving joints, ``(K,) int64``."""
        return np.flatnonzero(self.moving).astype(np.int64)

    @property
    def static_joints(self) -> np.ndarray:
        """Indices of the static joints, ``(16 - K,) int64``."""
        return np.flatnonzero(~self.moving).astype(np.int64)


class FitnessEvaluator:
    """Base class of the fitness strategies.

    Subclasses implement ``_load_masks(masks (C, H, W) uint8)`` and
    ``_counts(params: ProjectionParameters) -> (model, overlap)``, both (P, C) int64; those that
    count in packed words also override ``_load_packed(rows (C, H, row_bytes) uint8)``, which
    :meth:`set_packed_masks` calls (the default unpacks the rows for ``_load_masks``). Those
    with sub-tree rendering (``subtree`` in the registry of :mod:`mmocap.kernels`) also implement
    ``_load_static(params, static: StaticPart)``, which rasterises the static joints of the one
    pose of ``params``, and ``_counts_moving(params, static)``, which rasterises only the moving
    joints over that base and reads only their entries of ``params`` (the others are not
    computed). The defaults render every candidate in full: the same counts.

    Parameters
    ----------
    body : BodyModel
    cameras : list of Camera
        All of one image size; masks given to :meth:`set_masks` must be undistorted to their
        pinhole model.
    """

    name = "base"

    def __init__(self, body, cameras):
        self.scene = Scene.from_body(body, cameras)
        self.foreground: np.ndarray | None = None
        self.static: StaticPart | None = None

    def set_masks(self, masks) -> None:
        """Set the frame's foreground masks, ``(C, H, W)`` bool or uint8 (non-zero = foreground).

        Clears the static part (its base silhouette was counted against the old masks).
        """
        masks = validate_masks(masks, self.scene)
        self.static = None
        self.foreground = masks.reshape(masks.shape[0], -1).sum(axis=1, dtype=np.int64)
        self._load_masks(masks)

    def set_packed_masks(self, rows, width: int) -> None:
        """Set the frame's foreground masks from bit-packed rows, as the mask cache keeps them.

        Parameters
        ----------
        rows : (C, H, 8 * ceil(W / 64)) uint8
            :func:`pack_bits`' 64-bit words as bytes (column ``x`` is bit ``x % 8`` of byte
            ``x // 8``), padding bits zero. The evaluator may keep a view of them: leave them
            unchanged until the next masks are set.
        width : int
            ``W``, the cameras' image width.

        The same as :meth:`set_masks` of the unpacked masks (counts, fitness, the static part
        cleared), without unpacking them for the strategies that count in packed words.
        """
        rows = validate_packed_masks(rows, width, self.scene)
        self.static = None
        # Every row is whole 64-bit words; popcounts of words are fewer than of bytes.
        words = np.bitwise_count(rows.view(np.uint64))
        self.foreground = words.reshape(words.shape[0], -1).sum(axis=1, dtype=np.int64)
        self._load_packed(rows)

    def set_static(self, pose, moving_joints) -> None:
        """Hold every joint but ``moving_joints`` (and their descendants) at ``pose`` until cleared.

        Parameters
        ----------
        pose : (51,) float64
            The pose of the static joints.
        moving_joints : iterable of str or int
            Joint names or indices; their descendants move with them.

        Later calls of :meth:`counts` / :meth:`evaluate` take poses that agree with ``pose`` on
        every parameter that places a static joint (MmocapError otherwise) and return the counts
        of a full render of each pose. Setting the whole body as moving is the same as
        :meth:`clear_static`.
        """
        if self.foreground is None:
            raise MmocapError("set_masks() must be called before set_static()", source=self.name)
        pose = validate_poses(pose, "pose")
        if pose.shape[0] != 1:
            raise MmocapError(f"must be one pose (51,), got shape {pose.shape}", source="pose")
        moving = moving_closure(moving_joints)
        if moving.all():
            self.static = None
            return
        static = StaticPart(pose[0].copy(), moving, static_parameters(moving))
        self.static = None  # the base is half-made until _load_static returns
        self._load_static(projection_parameters(pose, self.scene), static)
        self.static = static

    def clear_static(self) -> None:
        """Render every joint of every candidate again."""
        self.static = None

    def counts(self, poses) -> tuple[np.ndarray, np.ndarray]:
        """``|M|`` and ``|M ∩ F|`` per (pose, camera), both ``(P, C) int64``."""
        if self.foreground is None:
            raise MmocapError("set_masks() must be called before evaluating poses", source=self.name)
        poses = validate_poses(poses)
        if self.static is None:
            return self._counts(projection_parameters(poses, self.scene))
        self._check_static(poses)
        # A strategy with sub-tree rendering draws only the moving joints, so only theirs are computed.
        subtree = type(self)._counts_moving is not FitnessEvaluator._counts_moving
        joints = self.static.moving_joints if subtree else None
        return self._counts_moving(projection_parameters(poses, self.scene, joints), self.static)

    def evaluate(self, poses) -> np.ndarray:
        """Fitness of each pose, ``(P, 51) float64 -> (P,) float64`` (0 = perfect match)."""
        poses = validate_poses(poses)
        if self.static is not None:
            # Also here for strategies that override counts() (they render in full).
            self._check_static(poses)
        model, overlap = self.counts(poses)
        return fitness_from_counts(model, overlap, self.foreground)

    def _check_static(self, poses: np.ndarray) -> None:
        """MmocapError unless every pose places the static joints as the static pose does."""
        static = self.static
        differs = poses[:, static.parameters] != static.pose[static.parameters]
        if differs.any():
            p, k = np.argwhere(differs)[0]
            name = np.asarray(PARAM_NAMES)[static.parameters][k]
            moving = ", ".join(JOINTS[j] for j in static.moving_joints)
            raise MmocapError(
                f"pose {p} changes {name}, which moves a static joint (moving: {moving}); "
                "call set_static() again or clear_static()",
                source="poses",
            )

    def _load_static(self, params: ProjectionParameters, static: StaticPart) -> None:
        """Prepare the base silhouette of the static joints; the default renders in full, so nothing."""

    def _counts_moving(self, params: ProjectionParameters, static: StaticPart) -> tuple[np.ndarray, np.ndarray]:
        """Counts with the static part set; the default renders every joint (the same counts)."""
        return self._counts(params)

    def _load_packed(self, rows: np.ndarray) -> None:
        """Take validated ``(C, H, row_bytes) uint8`` rows; the default unpacks them for ``_load_masks``."""
        self._load_masks(np.unpackbits(rows, axis=2, count=self.scene.width, bitorder="little"))

    def _load_masks(self, masks: np.ndarray) -> None:
        raise NotImplementedError

    def _counts(self, params: ProjectionParameters) -> tuple[np.ndarray, np.ndarray]:
        raise NotImplementedError


class CpuEvaluator(FitnessEvaluator):
    """Shared set-up of the numba CPU strategies (``naive``, ``simd`` and their threaded forms).

    ``threaded`` subclasses get one scratch buffer per possible thread (``NUMBA_NUM_THREADS``
    bounds ``numba.get_num_threads()``), allocated once and reused by every call; the others one.
    """

    threaded = False

    def __init__(self, body, cameras):
        super().__init__(body, cameras)
        self.n_scratch = numba.config.NUMBA_NUM_THREADS if self.threaded else 1

    def n_chunks(self) -> int:
        """Scratch buffers (threads) the next call uses: numba's current thread count, at most ``n_scratch``."""
        return min(numba.get_num_threads(), self.n_scratch) if self.threaded else 1
