"""2-D detections as anipose and FreeMoCap write them: DeepLabCut ``.h5`` and MediaPipe ``.npy``.

A recording's keypoints are OpenPose-format ``pose/<camera>_json/`` folders in any layout
(:mod:`mmocap.keypoints`). A folder without them is read in its own tool's format instead
(:func:`layout_sources`), converted to OpenPose's ``BODY_25B`` keypoints, so that everything after
reading (the subject among the people, the swaps, the triangulation, the person prior, the
keypoint term) is the same:

``anipose``
    ``pose-2d/<video stem>.h5`` per camera, or ``pose-2d-filtered/`` where anipose's filter wrote
    every camera's (the folder names are ``[pipeline] pose_2d`` and ``pose_2d_filter`` of the
    session's ``config.toml`` when it sets them). DeepLabCut's table: columns ``(scorer,
    [individuals,] bodyparts, coords)`` with coords ``x, y, likelihood`` in pixels of the video,
    a row per frame. Every individual of a multi-animal project is a person. The body parts are
    the project's own names, matched by :func:`body_part` (``left_knee``, ``knee_left``, ``LKnee``,
    ``l_knee`` are all ``LKnee``; the model zoo's ``full_human`` numbers its sides, ``1`` right and
    ``2`` left, in the MPII order it was trained on); the others are left out.
``freemocap``
    ``output_data/raw_data/mediapipe_2dData_numCams_numFrames_numTrackedPoints_pixelXY.npy``
    (``mediapipe2dData_...`` before FreeMoCap 1.1): ``(cameras, frames, points, 2 or 3)``, pixels
    of the videos, NaN where nothing was found, the 33 MediaPipe body landmarks first (hands and
    face follow and are left out). Its cameras are the videos of ``synchronized_videos/`` sorted by
    name, ignoring case, as FreeMoCap orders them. MediaPipe gives the 2-D points no confidence: a
    point that is there counts as found. OpenPose's ``Neck``, which MediaPipe has not, is the
    shoulders' midpoint.
"""

from __future__ import annotations

import re
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from mmocap.errors import MmocapError
from mmocap.keypoints import LIMB_JOINTS, MIN_CONFIDENCE, MODELS

#: The layout the detections are converted to.
MODEL = "BODY_25B"
#: anipose's default folders of 2-D detections (``[pipeline] pose_2d_filter`` and ``pose_2d``), filtered first.
ANIPOSE_FOLDERS = (("pose_2d_filter", "pose-2d-filtered"), ("pose_2d", "pose-2d"))
#: FreeMoCap's 2-D MediaPipe file, newest name first.
FREEMOCAP_FILES = tuple(Path("output_data") / "raw_data" / f"mediapipe{sep}2dData_numCams_numFrames_numTrackedPoints_pixelXY.npy"
                        for sep in ("_", ""))
#: MediaPipe Pose's 33 landmarks, in its order, named as :data:`mmocap.keypoints.MODELS` names them.
MEDIAPIPE_BODY = ("Nose", "LEyeInner", "LEye", "LEyeOuter", "REyeInner", "REye", "REyeOuter", "LEar", "REar", "MouthL",
                  "MouthR", "LShoulder", "RShoulder", "LElbow", "RElbow", "LWrist", "RWrist", "LPinky", "RPinky", "LIndex",
                  "RIndex", "LThumb", "RThumb", "LHip", "RHip", "LKnee", "RKnee", "LAnkle", "RAnkle", "LHeel", "RHeel",
                  "LBigToe", "RBigToe")

_SIDED = {"shoulder": "Shoulder", "elbow": "Elbow", "wrist": "Wrist", "hip": "Hip", "knee": "Knee", "ankle": "Ankle",
          "eye": "Eye", "ear": "Ear", "heel": "Heel", "bigtoe": "BigToe", "footindex": "BigToe", "toe": "BigToe",
          "smalltoe": "SmallToe"}
_UNSIDED = {"nose": "Nose", "neck": "Neck", "head": "Head", "headtop": "Head", "forehead": "Head"}
_SIDES = (("left", "L"), ("right", "R"), ("l", "L"), ("r", "R"))


