"""The per-sequence tracking loop, its resumable outputs and its summary.

Per frame: foreground masks (Horprasert, undistorted) -> CMA-ES warm-started from the previous
frame's pose -> the 15 markers -> Eq. 8's error against the ground truth. Rows of ``poses.csv``
and ``errors.csv`` are appended and flushed frame by frame; a rerun of the same config resumes
after the last complete frame. Each frame's search is seeded from (seed, frame number) and starts
from the previous row as written (full precision), so a resumed run writes the same poses as an
uninterrupted one.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from mmocap import atomic
from mmocap.config import TrackConfig, config_to_dict
from mmocap.errors import MmocapError
from mmocap.skeleton import DEFAULT_DOF_MASK, N_PARAMS, PARAM_NAMES, load_joint_limits, rest_pose

POSE_COLUMNS = ("frame", "fitness", "evaluations", "eval_ms", "frame_ms") + PARAM_NAMES
RUN_FORMAT = 1


@dataclass(frozen=True)
class TrackSummary:
    """What a finished run reports (also saved in ``run.json``)."""

    folder: Path
    frames: int
    mean_error_mm: float
    median_error_mm: float
    masks_ms_per_frame: float
    fitness_ms_per_frame: float
    optimizer_ms_per_frame: float
    other_ms_per_frame: float
    frame_ms_per_frame: float
    resumed_from: int

    @property
    def fps(self) -> float:
        return 1000.0 / self.frame_ms_per_frame if self.frame_ms_per_frame > 0 else float("nan")


def config_digest(config: TrackConfig) -> str:
    """Hash of everything that changes the poses (not the output folder)."""
    data = config_to_dict(config)
    data.pop("output")
    return hashlib.sha256(json.dumps(data, sort_keys=True).encode()).hexdigest()[:16]


def frame_seed(seed: int, frame: int) -> int:
    """The search seed of one frame: independent streams per (seed, frame)."""
    return int(np.random.SeedSequence([seed, frame]).generate_state(1)[0])


# -- the sequence and its masks ------------------------------------------------------------------


def open_configured_sequence(config: TrackConfig, progress: bool = True):
    """Open (generating it first if it is a missing built-in) the configured sequence."""
    from mmocap.datasets import humaneva, synthetic

    spec = config.sequence
    if spec.source == "synthetic":
        root = synthetic.ensure_sequence(spec.name, spec.root, short=spec.short, progress=progress)
        subject, action = spec.name.split("_", 1)
    else:
        root, subject, action = spec.root, spec.subject, spec.action
    return humaneva.open_sequence(root, subject, action, spec.trial, cameras=spec.cameras)


def select_frames(sequence, first: int | None, last: int | None) -> np.ndarray:
    """Indices into ``sequence.frames`` of the configured range; MmocapError if it is outside."""
    frames = sequence.frames
    lo, hi = int(frames[0]), int(frames[-1])
    first = lo if first is None else first
    last = hi if last is None else last
    if first < lo or last > hi or first > hi or last < lo:
        raise MmocapError(
            f"frames {first}..{last} are outside the sequence's usable frames {lo}..{hi}", source="sequence.first_frame/last_frame"
        )
    indices = np.flatnonzero((frames >= first) & (frames <= last))
    if len(indices) == 0:
        raise MmocapError(f"no usable frame in {first}..{last}", source="sequence.first_frame/last_frame")
    return indices


def pinhole(cameras):
    """The cameras without distortion: the kernels see masks already undistorted to these."""
    return [dataclasses.replace(cam, dist=np.zeros(5)) for cam in cameras]


# -- resumable CSV output -------------------------------------------------------------------------


def _complete_rows(path: Path, n_fields: int) -> list[list[str]]:
    """Rows of a CSV written by this module, dropping a trailing partial line (a killed run)."""
    if not path.exists():
        return []
    text = path.read_text(encoding="utf-8")
    lines = text.split("\n")
    rows = []
    for line in lines[1:-1]:  # the header, and what follows the last newline, are not rows
        fields = line.split(",")
        if len(fields) != n_fields:
            break
        rows.append(fields)
    return rows


def _rewrite(path: Path, header: tuple[str, ...], rows: list[list[str]]) -> None:
    atomic.write_text(path, ",".join(header) + "\n" + "".join(",".join(row) + "\n" for row in rows))


@dataclass
class _RunFiles:
    poses: Path
    errors: Path
    run_json: Path
    error_columns: tuple[str, ...]


def _prepare_folder(folder: Path, config: TrackConfig, marker_names, overwrite: bool) -> tuple[_RunFiles, list[list[str]], list[list[str]]]:
    """Create or reopen a run folder; return its files and the complete rows already there."""
    files = _RunFiles(
        folder / "poses.csv", folder / "errors.csv", folder / "run.json",
        ("frame", "error_mm") + tuple(f"{name}_mm" for name in marker_names),
    )  # fmt: skip
    try:
        folder.mkdir(parents=True, exist_ok=True)
        probe = folder / ".write-test"
        probe.write_text("")
        probe.unlink()
    except OSError as error:
        raise MmocapError(f"cannot write the output folder: {error.strerror}", source=f"output.folder ({folder})") from None
    digest = config_digest(config)
    if files.run_json.exists() and not overwrite:
        try:
            previous = json.loads(files.run_json.read_text(encoding="utf-8"))
        except (OSError, json.JSONDecodeError):
            raise MmocapError("unreadable run.json; use --overwrite to start again", source=files.run_json) from None
        if previous.get("config_digest") != digest:
            raise MmocapError(
                "holds a run of a different config; choose another output.folder or use --overwrite", source=files.run_json
            )
    if overwrite:
        for path in (files.poses, files.errors, files.run_json):
            path.unlink(missing_ok=True)
    pose_rows = _complete_rows(files.poses, len(POSE_COLUMNS))
    error_rows = _complete_rows(files.errors, len(files.error_columns))
    # Keep only frames present in both files; the poses file is written first each frame.
    done = min(len(pose_rows), len(error_rows))
    pose_rows, error_rows = pose_rows[:done], error_rows[:done]
    _rewrite(files.poses, POSE_COLUMNS, pose_rows)
    _rewrite(files.errors, files.error_columns, error_rows)
    return files, pose_rows, error_rows


def _write_run_json(files: _RunFiles, config: TrackConfig, status: str, summary: dict | None, extra: dict) -> None:
    from mmocap.machine import machine_info

    record = {
        "format": RUN_FORMAT,
        "status": status,
        "config": config_to_dict(config),
        "config_digest": config_digest(config),
        "seed": config.tracker.seed,
        "strategy": config.tracker.strategy,
        "machine": machine_info(),
        "summary": summary,
        **extra,
    }
    atomic.write_text(files.run_json, json.dumps(record, indent=2) + "\n")


# -- the loop -----------------------------------------------------------------------------------------


def marker_errors_mm(estimated: np.ndarray, truth: np.ndarray) -> tuple[float, np.ndarray]:
    """Eq. 8: mean distance over the known joints, and the per-joint distances, in millimetres."""
    distances = np.linalg.norm(estimated - truth, axis=1) * 1000.0
    return float(np.nanmean(distances)), distances


def initial_pose(config: TrackConfig, body, sequence, index: int) -> np.ndarray:
    """The first frame's start: fitted to its ground-truth joints, or the rest pose there."""
    from mmocap.fitting import fit_pose_to_joints

    if config.tracker.init == "ground-truth":
        if not sequence.valid[index]:
            raise MmocapError(
                f"frame {int(sequence.frames[index])} has no ground truth to fit the first pose to; "
                "start at a frame with ground truth or set tracker.init=rest",
                source="tracker.init",
            )
        return fit_pose_to_joints(body, sequence.joints[index])
    return rest_pose(body.rest_pivots[0])


