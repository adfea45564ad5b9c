"""2-D keypoints of a recording (OpenPose JSON), the subject among the people detected, and their
triangulation into the 15 HumanEva joints.

A detector's output per camera is a folder of OpenPose-format JSON files, one per video frame
(``{"people": [{"pose_keypoints_2d": [u0, v0, c0, u1, v1, c1, ...]}, ...]}``, pixels of the video
image, ``c`` the detector's confidence, 0 for a keypoint not found), in the order of the frames.
:data:`MODELS` names the keypoints of the layouts Pose2Sim and OpenPose write.

The pipeline (:func:`triangulate_subject`):

1. **The subject in each camera.** Other people may be detected too (bystanders). In the first
   frame, every pair of cameras and every pair of their detections is triangulated and scored by
   how well the other cameras' best detection agrees with it; the best combination is the subject.
   In later frames each camera keeps the detection nearest to the subject's previous joints
   reprojected, and the search is done again when none is near.
2. **Left/right swaps.** A detector sometimes swaps the sides of a person seen from behind: a
   camera whose detection agrees better with the others' triangulation once swapped is swapped.
   A camera whose only detection is another person's (a detector that follows one person
   followed a bystander) is left out of that frame (:data:`STRANGER_OFFSET`).
3. **Robust triangulation** per keypoint (DLT on undistorted points, weighted by confidence): the
   pair of cameras whose point most other cameras agree with (within ``max_error`` pixels) picks
   the cameras the point is triangulated from (:func:`robust_triangulate`).

Points here are in the cameras' working images (:class:`mmocap.camera.CameraRig`): the reader
rescales each video's pixels to its camera's.
"""

from __future__ import annotations

import itertools
import json
import re
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np

from mmocap.body import MARKER_NAMES
from mmocap.errors import MmocapError

_FACE = ("Nose", "LEye", "REye", "LEar", "REar")
_LIMBS = ("LShoulder", "RShoulder", "LElbow", "RElbow", "LWrist", "RWrist", "LHip", "RHip", "LKnee", "RKnee",
          "LAnkle", "RAnkle")
_FEET = ("LBigToe", "LSmallToe", "LHeel", "RBigToe", "RSmallToe", "RHeel")
#: Keypoint names of each layout, in the order of its ``pose_keypoints_2d``.
MODELS: dict[str, tuple[str, ...]] = {
    "BODY_25B": _FACE + _LIMBS + ("Neck", "Head") + _FEET,
    "BODY_25": ("Nose", "Neck", "RShoulder", "RElbow", "RWrist", "LShoulder", "LElbow", "LWrist", "CHip", "RHip", "RKnee",
                "RAnkle", "LHip", "LKnee", "LAnkle", "REye", "LEye", "REar", "LEar") + _FEET,
    "COCO": ("Nose", "Neck", "RShoulder", "RElbow", "RWrist", "LShoulder", "LElbow", "LWrist", "RHip", "RKnee", "RAnkle",
             "LHip", "LKnee", "LAnkle", "REye", "LEye", "REar", "LEar"),
    "COCO_17": _FACE + _LIMBS,
    "HALPE_26": _FACE + _LIMBS + ("Head", "Neck", "Hip", "LBigToe", "RBigToe", "LSmallToe", "RSmallToe", "LHeel", "RHeel"),
}
#: The 12 limb joints of :data:`mmocap.body.MARKER_NAMES` and the keypoint at each.
LIMB_JOINTS = {"lshoulder": "LShoulder", "lelbow": "LElbow", "lwrist": "LWrist", "rshoulder": "RShoulder",
               "relbow": "RElbow", "rwrist": "RWrist", "lhip": "LHip", "lknee": "LKnee", "lankle": "LAnkle",
               "rhip": "RHip", "rknee": "RKnee", "rankle": "RAnkle"}
#: Keypoints a camera trusts for picking the subject and testing for swaps.
ANCHORS = ("LShoulder", "RShoulder", "LHip", "RHip", "LKnee", "RKnee", "LElbow", "RElbow")
#: Detector confidence below which a keypoint counts as not found.
MIN_CONFIDENCE = 0.3
#: Reprojection error (pixels) above which a camera's keypoint is an outlier, per 1000 pixels of
#: the image diagonal: ~44 px in a 1088 x 1920 image, 11 px at a quarter of it.
MAX_ERROR_PER_KILOPIXEL = 20.0
#: A camera's detection whose anchors lie further than this many outlier thresholds from the other
#: cameras' triangulation is another person's: the subject's own stayed within 1.35 of it on the
#: demo and 0.41 on the synthetic recordings, a bystander a one-person detector followed 11.
STRANGER_OFFSET = 4.0


