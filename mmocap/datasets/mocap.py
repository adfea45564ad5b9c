"""The HumanEva toolkit's mocap side, ported: trial markers, sync files, subject files, joints.

Synchronisation, validity and the 15 joints follow the HumanEva toolkit (Sigal, Brown University:
``sync_stream.m``, ``@mocap_stream/cur_frame.m``, ``MarkerCoord2Xform.m``, ``@body_pose/error.m``):

- each camera's ``.ofs`` holds ``im_st, mc_st, mc_sc``: mocap sample ``mc_st + (image - im_st) * mc_sc``
  (1-based, fractional) is taken at image frame ``image``. The cameras are brought onto one
  synchronised frame count ``k = 1, 2, ...`` exactly as ``sync_stream.m`` does (a per-camera start
  image, one common mocap offset and the mean scaling): :func:`synchronise`.
- a frame's ground truth interpolates the two mocap samples around its fractional position; the
  frame is invalid (``valid`` False, ``joints`` NaN) when a required marker is all-zero in either
  sample or the position runs past the mocap data (:func:`interpolate_points`).
- real mocap (``.mat`` converted by the toolkit from the ``.c3d``, or the ``.c3d`` itself) carries
  Vicon Plug-in-Gait virtual markers (``PELO``, ``LFEO``, ...: each segment's origin followed by three
  axis points, which the toolkit takes by position as the z, x and y axes, and joint centres such
  as ``LFEP``); the joints are computed from them as ``cur_frame.m`` does, with the shoulder offsets
  of the subject's ``.mp`` file and the torso radius from the ``Static`` trial when present
  (:func:`virtual_marker_joints`). Synthetic mocap stores the 15 joints directly, labelled with their names.

The video side and the HumanEva-I folder layout are :mod:`mmocap.datasets.humaneva`'s.
"""

from __future__ import annotations

import re
import struct
from collections.abc import Sequence as SequenceOf
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import scipy.io

from mmocap.body import MARKER_NAMES
from mmocap.errors import MmocapError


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
REQUIRED_MARKERS = [
    "RASI", "LASI", "LPSI", "RELB", "STRN", "LTHI", "LWRA", "LELB", "T10", "RWRA", "RUPA", "RKNE", "RBAK", "LKNE", "CLAV",
    "RSHO", "LSHO", "C7", "RTIB", "LTIB", "LBHD", "RBHD", "RFHD", "LFHD", "LANK", "LHEE", "RANK", "LTOE", "RTOE", "RHEE",
    "LFIN", "RFRM|RFRA", "LFRM|LFRA", "RWRB", "RFIN", "LWRB", "RTHI", "LUPA", "RPSI",
]
VIRTUAL_MARKERS = (
    "PELO", "TRXO", "HEDO", "LFEP", "LFEO", "LTIO", "RFEP", "RFEO", "RTIO", "LCLO", "LHUO", "LRAO", "RCLO", "RHUO", "RRAO",
)
HEAD_LENGTH_MM = 316.103  # cur_frame.m's fixed head length


def label_index(labels, name: str) -> int | None:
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
                          source: Path, mp_source: Path) -> tuple[np.ndarray, np.ndarray]:
    """The 15 HumanEva joints (F, 15, 3) mm and ``valid (F,)`` from Plug-in-Gait virtual markers.

    A transcription of ``cur_frame.m`` ('body_pose' mode) and ``error.m``'s joint list: the thorax
    is the mean of the torso's proximal end and the head's base, elbows and knees the mean of the
    two segment ends meeting there.
    """
    labels = mocap.labels
    index = {name: label_index(labels, name) for name in VIRTUAL_MARKERS + ("LSHO", "RSHO")}
    missing = [name for name, i in index.items() if i is None] + [n for n in REQUIRED_MARKERS if label_index(labels, n) is None]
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
    required = [label_index(labels, n) for n in REQUIRED_MARKERS]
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
            np.arctan2(torso_radius / 2.0, torso))
        def point(xform, z):  # a point on a segment's axis, z millimetres from its origin
            return (xform @ np.array([0.0, 0.0, z, 1.0]))[:3]

        out = {"pelvis": point(pelvis, 0.0), "head": point(xf["head"], HEAD_LENGTH_MM),
               "thorax": 0.5 * (point(pelvis, torso) + point(xf["head"], 0.0))}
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
