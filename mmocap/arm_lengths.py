"""The subject's arm lengths measured from the silhouettes, between a refined run's passes.

Without keypoints, a static trial or ``body.measurements`` the body knows only the subject's
height, and the template scaled to it gives arms of its own proportion: 24 cm upper arms for a
1.78 m subject whose are 30, 23.5 cm for the Pose2Sim demo's subject whose keypoints say 28. An arm
too short cannot reach the silhouette of a raised arm, and the search keeps it down inside the
trunk's silhouette instead (docs/recordings.md, "Arm lengths from the silhouettes").

A refined run (``background.refine_passes``) has, before its pass, the previous pass's tracked
poses and its own refined masks. :func:`measure_arm_lengths` takes :data:`FRAMES` of those frames,
spread evenly, and for each candidate arm (upper arm and forearm both :data:`SCALES` times the
template's at the subject's height) builds the body and searches both arms' shoulders and elbows
from the tracked pose, the rest of the body held (:func:`arm_search_fitness`), every candidate
from the same starts and draws. The scale whose searched fitness, summed over the frames, is
least is kept, refined by a parabola through it and its neighbours. One scale for both segments:
a silhouette shows the whole arm's reach far better than where along it the elbow bends. The
pass then tracks with the measured arms; the measurement goes to ``arm_lengths.json`` in the
previous pass's folder (keyed by that pass's poses, so a pass tracked again is measured again) and
to run.json.
"""

from __future__ import annotations

import hashlib
import json
import time
from pathlib import Path

import numpy as np

from mmocap.errors import MmocapError

#: The measured lengths (:class:`mmocap.body.Subject` names), scaled together.
MEASURED = ("upper_arm", "forearm")
#: Candidate arms: both lengths times these, of the template's at the subject's height. None is
#: shorter: the template's arms are short for its height (the Pose2Sim demo's keypoints measure
#: its subject's upper arm at 1.19 times the template's, the forearm at 1.10), and where a pass
#: lost an arm inside the trunk's silhouette, shorter arms fit that pass better than the subject's.
SCALES = (1.0, 1.075, 1.15, 1.225, 1.3)
#: Frames the candidates are compared on, spread evenly over the previous pass's.
FRAMES = 20
#: The arms searched (shoulder and elbow of each).
ARMS = (("LShoulder", "LElbow"), ("RShoulder", "RElbow"))
#: Each frame's search, per candidate body: both arms locally from the tracked pose, then each arm
#: drawn within its limits and the best draw searched locally (:func:`arm_search_fitness`).
LOCAL_EVALUATIONS = 150
DRAWS = 50
ARM_EVALUATIONS = 100
#: The file, in the previous pass's folder, that holds the measurement.
ARM_LENGTHS_JSON = "arm_lengths.json"
_FORMAT = 3


def parabola_minimum(x: np.ndarray, f: np.ndarray) -> float:
    """Where the parabola through the least of ``f`` (K,) and its two neighbours has its minimum,
    within their ``x`` (K,) increasing; the end itself where the least is at an end."""
    best = int(np.argmin(f))
    if best in (0, len(f) - 1):
        return float(x[best])
    x0, x1, x2 = x[best - 1: best + 2]
    f0, f1, f2 = f[best - 1: best + 2]
    denominator = (x1 - x0) * (f1 - f2) - (x1 - x2) * (f1 - f0)
    if denominator == 0:
        return float(x1)
    vertex = x1 - 0.5 * ((x1 - x0) ** 2 * (f1 - f2) - (x1 - x2) ** 2 * (f1 - f0)) / denominator
    return float(np.clip(vertex, x0, x2))


