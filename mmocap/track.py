"""The per-sequence tracking loop, its resumable outputs and its summary.

Per frame: foreground masks (Horprasert, undistorted) -> the search (``tracker.search`` with
``tracker.optimizer``), started at the previous frame's pose with its root moved on by
``tracker.prediction`` of its last move -> the 15 markers -> Eq. 8's error against the ground
truth, and where the ground truth has the skin markers (:data:`mmocap.body.SKIN_MARKERS`),
Eq. 8 on those as the paper scores it: the same markers on the tracker's own surface
(:class:`SkinMarkers`) against the subject's. Rows of ``poses.csv`` and ``errors.csv`` are
appended and flushed frame by frame; a rerun of the same config resumes after the last complete
frame. Each frame's search is seeded from (seed, frame number) and starts from the last two rows
as written (full precision), so a resumed run writes the same poses as an uninterrupted one. The
folder's files, their formats, resume and the writer's lock belong to :mod:`mmocap.run_folder`.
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
from mmocap.locks import folder_lock
from mmocap.skeleton import DEFAULT_DOF_MASK


@dataclass(frozen=True)
class TrackSummary:
    """What a finished run reports (also saved in ``run.json``).

    ``mean_error_mm`` is Eq. 8 on the 15 joint centres; ``mean_marker_error_mm`` Eq. 8 on the
    skin markers (:class:`SkinMarkers`), NaN (``null`` in run.json) for a sequence without them
    or a run from before them.
    """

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
    ground_truth_frames: int = 0
    iou_mean: float = float("nan")
    iou_min: float = float("nan")
    keypoint_px_mean: float = float("nan")
    lost_frames: int = 0
    mean_marker_error_mm: float = float("nan")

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


class SkinMarkers:
    """The :data:`mmocap.body.SKIN_MARKERS` on the tracker's surface, and Eq. 8 on them.

    The markers are the vertices :func:`mmocap.body.skin_marker_vertices` picks on the
    full-resolution skinned mesh of the tracker's measurements (``subject``: those the run's
    :class:`~mmocap.body.BodyModel` was built for), by the rule the synthetic generator places
    the subject's markers with; they are posed by linear blend skinning. The mesh and ``body``
    must share the skeleton (offsets and joint frames), so that a tracked pose means the same
    on both.

    Parameters
    ----------
    body : BodyModel
        The run's body.
    subject : Subject or mapping, optional
        Its measurements (:func:`mmocap.inputs.body_subject`).

    Raises
    ------
    MmocapError
        The skinned mesh's skeleton is not the body's.
    """

    def __init__(self, body, subject=None):
        from mmocap.body import SKIN_MARKERS, load_skinned_mesh, skin_marker_vertices
        from mmocap.errors import MmocapError

        self.mesh = load_skinned_mesh(subject)
        if not (np.allclose(self.mesh.offsets, body.offsets, rtol=0, atol=1e-12)
                and np.allclose(self.mesh.frames, body.frames, rtol=0, atol=1e-12)):
            raise MmocapError("the skinned mesh of the body's measurements has another skeleton than the body",
                              source="body.measurements")
        self.names: tuple[str, ...] = tuple(SKIN_MARKERS)
        self.vertices = skin_marker_vertices(self.mesh)

    def points(self, poses: np.ndarray) -> np.ndarray:
        """The markers ``(P, 8, 3) float64`` (metres) of poses ``(P, 51) float64``."""
        from mmocap.datasets.motion import skin_points

        return skin_points(self.mesh, np.asarray(poses, dtype=np.float64), self.vertices)

    def truth(self, sequence) -> np.ndarray:
        """The subject's markers ``(F, 8, 3) float64`` (metres, NaN where not known) per usable frame of ``sequence``."""
        return np.stack([sequence.skin_markers[name] for name in self.names], axis=1)

    def errors_mm(self, pose: np.ndarray, truth: np.ndarray) -> tuple[float, np.ndarray]:
        """Eq. 8 on the skin markers of one pose ``(51,) float64`` against ``truth (8, 3) float64``
        (metres, NaN rows where a marker is not known): the mean over the known markers (NaN when
        none is) and each marker's distance ``(8,) float64``, in millimetres."""
        distances = np.linalg.norm(self.points(pose[None])[0] - truth, axis=1) * 1000.0
        known = np.isfinite(distances)
        return (float(distances[known].mean()) if known.any() else float("nan")), distances


