"""A run's inputs: from a track config to everything the tracker, overlays and exports need, in one place.

:func:`open_inputs` is the one way from a config to its :class:`RunInputs` (the sequence, the
frames to track, the body, the kernels' camera rig, the masks, the joint limits, the first pose).
``mmocap track``, a sweep's preparation, ``mmocap render``/``export`` (through :func:`open_run`),
``mmocap masks`` and ``scripts/mask_quality.py`` all go through it, so a new kind of sequence
(a class in :mod:`mmocap.sources`) reaches every one of them at once.
"""

from __future__ import annotations

import contextlib
import hashlib
import json
import os
import sys
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from mmocap.config import TrackConfig
from mmocap.errors import MmocapError


def note_to_stderr(message: str) -> None:
    """Print a one-line note (not an error) for the user."""
    print(message, file=sys.stderr, flush=True)


@dataclass(frozen=True)
class RunInputs:
    """What one run reads, checked and opened (nothing is written yet).

    Attributes
    ----------
    config : TrackConfig
    sequence : mmocap.datasets.video.VideoSequence
        Cameras at the working resolution, usable frames, ground truth where there is some.
    indices : (T,) int64
        Indices into ``sequence.frames`` of the frames to track.
    body : mmocap.body.BodyModel
        The configured vertex count and sampling seed, with ``body.measurements`` or else the
        sequence's own measurements.
    rig : CameraRig
        The kernels' cameras: pinhole (masks are undistorted) and all on one canvas.
    masks : mmocap.mask_cache.SequenceMasks or None
        The masks of the sequence (None when not asked for).
    limits : mmocap.skeleton.JointLimits
    """

    config: TrackConfig
    sequence: object
    indices: np.ndarray
    body: object
    rig: object
    masks: object | None
    limits: object

    @property
    def frame_numbers(self) -> np.ndarray:
        """``(T,) int64`` frame numbers to track."""
        return self.sequence.frames[self.indices]

    def digest(self) -> str:
        """What the run tracked, as 16 hex digits: every camera's inputs (videos, plates and
        calibration by content, sync, keypoints: ``cache_record``), the working images, the
        ground truth and the subject's measurements. A run resumed, rendered or exported with
        other inputs is refused (the data changed under it)."""
        sequence = self.sequence
        record = {
            "cameras": [sequence.cache_record(c) for c in range(len(sequence.rig))],
            "images": [[cam.name, cam.width, cam.height] for cam in sequence.rig],
            "frames": [int(sequence.frames[0]), int(sequence.frames[-1])],
            "truth": hashlib.sha256(np.ascontiguousarray(np.nan_to_num(sequence.joints, nan=-1e9)).tobytes()).hexdigest(),
            "subject": sequence.subject,
        }
        return hashlib.sha256(json.dumps(record, sort_keys=True, default=str).encode()).hexdigest()[:16]

    def first_poses(self, evaluator=None) -> np.ndarray:
        """``(H, 51) float64`` start hypotheses of the first frame (:func:`mmocap.first_pose.initial_poses`)."""
        from mmocap.first_pose import initial_poses

        return initial_poses(self, evaluator)


def open_sequence(config: TrackConfig, *, progress: bool = True, generate: bool = True):
    """The configured sequence, from its source (:data:`mmocap.sources.SOURCES`)."""
    from mmocap.sources import SOURCES

    return SOURCES[config.sequence.source].open(config.sequence, progress=progress, generate=generate)


def select_frames(sequence, first: int | None, last: int | None) -> np.ndarray:
    """Indices into ``sequence.frames`` of the configured range; MmocapError if it is outside."""
    frames = sequence.frames
    lo, hi = int(frames[0]), int(frames[-1])
    first = lo if first is None else first
    last = hi if last is None else last
    if first < lo or last > hi or first > hi or last < lo:
        raise MmocapError(
            f"frames {first}..{last} are outside the sequence's usable frames {lo}..{hi}",
            source="sequence.first_frame/last_frame",
        )
    indices = np.flatnonzero((frames >= first) & (frames <= last))
    if len(indices) == 0:
        raise MmocapError(f"no usable frame in {first}..{last}", source="sequence.first_frame/last_frame")
    return indices


