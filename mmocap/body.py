"""Body models: the skinned HM08 mesh, and the tracker's evenly resampled, joint-grouped vertex body.

Both come from ``mmocap/data/body_hm08.npz`` (built by ``scripts/build_body_asset.py`` from the
MakeHuman HM08 base mesh and CMU-MB rig, CC0): 13,380 skin vertices, 26,756 triangles, linear
blend skinning onto the 16 joints of :mod:`mmocap.skeleton`. The world frame is the project's
(metres, Z up, facing -Y, the subject's left is +X, feet on z = 0). The rest pose is the mesh's
A-pose: arms about 50 degrees below horizontal, elbows bent about 47 degrees forward. The rest mesh
is **1.666 m** tall (measured: top of the head at z = 1.6659) with the Root pivot 0.889 m above the floor.

Joint rest frames ``F_j`` (``frames``; see :mod:`mmocap.skeleton` for how they enter a rotation):

- identity for the spine, neck and legs;
- shoulder: local X along the upper arm (shoulder -> elbow); elbow: X along the forearm
  (elbow -> wrist); wrist: X along the hand (wrist -> middle knuckle). For all three, local Z is
  the elbow hinge axis ``normalise(upper_arm x forearm)`` (made orthogonal to X at the wrist) and
  ``Y = Z x X``. The left hinge axis points inward, down and a little forward, the right one
  outward, up and a little back (the mirror image, negated), so one sign flexes both elbows.

Sign conventions (tested in ``tests/test_body.py``), the same on both sides:

- **elbow Rz > 0 flexes the elbow**: the hand moves forward and towards the shoulder (the rest
  pose sits at about 47 degrees of flexion, so Rz = -47 degrees straightens the arm);
- **knee Rx > 0 flexes the knee**: the heel moves backward (+Y) and up; Rx < 0 hyperextends;
- hip Rx < 0 swings the thigh forward (-Y), Rx > 0 backward.

The tracker's :class:`BodyModel` resamples the skin to an exact vertex count
(:func:`mmocap.surface_sampling.even_samples`: area-weighted random candidates thinned to N by
weighted sample elimination, a Poisson-disk method) and assigns each vertex to the joint with the
largest interpolated skinning weight. A :class:`Subject` rescales the skeleton and the skin to
measured lengths; :data:`Measurements` validates the same measurements in a config.
"""

from __future__ import annotations

import math
import pickle
import zipfile
from collections.abc import Mapping
from dataclasses import dataclass, fields, replace
from functools import lru_cache
from pathlib import Path
from typing import Annotated

import numpy as np
import yaml
from pydantic import ConfigDict, Field
from typing_extensions import TypedDict

from mmocap.errors import MmocapError
from mmocap.skeleton import JOINTS, N_JOINTS, N_PARAMS, PARENTS, forward_kinematics, validate_poses

# mmocap.surface_sampling (trimesh, scipy: about a second to import) is imported by the builders
# that use it, since configs import this module for VERTEX_PRESETS, the vertex bounds and Measurements.

DEFAULT_ASSET = Path(__file__).resolve().parent / "data" / "body_hm08.npz"
VERTEX_PRESETS = {"27k": 27393, "20k": 20544, "13k": 13695}
"""The paper's three body sizes by name; ``vertices`` anywhere accepts a name or a count."""
MIN_VERTICES = 500
MAX_VERTICES = 200_000
"""Accepted vertex counts are ``MIN_VERTICES``..``MAX_VERTICES`` (the paper's largest body has
27,393); the sampler holds 4 candidates per vertex and their neighbour lists in memory."""
MARKER_NAMES = (
    "pelvis", "thorax", "head",
    "lshoulder", "lelbow", "lwrist", "rshoulder", "relbow", "rwrist",
    "lhip", "lknee", "lankle", "rhip", "rknee", "rankle",
)

# marker -> (joint it rides on, the rest point it sits at: a joint's pivot or an asset landmark);
# the 12 limb markers, lshoulder..rankle, sit on the pivots of LShoulder..RAnkle.
_MARKER_LAYOUT = {
    "pelvis": ("Root", "Root"), "thorax": ("UpperSpine", "Neck"), "head": ("Neck", "head_centre"),
    **{name: (joint, joint) for name, joint in zip(MARKER_NAMES[3:], JOINTS[4:], strict=True)},
}