def skin_markers_of(sequence, body, subject) -> SkinMarkers | None:
    """The run's :class:`SkinMarkers` when ``sequence``'s ground truth has every one of them
    (``sequence.skin_markers``), else None (a HumanEva trial or recording without them)."""
    from mmocap.body import SKIN_MARKERS

    known = getattr(sequence, "skin_markers", None) or {}
    return SkinMarkers(body, subject) if all(name in known for name in SKIN_MARKERS) else None


#: ``tracker.keypoint_weight`` when null and the recording has keypoints.
DEFAULT_KEYPOINT_WEIGHT = 0.3


def keypoint_weight(config: TrackConfig, sequence) -> float:
    """The weight of the keypoint term (:mod:`mmocap.keypoint_fitness`) of a run: 0 without keypoints."""
    if sequence.keypoints is None:
        return 0.0
    weight = config.tracker.keypoint_weight
    return DEFAULT_KEYPOINT_WEIGHT if weight is None else float(weight)


#: Frames over which the keypoint-free start keeps its heading hypotheses before it chooses one.
HYPOTHESIS_FRAMES = 6
#: Hypotheses kept after the first frame. Four, not two: the rest pose's limbs fit no frame, so the
#: first frame often ranks a hypothesis 20-30 degrees off above the one nearest the subject's
#: heading, which wins over the 6 frames once it is kept (docs/recordings.md, "Four hypotheses
#: kept"); each one more costs 5 searches of a run's hundreds.
HYPOTHESES_KEPT = 4
#: After the first frame the best hypothesis is kept with the best of those facing more than this
#: many degrees away from it, where any do, then the next best: front and back look alike in
#: silhouettes, so the choice between them is made over all :data:`HYPOTHESIS_FRAMES` frames, not
#: in the first.
OTHER_WAY_DEG = 90.0


def heading_gap_deg(a: float, b: float) -> float:
    """How far apart two headings ``a`` and ``b`` (degrees) are on the circle, 0-180."""
    gap = abs(a - b) % 360.0
    return min(gap, 360.0 - gap)


def kept_hypotheses(hypotheses: list[dict], count: int = HYPOTHESES_KEPT) -> list[dict]:
    """The ``count`` hypotheses tracked on after the first frame, of ``hypotheses`` sorted best
    first, each with its ``history`` of poses: the best, then the best of those facing more than
    :data:`OTHER_WAY_DEG` away from it (the heading is the root's rotation about Z, ``pose[5]``),
    then the next best; fewer when fewer were tried."""
    best, *others = hypotheses
    heading = np.degrees(best["history"][-1][5])
    away = [heading_gap_deg(np.degrees(h["history"][-1][5]), heading) > OTHER_WAY_DEG for h in others]
    if any(away):
        others.insert(0, others.pop(away.index(True)))
    return [best, *others][:count]