def run_track(
    config: TrackConfig,
    *,
    overwrite: bool = False,
    progress: bool = True,
    on_frame: Callable[[int, float, float], None] | None = None,
) -> TrackSummary:
    """Track the configured sequence and write ``poses.csv``, ``errors.csv`` and ``run.json``.

    Parameters
    ----------
    config : TrackConfig
    overwrite : bool
        Start again even if the folder holds a (possibly different) run.
    progress : bool
        Show progress bars (sequence generation and tracking).
    on_frame : callable, optional
        Called after each frame with (frames done, error in mm or NaN, seconds of the frame).

    Returns
    -------
    TrackSummary
    """
    from threadpoolctl import threadpool_limits

    from mmocap.body import load_body
    from mmocap.kernels import make_evaluator
    from mmocap.mask_cache import open_masks
    from mmocap.optimize import FrameOptimizer

    folder = config.run_folder
    sequence = open_configured_sequence(config, progress=progress)
    indices = select_frames(sequence, config.sequence.first_frame, config.sequence.last_frame)
    body = load_body(config.body.vertices, subject=config.body.measurements or sequence.subject, seed=config.body.seed)
    evaluator = make_evaluator(config.tracker.strategy, body, pinhole(sequence.cameras))
    masks_source = open_masks(sequence, config)
    limits = load_joint_limits()
    sigma = np.full(N_PARAMS, config.tracker.sigma_rotation)
    sigma[:3] = config.tracker.sigma_translation
    optimizer = FrameOptimizer(
        evaluator.evaluate, limits.lower, limits.upper, DEFAULT_DOF_MASK, sigma, config.tracker.evaluations, config.tracker.population
    )
    # Only now, with every input checked, does the run folder get touched.
    files, pose_rows, error_rows = _prepare_folder(folder, config, body.marker_names, overwrite)
    _write_run_json(files, config, "running", None, {"sequence": sequence.name})

    done = len(pose_rows)
    if done:
        previous = np.array([float(v) for v in pose_rows[-1][len(POSE_COLUMNS) - N_PARAMS :]])
    else:
        previous = initial_pose(config, body, sequence, int(indices[0]))
    todo = indices[done:]
    masks_source.fill(sequence.frames[todo], progress=progress)  # the first user of a sequence's masks fills the cache
    bar = None
    if progress and len(todo):
        from tqdm import tqdm

        bar = tqdm(total=len(indices), initial=done, unit="frame", desc=sequence.name, dynamic_ncols=True)
    frame_index = {int(f): i for i, f in enumerate(sequence.frames)}
    timings: list[tuple[float, float, float, float]] = []
    with threadpool_limits(limits=1, user_api="blas"), open(files.poses, "a", encoding="utf-8") as poses_out, open(
        files.errors, "a", encoding="utf-8"
    ) as errors_out:
        frames = masks_source.iter_masks(int(sequence.frames[todo[0]]), int(sequence.frames[todo[-1]])) if len(todo) else ()
        # A frame's time runs from the end of the previous frame, so it includes its masks.
        t0 = time.perf_counter()
        for frame_number, masks in frames:
            index = frame_index[int(frame_number)]
            evaluator.set_masks(masks)
            masks_seconds = time.perf_counter() - t0
            result = optimizer.optimize(previous, seed=frame_seed(config.tracker.seed, int(frame_number)))
            previous = result.pose
            if sequence.valid[index]:
                error, per_joint = marker_errors_mm(body.markers(result.pose[None])[0], sequence.joints[index])
                error_fields = [str(int(frame_number)), repr(error)] + [repr(float(d)) for d in per_joint]
            else:
                error = float("nan")
                error_fields = [str(int(frame_number))] + [""] * (len(files.error_columns) - 1)
            frame_seconds = time.perf_counter() - t0
            timings.append((masks_seconds, result.fitness_seconds, result.optimizer_seconds, frame_seconds))
            pose_fields = [
                str(int(frame_number)), repr(result.fitness), str(result.evaluations),
                repr(result.fitness_seconds * 1e3), repr(frame_seconds * 1e3),
            ] + [repr(float(v)) for v in result.pose]  # fmt: skip
            poses_out.write(",".join(pose_fields) + "\n")
            poses_out.flush()
            errors_out.write(",".join(error_fields) + "\n")
            errors_out.flush()
            pose_rows.append(pose_fields)
            error_rows.append(error_fields)
            if bar is not None:
                finished = [float(r[1]) for r in error_rows if r[1]]
                bar.set_postfix(err=f"{np.mean(finished):.1f}mm" if finished else "n/a", fps=f"{1.0 / frame_seconds:.2f}")
                bar.update(1)
            if on_frame is not None:
                on_frame(len(pose_rows), error, frame_seconds)
            t0 = time.perf_counter()
    if bar is not None:
        bar.close()
    from mmocap.plots import track_figures

    track_figures(folder)
    summary = _summarise(folder, pose_rows, error_rows, timings, resumed_from=done)
    _write_run_json(files, config, "complete", _summary_dict(summary), {"sequence": sequence.name})
    return summary