#: Skin markers, as HumanEva-I's mocap carries them beside the joints: name -> (joint whose pivot
#: anchors it, offset of the anchor (m), outward direction); the marker is the skin vertex near the
#: anchor furthest outward (:func:`skin_marker_vertices`), on the subject's surface and the tracker's.
SKIN_MARKERS = {
    "STRN": ("UpperSpine", (0, 0, 0.12), (0, -1, 0)), "C7": ("Neck", (0, 0, 0), (0, 1, 0)),
    "LASI": ("LHip", (0, 0, 0.08), (0, -1, 0)), "RASI": ("RHip", (0, 0, 0.08), (0, -1, 0)),
    "LKNE": ("LKnee", (0, 0, 0), (1, 0, 0)), "RKNE": ("RKnee", (0, 0, 0), (-1, 0, 0)),
    "LHEE": ("LAnkle", (0, 0, 0), (0, 1, 0)), "RHEE": ("RAnkle", (0, 0, 0), (0, 1, 0)),
}

# Segment lengths: measurement -> (joint whose segment stretches, the joint at its far end) per side.
_LENGTHS = {
    "upper_arm": (("LShoulder", "LElbow"), ("RShoulder", "RElbow")),
    "forearm": (("LElbow", "LWrist"), ("RElbow", "RWrist")),
    "thigh": (("LHip", "LKnee"), ("RHip", "RKnee")),
    "shank": (("LKnee", "LAnkle"), ("RKnee", "RAnkle")),
}
# Widths: measurement -> (joint whose segment widens along X, the left and right joints it spaces).
_WIDTHS = {"shoulder_width": ("UpperSpine", "LShoulder", "RShoulder"), "hip_width": ("Root", "LHip", "RHip")}
# Asset landmarks a subject's scaling carries, with the joint whose segment they belong to.
_LANDMARK_JOINT = {"head_centre": "Neck", "lknuckle": "LWrist", "rknuckle": "RWrist"}
_ARMS = (("LShoulder", "LElbow", "LWrist", "lknuckle"), ("RShoulder", "RElbow", "RWrist", "rknuckle"))


@dataclass(frozen=True)
class Subject:
    """Body measurements in metres; ``None`` keeps the mesh's own proportion.

    ``height`` is the standing height (floor to the top of the head) after every other
    measurement is applied; the others are distances between rest joint pivots: ``upper_arm``
    shoulder-elbow, ``forearm`` elbow-wrist, ``thigh`` hip-knee, ``shank`` knee-ankle (both sides),
    ``shoulder_width`` and ``hip_width`` left-right pivot distances.
    """

    height: float | None = None
    upper_arm: float | None = None
    forearm: float | None = None
    thigh: float | None = None
    shank: float | None = None
    shoulder_width: float | None = None
    hip_width: float | None = None

    def __post_init__(self):
        for field in fields(self):
            value = getattr(self, field.name)
            if value is None:
                continue
            low, high = _measurement_range(field.name)
            if isinstance(value, bool) or not isinstance(value, int | float) or not low <= value <= high:
                raise MmocapError(f"must be a length in metres within {low}..{high}, got {value!r}", source=field.name)
            object.__setattr__(self, field.name, float(value))

    @classmethod
    def from_mapping(cls, data: Mapping, source: str | Path | None = None) -> Subject:
        """Build from a mapping such as ``{"height": 1.78, "thigh": 0.45}``; unknown keys are an error."""
        if not isinstance(data, Mapping):
            raise MmocapError(f"a subject must be a mapping of measurements, got {type(data).__name__}", source=source)
        known = [field.name for field in fields(cls)]
        unknown = sorted(str(key) for key in data if key not in known)
        if unknown:
            message = f"unknown subject measurement(s) {', '.join(unknown)}; known: {', '.join(known)}"
            raise MmocapError(message, source=source)
        try:
            return cls(**data)
        except MmocapError as error:
            raise MmocapError(str(error), source=source) from None


def _measurement_range(name: str) -> tuple[float, float]:
    """Accepted values of a :class:`Subject` measurement, metres."""
    return (0.5, 2.5) if name == "height" else (0.03, 1.5)


