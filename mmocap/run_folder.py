"""The run folder: its files, their formats, resume, the writer's lock, and reopening a run.

A run folder (written by :func:`mmocap.track.run_track`) holds

- ``poses.csv``: one row per tracked frame, :data:`POSE_COLUMNS` (the 51 pose parameters in
  full precision, so that a resumed run continues from exactly the pose it wrote);
- ``errors.csv``: one row per tracked frame, ``frame, error_mm, <marker>_mm ...`` (Eq. 8 on
  the 15 joint centres, empty fields where a frame has no ground truth), then, where the
  sequence's ground truth has the :data:`mmocap.body.SKIN_MARKERS`, ``marker_error_mm,
  <NAME>_skin_mm ...`` (Eq. 8 on the skin markers; empty where a marker is not known). A run
  from before the skin columns keeps its header: it is complete, and resumes, as it is;
- ``quality.csv``: one row per tracked frame, :func:`quality_columns`: how well the fitted body
  explains the masks (IoU, precision, recall, per camera IoU), the distance of its limb joints to
  the 2-D keypoints where the recording has them, and whether the frame counts as lost; measured
  without ground truth;
- ``run.json``: the resolved config, its digest, the status (``running`` or ``complete``) and,
  once complete, the summary; never NaN (JSON has none: a missing figure is ``null``);
- ``.lock`` while a process writes the folder (:func:`mmocap.locks.folder_lock`).

Each frame appends its poses row, then its errors row, each one ``write`` of a whole line, so a
kill leaves at most a partial last line in either file, or a poses row without its errors row.
:func:`prepare_run_folder` keeps the frames complete in both and rewrites the files to them.
This module is the only one that reads or writes these files; :func:`mmocap.inputs.open_run`
reopens a run's inputs from its ``run.json``.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import math
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from mmocap import atomic
from mmocap.config import TrackConfig, config_to_dict, parse_track_config, pose_relevant, record_config
from mmocap.errors import MmocapError
from mmocap.skeleton import PARAM_NAMES

POSE_COLUMNS = ("frame", "fitness", "evaluations", "eval_ms", "frame_ms") + PARAM_NAMES
RUN_FORMAT = 1
POSES_CSV = "poses.csv"
ERRORS_CSV = "errors.csv"
QUALITY_CSV = "quality.csv"
RUN_JSON = "run.json"


#: The column of errors.csv that starts the skin markers' part (absent in runs without them).
MARKER_ERROR_COLUMN = "marker_error_mm"


def error_columns(marker_names: Sequence[str], skin_names: Sequence[str] = ()) -> tuple[str, ...]:
    """The header of ``errors.csv`` for these joint markers and, when ``skin_names`` are given,
    the skin markers: ``frame, error_mm, <joint>_mm ... [, marker_error_mm, <NAME>_skin_mm ...]``."""
    joints = ("frame", "error_mm") + tuple(f"{name}_mm" for name in marker_names)
    if not skin_names:
        return joints
    return joints + (MARKER_ERROR_COLUMN,) + tuple(f"{name}_skin_mm" for name in skin_names)


def quality_columns(camera_names: Sequence[str]) -> tuple[str, ...]:
    """The header of ``quality.csv`` for these cameras."""
    return ("frame", "iou", "precision", "recall", "keypoint_px", "lost") + tuple(f"iou_{name}" for name in camera_names)


def quality_row(frame: int, model: np.ndarray, overlap: np.ndarray, foreground: np.ndarray, keypoint_px: float | None,
                lost: bool) -> list[str]:
    """One ``quality.csv`` row from the fitted pose's per-camera counts ``model (C,)`` (|M|),
    ``overlap (C,)`` (|M∩F|) and ``foreground (C,)`` (|F|): the means over cameras of IoU
    ``|M∩F| / |M∪F|``, precision ``|M∩F| / |M|`` and recall ``|M∩F| / |F|`` (an empty
    denominator counts 0), then each camera's IoU."""
    model, overlap, foreground = (np.asarray(x, dtype=np.float64) for x in (model, overlap, foreground))
    with np.errstate(invalid="ignore", divide="ignore"):
        iou = np.nan_to_num(overlap / (model + foreground - overlap))
        precision = np.nan_to_num(overlap / model)
        recall = np.nan_to_num(overlap / foreground)
    kp = "" if keypoint_px is None or not np.isfinite(keypoint_px) else repr(float(keypoint_px))
    return ([str(int(frame)), repr(float(iou.mean())), repr(float(precision.mean())), repr(float(recall.mean())), kp,
             str(int(bool(lost)))] + [repr(float(v)) for v in iou])