def arm_search_fitness(evaluator, masks: list[np.ndarray], starts: np.ndarray, lower: np.ndarray,
                       upper: np.ndarray, sigma: np.ndarray, optimizer) -> float:
    """The fitness of one body summed over frames, each after a search of both arms.

    Each frame's arms are searched locally from the tracked pose (:data:`LOCAL_EVALUATIONS`), then
    each arm is drawn :data:`DRAWS` times within its joint limits and the best draw searched
    locally (:data:`ARM_EVALUATIONS`), kept where it fits better: a pass that lost an arm left it
    inside the trunk's silhouette, where a longer arm fits worse than a shorter one, and only a
    search from elsewhere finds the arm the silhouettes hold. Seeded by the frame's index alone, so
    every candidate body gets the same draws.

    Parameters
    ----------
    evaluator : FitnessEvaluator
        The candidate body's (``set_masks``, ``evaluate``).
    masks : list of (C, H, W) bool
        Each frame's masks.
    starts : (F, 51) float64
        Each frame's tracked pose, the search's start.
    lower, upper, sigma : (51,) float64
        Joint limits and the search's step sizes.
    optimizer : StageOptimizer

    Returns
    -------
    float
        The sum of each frame's best fitness.
    """
    from mmocap.plan import joint_parameters
    from mmocap.search import StageProblem, run_stage
    from mmocap.skeleton import JOINTS

    arms = [joint_parameters([JOINTS.index(name) for name in limb]) for limb in ARMS]
    both = arms[0] | arms[1]
    total = 0.0
    for index, (frame_masks, pose) in enumerate(zip(masks, starts, strict=True)):
        evaluator.set_masks(frame_masks)
        rng = np.random.default_rng([index, 7])
        best = np.clip(pose, lower, upper)
        best_f = float(evaluator.evaluate(best[None])[0])
        outcome = run_stage(optimizer, StageProblem(evaluator.evaluate, best, both, lower, upper, sigma,
                                                    LOCAL_EVALUATIONS, 20), rng)
        if outcome.fitness < best_f:
            best, best_f = outcome.pose, float(outcome.fitness)
        for arm in arms:
            draws = np.tile(best, (DRAWS, 1))
            draws[:, arm] = rng.uniform(lower[arm], upper[arm], (DRAWS, int(arm.sum())))
            values = evaluator.evaluate(draws)
            drawn = draws[int(np.argmin(values))]
            outcome = run_stage(optimizer, StageProblem(evaluator.evaluate, drawn, arm, lower, upper, 2 * sigma,
                                                        ARM_EVALUATIONS, 10), rng)
            if outcome.fitness < best_f:
                best, best_f = outcome.pose, float(outcome.fitness)
        total += best_f
    return total


def poses_digest(folder: Path) -> str:
    """16 hex digits of a pass's ``poses.csv`` (a pass tracked again is measured again)."""
    return hashlib.sha256((Path(folder) / "poses.csv").read_bytes()).hexdigest()[:16]


def read_arm_lengths(previous_folder: Path) -> dict[str, float]:
    """The lengths measured from the pass in ``previous_folder`` (:data:`ARM_LENGTHS_JSON`).

    Raises
    ------
    MmocapError
        Not measured yet, or measured from poses the pass no longer holds.
    """
    return {name: float(length) for name, length in _record(Path(previous_folder))["measured"].items()}


def _record(previous_folder: Path) -> dict:
    """The pass's :data:`ARM_LENGTHS_JSON`, checked fresh (see :func:`read_arm_lengths`)."""
    path = previous_folder / ARM_LENGTHS_JSON
    try:
        record = json.loads(path.read_text())
    except (OSError, ValueError):
        record = None
    if not (isinstance(record, dict) and all(isinstance(record.get(key), dict) for key in ("measured", "template_m"))):
        raise MmocapError("the arm lengths of this refined run are not measured yet (mmocap track measures them "
                          "from its previous pass)", source=path)
    if record.get("format") != _FORMAT or record.get("poses") != poses_digest(previous_folder):
        raise MmocapError("measured from another previous pass than the one there now; track the run again "
                          "with --overwrite", source=path)
    return record


