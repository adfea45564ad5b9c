"""The per-sequence tracking loop, its resumable outputs and its summary.

Per frame: foreground masks (Horprasert, undistorted) -> the search (``tracker.search`` with
``tracker.optimizer``), started at the previous frame's pose with its root moved on by
``tracker.prediction`` of its last move -> the 15 markers -> Eq. 8's error against the ground
truth. Rows of ``poses.csv`` and ``errors.csv`` are appended and flushed frame by frame; a rerun
of the same config resumes after the last complete frame. Each frame's search is seeded from
(seed, frame number) and starts from the last two rows as written (full precision), so a resumed
run writes the same poses as an uninterrupted one. The folder's files, their formats, resume and the writer's lock belong to
:mod:`mmocap.run_folder`.
"""

from __future__ import annotations

import dataclasses
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from mmocap import atomic, run_folder
from mmocap.config import TrackConfig
from mmocap.skeleton import DEFAULT_DOF_MASK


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


def predicted_start(previous: np.ndarray, before: np.ndarray | None, share: float) -> np.ndarray:
    """The start of the next frame's search: ``previous`` (51,) with its root translation moved on
    by ``share`` of its last step, from ``before`` (51,) to ``previous``; ``previous`` itself when
    there is no last step (``before`` None) or with ``share`` 0.

    A walking subject moves ~2 cm a frame at 60 Hz, one translation step size: started at the
    previous pose, the search ends behind the body by about that much (docs/tracking.md).
    """
    if before is None or share == 0:
        return previous
    start = previous.copy()
    start[:3] += share * (previous[:3] - before[:3])
    return start


def frame_seed(seed: int, frame: int) -> int:
    """The search seed of one frame: independent streams per (seed, frame)."""
    return int(np.random.SeedSequence([seed, frame]).generate_state(1)[0])


# -- the loop -----------------------------------------------------------------------------------------


def marker_errors_mm(estimated: np.ndarray, truth: np.ndarray) -> tuple[float, np.ndarray]:
    """Eq. 8: mean distance over the known joints, and the per-joint distances, in millimetres."""
    distances = np.linalg.norm(estimated - truth, axis=1) * 1000.0
    return float(np.nanmean(distances)), distances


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
    from mmocap.inputs import open_inputs
    from mmocap.kernels import make_evaluator
    from mmocap.search import make_search

    folder = config.run_folder
    inputs = open_inputs(config, progress=progress)  # checks background.per_camera against the cameras too
    sequence, indices, body = inputs.sequence, inputs.indices, inputs.body
    evaluator = make_evaluator(config.tracker.strategy, body, list(inputs.rig))
    optimizer = make_search(config.tracker, evaluator, inputs.limits.lower, inputs.limits.upper, DEFAULT_DOF_MASK)
    start = inputs.first_poses(evaluator)[0]
    # Only now, with every input checked, does the run folder get touched, by one process at a time.
    with run_folder.folder_lock(folder, "output.folder"):
        finished = None if overwrite else run_folder.finished_summary(config)
        if finished is not None and finished.get("frames") == len(indices):
            return _summary_from_dict(folder, finished)  # nothing to do: run.json stays as it is
        files, pose_rows, error_rows = run_folder.prepare_run_folder(folder, config, body.marker_names, sequence.name, overwrite)
        done = len(pose_rows)
        tracked = [run_folder.row_pose(row) for row in pose_rows[-2:]]  # as an uninterrupted run holds them
        timings = _track_frames(config, sequence, indices[done:], body, evaluator, inputs.masks, optimizer,
                                start, tracked, files, pose_rows, error_rows, progress, on_frame)
        from mmocap.plots import track_figures

        track_figures(folder)
        summary = _summarise(folder, pose_rows, error_rows, timings, resumed_from=done)
        run_folder.write_json(files.run_json, run_folder.run_record(config, "complete", sequence.name, _summary_dict(summary)))
    return summary