def config_digest(config: TrackConfig) -> str:
    """Hash of everything that changes the poses (not the output folder)."""
    data = pose_relevant(config_to_dict(config))
    data.pop("output")
    return hashlib.sha256(json.dumps(data, sort_keys=True).encode()).hexdigest()[:16]


# -- CSV rows -----------------------------------------------------------------------------------------


def read_rows(path: Path) -> tuple[list[str], list[list[str]]]:
    """Header and complete rows of a CSV written row by row by this module.

    What follows the last newline is a row cut by a kill and is dropped; a complete line with
    the wrong number of fields is damage, not a kill, and is refused.

    Raises
    ------
    MmocapError
        The file is unreadable or a complete line does not have the header's field count.
    """
    try:
        text = path.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as error:
        raise MmocapError(f"cannot read: {error}", source=path) from None
    lines = text.split("\n")
    header = lines[0].split(",") if len(lines) > 1 and lines[0] else []
    rows = []
    for number, line in enumerate(lines[1:-1], start=2):
        fields = line.split(",")
        if len(fields) != len(header):
            raise MmocapError(f"line {number} has {len(fields)} fields, the header {len(header)}", source=path)
        rows.append(fields)
    return header, rows


def format_rows(header: Sequence[str], rows: Sequence[Sequence[str]]) -> str:
    """CSV text of a header and rows (fields are numbers or empty, so no quoting is needed)."""
    return ",".join(header) + "\n" + "".join(",".join(row) + "\n" for row in rows)


def format_pose_row(frame: int, fitness: float, evaluations: int, eval_ms: float, frame_ms: float, pose: np.ndarray) -> list[str]:
    """One ``poses.csv`` row; floats as ``repr`` so that they read back bit for bit."""
    return [str(int(frame)), repr(float(fitness)), str(int(evaluations)), repr(float(eval_ms)), repr(float(frame_ms))] + [
        repr(float(v)) for v in pose
    ]


def error_row(frame: int, n_markers: int, error: float | None = None, per_joint: np.ndarray | None = None,
              n_skin: int = 0, skin_error: float | None = None, per_skin: np.ndarray | None = None) -> list[str]:
    """One ``errors.csv`` row; empty error fields for a frame without ground truth (``error`` None).

    Parameters
    ----------
    frame : int
    n_markers : int
        The joint columns of the header.
    error : float, optional
        Eq. 8 over the joints, mm; None without ground truth.
    per_joint : (n_markers,) float64, optional
    n_skin : int
        The skin-marker columns of the header (0: the header has none, nor ``marker_error_mm``).
    skin_error : float, optional
        Eq. 8 over the skin markers known in the frame, mm; None (or NaN) when none is.
    per_skin : (n_skin,) float64, optional
        Each skin marker's distance, mm; a NaN (marker not known) is written as an empty field.
    """
    row = [str(int(frame))] + ([""] * (n_markers + 1) if error is None else
                               [repr(float(error))] + [repr(float(d)) for d in per_joint])
    if n_skin:
        if skin_error is None or not math.isfinite(skin_error):
            row += [""] * (n_skin + 1)
        else:
            row += [repr(float(skin_error))] + [repr(float(d)) if math.isfinite(d) else "" for d in per_skin]
    return row


def pose_of_row(row: Sequence[str]) -> np.ndarray:
    """The ``(51,) float64`` pose of a ``poses.csv`` row."""
    return np.array([float(v) for v in row[len(POSE_COLUMNS) - len(PARAM_NAMES) :]])


# -- reading a run ----------------------------------------------------------------------------------


@dataclass(frozen=True)
class RunPoses:
    """The rows of a run's ``poses.csv``.

    Attributes
    ----------
    folder : Path
    frames : (F,) int64
        Video frame numbers (HumanEva numbering), increasing.
    fitness : (F,) float64
    evaluations : (F,) int64
    poses : (F, 51) float64
    """

    folder: Path
    frames: np.ndarray
    fitness: np.ndarray
    evaluations: np.ndarray
    poses: np.ndarray