def body_subject(config: TrackConfig, sequence) -> dict | None:
    """The measurements the run's body is built for: ``body.measurements``, or when null the
    sequence's subject (None: the mesh as built), with the arm lengths a refined run measured
    from its previous pass (:func:`measured_arm_names`). The tracker's skin markers sit on this
    body too."""
    subject = config.body.measurements or sequence.subject
    if not measured_arm_names(config, sequence):
        return subject
    from mmocap.arm_lengths import read_arm_lengths

    previous = previous_pass_config(config, refine_passes(config, sequence)).run_folder
    return {**(subject or {}), **read_arm_lengths(previous)}


def measured_arm_names(config: TrackConfig, sequence) -> tuple[str, ...]:
    """The arm lengths (:data:`mmocap.arm_lengths.MEASURED`) the run measures from its previous
    pass's silhouettes: with ``body.arm_lengths: silhouettes``, in a refined run, those that
    neither ``body.measurements`` nor the sequence (keypoints, a static trial) gives."""
    from mmocap.arm_lengths import MEASURED

    if config.body.arm_lengths != "silhouettes" or not refine_passes(config, sequence):
        return ()
    known = config.body.measurements or sequence.subject or {}
    return tuple(name for name in MEASURED if known.get(name) is None)


def measurements_note(subject: dict | None) -> str | None:
    """A line for the user when the body knows no segment length of the subject (``subject``: what
    :func:`body_subject` gives): its lengths are then the template's, scaled to the height. On
    the synthetic keypoint-free walks that is about half of the error (docs/recordings.md)."""
    if set(subject or {}) - {"height"}:
        return None
    known = "only the subject's height is known" if subject else "neither the subject's height nor their segments are known"
    return (f"body: {known} (no keypoints, static trial or body.measurements), so the segment lengths are the "
            "template's scaled to it; lengths measured with a tape in body.measurements track better")


def build_body(config: TrackConfig, sequence):
    """The run's body: ``body.vertices`` and ``body.seed``, measured as :func:`body_subject`."""
    from mmocap.body import load_body

    return load_body(config.body.vertices, subject=body_subject(config, sequence), seed=config.body.seed)


#: A refined run's previous pass, a whole run folder inside its own (``background.refine_passes``).
PREVIOUS_PASS = "previous-pass"


def refine_passes(config: TrackConfig, sequence) -> int:
    """How many times the run fits its plate-free background again from its own tracked body
    (``background.refine_passes``; ``auto``: once for a recording where some camera has no plate
    and there are no keypoints, which place the person themselves); MmocapError naming the key
    when a number is asked of a sequence with a plate in every camera, which leaves no plate-free
    background to refine."""

    def plate_free() -> bool:
        return not all(sequence.has_plate(c) for c in range(len(sequence.rig)))

    if config.background.refine_passes == "auto":  # only a recording has a plate-free background
        if config.sequence.source != "recording" or getattr(sequence, "keypoints", None) is not None:
            return 0
        return int(plate_free())
    passes = int(config.background.refine_passes)
    if passes and not plate_free():
        raise MmocapError("every camera of the sequence has an empty-scene plate: there is no plate-free background "
                          "to refine; leave it at 0", source="background.refine_passes")
    return passes


def previous_pass_config(config: TrackConfig, passes: int) -> TrackConfig:
    """The config of the pass before a run with ``passes`` refinements: the same run with one
    refinement fewer, in :data:`PREVIOUS_PASS` of its folder."""
    background = config.background.model_copy(update={"refine_passes": passes - 1})
    output = config.output.model_copy(update={"folder": config.run_folder / PREVIOUS_PASS})
    return config.model_copy(update={"background": background, "output": output})