def measure_arm_lengths(config, open_template_inputs, previous: Path, names: tuple[str, ...], note=None,
                        progress: bool = False) -> dict[str, float]:
    """Measure ``names`` (of :data:`MEASURED`) for the refined run ``config`` from its finished
    previous pass in ``previous``, write them to that pass's :data:`ARM_LENGTHS_JSON` and return
    them; a measurement already there from the same poses is returned as it is.

    Parameters
    ----------
    config : TrackConfig
        The refined run's.
    open_template_inputs : callable
        ``() -> RunInputs``: its inputs opened with ``body.arm_lengths: height`` (the template's
        arms, its refined masks); called only when there is something to measure.
    previous : Path
        Its previous pass's run folder.
    names : tuple of str
        The lengths to measure (:func:`mmocap.inputs.measured_arm_names`).
    note : callable, optional
        Takes the one-line notes for the user (what is measured, and what it gave).
    progress : bool
        A progress bar over the candidate bodies.
    """
    try:
        record = _record(previous)
    except MmocapError:
        record = _measure(config, open_template_inputs(), previous, names, note, progress)
    measured = {name: float(length) for name, length in record["measured"].items()}
    if note is not None:
        told = ", ".join(f"{name.replace('_', ' ')} {measured[name]:.3f} m" for name in measured)
        template = ", ".join(f"{record['template_m'][name]:.3f}" for name in measured)
        note(f"body: the arms measured from the previous pass's silhouettes: {told} (the template's at the "
             f"subject's height: {template}); the other segments are the template's")
    return measured


def _measure(config, inputs, previous: Path, names: tuple[str, ...], note, progress: bool) -> dict:
    """:func:`measure_arm_lengths`'s measurement itself: the record it writes to :data:`ARM_LENGTHS_JSON`."""
    from mmocap.body import load_body, skeleton_measurements
    from mmocap.kernels import make_evaluator
    from mmocap.run_folder import read_poses, write_json
    from mmocap.search import make_optimizer

    began = time.perf_counter()
    tracked = read_poses(previous)
    picks = np.unique(np.linspace(0, len(tracked.frames) - 1, min(FRAMES, len(tracked.frames))).round().astype(int))
    if note is not None:
        note(f"body: measuring the arms from the previous pass's silhouettes ({len(SCALES)} candidate bodies on "
             f"{len(picks)} frames)")
    wanted = {int(tracked.frames[i]): i for i in picks}
    inputs.masks.fill(np.array(sorted(wanted)), progress=progress)  # the pass reads them from the cache next
    masks = [next(inputs.masks.iter_masks(frame, frame))[1] for frame in wanted]
    starts = tracked.poses[[wanted[frame] for frame in wanted]]
    sigma = np.full(len(inputs.limits.lower), config.tracker.sigma_rotation)
    optimizer = make_optimizer(config.tracker)
    subject = dict(config.body.measurements or inputs.sequence.subject or {})
    template = skeleton_measurements(inputs.body)
    scales = np.asarray(SCALES)
    fitness = []
    bar = None
    if progress:
        from tqdm import tqdm

        bar = tqdm(total=len(scales), unit="body", desc="arm lengths", dynamic_ncols=True)
    for scale in scales:
        body = load_body(config.body.vertices, seed=config.body.seed,
                         subject={**subject, **{name: round(template[name] * scale, 4) for name in names}})
        evaluator = make_evaluator(config.tracker.strategy, body, list(inputs.rig))
        fitness.append(arm_search_fitness(evaluator, masks, starts, inputs.limits.lower, inputs.limits.upper,
                                          sigma, optimizer) / len(masks))
        if bar is not None:
            bar.update(1)
    if bar is not None:
        bar.close()
    scale = parabola_minimum(scales, np.asarray(fitness))
    record = {"format": _FORMAT, "poses": poses_digest(previous), "frames": [int(f) for f in wanted],
              "measured": {name: round(template[name] * scale, 4) for name in names},
              "template_m": {name: template[name] for name in names}, "scale": scale,
              "trials": {"scales": scales.tolist(), "mean_fitness": fitness},
              "seconds": round(time.perf_counter() - began, 1)}
    write_json(previous / ARM_LENGTHS_JSON, record)
    return record