@dataclass(frozen=True)
class RunErrors:
    """The rows of a run's ``errors.csv`` (NaN where a frame has no ground truth).

    Attributes
    ----------
    frames : (F,) int64
    error_mm : (F,) float64
        Eq. 8's mean over the joints.
    joint_names : tuple of str
        The per-joint columns without their ``_mm`` suffix.
    per_joint_mm : (F, J) float64
    marker_error_mm : (F,) float64 or None
        Eq. 8's mean over the skin markers; None for a run without the skin columns.
    skin_names : tuple of str
        The skin-marker columns without their ``_skin_mm`` suffix (empty without them).
    per_skin_mm : (F, S) float64
        Each skin marker's distance, NaN where it is not known; ``(F, 0)`` without them.
    """

    frames: np.ndarray
    error_mm: np.ndarray
    joint_names: tuple[str, ...]
    per_joint_mm: np.ndarray
    marker_error_mm: np.ndarray | None = None
    skin_names: tuple[str, ...] = ()
    per_skin_mm: np.ndarray | None = None


def _floats(rows: list[list[str]], column: int, path: Path, name: str) -> np.ndarray:
    try:
        return np.array([float(row[column]) if row[column] != "" else np.nan for row in rows])
    except ValueError:
        raise MmocapError(f"column {name!r} holds a value that is not a number", source=path) from None


def read_poses(folder: str | Path) -> RunPoses:
    """Read ``poses.csv`` of a run folder.

    Raises
    ------
    MmocapError
        The file is missing, has another header, holds no complete row, or a bad number.
    """
    folder = Path(folder)
    path = folder / POSES_CSV
    if not path.is_file():
        raise MmocapError("no poses.csv: not a run folder, or its run has not started", source=path)
    header, rows = read_rows(path)
    if tuple(header) != POSE_COLUMNS:
        raise MmocapError(
            "unexpected header; expected frame, fitness, evaluations, eval_ms, frame_ms, Tx ... RAnkle_Rz", source=path
        )
    if not rows:
        raise MmocapError("no tracked frames (only a header)", source=path)
    columns = [_floats(rows, i, path, name) for i, name in enumerate(POSE_COLUMNS)]
    poses = np.stack(columns[5:], axis=1)
    if not np.all(np.isfinite(poses)):
        raise MmocapError("a pose parameter is missing or not finite", source=path)
    frames = columns[0].astype(np.int64)
    if np.any(np.diff(frames) <= 0):
        raise MmocapError("frame numbers are not increasing", source=path)
    return RunPoses(folder, frames, columns[1], columns[2].astype(np.int64), poses)


def read_errors(folder: str | Path) -> RunErrors | None:
    """Read ``errors.csv`` of a run folder; None if the run has none."""
    path = Path(folder) / ERRORS_CSV
    if not path.is_file():
        return None
    header, rows = read_rows(path)
    if header[:2] != ["frame", "error_mm"]:
        raise MmocapError("unexpected header; expected frame, error_mm, <joint>_mm ...", source=path)
    columns = [_floats(rows, i, path, name) for i, name in enumerate(header)]
    skin = header.index(MARKER_ERROR_COLUMN) if MARKER_ERROR_COLUMN in header else len(header)

    def stacked(first: int, last: int) -> np.ndarray:
        return np.stack(columns[first:last], axis=1) if last > first else np.empty((len(rows), 0))

    names = tuple(name.removesuffix("_mm") for name in header[2:skin])
    errors = RunErrors(np.asarray(columns[0], dtype=np.int64), columns[1], names, stacked(2, skin))
    if skin == len(header):
        return dataclasses.replace(errors, per_skin_mm=np.empty((len(rows), 0)))
    return dataclasses.replace(errors, marker_error_mm=columns[skin],
                               skin_names=tuple(name.removesuffix("_skin_mm") for name in header[skin + 1:]),
                               per_skin_mm=stacked(skin + 1, len(header)))


# -- run.json -----------------------------------------------------------------------------------------