def _measurement_type(name: str):
    """The pydantic type of one measurement: a number within its range."""
    low, high = _measurement_range(name)
    return Annotated[float, Field(ge=low, le=high, strict=True)]  # strict: no bools, no strings


Measurements = TypedDict("Measurements", {field.name: _measurement_type(field.name) for field in fields(Subject)}, total=False)
Measurements.__pydantic_config__ = ConfigDict(extra="forbid")
"""The :class:`Subject` measurements as a config gives them (``body.measurements``): a plain dict
that pydantic validates key by key, so an error names the key (``body.measurements.thigh: ...``)."""


def load_subject_yaml(path: str | Path) -> Subject:
    """Read a :class:`Subject` from a YAML mapping such as ``{height: 1.78, thigh: 0.45}``."""
    path = Path(path)
    try:
        data = yaml.safe_load(path.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, yaml.YAMLError) as error:
        raise MmocapError(f"cannot read subject measurements: {error}", source=path) from None
    return Subject.from_mapping({} if data is None else data, source=path)


@dataclass(frozen=True)
class _Articulated:
    """The skeleton and markers shared by :class:`BodyModel` and :class:`SkinnedMesh`.

    Attributes
    ----------
    rest_pivots : (16, 3) float64
        Rest joint pivots, metres, feet on z = 0.
    offsets : (16, 3) float64
        ``rest_pivots[j] - rest_pivots[parent[j]]`` (Root: its rest pivot).
    frames : (16, 3, 3) float64
        Joint rest frames ``F_j`` (columns = local axes in world coordinates), proper rotations.
    marker_names : tuple of 15 str
        :data:`MARKER_NAMES`, the HumanEva joints.
    marker_joint : (15,) int64
        Joint each marker rides on.
    marker_local : (15, 3) float64
        Marker position relative to that joint's rest pivot.
    """

    rest_pivots: np.ndarray
    offsets: np.ndarray
    frames: np.ndarray
    marker_names: tuple[str, ...]
    marker_joint: np.ndarray
    marker_local: np.ndarray

    def markers(self, poses) -> np.ndarray:
        """World marker positions, metres.

        Parameters
        ----------
        poses : (P, 51) float64, or one (51,) pose

        Returns
        -------
        (P, 15, 3) float64, or (15, 3) for a single pose
        """
        single = np.ndim(poses) == 1
        transforms = forward_kinematics(validate_poses(poses), self.offsets, self.frames)[:, self.marker_joint]
        world = np.einsum("pmab,mb->pma", transforms[..., :3, :3], self.marker_local) + transforms[..., :3, 3]
        return world[0] if single else world

    def _joint_transforms(self, pose) -> np.ndarray:
        """``G_j`` (16, 4, 4) of one pose, checked to be a single (51,) vector."""
        if np.shape(pose) != (N_PARAMS,):
            raise MmocapError(f"pose must have shape ({N_PARAMS},), got {np.shape(pose)}", source="pose")
        return forward_kinematics(validate_poses(pose, "pose"), self.offsets, self.frames)[0]


@dataclass(frozen=True)
class BodyModel(_Articulated):
    """The tracker's body: N vertices evenly spread over the skin, grouped by joint (read-only arrays).

    Attributes
    ----------
    vx, vy, vz : (N,) float32
        Vertex positions relative to their joint's rest pivot; vertices of joint j are
        ``joint_start[j]:joint_start[j + 1]``.
    nx, ny, nz : (N,) float32
        Outward unit normals in the same (rest, world-aligned) frame.
    ndotv : (N,) float32
        ``n · v`` per vertex, for back-face culling.
    joint_start : (17,) int64
    patch_side : (16,) float64
        Eq. 4's ``l_r`` per joint, metres.

    Plus the skeleton and marker fields of ``_Articulated``.
    """

    vx: np.ndarray
    vy: np.ndarray
    vz: np.ndarray
    nx: np.ndarray
    ny: np.ndarray
    nz: np.ndarray
    ndotv: np.ndarray
    joint_start: np.ndarray
    patch_side: np.ndarray

    @property
    def n_vertices(self) -> int:
        return int(self.vx.shape[0])

    def vertices_world(self, pose) -> np.ndarray:
        """World positions ``(N, 3) float64`` of the vertices for one pose ``(51,) float64``."""
        transforms = self._joint_transforms(pose)
        local = np.stack([self.vx, self.vy, self.vz], axis=1).astype(np.float64)
        world = np.empty_like(local)
        for j in range(N_JOINTS):
            block = slice(self.joint_start[j], self.joint_start[j + 1])
            world[block] = local[block] @ transforms[j, :3, :3].T + transforms[j, :3, 3]
        return world