def passes_made(config: TrackConfig) -> int:
    """The refinements the run in ``config``'s folder made: its ``background.refine_passes``, or
    where that is ``auto`` (which depends on the sequence) what its run.json records."""
    from mmocap.run_folder import read_run_json

    passes = config.background.refine_passes
    if passes == "auto":
        return int((read_run_json(config.run_folder) or {}).get("background_refinements") or 0)
    return int(passes)


def first_pass_summary(config: TrackConfig) -> dict | None:
    """The run.json summary of a refined run's first pass (the one on the unrefined background);
    None for a run that refined nothing, or whose first pass has none."""
    from mmocap.run_folder import read_run_json

    passes = passes_made(config)
    if not passes:
        return None
    while passes:
        config, passes = previous_pass_config(config, passes), passes - 1
    return (read_run_json(config.run_folder) or {}).get("summary")


def all_passes_ms_per_frame(config: TrackConfig, fitness_ms: float | None, frame_ms: float | None
                            ) -> tuple[float | None, float | None]:
    """A run's fitness and frame milliseconds per frame with its previous passes' added: a refined
    run (``background.refine_passes``) tracks every frame once per pass, so that is what it costs.
    None where a pass's time is not known (its run.json is missing or has none)."""
    from mmocap.run_folder import read_run_json

    passes = passes_made(config)
    if not passes or fitness_ms is None or frame_ms is None:
        return fitness_ms, frame_ms
    previous = previous_pass_config(config, passes)
    summary = (read_run_json(previous.run_folder) or {}).get("summary") or {}
    before = all_passes_ms_per_frame(previous, summary.get("fitness_ms_per_frame"), summary.get("frame_ms_per_frame"))
    if None in before:
        return None, None
    return fitness_ms + before[0], frame_ms + before[1]


def previous_pass_finished(config: TrackConfig, passes: int) -> bool:
    """Whether the previous pass of a run with ``passes`` refinements has finished (its run.json says so)."""
    from mmocap.run_folder import read_run_json

    return (read_run_json(previous_pass_config(config, passes).run_folder) or {}).get("status") == "complete"


def _tracked_body(config: TrackConfig, sequence, body, passes: int):
    """The previous pass's bodies (:class:`mmocap.plate.TrackedBody`), from its finished run folder."""
    from mmocap.plate import TrackedBody
    from mmocap.run_folder import read_poses

    folder = previous_pass_config(config, passes).run_folder
    if not previous_pass_finished(config, passes):
        raise MmocapError("the previous pass of this refined run has not finished (mmocap track makes it first)",
                          source=folder)
    poses = read_poses(folder)
    return TrackedBody(body, sequence.cameras, poses.frames, poses.poses)


def mask_cache_folder(config: TrackConfig) -> Path | None:
    """Where the config's masks are cached: ``output.mask_cache_folder``, or its source's default
    when null; None when ``output.mask_cache`` is off. The one rule every user of the cache follows."""
    from mmocap.sources import SOURCES

    if not config.output.mask_cache:
        return None
    folder = config.output.mask_cache_folder
    return SOURCES[config.sequence.source].default_mask_cache(config.sequence) if folder is None else Path(folder)


def open_masks(config: TrackConfig, sequence, *, undistort: bool = True,
               note: Callable[[str], None] = note_to_stderr):
    """The masks of ``sequence`` with the config's ``background`` settings, in the config's mask
    cache (nothing is computed yet). A cache folder that cannot be made or written turns the
    cache off with one note; the masks are then computed frame by frame."""
    from mmocap.mask_cache import SequenceMasks

    folder = mask_cache_folder(config)
    if folder is not None:
        with contextlib.suppress(OSError):
            folder.mkdir(parents=True, exist_ok=True)
        if not (folder.is_dir() and os.access(folder, os.W_OK | os.X_OK)):
            note(f"mask cache: cannot write {folder} (not a writable folder); going on without a cache")
            folder = None
    return SequenceMasks(sequence, config.background, folder, undistort=undistort, note=note)