def body_part(name: str) -> str | None:
    """The ``BODY_25B`` keypoint a body part's name means, or None for one it has not.

    Examples: ``left_shoulder``, ``shoulder_left``, ``LShoulder``, ``l_shoulder``, ``leftShoulder``
    and ``shoulder2`` (DeepLabCut's ``full_human``) are ``LShoulder``; ``right_foot_index`` is
    ``RBigToe``; ``nose``, ``neck`` and ``head``/``forehead`` need no side; ``chin`` is None.
    """
    spaced = re.sub(r"(?<=[a-z0-9])(?=[A-Z])|(?<=[A-Z])(?=[A-Z][a-z])", " ", name)
    tokens = [token for token in re.split(r"[^0-9a-z]+", spaced.lower()) if token]
    side, rest = None, []
    for token in tokens:
        sided = dict(_SIDES).get(token)
        if sided and side is None and len(tokens) > 1:
            side = sided
        else:
            rest.append(token)
    word = "".join(rest)
    if side is None and word[-1:] in ("1", "2") and word[:-1] in _SIDED:
        side, word = ("R" if word[-1] == "1" else "L"), word[:-1]  # full_human: MPII's right side first
    if side is None:
        for prefix, letter in _SIDES:
            for stem in (word[len(prefix):] if word.startswith(prefix) else None,
                         word[: -len(prefix)] if word.endswith(prefix) else None):
                if stem in _SIDED:
                    return letter + _SIDED[stem]
        return _UNSIDED.get(word)
    return side + _SIDED[word] if word in _SIDED else None


def _limbs_missing(found: set[str], source: Path, parts: list[str]) -> None:
    if not set(LIMB_JOINTS.values()) & found:
        raise MmocapError(f"no body part names a limb joint (shoulder, elbow, wrist, hip, knee, ankle with a side); it has "
                          f"{', '.join(parts[:12])}{' ...' if len(parts) > 12 else ''}", source=source)


@dataclass(frozen=True)
class DeepLabCutFile:
    """One camera's DeepLabCut detections (``.h5``): a keypoint source of :func:`mmocap.keypoints.load_keypoints`."""

    path: Path
    model = MODEL

    @property
    def files(self) -> list[Path]:
        return [self.path]

    def read(self, n_frames: int) -> list[np.ndarray]:
        """Per frame, ``(P, 25, 3) float64`` (u, v, likelihood) in ``BODY_25B`` order of the people
        found (an individual with no part over :data:`mmocap.keypoints.MIN_CONFIDENCE` is not).

        Raises MmocapError naming the file: unreadable, not a DeepLabCut table, no limb joint among
        its body parts, two parts for one keypoint, more rows than the video has frames.
        """
        import pandas as pd

        try:
            table = pd.read_hdf(self.path)
        except (OSError, ValueError, KeyError, TypeError, RuntimeError) as error:  # HDF5ExtError is a RuntimeError
            # HDF5's errors carry its whole back trace: its last line says what failed.
            reason = (str(error).strip().splitlines() or [""])[-1].strip()
            raise MmocapError(f"unreadable DeepLabCut detections ({error.__class__.__name__}: {reason})",
                              source=self.path) from None
        names = list(getattr(getattr(table, "columns", None), "names", None) or [])
        if not isinstance(table, pd.DataFrame) or "bodyparts" not in names or "coords" not in names:
            raise MmocapError("not DeepLabCut detections (columns scorer, bodyparts, coords)", source=self.path)
        if len(table) > n_frames:
            raise MmocapError(f"{len(table)} rows for a video of {n_frames} frames", source=self.path)
        columns = table.columns
        scorer = columns.get_level_values(0)[0]  # the first scorer's, as anipose reads it
        table = table.loc[:, columns.get_level_values(0) == scorer]
        individuals = list(dict.fromkeys(table.columns.get_level_values("individuals"))) if "individuals" in names else [None]
        parts = list(dict.fromkeys(table.columns.get_level_values("bodyparts")))
        keys, slots = MODELS[MODEL], {}
        for part in parts:
            name = body_part(part)
            if name is None:
                continue
            if name in slots:
                raise MmocapError(f"body parts {slots[name]!r} and {part!r} are both {name}", source=self.path)
            slots[name] = part
        _limbs_missing(set(slots), self.path, parts)
        people = np.zeros((len(table), len(individuals), len(keys), 3))
        flat = table.droplevel(0, axis=1)
        for p, individual in enumerate(individuals):
            person = flat if individual is None else flat.xs(individual, axis=1, level="individuals")
            present = set(person.columns.get_level_values(0))
            for name, part in slots.items():
                if part not in present:  # a multi-animal project's parts of its "single" individual only
                    continue
                try:
                    values = person[part][["x", "y", "likelihood"]].to_numpy(dtype=np.float64)
                except (KeyError, ValueError, TypeError):
                    raise MmocapError(f"body part {part!r} lacks numbers x, y, likelihood", source=self.path) from None
                people[:, p, keys.index(name)] = values
        people[~np.isfinite(people).all(axis=-1)] = 0.0  # not found
        frames = [frame[(frame[:, :, 2] >= MIN_CONFIDENCE).any(axis=1)] for frame in people]
        return frames + [np.empty((0, len(keys), 3))] * (n_frames - len(frames))