def run_track(
    config: TrackConfig,
    *,
    overwrite: bool = False,
    progress: bool = True,
    on_frame: Callable[[int, float, float], None] | None = None,
    note: Callable[[str], None] | None = None,
) -> TrackSummary:
    """Track the configured sequence and write ``poses.csv``, ``errors.csv``, ``quality.csv`` and ``run.json``.

    Parameters
    ----------
    config : TrackConfig
    overwrite : bool
        Start again even if the folder holds a (possibly different) run.
    progress : bool
        Show progress bars (sequence generation and tracking).
    on_frame : callable, optional
        Called after each frame with (frames done, error in mm or NaN, seconds of the frame).
    note : callable, optional
        Takes one-line notes for the user (a calibration that looks off); default: stderr.

    Returns
    -------
    TrackSummary
    """
    from mmocap.arm_lengths import measure_arm_lengths
    from mmocap.inputs import (
        PREVIOUS_PASS,
        body_subject,
        measured_arm_names,
        measurements_note,
        note_to_stderr,
        open_inputs,
        open_sequence,
        previous_pass_config,
        refine_passes,
    )
    from mmocap.kernels import make_evaluator
    from mmocap.quality import calibration_check, calibration_warnings
    from mmocap.search import make_search

    note = note or note_to_stderr
    folder = config.run_folder
    opened = open_sequence(config, progress=progress)
    passes = refine_passes(config, opened)
    if passes:  # the pass before, in a run folder of its own inside this one (it resumes, too)
        previous = run_track(previous_pass_config(config, passes), overwrite=overwrite, progress=progress, note=note)
        note(f"background: fitted again with the previous pass's tracked body as the person prior "
             f"(that pass: mean IoU {previous.iou_mean:.3f}); tracking again")
        arms = measured_arm_names(config, opened)
        if arms:  # before the body is built from them; told once per run, not for its previous passes
            template = config.model_copy(update={"body": config.body.model_copy(update={"arm_lengths": "height"})})
            final = config.run_folder.name != PREVIOUS_PASS
            measure_arm_lengths(config, lambda: open_inputs(template, progress=False),
                                previous_pass_config(config, passes).run_folder, arms,
                                note if final else None, progress=progress and final)
    inputs = open_inputs(config, progress=progress, note=note)  # checks background.per_camera against the cameras too
    sequence, indices, body = inputs.sequence, inputs.indices, inputs.body
    evaluator = make_evaluator(config.tracker.strategy, body, list(inputs.rig))
    weight = keypoint_weight(config, sequence)
    if weight > 0:
        from mmocap.keypoint_fitness import KeypointFitness

        evaluator = KeypointFitness(evaluator, body, sequence.cameras, sequence.keypoints.model, weight)
    previous_masks = check = None
    if passes and config.tracker.previous_pass:  # its masks fresh: a sequence with a tracked body draws others
        previous_masks = open_inputs(previous_pass_config(config, passes), progress=False, note=note).masks
        check = make_evaluator(config.tracker.strategy, body, list(inputs.rig))
    optimizer = make_search(config.tracker, evaluator, inputs.limits.lower, inputs.limits.upper, DEFAULT_DOF_MASK,
                            previous_pass_check=check)
    skin = skin_markers_of(sequence, body, body_subject(config, sequence))
    told = measurements_note(body_subject(config, sequence))
    if told is not None and config.run_folder.name != PREVIOUS_PASS:  # once per run, not again for its previous pass
        note(told)
    # A resumed run uses the start only where it is the first frame's own pose (the second frame's
    # prediction moves on from it); made here all the same, since it may refuse the run.
    starts = inputs.first_poses(evaluator)
    # Only now, with every input checked, does the run folder get touched, by one process at a time.
    digest = inputs.digest()
    expected = [int(f) for f in inputs.frame_numbers]
    with folder_lock(folder, "output.folder"):
        finished = None if overwrite else run_folder.finished_summary(config, expected, digest)
        if finished is not None and finished.get("frames") == len(indices):
            return _summary_from_dict(folder, finished)  # nothing to do: run.json stays as it is
        # A resumed run chose its start before it stopped: the choice stays in its record.
        earlier = None if overwrite else (run_folder.read_run_json(folder) or {}).get("start_choice")
        files, pose_rows, error_rows, quality_rows = run_folder.prepare_run_folder(
            folder, config, body.marker_names, sequence.name, overwrite, sequence.rig.names, expected, digest, note,
            skin_names=() if skin is None else skin.names)
        done = len(pose_rows)
        checked = calibration_check(sequence)
        for line in calibration_warnings(checked, sequence):
            note(line)
        # A run resumed from before the skin columns goes on without them (files.error_columns).
        skin = skin if run_folder.MARKER_ERROR_COLUMN in files.error_columns else None
        loop = _Loop(config, inputs, evaluator, optimizer, files, pose_rows, error_rows, quality_rows, skin,
                     previous_masks)
        loop.measure_kept(progress)
        timings = loop.track(indices[done:], starts, progress, on_frame)
        from mmocap.plots import track_figures

        track_figures(folder)
        summary = _summarise(folder, pose_rows, error_rows, quality_rows, timings, resumed_from=done,
                             columns=files.error_columns)
        record = run_folder.run_record(config, "complete", sequence.name, _summary_dict(summary), digest)
        record["subject"] = {"measurements": dict(body_subject(config, sequence) or {}),
                             "from": "body.measurements" if config.body.measurements else "the sequence"}
        record["calibration_check_px"] = checked
        record["images"] = {cam.name: [cam.width, cam.height] for cam in sequence.rig}  # the working resolution
        record["background_refinements"] = passes
        record["start_choice"] = loop.start_choice or earlier
        run_folder.write_json(files.run_json, record)
    return summary


