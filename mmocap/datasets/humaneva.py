"""Reader of HumanEva-I sequences, real or synthetic (layout and formats: docs/data.md).

Synchronisation, validity and the 15 joints follow the HumanEva toolkit (Sigal, Brown University:
``sync_stream.m``, ``@mocap_stream/cur_frame.m``, ``MarkerCoord2Xform.m``, ``@body_pose/error.m``):

- each camera's ``.ofs`` holds ``im_st, mc_st, mc_sc``: mocap sample ``mc_st + (image - im_st) * mc_sc``
  (1-based, fractional) is taken at image frame ``image``. The cameras are brought onto one
  synchronised frame count ``k = 1, 2, ...`` exactly as ``sync_stream.m`` does (a per-camera start
  image, one common mocap offset and the mean scaling); frame numbers in this module are those ``k``.
  Frames 1-5 are dropped (HumanEva's first frames are unusable).
- a frame's ground truth interpolates the two mocap samples around its fractional position; the
  frame is invalid (``valid`` False, ``joints`` NaN) when a required marker is all-zero in either
  sample or the position runs past the mocap data.
- real mocap (``.mat`` converted by the toolkit from the ``.c3d``, or the ``.c3d`` itself) carries
  Vicon Plug-in-Gait virtual markers (``PELO``, ``LFEO``, ...: each segment's origin followed by three
  axis points, which the toolkit takes by position as the z, x and y axes, and joint centres such
  as ``LFEP``); the joints are computed from them as ``cur_frame.m`` does, with the shoulder offsets
  of the subject's ``.mp`` file and the torso radius from the ``Static`` trial when present. Synthetic
  mocap stores the 15 joints directly, labelled with their names.
"""

from __future__ import annotations

import contextlib
import dataclasses
import os
import re
import struct
import threading
from collections.abc import Iterator
from collections.abc import Sequence as SequenceOf
from dataclasses import dataclass, field
from pathlib import Path

import cv2
import numpy as np
import scipy.io

from mmocap.body import MARKER_NAMES
from mmocap.calib import read_humaneva_cal
from mmocap.camera import HUMANEVA_CAMERAS, Camera
from mmocap.errors import MmocapError

CAMERAS = HUMANEVA_CAMERAS
FIRST_USABLE_FRAME = 6
MIN_BACKGROUND_FRAMES = 10


@dataclass(frozen=True)
class Mocap:
    """Marker trajectories of one trial.

    Attributes
    ----------
    markers : (M, N, 3) float64
        Millimetres; an all-zero row is a missing marker.
    labels : tuple of str
        The N marker labels, as in the file.
    rate : float or None
        Samples per second, when the file says.
    poses : (M, 51) float64 or None
        True pose vectors (synthetic files only).
    """

    markers: np.ndarray
    labels: tuple[str, ...]
    rate: float | None = None
    poses: np.ndarray | None = None


def read_ofs(path: str | Path) -> tuple[float, float, float]:
    """Read a ``.ofs`` sync file: image start frame, mocap start frame, mocap frames per image frame."""
    path = Path(path)
    try:
        tokens = path.read_text(encoding="utf-8").split()
    except (OSError, UnicodeDecodeError) as error:
        raise MmocapError(f"cannot read sync file: {error.__class__.__name__}", source=path) from None
    if len(tokens) != 3:
        raise MmocapError(
            f"expected 3 numbers (image start, mocap start, mocap frames per image frame), found {len(tokens)}", source=path
        )
    try:
        im_st, mc_st, mc_sc = (float(token) for token in tokens)
    except ValueError:
        raise MmocapError(f"not numbers: {' '.join(tokens)}", source=path) from None
    if not (np.isfinite([im_st, mc_st, mc_sc]).all() and mc_sc > 0):
        raise MmocapError(f"needs finite numbers and a positive scaling, got {im_st} {mc_st} {mc_sc}", source=path)
    return im_st, mc_st, mc_sc


def read_mp(path: str | Path) -> dict[str, float]:
    """Read a Vicon ``.mp`` subject file (``$Name = value`` lines) into a dict."""
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8", errors="replace")
    except OSError as error:
        raise MmocapError(f"cannot read subject parameters: {error.__class__.__name__}", source=path) from None
    return {name: float(value) for name, value in re.findall(r"\$?(\w+)\s*=\s*([-+0-9.eE]+)", text)}


