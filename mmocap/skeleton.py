"""The paper's 16-joint skeleton, its 51-parameter pose vector and batched forward kinematics.

Conventions (tested in ``tests/test_skeleton.py``):

- A pose is ``(51,) float64``: ``Tx, Ty, Tz`` (metres, world frame, Z up) place the Root pivot,
  then ``Rx, Ry, Rz`` (radians) for each joint in :data:`JOINTS` order. All-zero rotations give
  the body's rest pose.
- A joint's rotation is ``R_j = F_j @ Rz(rz) @ Ry(ry) @ Rx(rx) @ F_j.T``: first about the joint's
  local X axis, then its Y, then its Z. ``F_j`` (3, 3) is the joint's constant rest frame, whose
  columns are the local axes in world coordinates at rest (identity for most joints; the body
  model makes the arm chain bone-aligned so the elbow is a hinge about its local Z).
- ``G_root = Trans(T) @ R_root`` and ``G_j = G_parent @ Trans(offset_j) @ R_j``; a point stored
  relative to joint j's rest pivot lands at ``G_j @ [p, 1]``.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache
from importlib import resources

import numba
import numpy as np
import yaml

from mmocap.errors import MmocapError

JOINTS: tuple[str, ...] = (
    "Root", "BottomSpine", "UpperSpine", "Neck",
    "LShoulder", "LElbow", "LWrist",
    "RShoulder", "RElbow", "RWrist",
    "LHip", "LKnee", "LAnkle",
    "RHip", "RKnee", "RAnkle",
)
"""The 16 joints, parents before children; a joint's index is its block in every per-joint array."""
N_JOINTS = len(JOINTS)
N_PARAMS = 3 + 3 * N_JOINTS

_PARENT_NAMES = {
    "Root": None, "BottomSpine": "Root", "UpperSpine": "BottomSpine", "Neck": "UpperSpine",
    "LShoulder": "UpperSpine", "LElbow": "LShoulder", "LWrist": "LElbow",
    "RShoulder": "UpperSpine", "RElbow": "RShoulder", "RWrist": "RElbow",
    "LHip": "Root", "LKnee": "LHip", "LAnkle": "LKnee",
    "RHip": "Root", "RKnee": "RHip", "RAnkle": "RKnee",
}
PARENTS = np.array([-1 if _PARENT_NAMES[j] is None else JOINTS.index(_PARENT_NAMES[j]) for j in JOINTS])
"""(16,) int64: the parent of each joint of :data:`JOINTS`, -1 for the Root."""

PARAM_NAMES: tuple[str, ...] = ("Tx", "Ty", "Tz") + tuple(
    f"{joint}_{axis}" for joint in JOINTS for axis in ("Rx", "Ry", "Rz")
)
"""The 51 pose parameter names, as the CSV columns spell them: ``Tx, Ty, Tz, Root_Rx, ..., RAnkle_Rz``."""

# Knees and elbows are hinges, wrists and ankles have two rotations, every other joint three
# (paper section 3): 3 + 10 * 3 + 4 * 1 + 4 * 2 = 39 free parameters.
_ACTIVE_AXES = {
    "LElbow": ("Rz",), "RElbow": ("Rz",), "LKnee": ("Rx",), "RKnee": ("Rx",),
    "LWrist": ("Ry", "Rz"), "RWrist": ("Ry", "Rz"), "LAnkle": ("Rx", "Ry"), "RAnkle": ("Rx", "Ry"),
}
DEFAULT_DOF_MASK = np.array(
    [True] * 3
    + [axis in _ACTIVE_AXES.get(joint, ("Rx", "Ry", "Rz")) for joint in JOINTS for axis in ("Rx", "Ry", "Rz")]
)
"""(51,) bool: the 39 parameters the tracker searches; the others stay 0."""


def joint_index(name: str) -> int:
    """Index of joint ``name`` in :data:`JOINTS`; MmocapError listing the names if unknown."""
    try:
        return JOINTS.index(name)
    except ValueError:
        raise MmocapError(f"unknown joint {name!r}; joints are {', '.join(JOINTS)}") from None


def rest_pose(root_position) -> np.ndarray:
    """The rest pose with the Root pivot at ``root_position`` (3,): ``(51,) float64``."""
    pose = np.zeros(N_PARAMS)
    pose[:3] = root_position
    return pose


def validate_poses(poses, name: str = "poses") -> np.ndarray:
    """Return ``poses`` as a C-contiguous ``(P, 51) float64`` array, or raise naming ``name``.

    A single ``(51,)`` pose is accepted and returned as ``(1, 51)``.
    """
    array = np.asarray(poses)
    if array.ndim == 1:
        array = array[None, :]
    if array.ndim != 2 or array.shape[1] != N_PARAMS:
        raise MmocapError(f"{name} must have shape (P, {N_PARAMS}), got {np.shape(poses)}")
    if not np.issubdtype(array.dtype, np.number) or np.issubdtype(array.dtype, np.complexfloating):
        raise MmocapError(f"{name} must be real numbers, got dtype {array.dtype}")
    array = np.ascontiguousarray(array, dtype=np.float64)
    if not np.all(np.isfinite(array)):
        raise MmocapError(f"{name} contains NaN or infinite values")
    return array