@dataclass(frozen=True)
class SkinnedMesh(_Articulated):
    """The full-resolution skin with linear blend skinning, for the synthetic renderer (read-only arrays).

    Attributes
    ----------
    rest_vertices : (V, 3) float64
        Rest positions, world frame, metres.
    faces : (T, 3) int32
        Triangles, counter-clockwise seen from outside.
    weight_joint : (V, 4) int64
        The 4 joints each vertex follows.
    weight_value : (V, 4) float64
        Their weights; rows sum to 1.

    Plus the skeleton and marker fields of ``_Articulated``.
    """

    rest_vertices: np.ndarray
    faces: np.ndarray
    weight_joint: np.ndarray
    weight_value: np.ndarray

    def pose(self, pose) -> np.ndarray:
        """Skinned world vertices ``(V, 3) float64`` for one pose ``(51,) float64``.

        ``v_world = sum_k w_k G_{j_k} [v_rest - pivot_{j_k}, 1]``.
        """
        transforms = self._joint_transforms(pose)
        # G_j @ Trans(-pivot_j), blended per vertex: one (3, 4) matrix per vertex.
        skinning = transforms[:, :3, :].copy()
        skinning[:, :, 3] -= np.einsum("jab,jb->ja", transforms[:, :3, :3], self.rest_pivots)
        blended = np.einsum("vk,vkab->vab", self.weight_value, skinning[self.weight_joint])
        return np.einsum("vab,vb->va", blended[:, :, :3], self.rest_vertices) + blended[:, :, 3]


def skin_marker_vertices(mesh: SkinnedMesh) -> np.ndarray:
    """Vertex indices ``(8,) int64`` of the :data:`SKIN_MARKERS` on ``mesh``'s rest surface, in their order."""
    rest = mesh.rest_vertices
    out = []
    for joint, offset, direction in SKIN_MARKERS.values():
        anchor = mesh.rest_pivots[JOINTS.index(joint)] + offset
        near = np.flatnonzero(np.linalg.norm(rest - anchor, axis=1) < 0.12)
        out.append(near[np.argmax((rest[near] - anchor) @ np.asarray(direction, float))])
    return np.array(out)


def skeleton_measurements(mesh: _Articulated) -> dict[str, float]:
    """The :class:`Subject` lengths and widths of ``mesh``'s rest skeleton (left side for the
    lengths), metres: what a :class:`Subject` with these values builds."""
    pivots = {name: mesh.rest_pivots[i] for i, name in enumerate(JOINTS)}
    lengths = {name: float(np.linalg.norm(pivots[far_end] - pivots[joint])) for name, ((joint, far_end), _) in _LENGTHS.items()}
    widths = {name: float(np.linalg.norm(pivots[left] - pivots[right])) for name, (_, left, right) in _WIDTHS.items()}
    return lengths | widths


def resolve_vertex_count(vertices) -> int:
    """A vertex count from an int (``MIN_VERTICES``..``MAX_VERTICES``) or a :data:`VERTEX_PRESETS` name."""
    if isinstance(vertices, str):
        if vertices not in VERTEX_PRESETS:
            raise MmocapError(f"unknown vertex preset {vertices!r}; presets: {', '.join(VERTEX_PRESETS)}", source="vertices")
        return VERTEX_PRESETS[vertices]
    if isinstance(vertices, bool) or not isinstance(vertices, int | np.integer):
        raise MmocapError(f"must be an int or a preset name, got {vertices!r}", source="vertices")
    if not MIN_VERTICES <= vertices <= MAX_VERTICES:
        raise MmocapError(f"must be within {MIN_VERTICES}..{MAX_VERTICES}, got {vertices}", source="vertices")
    return int(vertices)


