"""Realism knobs of the synthetic generator: a subject that is not the tracker's model, and
calibrations handed to the tracker with the error real ones have.

With every knob off (the default) a synthetic subject is the tracker's own template at the
subject's measurements, seen through exactly the cameras the tracker is given; that is what the
published figures were measured on. The knobs take the tracker's advantages away one by one:

``subject_mismatch`` (0 off; 1 the typical amount, up to 2)
    The rendered subject's segment lengths differ from the template's proportions (3 % per
    segment at 1), its limbs and trunk are thicker or thinner (8 % girth per segment), it wears
    loose clothing (the shirt stands 1.5 cm off the skin, the trousers 2 cm) and has hair (1.5 cm
    over the scalp). The tracker is told only what a user would measure: the height to the
    centimetre and the subject's listed segment lengths with a 1 cm tape error.
``calibration_error_px`` (0 off)
    The ``.cal`` files the tracker reads are the true cameras moved by a small rotation, a few
    millimetres, a focal-length and principal-point error, scaled so that points of the capture
    volume reproject this many pixels (RMS, at the video's resolution) from where the true camera
    sees them. The videos are rendered with the true cameras, kept in ``Calibration_Data/true/``.

The skin markers of the ground truth sit on the subject's skin (lengths and girth changed, under
the clothes), as motion-capture markers do.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping, Sequence

import cv2
import numpy as np

from mmocap.body import SkinnedMesh, Subject, load_skinned_mesh, skeleton_measurements
from mmocap.camera import Camera
from mmocap.datasets import raster
from mmocap.errors import MmocapError
from mmocap.skeleton import JOINTS, PARENTS

#: Per-segment spreads at ``subject_mismatch`` 1: length (relative), girth (relative), tape error (m).
LENGTH_SPREAD, GIRTH_SPREAD, TAPE_ERROR = 0.03, 0.08, 0.01
#: How far clothing and hair stand off the skin at ``subject_mismatch`` 1, metres.
SHIRT_OFFSET, TROUSERS_OFFSET, HAIR_OFFSET = 0.015, 0.02, 0.015
MAX_MISMATCH, MAX_CALIBRATION_PX = 2.0, 20.0
#: Shares of a calibration error, in the units of one "step" before it is scaled to the target:
#: rotation (rad), camera centre (m), focal length (relative), principal point (px at 640 wide).
_ROTATION_STEP, _CENTRE_STEP, _FOCAL_STEP, _CENTRE_PX_STEP = np.radians(0.1), 0.003, 0.002, 0.5


@dataclasses.dataclass(frozen=True)
class Realism:
    """The knobs of one synthetic subject folder (all 0: today's sequences)."""

    subject_mismatch: float = 0.0
    calibration_error_px: float = 0.0

    def __post_init__(self):
        for name, high in (("subject_mismatch", MAX_MISMATCH), ("calibration_error_px", MAX_CALIBRATION_PX)):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int | float) or not 0.0 <= value <= high:
                raise MmocapError(f"must be a number within 0..{high:g}, got {value!r}", source=name)
            object.__setattr__(self, name, float(value))

    @property
    def active(self) -> bool:
        return self.subject_mismatch > 0 or self.calibration_error_px > 0

    def folder_name(self) -> str:
        """The sub-folder of a dataset root that holds sequences made with these knobs."""
        return f"realism-mismatch{self.subject_mismatch:g}-calib{self.calibration_error_px:g}px"

    def settings(self) -> dict:
        """What the subject folder's ``synthetic.yaml`` records (nothing when every knob is off)."""
        return dataclasses.asdict(self) if self.active else {}


NO_REALISM = Realism()
"""Every knob off: the sequences the published figures were measured on."""