@dataclass(frozen=True)
class MediaPipeCamera:
    """One camera of FreeMoCap's MediaPipe ``.npy`` (camera ``index`` of its first axis): a keypoint
    source of :func:`mmocap.keypoints.load_keypoints`."""

    path: Path
    index: int
    model = MODEL

    @property
    def files(self) -> list[Path]:
        return [self.path]

    def read(self, n_frames: int) -> list[np.ndarray]:
        """Per frame, ``(P, 25, 3) float64`` in ``BODY_25B`` order: one person (confidence 1 where
        MediaPipe gives a point), or none where it gives no body point."""
        array = read_mediapipe(self.path)
        if array.shape[1] > n_frames:
            raise MmocapError(f"{array.shape[1]} frames for a video of {n_frames}", source=self.path)
        keys = MODELS[MODEL]
        body = np.asarray(array[self.index, :, : len(MEDIAPIPE_BODY), :2], dtype=np.float64)
        people = np.zeros((len(body), 1, len(keys), 3))
        for m, name in enumerate(MEDIAPIPE_BODY):
            if name in keys:
                seen = np.isfinite(body[:, m]).all(axis=1)
                people[seen, 0, keys.index(name)] = np.c_[body[seen, m], np.ones(int(seen.sum()))]
        # OpenPose's Neck, which MediaPipe has not, is the shoulders' midpoint: the bone to the head
        # of the person prior and the subject's region (mmocap.plate.person_prior).
        shoulders = people[:, 0, [keys.index("LShoulder"), keys.index("RShoulder")]]
        both = (shoulders[:, :, 2] > 0).all(axis=1)
        people[both, 0, keys.index("Neck")] = shoulders[both].mean(axis=1)
        frames = [frame[(frame[:, :, 2] > 0).any(axis=1)] for frame in people]
        return frames + [np.empty((0, len(keys), 3))] * (n_frames - len(frames))


def read_mediapipe(path: Path) -> np.ndarray:
    """FreeMoCap's 2-D array ``(C, F, N, 2 or 3)``, memory-mapped; MmocapError naming the file when
    it cannot be read or has another shape (N below the 33 body landmarks)."""
    try:
        array = np.load(path, mmap_mode="r", allow_pickle=False)
    except (OSError, ValueError) as error:
        raise MmocapError(f"unreadable MediaPipe detections ({error.__class__.__name__}: {error})", source=path) from None
    if array.ndim != 4 or array.shape[2] < len(MEDIAPIPE_BODY) or array.shape[3] not in (2, 3):
        raise MmocapError(f"has shape {array.shape}, not (cameras, frames, points >= {len(MEDIAPIPE_BODY)}, 2 or 3)",
                          source=path)
    return array


def _anipose_folder(session: Path, setting: str, default: str) -> Path:
    """A detections folder of an anipose session, as its ``config.toml``'s ``[pipeline]`` names it."""
    from mmocap.datasets.layouts import anipose_setting

    name, _ = anipose_setting(session, "pipeline", setting)
    return session / name if isinstance(name, str) and name else session / default