def load_skinned_mesh(subject: Subject | Mapping | None = None, path: str | Path | None = None) -> SkinnedMesh:
    """The full-resolution skinned mesh, fitted to ``subject``.

    Parameters
    ----------
    subject : Subject or mapping, optional
        Measurements (see :class:`Subject`); ``None`` keeps the mesh as built (1.666 m).
    path : path, optional
        Body asset; :data:`DEFAULT_ASSET` when omitted.

    Raises
    ------
    MmocapError
        The asset is missing or unreadable (naming the file), or the subject is invalid.
    """
    return _build_skinned_mesh(_subject(subject), _asset_key(path))


def load_body(vertices=27393, subject: Subject | Mapping | None = None, seed: int = 0,
              path: str | Path | None = None) -> BodyModel:
    """The tracker's body model with exactly ``vertices`` vertices, fitted to ``subject``.

    Parameters
    ----------
    vertices : int or str
        Vertex count (``MIN_VERTICES``..``MAX_VERTICES``) or a :data:`VERTEX_PRESETS` name ("27k", "20k", "13k").
    subject : Subject or mapping, optional
        Measurements (see :class:`Subject`); ``None`` keeps the mesh as built.
    seed : int
        Seed of the surface sampling; the same arguments give an identical body.
    path : path, optional
        Body asset; :data:`DEFAULT_ASSET` when omitted.

    Returns
    -------
    BodyModel
        Cached per argument set: repeated calls return the same read-only object.

    Raises
    ------
    MmocapError
        Bad arguments, or a missing or unreadable asset (naming the file).
    """
    if isinstance(seed, bool) or not isinstance(seed, int | np.integer) or seed < 0:
        raise MmocapError(f"must be a non-negative int, got {seed!r}", source="seed")
    return _build_body(resolve_vertex_count(vertices), _subject(subject), int(seed), _asset_key(path))


def _subject(subject) -> Subject:
    if subject is None:
        return Subject()
    if isinstance(subject, Subject):
        return subject
    return Subject.from_mapping(subject, source="subject")


def _asset_key(path) -> str:
    return str(Path(DEFAULT_ASSET if path is None else path).resolve())


@dataclass(frozen=True)
class _Asset:
    """The body asset's arrays (float64), or a subject's rescaled copy: skin, skinning, skeleton."""

    vertices: np.ndarray  # (V, 3)
    faces: np.ndarray  # (T, 3) int64
    weight_joint: np.ndarray  # (V, 4) int64
    weight_value: np.ndarray  # (V, 4)
    pivots: np.ndarray  # (16, 3)
    landmarks: dict[str, np.ndarray]  # the points of _LANDMARK_JOINT, (3,) each


@lru_cache(maxsize=4)
def _read_asset(path: str) -> _Asset:
    if not Path(path).is_file():
        raise MmocapError("body asset not found (rebuild it with scripts/build_body_asset.py)", source=path)
    try:
        # Opened here, not by np.load, which leaves its own file open when the archive is corrupt.
        with open(path, "rb") as file, np.load(file, allow_pickle=False) as data:
            arrays = {key: data[key] for key in data.files}
        asset = _Asset(
            vertices=arrays["vertices"].astype(np.float64),
            faces=arrays["faces"].astype(np.int64),
            weight_joint=arrays["weight_joint"].astype(np.int64),
            # Renormalised in float64: float32 rows miss 1 by ~1e-7, which would shift the rest pose.
            weight_value=_normalised_rows(arrays["weight_value"].astype(np.float64)),
            pivots=arrays["joint_pivots"].astype(np.float64),
            landmarks={
                name: point
                for name, point in zip(arrays["landmark_names"].tolist(), arrays["landmark_points"].astype(np.float64))
                if name in _LANDMARK_JOINT
            },
        )
        joint_names = tuple(arrays["joint_names"].tolist())
    except (OSError, ValueError, EOFError, KeyError, zipfile.BadZipFile, pickle.UnpicklingError) as error:
        raise MmocapError(f"unreadable body asset ({type(error).__name__}: {error})", source=path) from None
    problem = _asset_problem(asset, joint_names)
    if problem:
        raise MmocapError(f"corrupt body asset: {problem}", source=path)
    return asset