def _summarise(folder: Path, pose_rows, error_rows, timings, resumed_from: int) -> TrackSummary:
    """Errors over every frame of the run; the time split (video decoding and masks, fitness,
    optimiser, the rest: errors, CSV rows, progress) over the frames run by this call, since
    poses.csv keeps only the fitness and frame times, or over the CSV's frames if it ran none."""
    errors = np.array([float(r[1]) for r in error_rows if r[1]])
    if timings:
        masks_s, fitness_s, optimizer_s, frame_s = np.array(timings).mean(axis=0)
    else:
        fitness_s = np.mean([float(r[3]) for r in pose_rows]) / 1e3 if pose_rows else 0.0
        frame_s = np.mean([float(r[4]) for r in pose_rows]) / 1e3 if pose_rows else 0.0
        masks_s = optimizer_s = float("nan")
    return TrackSummary(
        folder=folder,
        frames=len(pose_rows),
        mean_error_mm=float(errors.mean()) if len(errors) else float("nan"),
        median_error_mm=float(np.median(errors)) if len(errors) else float("nan"),
        masks_ms_per_frame=float(masks_s * 1e3),
        fitness_ms_per_frame=float(fitness_s * 1e3),
        optimizer_ms_per_frame=float(optimizer_s * 1e3),
        other_ms_per_frame=float((frame_s - masks_s - fitness_s - optimizer_s) * 1e3),
        frame_ms_per_frame=float(frame_s * 1e3),
        resumed_from=resumed_from,
    )


def _summary_dict(summary: TrackSummary) -> dict:
    data = dataclasses.asdict(summary)
    data["folder"] = str(summary.folder)
    data["fps"] = summary.fps
    return data