def _json_ready(value: Any) -> Any:
    """``value`` with every non-finite float replaced by None (JSON has no NaN or infinity)."""
    if isinstance(value, float):
        return value if math.isfinite(value) else None
    if isinstance(value, dict):
        return {key: _json_ready(item) for key, item in value.items()}
    if isinstance(value, (list, tuple)):
        return [_json_ready(item) for item in value]
    return value


def write_json(path: Path, record: dict[str, Any]) -> None:
    """Write a JSON record atomically, non-finite floats as ``null``."""
    atomic.write_text(path, json.dumps(_json_ready(record), indent=2, allow_nan=False, default=str) + "\n")


def read_json(path: Path) -> dict[str, Any] | None:
    """A JSON object from ``path``; None if the file does not exist.

    Raises
    ------
    MmocapError
        The file is unreadable, not JSON (NaN included) or not an object.
    """

    def no_constants(name: str):
        raise ValueError(f"{name} is not JSON")

    try:
        record = json.loads(path.read_text(encoding="utf-8"), parse_constant=no_constants)
    except FileNotFoundError:
        return None
    except (OSError, UnicodeDecodeError, ValueError) as error:
        raise MmocapError(f"unreadable ({error})", source=path) from None
    if not isinstance(record, dict):
        raise MmocapError("is not a JSON object", source=path)
    return record


def read_run_json(folder: str | Path) -> dict[str, Any] | None:
    """The record in a run folder's ``run.json``, None if it has none (see :func:`read_json`)."""
    return read_json(Path(folder) / RUN_JSON)


def run_record(config: TrackConfig, status: str, sequence: str, summary: dict[str, Any] | None,
               inputs_digest: str | None = None) -> dict[str, Any]:
    """What ``run.json`` holds: also the code that ran (commit, and whether mmocap's files differed
    from it) and the digest of the inputs it tracked (:func:`mmocap.inputs.RunInputs.digest`)."""
    from mmocap.machine import code_version, machine_info

    return {
        "format": RUN_FORMAT,
        "status": status,
        "config": config_to_dict(config),
        "config_digest": config_digest(config),
        "seed": config.tracker.seed,
        "strategy": config.tracker.strategy,
        "machine": machine_info(),
        "code": code_version(),
        "sequence": sequence,
        "inputs_digest": inputs_digest,
        "summary": summary,
    }


def intact_rows(pose_rows: list[list[str]], error_rows: list[list[str]], expected: Sequence[int]) -> tuple[int, str]:
    """How many leading rows of a run hold exactly what the tracker wrote: frame ``expected[i]`` in
    row i of both CSVs, every number a number (the pose's finite). With the reason the next row is
    not, or ``""``. A run resumed after them writes what an undamaged run does: each frame's search
    starts from the two rows before it and its own seed."""
    for i, (pose, error) in enumerate(zip(pose_rows, error_rows)):
        if i >= len(expected):
            return i, f"holds a row after the last frame to track ({expected[-1]})"
        if pose[0] != str(int(expected[i])):
            return i, f"row {i + 1} is frame {pose[0]!r}, where frame {int(expected[i])} should be"
        if error[0] != pose[0]:
            return i, f"row {i + 1} of errors.csv is frame {error[0]!r}, poses.csv's {pose[0]}"
        try:
            values = [float(v) for v in pose[1:]]
            [float(v) for v in error[1:] if v != ""]
        except ValueError:
            return i, f"frame {pose[0]}'s row holds a value that is not a number"
        if not all(math.isfinite(v) for v in values[4:]):
            return i, f"frame {pose[0]}'s pose is not finite"
    return min(len(pose_rows), len(error_rows)), ""