def body_regions(mesh: SkinnedMesh, sleeves: bool) -> dict[str, np.ndarray]:
    """Boolean masks ``(V,)`` of the rest surface: ``trousers``, ``shoes``, ``skin``, ``hair`` and ``shirt`` (the rest)."""
    rest = mesh.rest_vertices
    dominant = mesh.weight_joint[np.arange(rest.shape[0]), np.argmax(mesh.weight_value, axis=1)]
    j = {name: i for i, name in enumerate(JOINTS)}
    pivots = mesh.rest_pivots
    legs = np.isin(dominant, [j[n] for n in ("LHip", "RHip", "LKnee", "RKnee", "LAnkle", "RAnkle")])
    waist = pivots[j["Root"], 2] + 0.04
    trousers = legs | ((dominant == j["Root"]) & (rest[:, 2] < waist))
    shoes = legs & (rest[:, 2] < pivots[j["LAnkle"], 2] + 0.03)
    skin = np.isin(dominant, [j["Neck"], j["LWrist"], j["RWrist"]])
    if not sleeves:
        skin |= np.isin(dominant, [j["LElbow"], j["RElbow"]])
    top = rest[:, 2].max()
    head_centre = pivots[j["Neck"], 2] + 0.6 * (top - pivots[j["Neck"], 2])
    behind_neck = (rest[:, 1] > pivots[j["Neck"], 1] + 0.02) & (rest[:, 2] > head_centre)
    hair = (dominant == j["Neck"]) & ((rest[:, 2] > top - 0.07) | behind_neck)
    # Later regions win, in the order the clothes are put on: trousers, shoes, skin, hair.
    trousers &= ~shoes
    skin &= ~hair
    return {"shirt": ~(trousers | shoes | skin | hair), "trousers": trousers, "shoes": shoes, "skin": skin, "hair": hair}


def _girth_offsets(mesh: SkinnedMesh, girth: np.ndarray) -> np.ndarray:
    """Displacements ``(V, 3)`` that scale each segment's flesh about its bone axis by ``girth (16,)``.

    Each of a vertex's four skinning joints pulls it by its own factor about its own axis, blended
    by the skinning weights, so that neighbouring segments meet without a seam.
    """
    pivots = mesh.rest_pivots
    children = [np.flatnonzero(PARENTS == j) for j in range(len(JOINTS))]
    axes = np.zeros((len(JOINTS), 3))
    for j, kids in enumerate(children):
        if len(kids) == 1:  # a limb: along the bone to the one child
            axis = pivots[kids[0]] - pivots[j]
        elif len(kids) == 0:  # wrists, ankles: the last bone's direction
            axis = pivots[j] - pivots[PARENTS[j]]
        else:  # the pelvis and chest: upright
            axis = np.array([0.0, 0.0, 1.0])
        axes[j] = axis / np.linalg.norm(axis)
    rest = mesh.rest_vertices
    offsets = np.zeros_like(rest)
    for k in range(mesh.weight_joint.shape[1]):
        joint = mesh.weight_joint[:, k]
        relative = rest - pivots[joint]
        radial = relative - np.sum(relative * axes[joint], axis=1, keepdims=True) * axes[joint]
        offsets += mesh.weight_value[:, k, None] * (girth[joint] - 1.0)[:, None] * radial
    return offsets