def layout_sources(folder: Path, layout, chosen: list[str], names: list[str]) -> list | None:
    """The keypoint sources (:class:`DeepLabCutFile` or :class:`MediaPipeCamera`, one per camera of
    ``chosen``, keys of ``layout.videos``; ``names`` the cameras' names for errors) that an anipose
    or FreeMoCap ``folder`` holds in its tool's format; None where it holds none.

    Raises MmocapError when some cameras have detections and others not, or FreeMoCap's file has
    another number of cameras than ``synchronized_videos/``.
    """
    if layout.kind == "anipose":
        for setting, default in ANIPOSE_FOLDERS:
            where = _anipose_folder(folder, setting, default)
            files = {key: where / f"{layout.videos[key].stem}.h5" for key in chosen}
            present = [key for key, path in files.items() if path.is_file()]
            if len(present) == len(chosen):
                return [DeepLabCutFile(files[key]) for key in chosen]
            if present and setting == "pose_2d":
                lacking = [name for key, name in zip(chosen, names) if key not in present]
                raise MmocapError(f"no detections for camera(s) {', '.join(lacking)} (<video stem>.h5)", source=where)
        return None
    if layout.kind == "freemocap":
        path = next((folder / name for name in FREEMOCAP_FILES if (folder / name).is_file()), None)
        if path is None:
            return None
        order = sorted(layout.videos, key=lambda key: layout.videos[key].name.lower())
        cameras = read_mediapipe(path).shape[0]
        if cameras != len(order):
            raise MmocapError(f"has {cameras} cameras for the {len(order)} videos of {layout.videos_dir.name}/",
                              source=path)
        return [MediaPipeCamera(path, order.index(key)) for key in chosen]
    return None


# -- writing, for the synthetic generator ------------------------------------------------------------


def dlc_part_name(name: str) -> str:
    """The DeepLabCut body part (COCO-style, ``left_knee``) the synthetic generator writes for a keypoint."""
    side = {"L": "left_", "R": "right_"}.get(name[0]) if name[1:2].isupper() else None
    stem = name[1:] if side else name
    return (side or "") + re.sub(r"(?<!^)(?=[A-Z])", "_", stem).lower()


def write_deeplabcut(path: Path, detections: np.ndarray, names: tuple[str, ...]) -> None:
    """Write one camera's ``detections (F, K, 3)``, or ``(F, P, K, 3)`` of P people (u, v,
    confidence; 0 where missed), of keypoints ``names`` as a DeepLabCut ``.h5``: one individual, or
    a multi-animal table of P (``person0``, ...); the parts whose keypoint is ever found."""
    import pandas as pd

    from mmocap import atomic

    people = detections[:, None] if detections.ndim == 3 else detections
    used = [k for k in range(len(names)) if (people[:, :, k, 2] > 0).any()]
    levels, level_names = [["DLC_mmocap"], [dlc_part_name(names[k]) for k in used], ["x", "y", "likelihood"]], [
        "scorer", "bodyparts", "coords"]
    if detections.ndim == 4:
        levels.insert(1, [f"person{p}" for p in range(people.shape[1])])
        level_names.insert(1, "individuals")
    values = people[:, :, used].copy()
    values[values[..., 2] <= 0, :2] = np.nan
    table = pd.DataFrame(values.reshape(len(values), -1),
                         columns=pd.MultiIndex.from_product(levels, names=level_names))
    path.parent.mkdir(parents=True, exist_ok=True)
    with atomic.atomic_path(path) as tmp:
        table.to_hdf(tmp, key="df_with_missing", format="table", mode="w")


def write_mediapipe(path: Path, detections: np.ndarray, names: tuple[str, ...]) -> None:
    """Write ``detections (C, F, K, 3)`` of keypoints ``names`` as FreeMoCap's 2-D MediaPipe array:
    the body landmarks MediaPipe shares with them, NaN elsewhere and where missed (the 42 hand and
    478 face points NaN too, the third channel 0 as MediaPipe's depth is not simulated)."""
    from mmocap import atomic

    array = np.full(detections.shape[:2] + (len(MEDIAPIPE_BODY) + 42 + 478, 3), np.nan)
    for m, name in enumerate(MEDIAPIPE_BODY):
        if name in names:
            found = detections[:, :, names.index(name), 2] > 0
            array[found, m, :2] = detections[:, :, names.index(name), :2][found]
            array[found, m, 2] = 0.0
    path.parent.mkdir(parents=True, exist_ok=True)
    with atomic.atomic_path(path) as tmp, open(tmp, "wb") as handle:
        np.save(handle, array)