def _asset_problem(asset: _Asset, joint_names: tuple) -> str | None:
    """What is wrong with a loaded asset, or None."""
    n = len(asset.vertices)
    if joint_names != JOINTS:
        return f"joint names {joint_names} differ from the skeleton's"
    if asset.vertices.ndim != 2 or asset.vertices.shape[1] != 3 or n < 4:
        return f"vertices have shape {asset.vertices.shape}"
    if asset.faces.ndim != 2 or asset.faces.shape[1] != 3 or len(asset.faces) == 0:
        return f"faces have shape {asset.faces.shape}"
    if asset.faces.min() < 0 or asset.faces.max() >= n:
        return "faces are not (T, 3) indices of the vertices"
    if asset.weight_joint.shape != (n, 4) or asset.weight_value.shape != (n, 4):
        return "skinning weights are not (V, 4)"
    if asset.weight_joint.min() < 0 or asset.weight_joint.max() >= N_JOINTS:
        return "skinning names a joint out of range"
    if not np.allclose(asset.weight_value.sum(axis=1), 1.0, atol=1e-4):
        return "skinning weights do not sum to 1"
    if asset.pivots.shape != (N_JOINTS, 3):
        return f"joint pivots have shape {asset.pivots.shape}"
    missing = set(_LANDMARK_JOINT) - set(asset.landmarks)
    if missing or any(point.shape != (3,) for point in asset.landmarks.values()):
        return f"landmarks {sorted(_LANDMARK_JOINT)} are missing or not 3-vectors"
    if not all(np.all(np.isfinite(a)) for a in (asset.vertices, asset.weight_value, asset.pivots)):
        return "non-finite values"
    return None


def _fit_subject(asset: _Asset, subject: Subject) -> _Asset:
    """The asset scaled to ``subject``'s measurements, feet back on z = 0.

    With the length measurements fixed in metres the height is affine in the overall scale
    (as long as the same vertices stay highest and lowest), so secant steps match it exactly.
    """
    if subject == Subject():
        return asset
    if subject.height is None:
        return _scaled(asset, subject, 1.0)
    target = subject.height
    previous_scale = target / _height(asset.vertices)
    previous_height = _height(_scaled(asset, subject, previous_scale).vertices)
    scale = previous_scale * target / previous_height
    for _ in range(8):
        if not 0 < scale < 10:
            break
        fitted = _scaled(asset, subject, scale)
        height = _height(fitted.vertices)
        if abs(height - target) < 1e-9:
            return fitted
        slope = (height - previous_height) / (scale - previous_scale)
        previous_scale, previous_height = scale, height
        scale += (target - height) / slope
    raise MmocapError(f"the limb measurements do not fit a height of {target} m", source="subject")


def _scaled(asset: _Asset, subject: Subject, scale: float) -> _Asset:
    """The asset with each joint's segment mapped by ``S_j(p) = pivot'_j + A_j (p - pivot_j)``.

    A child's new pivot is its parent's map of its old pivot; each skin vertex takes the
    skinning-weighted blend of its joints' maps, so the skin stays smooth across the joints.
    """
    maps = _segment_maps(asset.pivots, subject, scale)
    pivots = np.empty_like(asset.pivots)
    pivots[0] = scale * asset.pivots[0]
    for j in range(1, N_JOINTS):  # parents precede their children in JOINTS
        parent = PARENTS[j]
        pivots[j] = pivots[parent] + maps[parent] @ (asset.pivots[j] - asset.pivots[parent])

    def carry(points: np.ndarray, joints: np.ndarray) -> np.ndarray:
        return pivots[joints] + np.einsum("nab,nb->na", maps[joints], points - asset.pivots[joints])

    vertices = sum(
        weight[:, None] * carry(asset.vertices, joints)
        for weight, joints in zip(asset.weight_value.T, asset.weight_joint.T, strict=True)
    )
    floor = np.array([0.0, 0.0, vertices[:, 2].min()])
    landmarks = {
        name: carry(point[None], np.array([JOINTS.index(_LANDMARK_JOINT[name])]))[0] - floor
        for name, point in asset.landmarks.items()
    }
    return replace(asset, vertices=vertices - floor, pivots=pivots - floor, landmarks=landmarks)