def _track_frames(config, sequence, todo, body, evaluator, masks_source, optimizer, start, tracked, files, pose_rows,
                  error_rows, progress, on_frame) -> list[tuple[float, float, float, float]]:  # fmt: skip
    """Track the frames ``todo`` (indices into ``sequence.frames``), appending to the CSVs and to
    ``pose_rows``/``error_rows``; return each frame's (masks, fitness, optimiser, frame) seconds.
    ``tracked`` holds the last (up to two) tracked poses, ``start`` the first frame's."""
    from threadpoolctl import threadpool_limits

    masks_source.fill(sequence.frames[todo], progress=progress)  # the first user of a sequence's masks fills the cache
    bar = None
    if progress and len(todo):
        from tqdm import tqdm

        bar = tqdm(total=len(pose_rows) + len(todo), initial=len(pose_rows), unit="frame", desc=sequence.name, dynamic_ncols=True)
    frame_index = {int(f): i for i, f in enumerate(sequence.frames)}
    n_markers = len(files.error_columns) - 2
    fitted = config.tracker.init == "ground-truth"  # the first frame's start is its own pose
    timings: list[tuple[float, float, float, float]] = []
    with threadpool_limits(limits=1, user_api="blas"), atomic.open_append(files.poses) as poses_out, atomic.open_append(
        files.errors
    ) as errors_out:
        # The cache's bit-packed rows go to the evaluator as they are (no unpacking and repacking);
        # decided after the fill, which turns the cache off when it cannot be written.
        packed = masks_source.cached
        frames = ()
        if len(todo):
            span = int(sequence.frames[todo[0]]), int(sequence.frames[todo[-1]])
            frames = masks_source.iter_packed(*span) if packed else masks_source.iter_masks(*span)
        # A frame's time runs from the end of the previous frame, so it includes its masks.
        t0 = time.perf_counter()
        for frame_number, masks in frames:
            index = frame_index[int(frame_number)]
            if packed:
                evaluator.set_packed_masks(masks, masks_source.width)
            else:
                evaluator.set_masks(masks)
            masks_seconds = time.perf_counter() - t0
            # The second frame moves on from the first frame's start only when that start is the
            # first frame's own pose (fitted to its ground truth; a step of about nothing); the
            # rest pose is no pose of the sequence.
            previous = tracked[-1] if tracked else start
            before = tracked[-2] if len(tracked) >= 2 else (start if tracked and fitted else None)
            frame_start = predicted_start(previous, before, config.tracker.prediction)
            result = optimizer.optimize(frame_start, seed=frame_seed(config.tracker.seed, int(frame_number)))
            tracked = [*tracked[-1:], result.pose]
            if sequence.valid[index]:
                error, per_joint = marker_errors_mm(body.markers(result.pose[None])[0], sequence.joints[index])
                error_fields = run_folder.error_row(frame_number, n_markers, error, per_joint)
            else:
                error = float("nan")
                error_fields = run_folder.error_row(frame_number, n_markers)
            frame_seconds = time.perf_counter() - t0
            timings.append((masks_seconds, result.fitness_seconds, result.optimizer_seconds, frame_seconds))
            pose_fields = run_folder.pose_row(
                frame_number, result.fitness, result.evaluations, result.fitness_seconds * 1e3, frame_seconds * 1e3, result.pose
            )
            # One write and flush per line, poses first: a kill leaves a partial last line or a
            # poses row without its errors row, both dropped on resume (run_folder.prepare_run_folder).
            poses_out.write(",".join(pose_fields) + "\n")  # each write is flushed
            errors_out.write(",".join(error_fields) + "\n")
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
    return timings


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


def _summary_from_dict(folder: Path, data: dict) -> TrackSummary:
    """A :class:`TrackSummary` from run.json's summary (``null`` figures read as NaN)."""
    fields = {f.name for f in dataclasses.fields(TrackSummary)} - {"folder"}
    values = {name: float("nan") if data.get(name) is None else data[name] for name in fields}
    values.update(frames=int(values["frames"]), resumed_from=int(values["frames"]))  # every frame was there already
    return TrackSummary(folder=folder, **values)
