"""The bounds a calibration's cameras keep (the readers of :mod:`mmocap.calib` apply them to every
reader's cameras), each sane for any real camera and far from the numbers that made a camera
silently see nothing (``fx = 1e300``, ``k1 = 1e6``, a camera 1 km away) or failed later in
numerical code (a rotation of ``1e300``, ``fx = 1e-300``).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from pathlib import Path

import cv2
import numpy as np

from mmocap.camera import Camera
from mmocap.errors import MmocapError

SNAP_TOLERANCE = 1e-3
"""Largest entry-wise distance of a file's rotation matrix from a rotation that is snapped to it."""
IMAGE_SIDE_RANGE = (1, 20_000)
"""Image widths and heights a calibration may give, pixels."""
FOCAL_RANGE = (0.1, 100.0)
"""Focal lengths, as multiples of the image's larger side."""
SKEW_LIMIT = 1.0
"""Largest skew coefficient ``|K[0, 1] / fx|`` (real cameras: 0)."""
DISTORTION_LIMITS = {"k1": 10.0, "k2": 100.0, "p1": 1.0, "p2": 1.0, "k3": 1000.0}
"""Largest magnitude of each of OpenCV's distortion coefficients (real lenses: ``|k1| < 1``)."""
ROTATION_VECTOR_LIMIT = 2 * math.pi
"""Longest Rodrigues rotation vector (its length is the angle in radians)."""
MAX_CAMERA_DISTANCE = 100.0
"""Farthest a camera centre may lie from the world origin, metres (no capture volume is 100 m across)."""


def check_distinct_names(cameras: Sequence[Camera], source: str | Path) -> list[Camera]:
    """``cameras`` as a list if no two share a name; MmocapError naming ``source`` and the name if
    two do (one would replace the other's file or entry)."""
    seen: dict[str, int] = {}
    for number, cam in enumerate(cameras, start=1):
        if cam.name in seen:
            raise MmocapError(f"cameras {seen[cam.name]} and {number} are both named {cam.name!r}; each camera needs a name "
                              "of its own", source=source)
        seen[cam.name] = number
    return list(cameras)


def rotation_of_vector(rvec: np.ndarray, field: str, path: Path) -> np.ndarray:
    """The rotation matrix of a Rodrigues vector no longer than :data:`ROTATION_VECTOR_LIMIT`."""
    with np.errstate(over="ignore"):  # a vector of 1e300 overflows its length; its largest entry tells as much
        angle = float(np.linalg.norm(rvec))
    angle = angle if math.isfinite(angle) else float(np.abs(rvec).max())
    if not angle <= ROTATION_VECTOR_LIMIT:
        raise MmocapError(f"field '{field}' is a rotation of {angle:.6g} radians, more than a turn "
                          f"({ROTATION_VECTOR_LIMIT:.4f}): is it in degrees?", source=path)
    return cv2.Rodrigues(np.asarray(rvec, dtype=np.float64))[0]


def bounds_problem(K: np.ndarray, dist: np.ndarray, R: np.ndarray, t: np.ndarray, width: int, height: int) -> str | None:
    """Why a camera's numbers are absurd (the module docstring's bounds), else None."""
    low, high = IMAGE_SIDE_RANGE
    for side, value in (("width", width), ("height", height)):
        if not low <= value <= high:
            return f"{side} {value} px is outside {low}..{high}"
    side = max(width, height)
    for field, focal in (("fx", K[0, 0]), ("fy", K[1, 1])):
        if not FOCAL_RANGE[0] * side <= focal <= FOCAL_RANGE[1] * side:
            return (f"focal lengths must lie within {FOCAL_RANGE[0]:g}..{FOCAL_RANGE[1]:g} times the image's larger side "
                    f"({FOCAL_RANGE[0] * side:g}..{FOCAL_RANGE[1] * side:g} px), got {field} = {focal:.6g}")
    if abs(K[0, 1]) > SKEW_LIMIT * K[0, 0]:
        return f"skew {K[0, 1]:.6g} px is more than {SKEW_LIMIT:g} x fx"
    for field, centre, extent in (("cx", K[0, 2], width), ("cy", K[1, 2], height)):
        if not -extent <= centre <= 2 * extent:
            return f"principal point {field} = {centre:.6g} px lies more than an image size ({extent} px) outside the image"
    for (field, limit), value in zip(DISTORTION_LIMITS.items(), dist):
        if abs(value) > limit:
            return f"distortion {field} = {value:.6g} is beyond +-{limit:g} (real lenses: |k1| < 1)"
    if np.abs(R).max() > 1.0 + SNAP_TOLERANCE:
        return f"singular/non-rotation R (an entry is {np.abs(R).max():.6g}; a rotation's are within -1..1)"
    distance = float(np.linalg.norm(R.T @ t))
    if distance > MAX_CAMERA_DISTANCE:
        return (f"the camera centre lies {distance:.6g} m from the world origin, more than {MAX_CAMERA_DISTANCE:g} m "
                "(are the translations in millimetres?)")
    return None