def _segment_maps(pivots: np.ndarray, subject: Subject, scale: float) -> np.ndarray:
    """Linear part ``A_j`` (16, 3, 3) of each segment's map for an overall ``scale``."""
    maps = np.repeat(scale * np.eye(3)[None], N_JOINTS, axis=0)
    for name, segments in _LENGTHS.items():
        length = getattr(subject, name)
        if length is None:
            continue
        for joint, far_end in segments:
            j = JOINTS.index(joint)
            bone = pivots[JOINTS.index(far_end)] - pivots[j]
            rest_length = np.linalg.norm(bone)
            axis = bone / rest_length
            # Stretch along the bone only, keeping the girth: A @ bone has length ``length``.
            maps[j] += (length / rest_length - scale) * np.outer(axis, axis)
    for name, (joint, left, right) in _WIDTHS.items():
        width = getattr(subject, name)
        if width is None:
            continue
        # The mesh is left-right symmetric about x = 0, so widening along X spaces the pair to ``width``.
        rest_width = np.linalg.norm(pivots[JOINTS.index(left)] - pivots[JOINTS.index(right)])
        maps[JOINTS.index(joint)][0, 0] = width / rest_width
    return maps


def _height(vertices: np.ndarray) -> float:
    return float(vertices[:, 2].max() - vertices[:, 2].min())


def _joint_frames(pivots: np.ndarray, landmarks: dict[str, np.ndarray]) -> np.ndarray:
    """Rest frames ``F_j`` (16, 3, 3): identity, except the bone-aligned arm chain (module docstring)."""
    frames = np.repeat(np.eye(3)[None], N_JOINTS, axis=0)
    for shoulder, elbow, wrist, knuckle in _ARMS:
        s, e, w = (pivots[JOINTS.index(name)] for name in (shoulder, elbow, wrist))
        upper_arm, forearm, hand = e - s, w - e, landmarks[knuckle] - w
        # Rotating about upper_arm x forearm turns the forearm further away from the upper arm's
        # direction, i.e. a positive angle flexes the elbow.
        hinge = _unit(np.cross(upper_arm, forearm))
        for joint, bone in ((shoulder, upper_arm), (elbow, forearm), (wrist, hand)):
            x = _unit(bone)
            z = _unit(hinge - (hinge @ x) * x)
            frames[JOINTS.index(joint)] = np.column_stack([x, np.cross(z, x), z])
    return frames


def _articulation(fitted: _Asset) -> dict:
    """The ``_Articulated`` fields of a fitted body."""
    offsets = fitted.pivots - fitted.pivots[PARENTS]
    offsets[0] = fitted.pivots[0]
    points = {**dict(zip(JOINTS, fitted.pivots)), **fitted.landmarks}
    marker_joint = np.array([JOINTS.index(_MARKER_LAYOUT[name][0]) for name in MARKER_NAMES])
    marker_point = np.array([points[_MARKER_LAYOUT[name][1]] for name in MARKER_NAMES])
    return dict(
        rest_pivots=fitted.pivots,
        offsets=offsets,
        frames=_joint_frames(fitted.pivots, fitted.landmarks),
        marker_names=MARKER_NAMES,
        marker_joint=marker_joint,
        marker_local=marker_point - fitted.pivots[marker_joint],
    )


@lru_cache(maxsize=8)
def _build_skinned_mesh(subject: Subject, path: str) -> SkinnedMesh:
    asset = _read_asset(path)
    fitted = _fit_subject(asset, subject)
    return _read_only(
        SkinnedMesh(
            **_articulation(fitted),
            rest_vertices=fitted.vertices,
            faces=asset.faces.astype(np.int32),
            weight_joint=asset.weight_joint,
            weight_value=asset.weight_value,
        )
    )