def finished_summary(config: TrackConfig, expected: Sequence[int] | None = None,
                     inputs_digest: str | None = None) -> dict[str, Any] | None:
    """The summary in ``run.json`` if the config's run folder holds a complete run of it, else None
    (also when run.json is unreadable: the run is then tried again, and reports why it cannot).

    Complete means the files agree, not only that run.json says so: both CSVs hold exactly the
    frame numbers to track, ``expected`` (by default the summary's count of consecutive frames),
    intact (:func:`intact_rows`), and the summary's mean error is errors.csv's; with
    ``inputs_digest``, the run tracked these inputs.
    Anything else is resumed (and so repaired) or refused by :func:`prepare_run_folder`.
    """
    folder = config.run_folder
    try:
        record = read_run_json(folder)
    except MmocapError:
        return None
    if not record or record.get("status") != "complete" or record.get("config_digest") != config_digest(config):
        return None
    if inputs_digest is not None and record.get("inputs_digest") not in (None, inputs_digest):
        return None
    summary = record.get("summary")
    if not isinstance(summary, dict):
        return None
    try:
        pose_rows = _resumable_rows(folder / POSES_CSV, POSE_COLUMNS)
        error_header, error_rows = read_rows(folder / ERRORS_CSV) if (folder / ERRORS_CSV).is_file() else ([], [])
    except MmocapError:
        return None
    if expected is None:  # without the sequence: the summary's count of consecutive frames from the first row's
        count = summary.get("frames")
        if not pose_rows or not isinstance(count, int) or not pose_rows[0][0].isdigit():
            return None
        first = config.sequence.first_frame or int(pose_rows[0][0])
        expected = list(range(first, first + count))
    kept, _ = intact_rows(pose_rows, error_rows, expected)
    if kept != len(expected) or len(pose_rows) != kept or len(error_rows) != kept:
        return None
    if not _agrees(error_rows, 1, summary.get("mean_error_mm")):
        return None
    # A run from before the skin columns has neither them nor their mean: complete all the same.
    if MARKER_ERROR_COLUMN in error_header and not _agrees(error_rows, error_header.index(MARKER_ERROR_COLUMN),
                                                           summary.get("mean_marker_error_mm")):
        return None
    return summary


def _agrees(error_rows: list[list[str]], column: int, stored: Any) -> bool:
    """Whether a summary's mean ``stored`` is the mean of errors.csv's ``column`` (or the column is empty)."""
    errors = [float(row[column]) for row in error_rows if row[column]]
    return not errors or (stored is not None and
                          abs(float(np.mean(errors)) - float(stored)) <= 1e-6 * max(1.0, abs(float(stored))))


def read_run_config(folder: str | Path) -> TrackConfig:
    """The resolved :class:`mmocap.config.TrackConfig` saved in a run folder's ``run.json``;
    MmocapError when it no longer matches the digest saved with it (edited by hand)."""
    path = Path(folder) / RUN_JSON
    record = read_run_json(folder)
    if record is None:
        raise MmocapError("no run.json: not a run folder", source=path)
    if not isinstance(record.get("config"), dict):
        raise MmocapError("missing field 'config' (the resolved track config)", source=path)
    config = parse_track_config(record_config(record["config"]), source=f"{path} (config)")
    if "config_digest" in record and record["config_digest"] != config_digest(config):
        raise MmocapError("its config no longer matches the digest it was tracked with (edited by hand?); track the "
                          "sequence again with --overwrite", source=path)
    return config


# -- resume ---------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class RunFiles:
    """The files of one run folder, the errors.csv header of its body's markers and the
    quality.csv header of its cameras."""

    folder: Path
    error_columns: tuple[str, ...]
    quality_columns: tuple[str, ...] = ()

    @property
    def poses(self) -> Path:
        return self.folder / POSES_CSV

    @property
    def errors(self) -> Path:
        return self.folder / ERRORS_CSV

    @property
    def quality(self) -> Path:
        return self.folder / QUALITY_CSV

    @property
    def run_json(self) -> Path:
        return self.folder / RUN_JSON


def _resumable_rows(path: Path, header: tuple[str, ...] | tuple[tuple[str, ...], ...]) -> list[list[str]]:
    """The complete rows of a CSV of this run under ``header`` (or one of several headers)."""
    if not path.exists():
        return []
    accepted = header if header and isinstance(header[0], tuple) else (header,)
    found, rows = read_rows(path)
    if found and tuple(found) not in accepted:
        raise MmocapError("unexpected header (not written by this mmocap); use --overwrite to start again", source=path)
    return rows