def start_choice(hypotheses: list[dict], count: int) -> dict:
    """How the keypoint-free start chose its heading (run.json's ``start_choice``): the hypotheses
    tried, the frames they were compared over, the chosen and the runner-up's heading at the end of
    those frames (degrees) and mean fitness, and their gaps (None without a runner-up). ``hypotheses``
    are sorted best first, each with its ``history`` of poses and summed ``fitness``."""
    frames = len(hypotheses[0]["history"])

    def summary(hypothesis):
        return {"heading_deg": float(np.degrees(hypothesis["history"][-1][5]) % 360.0),
                "mean_fitness": hypothesis["fitness"] / frames}

    chosen = summary(hypotheses[0])
    runner_up = summary(hypotheses[1]) if len(hypotheses) > 1 else None
    record = {"hypotheses": count, "frames": frames, "chosen": chosen, "runner_up": runner_up,
              "heading_gap_deg": None, "fitness_gap": None}
    if runner_up is not None:
        record.update(heading_gap_deg=float(heading_gap_deg(chosen["heading_deg"], runner_up["heading_deg"])),
                      fitness_gap=float(runner_up["mean_fitness"] - chosen["mean_fitness"]))
    return record


class _Loop:
    """One run's frame loop: the search per frame, and each frame's rows in the three CSVs."""

    def __init__(self, config, inputs, evaluator, optimizer, files, pose_rows, error_rows, quality_rows, skin=None,
                 previous_masks=None):
        from mmocap.keypoints import LIMB_JOINTS

        self.config, self.inputs, self.evaluator, self.optimizer, self.files = config, inputs, evaluator, optimizer, files
        # A refined pass's previous pass's masks, read frame by frame beside its own (the optimiser's set_prior).
        self.previous_masks, self.previous_frames = previous_masks, iter(())
        self.pose_rows, self.error_rows, self.quality_rows = pose_rows, error_rows, quality_rows
        self.sequence, self.body = inputs.sequence, inputs.body
        self.start_choice = None  # set when this loop chooses among the first frame's hypotheses
        self.frame_index = {int(f): i for i, f in enumerate(self.sequence.frames)}
        self.n_markers = len(self.body.marker_names)
        self.skin = skin  # SkinMarkers, or None: errors.csv has no skin columns
        if skin is not None:  # (F, 8, 3) metres, the subject's markers
            self.skin_truth = skin.truth(self.sequence)
        triangulated = self.sequence.triangulated() if hasattr(self.sequence, "triangulated") else None
        self.observed = None if triangulated is None else triangulated[1]
        self.used = None if triangulated is None else triangulated[2]
        self.limb_markers = [self.body.marker_names.index(name) for name in LIMB_JOINTS]
        sizes = getattr(self.sequence, "calibrated_sizes", None) or [(cam.width, cam.height) for cam in self.sequence.rig]
        self.scales = np.array([size[0] / cam.width for size, cam in zip(sizes, self.sequence.rig)])

    # -- per frame ------------------------------------------------------------------------------

    def _load(self, frame_number: int, masks, packed: bool) -> None:
        if packed:
            self.evaluator.set_packed_masks(masks, self.inputs.masks.width)
        else:
            self.evaluator.set_masks(masks)
        if hasattr(self.evaluator, "set_keypoints"):
            self.evaluator.set_keypoints(self.observed[self.frame_index[frame_number]])
        if self.previous_masks is not None:  # a refined pass that tries the previous pass's pose too
            number, previous = next(self.previous_frames)
            assert number == frame_number, (number, frame_number)
            self.optimizer.set_prior(self.sequence.tracked_body.pose(frame_number), previous)

    def _quality(self, frame_number: int, pose: np.ndarray) -> list[str]:
        from mmocap.quality import is_lost, keypoint_distance

        model, overlap = self.evaluator.counts(pose[None])
        keypoint_px = subject_px = float("nan")
        if self.observed is not None:
            index = self.frame_index[frame_number]
            limbs = self.body.markers(pose[None])[0][self.limb_markers]
            keypoint_px, subject_px = keypoint_distance(limbs, self.sequence.cameras, self.observed[index],
                                                        self.sequence.keypoints.model, self.scales, self.used[index])
        foreground = self.evaluator.foreground
        union = model[0] + foreground - overlap[0]
        iou = float(np.mean(np.where(union > 0, overlap[0] / np.maximum(union, 1), 0.0)))
        return run_folder.quality_row(frame_number, model[0], overlap[0], foreground, keypoint_px,
                                      is_lost(iou, keypoint_px, subject_px))

    def _errors(self, frame_number: int, pose: np.ndarray) -> tuple[float, list[str]]:
        """The frame's joint error (mm, NaN without ground truth) and its errors.csv row."""
        index = self.frame_index[frame_number]
        error, per_joint = None, None
        if self.sequence.valid[index]:
            error, per_joint = marker_errors_mm(self.body.markers(pose[None])[0], self.sequence.joints[index])
        skin_error = per_skin = None
        if self.skin is not None:
            skin_error, per_skin = self.skin.errors_mm(pose, self.skin_truth[index])
        row = run_folder.error_row(frame_number, self.n_markers, error, per_joint,
                                   0 if self.skin is None else len(self.skin.names), skin_error, per_skin)
        return (float("nan") if error is None else error), row

    def _search(self, frame_number: int, history: list[np.ndarray], start: np.ndarray, fitted: bool):
        """The frame's search from ``history`` (the last tracked poses), or from ``start`` at the first frame."""
        previous = history[-1] if history else start
        before = history[-2] if len(history) >= 2 else (start if history and fitted else None)
        frame_start = predicted_start(previous, before, self.config.tracker.prediction)
        return self.optimizer.optimize(frame_start, seed=frame_seed(self.config.tracker.seed, frame_number))

    # -- the run --------------------------------------------------------------------------------

    def measure_kept(self, progress: bool) -> None:
        """Quality rows for kept frames that have none (a run resumed from before quality.csv)."""
        kept = self.pose_rows[len(self.quality_rows):]
        if not kept:
            return
        self.inputs.masks.fill(np.array([int(row[0]) for row in kept]), progress=progress)
        poses = {int(row[0]): run_folder.pose_of_row(row) for row in kept}
        with atomic.open_append(self.files.quality) as out:
            for frame_number, masks in self.inputs.masks.iter_masks(min(poses), max(poses)):
                if frame_number in poses:
                    self.evaluator.set_masks(masks)
                    row = self._quality(frame_number, poses[frame_number])
                    out.write(",".join(row) + "\n")
                    self.quality_rows.append(row)

    def track(self, todo: np.ndarray, starts: np.ndarray | None, progress: bool, on_frame) -> list:
        """Track the frames ``todo`` (indices into ``sequence.frames``), appending their rows; return each
        frame's (masks, fitness, optimiser, frame) seconds. ``starts`` are the first frame's start
        hypotheses (None when resuming): with several, each is tracked for :data:`HYPOTHESIS_FRAMES`
        frames and the one of least mean fitness kept."""
        from threadpoolctl import threadpool_limits

        sequence, masks_source = self.sequence, self.inputs.masks
        masks_source.fill(sequence.frames[todo], progress=progress)  # the first user of a sequence's masks fills the cache
        bar = None
        if progress and len(todo):
            from tqdm import tqdm

            bar = tqdm(total=len(self.pose_rows) + len(todo), initial=len(self.pose_rows), unit="frame", desc=sequence.name,
                       dynamic_ncols=True)
        fitted = self.config.tracker.init == "ground-truth"  # the first frame's start is its own pose
        # As an uninterrupted run holds them: the last two rows written.
        chosen = {"history": [run_folder.pose_of_row(row) for row in self.pose_rows[-2:]],
                  "start": starts[0] if starts is not None and len(starts) == 1 else None}
        hypotheses = None
        if starts is not None and len(starts) > 1 and not self.pose_rows:
            hypotheses = [{"history": [], "start": start, "fitness": 0.0, "rows": []} for start in starts]
        timings: list[tuple[float, float, float, float]] = []
        with threadpool_limits(limits=1, user_api="blas"), atomic.open_append(self.files.poses) as poses_out, \
                atomic.open_append(self.files.errors) as errors_out, atomic.open_append(self.files.quality) as quality_out:
            # The cache's bit-packed rows go to the evaluator as they are (no unpacking and repacking);
            # decided after the fill, which turns the cache off when it cannot be written.
            packed = masks_source.cached
            frames = ()
            if len(todo):
                span = int(sequence.frames[todo[0]]), int(sequence.frames[todo[-1]])
                frames = masks_source.iter_packed(*span) if packed else masks_source.iter_masks(*span)
                if self.previous_masks is not None:
                    self.previous_masks.fill(sequence.frames[todo], progress=progress)
                    self.previous_frames = self.previous_masks.iter_masks(*span)
            outputs = (poses_out, errors_out, quality_out)
            # A frame's time runs from the end of the previous frame, so it includes its masks.
            t0 = time.perf_counter()
            for step, (frame_number, masks) in enumerate(frames):
                frame_number = int(frame_number)
                self._load(frame_number, masks, packed)
                masks_seconds = time.perf_counter() - t0
                if hypotheses is not None:
                    fitness_s = optimizer_s = 0.0
                    for hypothesis in hypotheses:
                        result = self._search(frame_number, hypothesis["history"], hypothesis["start"], fitted)
                        hypothesis["history"].append(result.pose)
                        hypothesis["fitness"] += result.fitness
                        fitness_s += result.fitness_seconds
                        optimizer_s += result.optimizer_seconds
                        hypothesis["rows"].append((frame_number, result, self._errors(frame_number, result.pose),
                                                   self._quality(frame_number, result.pose)))
                    hypotheses.sort(key=lambda h: h["fitness"])
                    if step == 0:
                        hypotheses = kept_hypotheses(hypotheses)
                    frame_seconds = time.perf_counter() - t0
                    timings.append((masks_seconds, fitness_s, optimizer_s, frame_seconds))
                    if step + 1 == HYPOTHESIS_FRAMES or step + 1 == len(todo):
                        self.start_choice = start_choice(hypotheses, len(starts))
                        run_folder.write_json(self.files.run_json, {**(run_folder.read_run_json(self.files.folder) or {}),
                                                                    "start_choice": self.start_choice})
                        chosen, hypotheses = hypotheses[0], None
                        # Each row keeps its own frame's time, every hypothesis's search in it.
                        for (number, result, (error, error_fields), quality_fields), (*_, seconds) in zip(
                                chosen["rows"], timings[-len(chosen["rows"]):]):
                            self._write(outputs, number, result, error_fields, quality_fields, seconds, bar)
                            if on_frame is not None:
                                on_frame(len(self.pose_rows), error, seconds)
                        chosen["history"] = chosen["history"][-2:]
                    t0 = time.perf_counter()
                    continue
                result = self._search(frame_number, chosen["history"], chosen["start"], fitted)
                chosen["history"] = [*chosen["history"][-1:], result.pose]
                error, error_fields = self._errors(frame_number, result.pose)
                quality_fields = self._quality(frame_number, result.pose)
                frame_seconds = time.perf_counter() - t0
                timings.append((masks_seconds, result.fitness_seconds, result.optimizer_seconds, frame_seconds))
                self._write(outputs, frame_number, result, error_fields, quality_fields, frame_seconds, bar)
                if on_frame is not None:
                    on_frame(len(self.pose_rows), error, frame_seconds)
                t0 = time.perf_counter()
        if bar is not None:
            bar.close()
        return timings

    def _write(self, outputs, frame_number: int, result, error_fields, quality_fields, frame_seconds: float, bar) -> None:
        """Append one frame's rows. One write and flush per line, poses first: a kill leaves a partial
        last line or a poses row without its errors row, both dropped on resume
        (:func:`mmocap.run_folder.prepare_run_folder`); a missing quality row is measured again."""
        poses_out, errors_out, quality_out = outputs
        pose_fields = run_folder.format_pose_row(frame_number, result.fitness, result.evaluations, result.fitness_seconds * 1e3,
                                          frame_seconds * 1e3, result.pose)
        poses_out.write(",".join(pose_fields) + "\n")  # each write is flushed
        errors_out.write(",".join(error_fields) + "\n")
        quality_out.write(",".join(quality_fields) + "\n")
        self.pose_rows.append(pose_fields)
        self.error_rows.append(error_fields)
        self.quality_rows.append(quality_fields)
        if bar is not None:
            finished = [float(r[1]) for r in self.error_rows if r[1]]
            shown = f"{np.mean(finished):.1f}mm" if finished else f"iou {float(quality_fields[1]):.2f}"
            bar.set_postfix(err=shown, fps=f"{1.0 / frame_seconds:.2f}")
            bar.update(1)