def open_inputs(config: TrackConfig, *, progress: bool = True, generate: bool = True, masks: bool = True,
                undistort: bool = True, note: Callable[[str], None] = note_to_stderr) -> RunInputs:
    """Open and check everything a run of ``config`` reads, before anything is written.

    Parameters
    ----------
    config : TrackConfig
    progress : bool
        Progress bars (a synthetic sequence generated on first use).
    generate : bool
        Generate a missing built-in synthetic sequence; False refuses with the command that does it.
    masks : bool
        Open the masks (checks ``background.per_camera`` against the cameras).
    undistort : bool
        Masks undistorted into the pinhole image (the tracker's) or raw.
    note : callable
        Takes one-line notes (a mask cache that cannot be written).

    Returns
    -------
    RunInputs

    Raises
    ------
    MmocapError
        Naming the file or key at fault.
    """
    from mmocap.skeleton import load_joint_limits

    sequence = open_sequence(config, progress=progress, generate=generate)
    indices = select_frames(sequence, config.sequence.first_frame, config.sequence.last_frame)
    body = build_body(config, sequence)
    passes = refine_passes(config, sequence)
    if passes and masks:  # drawn with the body the previous pass fitted (its arms may be measured anew here)
        previous_body = build_body(previous_pass_config(config, passes), sequence)
        sequence.tracked_body = _tracked_body(config, sequence, previous_body, passes)
    mask_source = open_masks(config, sequence, undistort=undistort, note=note) if masks else None
    return RunInputs(config, sequence, indices, body, sequence.rig.pinhole().on_canvas(), mask_source, load_joint_limits())


def open_run(folder: str | Path, progress: bool = False) -> RunInputs:
    """Reopen a run folder's inputs exactly as ``mmocap track`` opened them (without masks).

    A synthetic sequence that is no longer there is not generated again behind the user's back
    (it takes minutes): the MmocapError gives the ``mmocap synth`` command that does it. One whose
    data changed since the run (:meth:`RunInputs.digest`) is refused, naming the run's run.json.
    """
    from mmocap.run_folder import RUN_JSON, read_run_config, read_run_json

    record = read_run_json(folder) or {}
    config = _with_recorded_arms(read_run_config(folder), record)
    inputs = open_inputs(config, progress=progress, generate=False, masks=False)
    known = record.get("inputs_digest")
    if known is not None and known != inputs.digest():
        raise MmocapError("its sequence changed since it was tracked (videos, calibration, keypoints or ground truth); "
                          "track it again with --overwrite", source=Path(folder) / RUN_JSON)
    return inputs


def _with_recorded_arms(config: TrackConfig, record: dict) -> TrackConfig:
    """``config`` of a run that measured its arm lengths, its body built for the measurements its
    run.json (``record``) says it was tracked with: those are the lengths it tracked with, also
    in a copy of the run without its previous pass's measurement file."""
    from mmocap.arm_lengths import MEASURED

    recorded = (record.get("subject") or {}).get("measurements") or {}
    if config.body.arm_lengths != "silhouettes" or any(name not in recorded for name in MEASURED):
        return config
    return config.model_copy(update={"body": config.body.model_copy(update={"measurements": dict(recorded)})})


def fill_masks(config: TrackConfig, progress: bool = False) -> None:
    """Fill the mask cache for the frames a config runs on (a sweep does it once per sequence,
    before its runs); nothing when the config's cache is off."""
    if mask_cache_folder(config) is None:
        return
    passes = refine_passes(config, open_sequence(config, progress=progress))
    if passes:  # a refined pass's masks need the pass before it: only the first pass's are known now
        fill_masks(previous_pass_config(config, passes), progress)
        return
    inputs = open_inputs(config, progress=progress)
    inputs.masks.fill(inputs.frame_numbers, progress=progress)