def _default_model(count: int, path: Path) -> str:
    matches = [name for name, names in MODELS.items() if len(names) == count]
    if not matches:
        raise MmocapError(f"{count} keypoints per person fit no known layout ({', '.join(MODELS)})", source=path)
    # 25 keypoints are OpenPose's BODY_25 unless the recording's Config.toml says BODY_25B.
    return matches[0] if count != 25 else "BODY_25"


def frame_files(folder: Path) -> tuple[list[Path], list[Path]]:
    """The keypoint files of a folder in frame order, and the ``*.json`` files left out.

    The frames are the files named like most of them (``cam01.0000.json``, ``cam01.0001.json``...:
    the same name but for its digits), in the order of the last number in their names; files named
    otherwise (``del_000000_0.json`` left by an editing tool) are not frames.
    """
    files = sorted(folder.glob("*.json"))
    patterns = [re.sub(r"\d+", "#", p.name) for p in files]
    if not files:
        return [], []
    common = max(set(patterns), key=lambda pattern: (patterns.count(pattern), pattern))
    frames = [p for p, pattern in zip(files, patterns) if pattern == common]
    frames.sort(key=lambda p: int(re.findall(r"\d+", p.name)[-1]) if re.findall(r"\d+", p.name) else 0)
    return frames, [p for p, pattern in zip(files, patterns) if pattern != common]