@lru_cache(maxsize=16)
def _build_body(n: int, subject: Subject, seed: int, path: str) -> BodyModel:
    from mmocap.surface_sampling import vertex_normals

    asset = _read_asset(path)
    triangle, barycentric, joint = _surface_samples(n, seed, path)
    fitted = _fit_subject(asset, subject)
    corners = asset.faces[triangle]
    local = np.einsum("nk,nkd->nd", barycentric, fitted.vertices[corners]) - fitted.pivots[joint]
    normals = _unit(np.einsum("nk,nkd->nd", barycentric, vertex_normals(fitted.vertices, asset.faces)[corners]))
    local, normals = local.astype(np.float32), normals.astype(np.float32)
    ndotv = np.einsum("nd,nd->n", normals.astype(np.float64), local.astype(np.float64)).astype(np.float32)
    counts = np.bincount(joint, minlength=N_JOINTS)
    return _read_only(
        BodyModel(
            **_articulation(fitted),
            vx=local[:, 0].copy(), vy=local[:, 1].copy(), vz=local[:, 2].copy(),
            nx=normals[:, 0].copy(), ny=normals[:, 1].copy(), nz=normals[:, 2].copy(),
            ndotv=ndotv,
            joint_start=np.concatenate([[0], np.cumsum(counts)]).astype(np.int64),
            patch_side=_patch_side(asset, fitted, triangle, joint),
        )
    )


def _patch_side(asset: _Asset, fitted: _Asset, triangle: np.ndarray, joint: np.ndarray) -> np.ndarray:
    """Eq. 4's ``l_r = sqrt(l_t^2 / 2)`` per joint, ``l_t`` the mean triangle side at the sampled density.

    The samples are spread evenly, so each stands for 1/N of the rest skin's area, times its
    triangle's change of area under the subject's scaling. A triangulation of n points over an
    area a has about 2n triangles (Euler's formula), so near-equilateral ones have side
    ``l_t = sqrt(2 a / (sqrt(3) n))``.
    """
    from mmocap.surface_sampling import triangle_areas

    rest_area = triangle_areas(asset.vertices, asset.faces)
    area_change = triangle_areas(fitted.vertices, asset.faces)[triangle] / rest_area[triangle]
    part_area = rest_area.sum() / len(triangle) * np.bincount(joint, weights=area_change, minlength=N_JOINTS)
    mean_side = np.sqrt(2.0 * part_area / (math.sqrt(3.0) * np.bincount(joint, minlength=N_JOINTS)))
    return mean_side / math.sqrt(2.0)


@lru_cache(maxsize=8)
def _surface_samples(n: int, seed: int, path: str) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``n`` points spread evenly over the rest skin, grouped by joint.

    Returns the triangle (N,) int64 and barycentric coordinates (N, 3) float64 of each point, and
    its joint (N,) int64 (largest interpolated skinning weight), sorted by joint and, within a
    joint, by triangle, which keeps neighbouring vertices close in memory.
    """
    from mmocap.surface_sampling import even_samples

    asset = _read_asset(path)
    vertices, faces = asset.vertices, asset.faces
    triangle, barycentric = even_samples(vertices, faces, n, seed)
    dense = np.zeros((len(vertices), N_JOINTS))
    np.add.at(dense, (np.arange(len(vertices))[:, None], asset.weight_joint), asset.weight_value)
    joint = np.argmax(np.einsum("nk,nkj->nj", barycentric, dense[faces[triangle]]), axis=1)
    empty = [JOINTS[j] for j in np.flatnonzero(np.bincount(joint, minlength=N_JOINTS) == 0)]
    if empty:
        raise MmocapError(f"{n} leave joint(s) {', '.join(empty)} without a vertex; ask for more", source="vertices")
    order = np.lexsort((triangle, joint))
    return _frozen(triangle[order]), _frozen(barycentric[order]), _frozen(joint[order])


def _normalised_rows(weights: np.ndarray) -> np.ndarray:
    return weights / weights.sum(axis=1, keepdims=True)


def _unit(vectors: np.ndarray) -> np.ndarray:
    return vectors / np.linalg.norm(vectors, axis=-1, keepdims=True)


def _frozen(array: np.ndarray) -> np.ndarray:
    array.flags.writeable = False
    return array


def _read_only(model):
    """``model`` with all its array fields made read-only: cached models are shared between callers."""
    for field in fields(model):
        value = getattr(model, field.name)
        if isinstance(value, np.ndarray):
            value.flags.writeable = False
    return model