def prepare_run_folder(
    folder: Path, config: TrackConfig, marker_names: Sequence[str], sequence: str, overwrite: bool,
    camera_names: Sequence[str] = (), expected: Sequence[int] | None = None, inputs_digest: str | None = None,
    note=None, skin_names: Sequence[str] = (),
) -> tuple[RunFiles, list[list[str]], list[list[str]], list[list[str]]]:
    """Create or reopen a run folder (the caller holds its :func:`mmocap.locks.folder_lock`).

    Marks the run ``running`` in run.json, keeps the frames complete in both CSVs (a partial
    last line in either, or a poses row without its errors row, is dropped) and rewrites the
    CSVs to them, so that rows are appended to whole lines. ``quality.csv`` keeps its rows of
    those frames; the caller measures the frames it lacks again (a run from before the file).
    With ``expected`` (the frame numbers to track) only the intact leading rows are kept
    (:func:`intact_rows`): a damaged row and those after it are tracked again, with one line to
    ``note``. A run of other inputs (``inputs_digest``: the sequence changed under it) is refused.
    ``errors.csv`` gets the skin-marker columns of ``skin_names`` (:func:`error_columns`), except
    in a run resumed from before them: a folder whose errors.csv holds rows under the joints-only
    header goes on in that header (``files.error_columns``), so that no frame is tracked again.

    Returns
    -------
    files : RunFiles
        Its ``error_columns`` are the header the run goes on writing.
    pose_rows, error_rows : list of list of str
        The complete rows already there, frame for frame.
    quality_rows : list of list of str
        The quality rows of the first of those frames (as many as ``quality.csv`` holds).

    Raises
    ------
    MmocapError
        The folder holds another config's run, an unreadable run.json, rows but no run.json,
        damaged CSVs, or the two CSVs disagree on their frames; nothing is changed then.
    """
    files = RunFiles(folder, error_columns(marker_names, skin_names), quality_columns(camera_names))
    joints_only = error_columns(marker_names)
    if overwrite:
        pose_rows, error_rows, quality_rows = [], [], []
    else:
        record = read_run_json(folder)
        if record is not None and record.get("config_digest") != config_digest(config):
            raise MmocapError(
                "holds a run of a different config; choose another output.folder or use --overwrite", source=files.run_json
            )
        known = None if record is None else record.get("inputs_digest")
        if inputs_digest is not None and known is not None and known != inputs_digest:
            raise MmocapError("holds a run of other inputs: the sequence (its videos, calibration, keypoints or ground "
                              "truth) changed since it was tracked; use --overwrite to track it again", source=files.run_json)
        pose_rows = _resumable_rows(files.poses, POSE_COLUMNS)
        error_rows = _resumable_rows(files.errors, (files.error_columns, joints_only))
        if record is None and (pose_rows or error_rows):
            raise MmocapError("holds tracked rows but no run.json; use --overwrite to start again", source=folder)
        done = min(len(pose_rows), len(error_rows))
        if expected is not None:
            intact, reason = intact_rows(pose_rows[:done], error_rows[:done], expected)
            if reason and note is not None:
                note(f"{folder}: {reason}; keeping the {intact} frame(s) before it and tracking the rest again")
            done = intact
        pose_rows, error_rows = pose_rows[:done], error_rows[:done]
        if error_rows and len(error_rows[0]) == len(joints_only) != len(files.error_columns):
            files = dataclasses.replace(files, error_columns=joints_only)  # a run from before the skin columns
        for number, (pose, error) in enumerate(zip(pose_rows, error_rows), start=2):
            if pose[0] != error[0]:
                raise MmocapError(
                    f"line {number} is frame {error[0]}, poses.csv's is frame {pose[0]}; use --overwrite to start again",
                    source=files.errors,
                )
        try:
            quality_rows = _resumable_rows(files.quality, files.quality_columns)
        except MmocapError:
            quality_rows = []  # measured again from the poses: nothing of the run is lost
        kept = 0
        while kept < min(len(quality_rows), done) and quality_rows[kept][0] == pose_rows[kept][0]:
            kept += 1
        quality_rows = quality_rows[:kept]
    write_json(files.run_json, run_record(config, "running", sequence, None, inputs_digest))
    atomic.write_text(files.poses, format_rows(POSE_COLUMNS, pose_rows))
    atomic.write_text(files.errors, format_rows(files.error_columns, error_rows))
    atomic.write_text(files.quality, format_rows(files.quality_columns, quality_rows))
    return files, pose_rows, error_rows, quality_rows