def _strings(value) -> list[str]:
    """Flatten a MATLAB cell/char array as loaded by scipy into a list of stripped strings."""
    if isinstance(value, str):
        return [value.strip()]
    if isinstance(value, np.ndarray) and value.dtype.kind in "US":
        return [str(v).strip() for v in value.ravel()]
    if isinstance(value, (list, tuple, np.ndarray)):
        return [s for item in value for s in _strings(item)]
    return []


def _records(value) -> list[dict]:
    """A MATLAB struct array as loaded with ``simplify_cells=True``: a dict or a list of dicts."""
    if isinstance(value, dict):
        return [value]
    if isinstance(value, (list, tuple, np.ndarray)):
        return [r for item in value for r in _records(item)]
    return []


def _mat_labels(groups, path: Path) -> list[str]:
    """POINT:LABELS of a readc3d-style ``ParameterGroup``."""
    for group in _records(groups):
        if any("POINT" in name for name in _strings(group.get("name"))):
            for parameter in _records(group.get("Parameter")):
                if any("LABELS" in name for name in _strings(parameter.get("name"))):
                    return _strings(parameter.get("data"))
    raise MmocapError("ParameterGroup has no POINT:LABELS", source=path)


def read_mocap(path: str | Path) -> Mocap:
    """Read a trial's markers from a toolkit ``.mat`` (``Markers``, ``ParameterGroup``) or a ``.c3d``.

    Raises
    ------
    MmocapError
        Unreadable file, missing variables, a label count that does not match the markers, or NaN
        markers (HumanEva marks missing markers with zeros, so NaN means a broken file).
    """
    path = Path(path)
    poses = None
    if path.suffix.lower() == ".mat":
        try:
            data = scipy.io.loadmat(path, simplify_cells=True)
        except NotImplementedError:
            raise MmocapError("MATLAB v7.3 (HDF5) files are not supported; use the .c3d or save with -v7", source=path) from None
        except (OSError, ValueError, TypeError) as error:
            raise MmocapError(f"cannot read mocap: {error}", source=path) from None
        if "Markers" not in data or "ParameterGroup" not in data:
            raise MmocapError("needs the variables Markers and ParameterGroup (HumanEva toolkit .mat)", source=path)
        markers = np.asarray(data["Markers"], dtype=np.float64)
        if markers.ndim == 2 and markers.shape[-1] == 3:  # one marker: MATLAB drops the singleton axis
            markers = markers[:, None, :]
        labels = _mat_labels(data["ParameterGroup"], path)
        rate = float(data["VideoFrameRate"]) if np.size(data.get("VideoFrameRate", [])) == 1 else None
        if "Poses" in data:
            poses = np.atleast_2d(np.asarray(data["Poses"], dtype=np.float64))
    elif path.suffix.lower() == ".c3d":
        markers, labels, rate = read_c3d(path)
    else:
        raise MmocapError("mocap must be a .mat or .c3d file", source=path)
    if markers.ndim != 3 or markers.shape[2] != 3 or markers.shape[0] == 0:
        raise MmocapError(f"Markers must have shape (frames, markers, 3), got {markers.shape}", source=path)
    if len(labels) != markers.shape[1]:
        raise MmocapError(f"{len(labels)} labels for {markers.shape[1]} markers", source=path)
    if not np.all(np.isfinite(markers)):
        frame = int(np.argwhere(~np.isfinite(markers))[0, 0]) + 1
        raise MmocapError(
            f"Markers has NaN/inf values (first at mocap frame {frame}); missing markers must be zeros", source=path
        )
    if poses is not None and poses.shape != (markers.shape[0], 51):
        raise MmocapError(f"Poses must have shape ({markers.shape[0]}, 51), got {poses.shape}", source=path)
    return Mocap(markers, tuple(labels), rate, poses)


def read_c3d(path: Path) -> tuple[np.ndarray, list[str], float]:
    """Markers ``(M, N, 3)`` mm, labels and rate of a ``.c3d`` file (points with a negative residual
    are C3D's "invalid" and become zeros, HumanEva's missing marker)."""
    import c3d

    try:
        with open(path, "rb") as handle:
            reader = c3d.Reader(handle)
            labels = [label.strip() for label in reader.point_labels]
            frames = [points[:, :3] * np.where(points[:, 3:4] < 0, 0.0, 1.0) for _, points, _ in reader.read_frames()]
            rate = float(reader.point_rate)
    # The c3d package's failures.
    except (OSError, ValueError, AssertionError, KeyError, IndexError, EOFError, struct.error) as error:
        raise MmocapError(f"cannot read C3D: {error.__class__.__name__}: {error}", source=path) from None
    if not frames:
        raise MmocapError("the C3D file has no frames", source=path)
    return np.asarray(frames, dtype=np.float64), labels, rate