def _summarise(folder: Path, pose_rows, error_rows, quality_rows, timings, resumed_from: int,
               columns: tuple[str, ...] = ()) -> TrackSummary:
    """Errors, quality, and the fitness and frame times over every frame of the run (poses.csv keeps
    each frame's); the rest of the time split (video decoding and masks, optimiser, and the rest:
    errors, CSV rows, progress) over the frames run by this call, NaN if it ran none. ``columns``:
    errors.csv's header, whose ``marker_error_mm`` (if any) gives the mean skin-marker error."""
    from mmocap.quality import summarise

    errors = np.array([float(r[1]) for r in error_rows if r[1]])
    skin_column = columns.index(run_folder.MARKER_ERROR_COLUMN) if run_folder.MARKER_ERROR_COLUMN in columns else None
    skin_errors = [] if skin_column is None else [float(r[skin_column]) for r in error_rows if r[skin_column]]
    fitness_s = np.mean([float(r[3]) for r in pose_rows]) / 1e3 if pose_rows else 0.0
    frame_s = np.mean([float(r[4]) for r in pose_rows]) / 1e3 if pose_rows else 0.0
    if timings:
        masks_s, call_fitness_s, optimizer_s, call_frame_s = np.array(timings).mean(axis=0)
        other_s = call_frame_s - masks_s - call_fitness_s - optimizer_s
    else:
        masks_s = optimizer_s = other_s = float("nan")
    quality = summarise(quality_rows)
    return TrackSummary(
        folder=folder,
        frames=len(pose_rows),
        mean_error_mm=float(errors.mean()) if len(errors) else float("nan"),
        median_error_mm=float(np.median(errors)) if len(errors) else float("nan"),
        masks_ms_per_frame=float(masks_s * 1e3),
        fitness_ms_per_frame=float(fitness_s * 1e3),
        optimizer_ms_per_frame=float(optimizer_s * 1e3),
        other_ms_per_frame=float(other_s * 1e3),
        frame_ms_per_frame=float(frame_s * 1e3),
        resumed_from=resumed_from,
        ground_truth_frames=len(errors),
        iou_mean=quality["iou_mean"],
        iou_min=quality["iou_min"],
        keypoint_px_mean=float("nan") if quality["keypoint_px_mean"] is None else quality["keypoint_px_mean"],
        lost_frames=quality["lost_frames"],
        mean_marker_error_mm=float(np.mean(skin_errors)) if skin_errors else float("nan"),
    )


def _summary_dict(summary: TrackSummary) -> dict:
    data = dataclasses.asdict(summary)
    data["folder"] = str(summary.folder)
    data["fps"] = summary.fps
    return data


def _summary_from_dict(folder: Path, data: dict) -> TrackSummary:
    """A :class:`TrackSummary` from run.json's summary (``null`` figures read as NaN)."""
    fields = {f.name for f in dataclasses.fields(TrackSummary)} - {"folder"}
    defaults = {f.name: f.default for f in dataclasses.fields(TrackSummary) if f.default is not dataclasses.MISSING}
    values = {name: defaults.get(name, float("nan")) if data.get(name) is None else data[name] for name in fields}
    values.update(frames=int(values["frames"]), resumed_from=int(values["frames"]))  # every frame was there already
    values.update(ground_truth_frames=int(values["ground_truth_frames"]), lost_frames=int(values["lost_frames"]))
    return TrackSummary(folder=folder, **values)