def read_openpose_folder(folder: Path, n_frames: int) -> list[list[np.ndarray]]:
    """The detections of one camera: per frame, ``(P, K, 3) float64`` (u, v, confidence) of its P people.

    The frames are :func:`frame_files`. A folder with more frames than ``n_frames`` is refused (it
    belongs to another video); with fewer, the missing last frames have no detections.

    Raises
    ------
    MmocapError
        Naming the file: not JSON, no ``people`` list, a ``pose_keypoints_2d`` whose length is not
        a multiple of 3 or differs from the other files'.
    """
    files, _ = frame_files(folder)
    if not files:
        raise MmocapError("no keypoint files (*.json)", source=folder)
    if len(files) > n_frames:
        raise MmocapError(f"{len(files)} keypoint files for a video of {n_frames} frames", source=folder)
    frames, width = [], None
    for path in files:
        try:
            data = json.loads(path.read_text(encoding="utf-8"))
        except (OSError, UnicodeDecodeError, ValueError) as error:
            raise MmocapError(f"unreadable keypoints ({error.__class__.__name__}: {error})", source=path) from None
        people = data.get("people") if isinstance(data, dict) else None
        if not isinstance(people, list):
            raise MmocapError("no 'people' list: not OpenPose keypoints", source=path)
        detections = []
        for number, person in enumerate(people):
            values = person.get("pose_keypoints_2d") if isinstance(person, dict) else None
            try:
                array = np.asarray(values, dtype=np.float64)
            except (TypeError, ValueError):
                array = np.empty(0)
            if array.ndim != 1 or array.size == 0 or array.size % 3 or not np.all(np.isfinite(array)):
                raise MmocapError(f"person {number}: pose_keypoints_2d must be finite numbers u, v, c per keypoint",
                                  source=path)
            if width is not None and array.size != width:
                raise MmocapError(f"person {number} has {array.size // 3} keypoints, the other files {width // 3}",
                                  source=path)
            width = array.size
            detections.append(array.reshape(-1, 3))
        frames.append(np.array(detections).reshape(len(detections), -1, 3) if detections else None)
    if width is None:
        raise MmocapError("no person detected in any frame", source=folder)
    empty = np.empty((0, width // 3, 3))
    frames = [empty if f is None else f for f in frames]
    return frames + [empty] * (n_frames - len(frames))


@dataclass(frozen=True)
class Keypoints:
    """The 2-D detections of a recording, in the working images of its cameras.

    Attributes
    ----------
    model : str
        A key of :data:`MODELS`.
    people : list (per frame) of list (per camera) of (P, K, 3) float64
        u, v in the camera's working image, confidence; ``(0, K, 3)`` where nobody was found.
    sources : tuple
        Each camera's keypoint source: its OpenPose folder, or a reader of another tool's format
        (:mod:`mmocap.datasets.detections`).
    """

    model: str
    people: list
    sources: tuple

    @property
    def names(self) -> tuple[str, ...]:
        return MODELS[self.model]

    def index(self, name: str) -> int:
        return self.names.index(name)


def load_keypoints(folders: list, video_sizes: list[tuple[int, int]], rig, n_frames: int,
                   model: str | None = None, first_files: list[int] | None = None,
                   video_lengths: list[int] | None = None) -> Keypoints:
    """Read every camera's keypoints and rescale the points to the cameras' working images.

    Parameters
    ----------
    folders : list of (Path or reader)
        One per camera of ``rig``, in its order: an OpenPose folder, or a reader of another tool's
        format (an object with ``read(n_frames)`` giving :func:`read_openpose_folder`'s frames and
        the ``model`` they are in: :mod:`mmocap.datasets.detections`).
    video_sizes : list of (width, height)
        The videos' own sizes, whose pixels the files give.
    rig : CameraRig
    n_frames : int
        Frames of the sequence.
    model : str, optional
        A key of :data:`MODELS`; by default the readers' model, or the layout with the OpenPose
        files' keypoint count.
    first_files : list of int, optional
        Per camera, the file (0-based) of the sequence's first frame: the files follow the video,
        whose first frames a sync offset skips. Default 0.
    video_lengths : list of int, optional
        Per camera, the video's frame count, the most files its folder may hold (default ``n_frames``).
    """
    first_files = first_files or [0] * len(folders)
    video_lengths = video_lengths or [n_frames] * len(folders)
    per_camera = [(folder.read(length) if hasattr(folder, "read") else read_openpose_folder(folder, length))
                  [first : first + n_frames] for folder, first, length in zip(folders, first_files, video_lengths)]
    readers = {folder.model for folder in folders if hasattr(folder, "model")}
    if model is None and len(readers) == 1:
        (model,) = readers
    counts = {frames[0].shape[1] for frames in per_camera}
    if len(counts) != 1:
        raise MmocapError(f"cameras have different keypoint counts ({', '.join(map(str, sorted(counts)))})",
                          source=folders[0].parent)
    (count,) = counts
    if model is None:
        model = _default_model(count, folders[0])
    elif model not in MODELS:
        raise MmocapError(f"unknown keypoint layout {model!r}; known: {', '.join(MODELS)}", source="pose_model")
    if len(MODELS[model]) != count:
        raise MmocapError(f"{model} has {len(MODELS[model])} keypoints, the files {count}", source=folders[0])
    for c, (cam, (width, height)) in enumerate(zip(rig, video_sizes)):
        sx, sy = cam.width / width, cam.height / height
        for frame in per_camera[c]:
            frame[..., 0] = sx * (frame[..., 0] + 0.5) - 0.5
            frame[..., 1] = sy * (frame[..., 1] + 0.5) - 0.5
            frame[frame[..., 2] < MIN_CONFIDENCE] = np.nan  # not found: no position either
    people = [[per_camera[c][f] for c in range(len(rig))] for f in range(n_frames)]
    return Keypoints(model, people, tuple(folders))


# -- triangulation ----------------------------------------------------------------------------------


def _normalised(points: np.ndarray, camera) -> np.ndarray:
    """``(N, 2)`` pixels of the raw (distorted) image -> ideal normalised coordinates ``(N, 2)``."""
    good = np.all(np.isfinite(points), axis=1)
    out = np.full(points.shape, np.nan)
    if good.any():
        out[good] = cv2.undistortPoints(points[good].reshape(-1, 1, 2), camera.K, camera.dist).reshape(-1, 2)
    return out


def triangulate(normalised: np.ndarray, weights: np.ndarray, cameras) -> np.ndarray:
    """Weighted DLT of each point seen in several cameras.

    Parameters
    ----------
    normalised : (C, N, 2) float64
        Ideal normalised image coordinates (NaN where unseen).
    weights : (C, N) float64
        0 where unseen.
    cameras : sequence of Camera

    Returns
    -------
    (N, 3) float64
        World points; NaN where fewer than two cameras see one.
    """
    n = normalised.shape[1]
    rows = np.zeros((n, 2 * len(cameras), 4))
    for c, cam in enumerate(cameras):
        P = np.hstack([cam.R, cam.t[:, None]])
        x, y = np.nan_to_num(normalised[c, :, 0]), np.nan_to_num(normalised[c, :, 1])
        w = np.where(np.isfinite(normalised[c, :, 0]), weights[c], 0.0)[:, None]
        rows[:, 2 * c] = w * (x[:, None] * P[2] - P[0])
        rows[:, 2 * c + 1] = w * (y[:, None] * P[2] - P[1])
    _, _, vt = np.linalg.svd(rows)
    homogeneous = vt[:, -1]
    seen = (weights > 0).sum(axis=0) >= 2
    with np.errstate(divide="ignore", invalid="ignore"):
        points = homogeneous[:, :3] / homogeneous[:, 3:]
    points[~seen] = np.nan
    return points


def reprojection_errors(points: np.ndarray, observed: np.ndarray, cameras) -> np.ndarray:
    """``(C, N)`` pixel distances between ``observed (C, N, 2)`` and ``points (N, 3)`` projected (NaN where either is)."""
    errors = np.full(observed.shape[:2], np.nan)
    good = np.all(np.isfinite(points), axis=1)
    for c, cam in enumerate(cameras):
        if good.any():
            projected = cam.project(points[good])
            errors[c, good] = np.linalg.norm(projected - observed[c, good], axis=1)
    return errors


def robust_triangulate(observed: np.ndarray, cameras, max_error: float) -> tuple[np.ndarray, np.ndarray]:
    """Triangulate ``observed (C, N, 3)`` (u, v, confidence; NaN where unseen) robustly, per point:
    every pair of cameras that sees it is triangulated, the pair with the most cameras within
    ``max_error`` pixels of its point (then the least mean error) wins, and the point is
    triangulated again from those cameras (its inliers). With only two cameras they must agree.

    Returns the ``(N, 3)`` points (NaN where no two cameras agree) and the ``(C, N) bool`` cameras used.
    """
    normalised = np.stack([_normalised(observed[c, :, :2], cam) for c, cam in enumerate(cameras)])
    weights = np.where(np.isfinite(observed[..., 2]), np.nan_to_num(observed[..., 2]), 0.0)
    seen = weights > 0
    n_points = observed.shape[1]
    best_count = np.zeros(n_points, dtype=np.int64)
    best_error = np.full(n_points, np.inf)
    used = np.zeros(seen.shape, dtype=bool)
    for a, b in itertools.combinations(range(len(cameras)), 2):
        pair = np.zeros_like(weights)
        pair[[a, b]] = weights[[a, b]]
        points = triangulate(normalised, pair, cameras)
        errors = np.where(seen, reprojection_errors(points, observed[..., :2], cameras), np.inf)
        inliers = np.nan_to_num(errors, nan=np.inf) <= max_error
        count = inliers.sum(axis=0)
        mean = np.where(count > 0, np.where(inliers, errors, 0.0).sum(axis=0) / np.maximum(count, 1), np.inf)
        better = (count >= 2) & ((count > best_count) | ((count == best_count) & (mean < best_error)))
        best_count[better], best_error[better] = count[better], mean[better]
        used[:, better] = inliers[:, better]
    points = triangulate(normalised, np.where(used, weights, 0.0), cameras)
    points[best_count < 2] = np.nan
    return points, used


def max_error_px(rig) -> float:
    """The outlier threshold of :func:`robust_triangulate` for a rig's images."""
    height, width = rig.canvas
    return MAX_ERROR_PER_KILOPIXEL * float(np.hypot(width, height)) / 1000.0


# -- the subject -----------------------------------------------------------------------------------


def swap_table(names: tuple[str, ...]) -> np.ndarray:
    """Index permutation that swaps every left keypoint with its right one."""
    order = np.arange(len(names))
    for i, name in enumerate(names):
        if name[0] in "LR" and name[1:2].isupper():
            other = ("R" if name[0] == "L" else "L") + name[1:]
            if other in names:
                order[i] = names.index(other)
    return order


def _score(points: np.ndarray, detections: list[np.ndarray], cameras, anchors: np.ndarray) -> tuple[float, list[int]]:
    """How well 3-D ``points`` (K, 3) explain each camera's nearest detection: the median reprojection
    error over cameras and anchor keypoints, and the detection chosen in each camera (-1: none)."""
    choice, medians = [], []
    for cam, people in zip(cameras, detections):
        if len(people) == 0 or not np.isfinite(points[anchors]).any():
            choice.append(-1)
            continue
        projected = np.full((len(anchors), 2), np.nan)
        good = np.isfinite(points[anchors, 0])
        projected[good] = cam.project(points[anchors][good])
        distances = np.linalg.norm(people[:, anchors, :2] - projected[None], axis=2)  # (P, A), NaN where unseen
        seen = np.isfinite(distances)
        per_person = np.full(len(people), np.inf)
        for p in np.flatnonzero(seen.sum(axis=1) >= 2):
            per_person[p] = np.median(distances[p][seen[p]])
        best = int(np.argmin(per_person))
        choice.append(best if np.isfinite(per_person[best]) else -1)
        medians.append(per_person[best])
    return (float(np.median(medians)) if medians else np.inf), choice


def _search_subject(detections: list[np.ndarray], cameras, anchors: np.ndarray) -> tuple[float, list[int]]:
    """The detection combination of one frame whose triangulation the cameras agree on best."""
    best = (np.inf, [-1] * len(cameras))
    for a, b in itertools.combinations(range(len(cameras)), 2):
        for i, j in itertools.product(range(len(detections[a])), range(len(detections[b]))):
            pair = np.stack([detections[a][i], detections[b][j]])
            normalised = np.stack([_normalised(pair[k, :, :2], cameras[c]) for k, c in enumerate((a, b))])
            weights = np.where(np.isfinite(pair[..., 2]), pair[..., 2], 0.0)
            points = triangulate(normalised, weights, [cameras[a], cameras[b]])
            score = _score(points, detections, cameras, anchors)
            if score[0] < best[0]:
                best = score
    return best


def triangulate_subject(keypoints: Keypoints, rig) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The subject's keypoints in the world, frame by frame.

    Returns
    -------
    points : (F, K, 3) float64
        World positions, metres; NaN where no two cameras agree.
    observed : (F, C, K, 3) float64
        The subject's detection in each camera (u, v, confidence; NaN where none), swaps undone.
    used : (F, C, K) bool
        The cameras each point was triangulated from.
    """
    cameras = list(rig)
    names = keypoints.names
    anchors = np.array([names.index(n) for n in ANCHORS if n in names])
    swap = swap_table(names)
    limit = max_error_px(rig)
    n_frames, n_keys = len(keypoints.people), len(names)
    points = np.full((n_frames, n_keys, 3), np.nan)
    observed = np.full((n_frames, len(cameras), n_keys, 3), np.nan)
    used = np.zeros((n_frames, len(cameras), n_keys), dtype=bool)
    previous = None
    for f, detections in enumerate(keypoints.people):
        score, choice = (np.inf, None) if previous is None else _score(previous, detections, cameras, anchors)
        if choice is None or not score < limit:
            score, choice = _search_subject(detections, cameras, anchors)
        frame = np.full((len(cameras), n_keys, 3), np.nan)
        for c, person in enumerate(choice):
            if person >= 0:
                frame[c] = detections[c][person]
        frame = _undo_swaps(frame, cameras, swap, anchors, limit)
        frame = _drop_strangers(frame, cameras, anchors, limit)
        points[f], used[f] = robust_triangulate(frame, cameras, limit)
        observed[f] = frame
        if np.isfinite(points[f, anchors, 0]).sum() >= 3:
            previous = points[f]
    return points, observed, used


def _anchors_seen_by_others(frame: np.ndarray, c: int, cameras, anchors: np.ndarray, limit: float) -> np.ndarray | None:
    """``(A, 2)`` the anchor keypoints as the cameras other than ``c`` triangulate them, projected
    into camera ``c`` (NaN where they do not); None where they triangulate fewer than 3."""
    others = [k for k in range(len(cameras)) if k != c]
    points, _ = robust_triangulate(frame[others], [cameras[k] for k in others], limit)
    if np.isfinite(points[anchors, 0]).sum() < 3:
        return None
    projected = np.full((len(anchors), 2), np.nan)
    good = np.isfinite(points[anchors, 0])
    projected[good] = cameras[c].project(points[anchors][good])
    return projected


def detection_offset(frame: np.ndarray, c: int, cameras, anchors: np.ndarray, limit: float) -> float:
    """Camera ``c``'s offset in ``frame (C, K, 3)``: the median distance (pixels) of its ``anchors``
    keypoints from where the other cameras triangulate them; NaN where they triangulate fewer than
    3, or the camera sees none of them."""
    projected = _anchors_seen_by_others(frame, c, cameras, anchors, limit)
    return float("nan") if projected is None else _median(np.linalg.norm(frame[c, anchors, :2] - projected, axis=1))


def _drop_strangers(frame: np.ndarray, cameras, anchors: np.ndarray, limit: float) -> np.ndarray:
    """``frame (C, K, 3)`` without the detection of a camera whose anchors lie further than
    :data:`STRANGER_OFFSET` times ``limit`` from the other cameras' triangulation: another person's,
    where a detector that follows one person (MediaPipe) followed a bystander, not the subject."""
    if len(cameras) < 3:
        return frame
    frame = frame.copy()
    for c in range(len(cameras)):
        if detection_offset(frame, c, cameras, anchors, limit) > STRANGER_OFFSET * limit:
            frame[c] = np.nan
    return frame


def _undo_swaps(frame: np.ndarray, cameras, swap: np.ndarray, anchors: np.ndarray, limit: float) -> np.ndarray:
    """``frame (C, K, 3)`` with each camera's detection swapped left for right where the swapped one
    agrees better with the other cameras' triangulation."""
    if len(cameras) < 3:
        return frame
    frame = frame.copy()
    for c in range(len(cameras)):
        projected = _anchors_seen_by_others(frame, c, cameras, anchors, limit)
        if projected is None:
            continue
        as_is = _median(np.linalg.norm(frame[c, anchors, :2] - projected, axis=1))
        swapped = _median(np.linalg.norm(frame[c, swap[anchors], :2] - projected, axis=1))
        if np.isfinite(swapped) and (not np.isfinite(as_is) or swapped < 0.5 * as_is):
            frame[c] = frame[c, swap]
    return frame


def _median(values: np.ndarray) -> float:
    """Median of the finite values; NaN when there are none."""
    values = values[np.isfinite(values)]
    return float(np.median(values)) if len(values) else float("nan")


def humaneva_joints(points: np.ndarray, model: str) -> np.ndarray:
    """``(F, 15, 3)`` HumanEva joints (:data:`mmocap.body.MARKER_NAMES`) from triangulated keypoints:
    the 12 limb joints; pelvis, thorax and head are NaN (no layout marks them where the HumanEva
    joints are)."""
    names = MODELS[model]
    joints = np.full((len(points), len(MARKER_NAMES), 3), np.nan)
    for j, name in enumerate(MARKER_NAMES):
        if name in LIMB_JOINTS:
            joints[:, j] = points[:, names.index(LIMB_JOINTS[name])]
    return joints


def segment_lengths(joints: np.ndarray) -> dict[str, float]:
    """Median segment lengths (metres) of ``(F, 15, 3)`` joints, as :class:`mmocap.body.Subject`
    measurements: ``upper_arm``, ``forearm``, ``thigh``, ``shank`` (mean of both sides),
    ``shoulder_width``, ``hip_width``; a measurement without a frame that shows it is left out."""
    index = {name: i for i, name in enumerate(MARKER_NAMES)}

    def median_distance(pairs):
        distances = [np.linalg.norm(joints[:, index[a]] - joints[:, index[b]], axis=1) for a, b in pairs]
        values = np.concatenate(distances)
        values = values[np.isfinite(values)]
        return float(np.median(values)) if len(values) else None

    pairs = {
        "upper_arm": [("lshoulder", "lelbow"), ("rshoulder", "relbow")],
        "forearm": [("lelbow", "lwrist"), ("relbow", "rwrist")],
        "thigh": [("lhip", "lknee"), ("rhip", "rknee")],
        "shank": [("lknee", "lankle"), ("rknee", "rankle")],
        "shoulder_width": [("lshoulder", "rshoulder")],
        "hip_width": [("lhip", "rhip")],
    }
    lengths = {name: median_distance(p) for name, p in pairs.items()}
    return {name: value for name, value in lengths.items() if value is not None}
