"""Qualisys Track Manager calibrations (``.qca.txt``): the cameras of a Qualisys export, read as
Pose2Sim reads them.

The file is XML: ``<calibration><cameras><camera serial=... model=...>`` with, per camera,

- ``fov_video left right top bottom``: the video image's pixel rectangle on the sensor (inclusive),
  so the image is ``right - left + 1`` by ``bottom - top + 1`` pixels;
- ``intrinsic``: ``focalLengthU/V`` and ``centerPointU/V`` in the sensor's sub-pixel units, 64 to a
  pixel (``sensorMaxU`` is 64 times the sensor's last column), the principal point counted from
  the sensor's corner (hence minus ``fov_video``'s ``left``/``top`` in the image); the distortion
  ``radialDistortion1/2`` and ``tangentalDistortion1/2``, which Pose2Sim also divides by 64 (and
  this reader with it, so that both give the same cameras; ``radialDistortion3`` is ignored as
  Pose2Sim does);
- ``transform r11 .. r33 x y z``: the camera's pose in the world, the position in millimetres; the
  rows ``(r11 r12 r13)``... are the camera axes in world coordinates, for a camera that looks along
  its -z with y up: OpenCV's camera turns that one by 180 degrees about x (``y``, ``z`` flipped).

So ``K = [[fu, 0, cu], [0, fv, cv], [0, 0, 1]]`` with ``fu = focalLengthU / 64`` and
``cu = centerPointU / 64 - left``, and ``R = diag(1, -1, -1) @ M``, ``t = -R @ (x, y, z) / 1000``
with ``M`` the matrix of rows ``(r11 r12 r13), (r21 r22 r23), (r31 r32 r33)``. Only video cameras
(``model`` naming video, or ``none`` as Pose2Sim's own exports write) are kept when the file has
any; cameras are ordered by natural order of their ``serial``, their names.
"""

from __future__ import annotations

import re
import xml.etree.ElementTree as ElementTree
from pathlib import Path

import numpy as np

from mmocap.camera import Camera
from mmocap.errors import MmocapError

#: Sub-pixel units per pixel of a Qualisys sensor.
SUBPIXELS = 64.0
#: OpenCV's camera axes from a Qualisys camera's: 180 degrees about x.
_FLIP = np.diag([1.0, -1.0, -1.0])
_INTRINSIC = ("focalLengthU", "focalLengthV", "centerPointU", "centerPointV", "radialDistortion1", "radialDistortion2",
              "tangentalDistortion1", "tangentalDistortion2")
_TRANSFORM = ("r11", "r12", "r13", "r21", "r22", "r23", "r31", "r32", "r33", "x", "y", "z")
_FOV = ("left", "right", "top", "bottom")


def natural_key(name: str) -> list:
    """Sort key that orders ``cam2`` before ``cam10``."""
    return [int(part) if part.isdigit() else part.lower() for part in re.split(r"(\d+)", name)]


def _numbers(element, names: tuple[str, ...], where: str, path: Path) -> dict[str, float]:
    if element is None:
        raise MmocapError(f"{where} is missing", source=path)
    values = {}
    for name in names:
        text = element.get(name)
        if text is None:
            raise MmocapError(f"{where} has no attribute {name!r}", source=path)
        try:
            values[name] = float(text)
        except ValueError:
            raise MmocapError(f"{where}.{name} is not a number: {text!r}", source=path) from None
        if not np.isfinite(values[name]):
            raise MmocapError(f"{where}.{name} is not finite: {text!r}", source=path)
    return values


def read_qualisys(path: str | Path) -> list[Camera]:
    """Read a Qualisys ``.qca.txt`` calibration (format: the module docstring).

    Returns
    -------
    list of Camera
        Named by their serial, in natural order, translations in metres.

    Raises
    ------
    MmocapError
        Naming the file and the camera's element at fault: not XML, no cameras, a missing or
        non-numeric attribute, a rotation that is not one.
    """
    path = Path(path)
    try:
        root = ElementTree.fromstring(path.read_bytes())
    except FileNotFoundError:
        raise MmocapError("no such calibration file", source=path) from None
    except OSError as error:
        raise MmocapError(f"cannot read calibration: {error.strerror}", source=path) from None
    except ElementTree.ParseError as error:
        raise MmocapError(f"not a Qualisys calibration (XML): {error}", source=path) from None
    elements = root.findall("cameras/camera")
    if root.tag != "calibration" or not elements:
        raise MmocapError("no <calibration><cameras><camera> elements: not a Qualisys .qca.txt", source=path)
    video = [e for e in elements if re.search("video|none", e.get("model", ""), re.IGNORECASE)]
    cameras = []
    for number, element in enumerate(video or elements, start=1):
        name = element.get("serial") or f"camera{number}"
        where = f"camera {name}"
        fov = _numbers(element.find("fov_video"), _FOV, f"{where} fov_video", path)
        intrinsic = _numbers(element.find("intrinsic"), _INTRINSIC, f"{where} intrinsic", path)
        transform = _numbers(element.find("transform"), _TRANSFORM, f"{where} transform", path)
        width, height = fov["right"] - fov["left"] + 1, fov["bottom"] - fov["top"] + 1
        if width < 1 or height < 1 or width != int(width) or height != int(height):
            raise MmocapError(f"{where} fov_video gives a {width:g}x{height:g} image", source=path)
        K = np.array([[intrinsic["focalLengthU"] / SUBPIXELS, 0.0, intrinsic["centerPointU"] / SUBPIXELS - fov["left"]],
                      [0.0, intrinsic["focalLengthV"] / SUBPIXELS, intrinsic["centerPointV"] / SUBPIXELS - fov["top"]],
                      [0.0, 0.0, 1.0]])
        dist = np.array([intrinsic[key] / SUBPIXELS for key in _INTRINSIC[4:]] + [0.0])
        rows = np.array([transform[key] for key in _TRANSFORM[:9]]).reshape(3, 3)
        u, _, vt = np.linalg.svd(rows)  # files print rotations to ~16 digits: snap to the nearest rotation
        rotation = _FLIP @ (u @ vt)
        position = np.array([transform["x"], transform["y"], transform["z"]]) / 1000.0
        if np.abs(u @ vt - rows).max() > 1e-3:
            raise MmocapError(f"{where} transform r11..r33 is not a rotation", source=path)
        try:
            cameras.append(Camera(name, K, dist, rotation, -rotation @ position, int(width), int(height), True))
        except MmocapError as error:  # the Camera's own check, which names the camera already
            raise MmocapError(str(error), source=path) from None
    names = [cam.name for cam in cameras]
    twice = sorted({n for n in names if names.count(n) > 1})
    if twice:
        raise MmocapError(f"camera serials must be distinct; {', '.join(twice)} appear more than once", source=path)
    return sorted(cameras, key=lambda cam: natural_key(cam.name))