@dataclass(frozen=True)
class JointLimits:
    """Search bounds of the 51 parameters.

    Attributes
    ----------
    lower, upper : (51,) float64
        Translations in metres, rotations in radians, relative to the rest pose. Parameters that
        the DOF mask drops have both bounds 0.
    """

    lower: np.ndarray
    upper: np.ndarray

    def clip(self, poses: np.ndarray) -> np.ndarray:
        """``poses`` (P, 51) clipped into the limits."""
        return np.clip(poses, self.lower, self.upper)


@lru_cache(maxsize=1)
def load_joint_limits() -> JointLimits:
    """Read ``mmocap/data/joint_limits.yaml`` (degrees and metres) into :class:`JointLimits`."""
    source = resources.files("mmocap") / "data" / "joint_limits.yaml"
    data = yaml.safe_load(source.read_text(encoding="utf-8"))
    lower = np.zeros(N_PARAMS)
    upper = np.zeros(N_PARAMS)
    for i, axis in enumerate(("Tx", "Ty", "Tz")):
        lower[i], upper[i] = data["translation"][axis]
    for j, joint in enumerate(JOINTS):
        for k, axis in enumerate(("Rx", "Ry", "Rz")):
            lo, hi = data["rotation"][joint].get(axis, (0.0, 0.0))
            lower[3 + 3 * j + k], upper[3 + 3 * j + k] = np.radians(lo), np.radians(hi)
    if np.any(lower > upper):
        raise MmocapError("a lower limit exceeds its upper limit", source=str(source))
    return JointLimits(lower, upper)


@numba.njit(cache=True)
def _rotation_xyz(rx: float, ry: float, rz: float) -> np.ndarray:
    """``Rz(rz) @ Ry(ry) @ Rx(rx)`` as a (3, 3) array."""
    cx, sx = np.cos(rx), np.sin(rx)
    cy, sy = np.cos(ry), np.sin(ry)
    cz, sz = np.cos(rz), np.sin(rz)
    out = np.empty((3, 3))
    out[0, 0] = cz * cy
    out[0, 1] = cz * sy * sx - sz * cx
    out[0, 2] = cz * sy * cx + sz * sx
    out[1, 0] = sz * cy
    out[1, 1] = sz * sy * sx + cz * cx
    out[1, 2] = sz * sy * cx - cz * sx
    out[2, 0] = -sy
    out[2, 1] = cy * sx
    out[2, 2] = cy * cx
    return out


@numba.njit(cache=True)
def _matmul3(a, b, out):
    """``out = a @ b`` for 3x3 blocks; explicit loops avoid BLAS calls on tiny matrices."""
    for r in range(3):
        for c in range(3):
            out[r, c] = a[r, 0] * b[0, c] + a[r, 1] * b[1, c] + a[r, 2] * b[2, c]


@numba.njit(cache=True)
def _forward_kinematics(poses, offsets, frames, parents, out):
    """Fill ``out`` (P, 16, 4, 4) float64 with ``G_j`` of every pose (see :func:`forward_kinematics`).

    ``poses`` (P, 51), ``offsets`` (16, 3) and ``frames`` (16, 3, 3) are C-contiguous float64;
    ``parents`` (16,) int64 must list every parent before its children.
    """
    n_poses = poses.shape[0]
    n_joints = offsets.shape[0]
    tmp = np.empty((3, 3))
    rot = np.empty((3, 3))
    for p in range(n_poses):
        for j in range(n_joints):
            local = _rotation_xyz(poses[p, 3 + 3 * j], poses[p, 4 + 3 * j], poses[p, 5 + 3 * j])
            frame = frames[j]
            _matmul3(frame, local, tmp)
            _matmul3(tmp, frame.T, rot)
            parent = parents[j]
            g = out[p, j]
            if parent < 0:
                g[:3, :3] = rot
                g[:3, 3] = poses[p, :3]
            else:
                gp = out[p, parent]
                _matmul3(gp, rot, g)
                for r in range(3):
                    g[r, 3] = gp[r, 3] + gp[r, 0] * offsets[j, 0] + gp[r, 1] * offsets[j, 1] + gp[r, 2] * offsets[j, 2]
            g[3, :3] = 0.0
            g[3, 3] = 1.0


def forward_kinematics(poses, offsets, frames=None) -> np.ndarray:
    """World transforms of every joint for a batch of poses.

    Parameters
    ----------
    poses : (P, 51) float64
        Pose vectors (see the module docstring); a single (51,) pose is accepted.
    offsets : (16, 3) float64
        ``rest_pivot[j] - rest_pivot[parent[j]]``; the Root's row is ignored (``T`` places it).
    frames : (16, 3, 3) float64, optional
        Joint rest frames ``F_j``; identity when omitted.

    Returns
    -------
    (P, 16, 4, 4) float64
        ``G_j``, mapping a point given relative to joint j's rest pivot to world coordinates.
    """
    poses = validate_poses(poses)
    offsets = np.ascontiguousarray(offsets, dtype=np.float64)
    if offsets.shape != (N_JOINTS, 3):
        raise MmocapError(f"offsets must have shape ({N_JOINTS}, 3), got {offsets.shape}")
    if frames is None:
        frames = np.broadcast_to(np.eye(3), (N_JOINTS, 3, 3))
    frames = np.ascontiguousarray(frames, dtype=np.float64)
    if frames.shape != (N_JOINTS, 3, 3):
        raise MmocapError(f"frames must have shape ({N_JOINTS}, 3, 3), got {frames.shape}")
    out = np.empty((poses.shape[0], N_JOINTS, 4, 4))
    _forward_kinematics(poses, offsets, frames, PARENTS, out)
    return out