def mismatched_subject(measurements: Mapping[str, float], sleeves: bool, amount: float,
                       rng: np.random.Generator) -> tuple[SkinnedMesh, SkinnedMesh, dict[str, float]]:
    """A subject that is not the tracker's template.

    Parameters
    ----------
    measurements : mapping
        The subject's listed measurements (``SUBJECTS[...]["measurements"]``), metres.
    sleeves : bool
        Whether the shirt covers the forearms (clothing reaches there).
    amount : float
        ``subject_mismatch``, 0..2.
    rng : numpy.random.Generator

    Returns
    -------
    rendered : SkinnedMesh
        The surface the cameras see: true lengths, girth changed, clothes and hair on.
    skin : SkinnedMesh
        The same body without clothes and hair, where the skin markers sit.
    told : dict
        What the tracker is given (``subject.yaml``): the height to the centimetre and the listed
        segment lengths as a tape measures them.
    """
    template = load_skinned_mesh(Subject.from_mapping(measurements))
    true_lengths = {name: value * float(1.0 + LENGTH_SPREAD * amount * rng.standard_normal())
                    for name, value in skeleton_measurements(template).items()}
    subject = Subject.from_mapping({"height": measurements["height"], **true_lengths})
    mesh = load_skinned_mesh(subject)
    girth = np.clip(1.0 + GIRTH_SPREAD * amount * rng.standard_normal(len(JOINTS)), 0.75, 1.35)
    # Left and right limbs of one person match.
    for left, right in (("LShoulder", "RShoulder"), ("LElbow", "RElbow"), ("LWrist", "RWrist"),
                        ("LHip", "RHip"), ("LKnee", "RKnee"), ("LAnkle", "RAnkle")):
        girth[JOINTS.index(right)] = girth[JOINTS.index(left)]
    skin_vertices = mesh.rest_vertices + _girth_offsets(mesh, girth)
    skin = dataclasses.replace(mesh, rest_vertices=skin_vertices)
    regions = body_regions(skin, sleeves)
    normals = raster.vertex_normals(skin_vertices, np.ascontiguousarray(skin.faces, dtype=np.int32))
    stand_off = amount * (SHIRT_OFFSET * regions["shirt"] + TROUSERS_OFFSET * regions["trousers"]
                          + HAIR_OFFSET * regions["hair"])
    rendered = dataclasses.replace(skin, rest_vertices=skin_vertices + stand_off[:, None] * normals)
    told = {"height": round(float(skin_vertices[:, 2].max() - skin_vertices[:, 2].min()), 2)}
    for name in measurements:
        if name != "height":
            told[name] = round(true_lengths[name] + TAPE_ERROR * amount * float(rng.standard_normal()), 3)
    return rendered, skin, told


def _reprojection_rms(true: Camera, told: Camera, points: np.ndarray) -> float:
    """RMS distance, pixels, between where ``true`` and ``told`` see ``points (N, 3)``."""
    return float(np.sqrt(np.mean(np.sum((true.project(points) - told.project(points)) ** 2, axis=1))))


def _capture_volume(seed: int) -> np.ndarray:
    """Points ``(400, 3)`` of the volume the subject moves in: 1.5 m about the origin, 0-2 m high."""
    rng = np.random.default_rng(seed)
    radius, angle = 1.5 * np.sqrt(rng.uniform(size=400)), rng.uniform(0, 2 * np.pi, 400)
    return np.stack([radius * np.cos(angle), radius * np.sin(angle), rng.uniform(0.0, 2.0, 400)], axis=1)


def _moved(cam: Camera, step: dict, scale: float) -> Camera:
    """``cam`` moved by ``scale`` times one random ``step`` (rotation vector, centre shift, focal, principal point)."""
    R = cv2.Rodrigues(scale * step["rotation"])[0] @ cam.R
    K = cam.K.copy()
    K[:2, :2] *= 1.0 + scale * step["focal"]
    K[:2, 2] += scale * step["centre_px"]
    return dataclasses.replace(cam, K=K, R=R, t=-R @ (cam.center + scale * step["shift"]))


def perturbed_cameras(rig: Sequence[Camera], rms_px: float, rng: np.random.Generator) -> tuple[list[Camera], list[float]]:
    """The cameras handed to the tracker: each true camera moved so that the capture volume
    reprojects ``rms_px`` pixels (RMS) away from where the true camera sees it, and the RMS
    reached per camera."""
    points = _capture_volume(17)
    told, reached = [], []
    for cam in rig:
        axis = rng.standard_normal(3)
        step = {"rotation": _ROTATION_STEP * axis / np.linalg.norm(axis) * abs(rng.standard_normal()),
                "shift": _CENTRE_STEP * rng.standard_normal(3), "focal": _FOCAL_STEP * rng.standard_normal(),
                "centre_px": _CENTRE_PX_STEP * cam.width / 640.0 * rng.standard_normal(2)}
        # The error grows about linearly with the step for steps this small: a few secant updates.
        scale = 1.0
        for _ in range(3):
            rms = _reprojection_rms(cam, _moved(cam, step, scale), points)
            scale *= rms_px / rms if rms > 0 else 1.0
        camera = _moved(cam, step, scale)
        told.append(camera)
        reached.append(round(_reprojection_rms(cam, camera, points), 3))
    return told, reached