def interpolate_points(markers: np.ndarray, indices, positions: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Markers ``indices`` linearly interpolated at fractional 1-based mocap ``positions`` (F,).

    Returns ``(F, n, 3)`` mm and ``valid (F,)``: both neighbouring samples exist and no marker is
    all-zero in either (``cur_frame.m``'s test).
    """
    lo = np.floor(positions).astype(np.int64)
    hi = np.ceil(positions).astype(np.int64)
    inside = (lo >= 1) & (hi <= markers.shape[0])
    lo_i, hi_i = np.clip(lo - 1, 0, markers.shape[0] - 1), np.clip(hi - 1, 0, markers.shape[0] - 1)
    a, b = markers[lo_i][:, indices], markers[hi_i][:, indices]
    present = np.all(np.any(a != 0, axis=2) & np.any(b != 0, axis=2), axis=1)
    alpha = (positions - lo)[:, None, None]
    return (1.0 - alpha) * a + alpha * b, inside & present


# Markers whose presence makes a real mocap frame valid (cur_frame.m's midx; "RFRM|RFRA": either name).
_REQUIRED = [
    "RASI", "LASI", "LPSI", "RELB", "STRN", "LTHI", "LWRA", "LELB", "T10", "RWRA", "RUPA", "RKNE", "RBAK", "LKNE", "CLAV",
    "RSHO", "LSHO", "C7", "RTIB", "LTIB", "LBHD", "RBHD", "RFHD", "LFHD", "LANK", "LHEE", "RANK", "LTOE", "RTOE", "RHEE",
    "LFIN", "RFRM|RFRA", "LFRM|LFRA", "RWRB", "RFIN", "LWRB", "RTHI", "LUPA", "RPSI",
]  # fmt: skip
_VIRTUAL = (
    "PELO", "TRXO", "HEDO", "LFEP", "LFEO", "LTIO", "RFEP", "RFEO", "RTIO", "LCLO", "LHUO", "LRAO", "RCLO", "RHUO", "RRAO",
)  # fmt: skip
HEAD_LENGTH_MM = 316.103  # cur_frame.m's fixed head length


def _label_index(labels, name: str) -> int | None:
    """First label containing ``name`` (the toolkit's ``findstr`` match), or None."""
    for option in name.split("|"):
        for i, label in enumerate(labels):
            if option in label:
                return i
    return None


def _y_rotation(theta: float) -> np.ndarray:
    """The toolkit's ``yRotation(theta)`` (4, 4): ``[[c, 0, -s], [0, 1, 0], [s, 0, c]]``."""
    c, s = np.cos(theta), np.sin(theta)
    return np.array([[c, 0, -s, 0], [0, 1, 0, 0], [s, 0, c, 0], [0, 0, 0, 1.0]])


def _segment_xform(mf, mc, alpha, coord, origin, rot_offset=None) -> np.ndarray | None:
    """``MarkerCoord2Xform``: (4, 4) segment transform from its virtual markers.

    ``coord`` is the index of the segment's origin label; the next three labels are its z, x and y
    axis points (Plug-in-Gait's P, A, L order), ``origin`` the marker the transform is placed at.

    The axes are slerped between the two samples, the origin interpolated linearly. None when the
    axes are not orthogonal (the toolkit stops with "Bad marker data"; here the frame is invalid).
    """
    from scipy.spatial.transform import Rotation, Slerp

    rotations = []
    for m in (mf, mc):
        o, z, x, y = m[coord], m[coord + 1], m[coord + 2], m[coord + 3]
        if any(not np.any(p) for p in (o, x, y, z)):
            rotations.append(np.eye(3))
            continue
        axes = np.stack([x - o, y - o, z - o], axis=1)
        axes /= np.linalg.norm(axes, axis=0)
        gram = axes.T @ axes
        if np.abs(gram - np.eye(3)).max() > 1e-4:
            return None
        rotations.append(axes)
    if np.linalg.det(rotations[0]) < 0 or np.linalg.det(rotations[1]) < 0:
        return None
    rotation = Slerp([0.0, 1.0], Rotation.from_matrix(np.stack(rotations)))([alpha]).as_matrix()[0]
    out = np.eye(4)
    out[:3, :3] = rotation
    out[:3, 3] = (1.0 - alpha) * mf[origin] + alpha * mc[origin]
    return out if rot_offset is None else out @ rot_offset


def _length(m_floor, m_ceil, a, b) -> float:
    """``LimbLength`` over the two samples: mean distance of markers a and b where both are present."""
    d = [np.linalg.norm(m[a] - m[b]) for m in (m_floor, m_ceil) if np.any(m[a]) and np.any(m[b])]
    return float(np.mean(d)) if d else 0.0


def virtual_marker_joints(mocap: Mocap, positions: np.ndarray, mp: dict, static: Mocap | None,
                          source: Path, mp_source: Path) -> tuple[np.ndarray, np.ndarray]:  # fmt: skip
    """The 15 HumanEva joints (F, 15, 3) mm and ``valid (F,)`` from Plug-in-Gait virtual markers.

    A transcription of ``cur_frame.m`` ('body_pose' mode) and ``error.m``'s joint list: the thorax
    is the mean of the torso's proximal end and the head's base, elbows and knees the mean of the
    two segment ends meeting there.
    """
    labels = mocap.labels
    index = {name: _label_index(labels, name) for name in _VIRTUAL + ("LSHO", "RSHO")}
    missing = [name for name, i in index.items() if i is None] + [n for n in _REQUIRED if _label_index(labels, n) is None]
    if missing:
        names = ", ".join(sorted(set(missing)))
        raise MmocapError(f"mocap lacks the markers {names} needed for the HumanEva joints", source=source)
    offsets = {}
    for side in "LR":
        key = next((k for k in mp if f"{side}ShoulderOffset" in k), None)
        if key is None:
            raise MmocapError(f"needs {side}ShoulderOffset (the subject's .mp file)", source=mp_source)
        offsets[side] = mp[key]
    shoulders = (static or mocap).markers
    torso_radius = np.mean(np.linalg.norm(shoulders[:, index["LSHO"]] - shoulders[:, index["RSHO"]], axis=1)) / 2.0 - 7.0
    required = [_label_index(labels, n) for n in _REQUIRED]
    _, valid = interpolate_points(mocap.markers, required, positions)
    joints = np.full((positions.size, 15, 3), np.nan)
    n = mocap.markers.shape[0]
    flip = _y_rotation(np.pi)
    for f, pos in enumerate(positions):
        lo = int(np.floor(pos))
        if not valid[f] or lo + 1 > n:
            valid[f] = False
            continue
        mf, mc, alpha = mocap.markers[lo - 1], mocap.markers[lo], pos - lo
        ends = (mf, mocap.markers[int(np.ceil(pos)) - 1])  # LimbLength's two samples: floor and ceil
        i = index
        xf = {
            "pelvis": _segment_xform(mf, mc, alpha, i["PELO"], i["PELO"]),
            "head": _segment_xform(mf, mc, alpha, i["HEDO"], i["TRXO"]),
        }
        for s in "LR":
            xf[s + "shoulder"] = _segment_xform(mf, mc, alpha, i[s + "HUO"], i[s + "CLO"])
            xf[s + "elbow"] = _segment_xform(mf, mc, alpha, i[s + "RAO"], i[s + "HUO"])
            xf[s + "thigh"] = _segment_xform(mf, mc, alpha, i[s + "FEO"], i[s + "FEP"], flip)
            xf[s + "tibia"] = _segment_xform(mf, mc, alpha, i[s + "TIO"], i[s + "FEO"], flip)
        if any(x is None for x in xf.values()):
            valid[f] = False
            continue
        torso = _length(*ends, i["TRXO"], i["PELO"])
        pelvis = xf["pelvis"] @ np.array([[1, 0, 0, -50.0], [0, 1, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1]]) @ _y_rotation(
            np.arctan2(torso_radius / 2.0, torso))  # fmt: skip
        def point(xform, z):  # a point on a segment's axis, z millimetres from its origin
            return (xform @ np.array([0.0, 0.0, z, 1.0]))[:3]

        out = {"pelvis": point(pelvis, 0.0), "head": point(xf["head"], HEAD_LENGTH_MM),
               "thorax": 0.5 * (point(pelvis, torso) + point(xf["head"], 0.0))}  # fmt: skip
        for s in "LR":
            upper = _length(*ends, i[s + "CLO"], i[s + "HUO"])
            lower = _length(*ends, i[s + "HUO"], i[s + "RAO"])
            diff = xf[s + "elbow"][:3, 3] - point(xf[s + "shoulder"], -upper)
            tilt = np.arctan2(offsets[s] / 2.0, upper)
            shoulder = xf[s + "shoulder"] @ _y_rotation(-tilt)
            elbow = xf[s + "elbow"].copy()
            elbow[:3, 3] = point(shoulder, -upper) + diff
            elbow = elbow @ _y_rotation(tilt)
            thigh = _length(*ends, i[s + "FEP"], i[s + "FEO"])
            shank = _length(*ends, i[s + "FEO"], i[s + "TIO"])
            side = s.lower()
            out[side + "shoulder"] = point(shoulder, 0.0)
            out[side + "elbow"] = 0.5 * (point(shoulder, -upper) + point(elbow, 0.0))
            out[side + "wrist"] = point(elbow, -lower)
            out[side + "hip"] = point(xf[s + "thigh"], 0.0)
            out[side + "knee"] = 0.5 * (point(xf[s + "thigh"], thigh) + point(xf[s + "tibia"], 0.0))
            out[side + "ankle"] = point(xf[s + "tibia"], shank)
        joints[f] = [out[name] for name in MARKER_NAMES]
    return joints, valid


def synchronise(offsets: SequenceOf[tuple[float, float, float]]) -> tuple[np.ndarray, float, float]:
    """Common synchronisation of several cameras, as ``sync_stream.m``.

    Parameters
    ----------
    offsets : sequence of (im_st, mc_st, mc_sc)
        One ``.ofs`` per camera.

    Returns
    -------
    start : (C,) int64
        Image frame (1-based) of each camera at synchronised frame 1.
    mocap_start : float
        Mocap position (1-based) at synchronised frame 1.
    mocap_scale : float
        Mocap samples per synchronised frame.
    """
    common_time, common_scaling = offsets[0][1], offsets[0][2]
    start = [offsets[0][0]]
    for im_st, mc_st, mc_sc in offsets[1:]:
        start.append(im_st + (common_time - mc_st) / mc_sc)
        common_scaling += mc_sc
    start = np.array(start)
    common_scaling /= len(offsets)
    common_time -= common_scaling * (start.min() - 1.0)
    start = start - start.min() + 1.0
    if common_time < 1.0:
        start -= (common_time - 1.0) / common_scaling
        common_time = 1.0
    return np.round(start).astype(np.int64), float(common_time), float(common_scaling)


def video_frames(path: str | Path) -> tuple[int, int, int, int]:
    """Frame count its header claims, frames that decode, width and height of a video; zeros if it cannot be opened.

    A file cut short (a killed writer, a partial copy) keeps its header's count; the frames that
    decode are found by seeking, in ~log2(count) reads, since a cut file decodes up to the cut.
    """
    capture = cv2.VideoCapture(str(path))
    try:
        if not capture.isOpened():
            return 0, 0, 0, 0
        claimed = max(int(capture.get(cv2.CAP_PROP_FRAME_COUNT)), 0)
        width, height = int(capture.get(cv2.CAP_PROP_FRAME_WIDTH)), int(capture.get(cv2.CAP_PROP_FRAME_HEIGHT))

        def decodes(index: int) -> bool:
            capture.set(cv2.CAP_PROP_POS_FRAMES, index)
            return bool(capture.read()[0])

        with _native_stderr_silenced():  # FFmpeg prints a line per undecodable frame
            if claimed == 0 or decodes(claimed - 1):
                return claimed, claimed, width, height
            good, bad = 0, claimed - 1  # frames before `good` decode, frame `bad` does not
            while good < bad:
                middle = (good + bad) // 2
                good, bad = (middle + 1, bad) if decodes(middle) else (good, middle)
        return claimed, good, width, height
    finally:
        capture.release()


# File descriptor 2 is the process's: one thread at a time may point it elsewhere and back.
_STDERR_LOCK = threading.Lock()


@contextlib.contextmanager
def _native_stderr_silenced() -> Iterator[None]:
    """Send file descriptor 2 (where C libraries print) to /dev/null for the block."""
    with _STDERR_LOCK:
        try:
            saved = os.dup(2)
        except OSError:  # no stderr at all
            yield
            return
        try:
            with open(os.devnull, "wb") as null:
                os.dup2(null.fileno(), 2)
            yield
        finally:
            os.dup2(saved, 2)
            os.close(saved)


def _video_info(path: Path) -> tuple[int, int, int]:
    """Frame count, width, height of an AVI; MmocapError if it is missing, unreadable or truncated."""
    if not path.is_file():
        raise MmocapError("video not found", source=path)
    claimed, decodable, width, height = video_frames(path)
    if claimed == 0 and width == 0:
        raise MmocapError("cannot open the video (unreadable or not a video)", source=path)
    if claimed <= 0 or width <= 0 or height <= 0:
        raise MmocapError("the video has no frames", source=path)
    if decodable < claimed:
        raise MmocapError(f"the video is truncated: {decodable} of its {claimed} frames decode", source=path)
    return claimed, width, height


#: Largest distance of a calibration's principal point from its video's centre, per image side.
#: Real lenses stay within a few per cent; a calibration of another image size lands far out
#: (one of a 2x larger image puts it at the corner of the smaller one, one of a 2x smaller image
#: at a quarter of it).
PRINCIPAL_POINT_SPREAD = 0.2


def _check_image_size(camera: Camera, cal: Path, video: Path) -> Camera:
    """``camera`` if its principal point lies near its video's centre; MmocapError naming the ``.cal`` if not.

    ``.cal`` files store no image size, so this is the check that the calibration was made for
    the video's size.
    """
    cx, cy = camera.K[0, 2], camera.K[1, 2]
    w, h = camera.width, camera.height
    if abs(cx - (w - 1) / 2) > PRINCIPAL_POINT_SPREAD * w or abs(cy - (h - 1) / 2) > PRINCIPAL_POINT_SPREAD * h:
        raise MmocapError(f"principal point ({cx:.1f}, {cy:.1f}) px is far from the centre of the {w}x{h} video "
                          f"{video.name}: the calibration was made for another image size", source=cal)  # fmt: skip
    return camera


def _as_camera_image(frame: np.ndarray, camera: Camera) -> np.ndarray:
    """Decoded BGR frame -> (H, W, 3) uint8 for colour cameras, (H, W) uint8 for grey ones."""
    if camera.is_color:
        return frame if frame.ndim == 3 else cv2.cvtColor(frame, cv2.COLOR_GRAY2BGR)
    return frame if frame.ndim == 2 else cv2.cvtColor(frame, cv2.COLOR_BGR2GRAY)


@dataclass
class Sequence:
    """One trial of one subject, seen by several cameras, with its ground truth (docs/architecture.md).

    Attributes
    ----------
    name : str
        ``<subject>_<action>_<trial>``.
    cameras : list of Camera
        With their distortion, in the order used everywhere.
    frames : (F,) int64
        Usable synchronised frame numbers (1-based, from 6).
    joints : (F, 15, 3) float64
        Ground-truth joints (``mmocap.body.MARKER_NAMES`` order), metres, NaN where invalid.
    valid : (F,) bool
        Ground truth present for the frame.
    subject : dict or None
        Body measurements (metres) from ``subject.yaml`` if the sequence has one.
    poses : (F, 51) float64 or None
        True pose vectors (synthetic sequences only).
    skin_markers : dict of str to (F, 3) float64
        Other markers of the mocap file (synthetic skin markers), metres, NaN where missing.
    """

    name: str
    cameras: list[Camera]
    frames: np.ndarray
    joints: np.ndarray
    valid: np.ndarray
    subject: dict | None
    poses: np.ndarray | None
    skin_markers: dict[str, np.ndarray]
    subject_dir: Path
    videos: list[Path]
    backgrounds: list[Path]
    video_start: np.ndarray
    silhouettes: list[Path] = field(default_factory=list)

    def _video_index(self, camera: int, frame_number: int) -> int:
        """0-based index in camera ``camera``'s video of synchronised frame ``frame_number``."""
        return int(self.video_start[camera]) + frame_number - 2

    def iter_images(self, start: int | None = None, stop: int | None = None) -> Iterator[tuple[int, list[np.ndarray]]]:
        """Yield ``(frame_number, [image per camera])`` for usable frames ``start..stop`` (both inclusive).

        Images: colour ``(H, W, 3) uint8`` BGR, grey ``(H, W) uint8``. Default: all usable frames.
        """
        first = int(self.frames[0]) if start is None else int(start)
        last = int(self.frames[-1]) if stop is None else int(stop)
        if first < self.frames[0] or last > self.frames[-1]:
            raise MmocapError(f"frames {first}..{last} are outside the usable frames {self.frames[0]}..{self.frames[-1]}",
                              source=self.name)  # fmt: skip
        captures = [cv2.VideoCapture(str(path)) for path in self.videos]
        try:
            for c, capture in enumerate(captures):
                capture.set(cv2.CAP_PROP_POS_FRAMES, self._video_index(c, first))
            for number in range(first, last + 1):
                images = []
                for c, capture in enumerate(captures):
                    ok, frame = capture.read()
                    if not ok:
                        raise MmocapError(f"cannot decode video frame {self._video_index(c, number) + 1}", source=self.videos[c])
                    images.append(_as_camera_image(frame, self.cameras[c]))
                yield number, images
        finally:
            for capture in captures:
                capture.release()

    def background_images(self, camera_name: str) -> np.ndarray:
        """All frames of a camera's background video: ``(N, H, W, 3)`` or ``(N, H, W)`` uint8."""
        c = self._camera_index(camera_name)
        path = self.backgrounds[c]
        capture = cv2.VideoCapture(str(path))
        frames = []
        try:
            while True:
                ok, frame = capture.read()
                if not ok:
                    break
                frames.append(_as_camera_image(frame, self.cameras[c]))
        finally:
            capture.release()
        if len(frames) < MIN_BACKGROUND_FRAMES:
            raise MmocapError(
                f"background video has {len(frames)} readable frames, needs at least {MIN_BACKGROUND_FRAMES}", source=path
            )
        return np.stack(frames)

    def true_masks(self, camera_name: str) -> np.ndarray | None:
        """True silhouettes ``(F, H, W) bool`` of the usable frames (synthetic sequences), else None."""
        from mmocap.datasets.synthetic import read_true_masks

        c = self._camera_index(camera_name)
        if c >= len(self.silhouettes) or not self.silhouettes[c].is_file():
            return None
        numbers, masks = read_true_masks(self.silhouettes[c])
        lookup = {int(n): i for i, n in enumerate(numbers)}
        wanted = [self._video_index(c, int(k)) + 1 for k in self.frames]
        missing = [w for w in wanted if w not in lookup]
        if missing:
            raise MmocapError(f"has no mask for video frame {missing[0]}", source=self.silhouettes[c])
        return masks[[lookup[w] for w in wanted]]

    def _camera_index(self, camera_name: str) -> int:
        names = [cam.name for cam in self.cameras]
        if camera_name not in names:
            raise MmocapError(f"unknown camera {camera_name!r}; this sequence has {', '.join(names)}", source=self.name)
        return names.index(camera_name)


def _find_mocap(subject_dir: Path, action: str, trial: int) -> Path:
    for suffix in (".mat", ".c3d"):  # the toolkit prefers the .mat it converted
        path = subject_dir / "Mocap_Data" / f"{action}_{trial}{suffix}"
        if path.is_file():
            return path
    raise MmocapError(f"no ground truth {action}_{trial}.mat or .c3d", source=subject_dir / "Mocap_Data")


def _ground_truth(
    subject_dir: Path, mocap_path: Path, positions: np.ndarray
) -> tuple[np.ndarray, np.ndarray, dict, np.ndarray | None]:
    """Joints (F, 15, 3) mm, valid (F,), other markers and poses at fractional mocap ``positions`` (1-based)."""
    mocap = read_mocap(mocap_path)
    if all(name in mocap.labels for name in MARKER_NAMES):  # synthetic: the joints themselves
        joints, valid = interpolate_points(mocap.markers, [mocap.labels.index(n) for n in MARKER_NAMES], positions)
    else:
        static = None
        for suffix in (".mat", ".c3d"):
            candidate = subject_dir / "Mocap_Data" / f"Static{suffix}"
            if candidate.is_file():
                static = read_mocap(candidate)
                break
        mp_path = subject_dir / "Mocap_Data" / f"{subject_dir.name}.mp"
        mp = read_mp(mp_path) if mp_path.is_file() else {}
        joints, valid = virtual_marker_joints(mocap, positions, mp, static, source=mocap_path, mp_source=mp_path)
    others = {}
    for i, label in enumerate(mocap.labels):
        if label not in MARKER_NAMES:
            points, ok = interpolate_points(mocap.markers, [i], positions)
            others[label] = np.where(ok[:, None], points[:, 0] / 1000.0, np.nan)
    poses = None
    if mocap.poses is not None:
        lo = np.clip(np.floor(positions).astype(int) - 1, 0, len(mocap.poses) - 1)
        hi = np.clip(lo + 1, 0, len(mocap.poses) - 1)
        alpha = (positions - np.floor(positions))[:, None]
        poses = (1.0 - alpha) * mocap.poses[lo] + alpha * mocap.poses[hi]
    return joints, valid, others, poses


def open_sequence(root: str | Path, subject: str = "S1", action: str = "Walking", trial: int = 1,
                  cameras: SequenceOf[str] | None = None) -> Sequence:  # fmt: skip
    """Open ``root/<subject>`` trial ``<action>_<trial>`` (HumanEva-I layout).

    Parameters
    ----------
    root : path
        Folder holding the subject folders.
    subject, action, trial
        E.g. ``"S1", "Walking", 1``.
    cameras : sequence of str, optional
        Camera names to use, in that order; default every HumanEva-I camera whose video exists.

    Raises
    ------
    MmocapError
        One line naming the file at fault: a missing video, calibration, sync or ground-truth file,
        videos of different lengths or sizes, a ``.cal``/``.ofs`` with the wrong count of numbers,
        an unreadable or truncated AVI, a background video shorter than 10 frames, NaN in the mocap.
    """
    subject_dir = Path(root) / subject
    if not subject_dir.is_dir():
        raise MmocapError("subject folder not found", source=subject_dir)
    stem = f"{action}_{trial}"
    if cameras is None:
        cameras = [c for c in CAMERAS if (subject_dir / "Image_Data" / f"{stem}_({c}).avi").is_file()]
        if not cameras:
            raise MmocapError(f"no {stem}_(<camera>).avi video", source=subject_dir / "Image_Data")
    elif len(cameras) == 0 or len(set(cameras)) != len(cameras):
        raise MmocapError(f"needs distinct camera names, got {list(cameras)}", source="cameras")
    videos = [subject_dir / "Image_Data" / f"{stem}_({c}).avi" for c in cameras]
    backgrounds = [subject_dir / "Background" / f"Background_1_({c}).avi" for c in cameras]
    infos = [_video_info(path) for path in videos]
    for path in backgrounds:
        if _video_info(path)[0] < MIN_BACKGROUND_FRAMES:
            raise MmocapError(f"background video has fewer than {MIN_BACKGROUND_FRAMES} frames", source=path)
    cams = []
    for name, path, (_, width, height) in zip(cameras, videos, infos):
        cal = subject_dir / "Calibration_Data" / f"{name}.cal"
        if not cal.is_file():
            raise MmocapError("calibration not found", source=cal)
        cams.append(_check_image_size(read_humaneva_cal(cal, name=name, width=width, height=height), cal, path))
    sizes = [(w, h) for _, w, h in infos]
    odd = next((i for i, size in enumerate(sizes) if size != sizes[0]), None)
    if odd is not None:
        (width, height), (first_width, first_height) = sizes[odd], sizes[0]
        raise MmocapError(
            f"video is {width}x{height}, {cameras[0]}'s is {first_width}x{first_height}: videos have different sizes",
            source=videos[odd],
        )
    offsets = []
    for name in cameras:
        ofs = subject_dir / "Sync_Data" / f"{stem}_({name}).ofs"
        if not ofs.is_file():
            raise MmocapError("sync file not found", source=ofs)
        offsets.append(read_ofs(ofs))
    start, mocap_start, mocap_scale = synchronise(offsets)
    lengths = np.array([count for count, _, _ in infos]) - start + 1
    if len(set(lengths.tolist())) > 1:
        longest = int(np.argmax(lengths))
        listed = ", ".join(f"{c}: {n}" for c, n in zip(cameras, lengths))
        raise MmocapError(f"videos have different lengths after synchronisation ({listed})", source=videos[longest])
    if lengths[0] < FIRST_USABLE_FRAME:
        raise MmocapError(f"has {lengths[0]} frames; frames 1-5 are unusable, so nothing is left", source=videos[0])
    frames = np.arange(FIRST_USABLE_FRAME, int(lengths[0]) + 1, dtype=np.int64)
    positions = mocap_start + (frames - 1) * mocap_scale
    joints_mm, valid, others, poses = _ground_truth(subject_dir, _find_mocap(subject_dir, action, trial), positions)
    joints = np.where(valid[:, None, None], joints_mm / 1000.0, np.nan)
    measurements = None
    subject_yaml = subject_dir / "subject.yaml"
    if subject_yaml.is_file():
        from mmocap.body import load_subject_yaml

        parsed = load_subject_yaml(subject_yaml)
        measurements = {k: v for k, v in dataclasses.asdict(parsed).items() if v is not None}
    silhouettes = [subject_dir / "Silhouettes" / f"{stem}_({c}).npz" for c in cameras]
    return Sequence(f"{subject}_{action}_{trial}", cams, frames, joints, valid, measurements, poses, others,
                    subject_dir, videos, backgrounds, start, silhouettes)  # fmt: skip
