"""The subject's arm lengths measured from the silhouettes, between a refined run's passes.

Without keypoints, a static trial or ``body.measurements`` the body knows only the subject's
height, and the template scaled to it gives arms of its own proportion: 24 cm upper arms for a
1.78 m subject whose are 30, 23.5 cm for the Pose2Sim demo's subject whose keypoints say 28. An arm
too short cannot reach the silhouette of a raised arm, and the search keeps it down inside the
trunk's silhouette instead (docs/recordings.md, "Arm lengths from the silhouettes").

A refined run (``background.refine_passes``) has, before its pass, the previous pass's tracked
poses and its own refined masks. :func:`measure_arm_lengths` takes :data:`FRAMES` of those frames,
spread evenly, and for each candidate length builds the body with it and searches both arms'
shoulders and elbows locally from the tracked pose (:data:`EVALUATIONS` per frame, the rest of the
body held), on every candidate from the same starts and seeds. The length whose searched fitness,
summed over the frames, is least is kept, refined by a parabola through it and its neighbours:
first the upper arm (the forearm at the template's), then the forearm. Each candidate is a
:data:`SCALES` multiple of the template's length at the subject's height. The pass then tracks
with the measured arms; the measurement goes to ``arm_lengths.json`` in the previous pass's folder
(keyed by that pass's poses, so a pass tracked again is measured again) and to run.json.
"""

from __future__ import annotations

import hashlib
import json
from pathlib import Path

import numpy as np

from mmocap.errors import MmocapError

#: The measured lengths (:class:`mmocap.body.Subject` names), in the order they are measured.
MEASURED = ("upper_arm", "forearm")
#: Candidate lengths, times the template's at the subject's height.
SCALES = (0.9, 1.0, 1.1, 1.2, 1.3)
#: Frames the candidates are compared on, spread evenly over the previous pass's.
FRAMES = 20
#: Fitness evaluations of each frame's local search of the arms, per candidate.
EVALUATIONS = 300
#: The file, in the previous pass's folder, that holds the measurement.
ARM_LENGTHS_JSON = "arm_lengths.json"
_FORMAT = 1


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
                       upper: np.ndarray, sigma: np.ndarray, optimizer, evaluations: int = EVALUATIONS) -> float:
    """The fitness of one body summed over frames, each after a local search of both arms.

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
    evaluations : int
        Each frame's search budget.

    Returns
    -------
    float
        The sum of each frame's best fitness (the start's where the search found no better).
    """
    from mmocap.plan import joint_parameters
    from mmocap.search import StageProblem, run_stage
    from mmocap.skeleton import JOINTS

    arms = joint_parameters([JOINTS.index(name) for name in ("LShoulder", "LElbow", "RShoulder", "RElbow")])
    total = 0.0
    for index, (frame_masks, pose) in enumerate(zip(masks, starts, strict=True)):
        evaluator.set_masks(frame_masks)
        start = np.clip(pose, lower, upper)
        problem = StageProblem(evaluator.evaluate, start, arms, lower, upper, sigma, evaluations, 20)
        outcome = run_stage(optimizer, problem, np.random.default_rng([index, 7]))
        total += min(float(evaluator.evaluate(start[None])[0]), float(outcome.fitness))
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
    path = Path(previous_folder) / ARM_LENGTHS_JSON
    try:
        record = json.loads(path.read_text())
        measured = {name: float(record["measured"][name]) for name in record["measured"]}
        fresh = record.get("format") == _FORMAT and record.get("poses") == poses_digest(previous_folder)
    except (OSError, ValueError, KeyError, TypeError):
        raise MmocapError("the arm lengths of this refined run are not measured yet (mmocap track measures them "
                          "from its previous pass)", source=path) from None
    if not fresh:
        raise MmocapError("measured from another previous pass than the one there now; track the run again "
                          "with --overwrite", source=path)
    return measured


def measure_arm_lengths(config, inputs, previous: Path, names: tuple[str, ...], note=None) -> dict[str, float]:
    """Measure ``names`` (of :data:`MEASURED`) for the refined run ``config`` from its finished
    previous pass in ``previous``, write them to that pass's :data:`ARM_LENGTHS_JSON` and return
    them; a measurement already there from the same poses is returned as it is.

    Parameters
    ----------
    config : TrackConfig
        The refined run's.
    inputs : RunInputs
        Its inputs opened with ``body.arm_lengths: height`` (the template's arms, its refined masks).
    previous : Path
        Its previous pass's run folder.
    names : tuple of str
        The lengths to measure (:func:`mmocap.inputs.measured_arm_names`).
    note : callable, optional
        Takes the one-line notes for the user (what is measured, and what it gave).
    """
    try:
        measured = read_arm_lengths(previous)
    except MmocapError:
        measured = _measure(config, inputs, previous, names, note)
    if note is not None:
        record = json.loads((previous / ARM_LENGTHS_JSON).read_text())
        told = ", ".join(f"{name.replace('_', ' ')} {measured[name]:.3f} m" for name in measured)
        template = ", ".join(f"{record['template_m'][name]:.3f}" for name in measured)
        note(f"body: the arms measured from the previous pass's silhouettes: {told} (the template's at the "
             f"subject's height: {template}); the other segments are the template's")
    return measured


def _measure(config, inputs, previous: Path, names: tuple[str, ...], note) -> dict[str, float]:
    """:func:`measure_arm_lengths`'s measurement itself, written to :data:`ARM_LENGTHS_JSON`."""
    from mmocap.body import load_body, skeleton_measurements
    from mmocap.kernels import make_evaluator
    from mmocap.run_folder import read_poses, write_json
    from mmocap.search import make_optimizer

    if note is not None:
        note(f"body: measuring the arms from the previous pass's silhouettes ({len(SCALES) * len(names)} candidate "
             f"bodies on {FRAMES} frames)")
    tracked = read_poses(previous)
    picks = np.unique(np.linspace(0, len(tracked.frames) - 1, min(FRAMES, len(tracked.frames))).round().astype(int))
    wanted = {int(tracked.frames[i]): i for i in picks}
    inputs.masks.fill(np.array(sorted(wanted)))  # the pass reads them from the cache next
    masks = [next(inputs.masks.iter_masks(frame, frame))[1] for frame in wanted]
    starts = tracked.poses[[wanted[frame] for frame in wanted]]
    sigma = np.full(len(inputs.limits.lower), config.tracker.sigma_rotation)
    optimizer = make_optimizer(config.tracker)
    subject = dict(config.body.measurements or inputs.sequence.subject or {})
    template = skeleton_measurements(inputs.body)
    measured, trials = {}, {}
    for name in names:
        lengths = np.array([round(template[name] * scale, 4) for scale in SCALES])
        fitness = []
        for length in lengths:
            body = load_body(config.body.vertices, subject={**subject, **measured, name: float(length)},
                             seed=config.body.seed)
            evaluator = make_evaluator(config.tracker.strategy, body, list(inputs.rig))
            fitness.append(arm_search_fitness(evaluator, masks, starts, inputs.limits.lower, inputs.limits.upper,
                                              sigma, optimizer) / len(masks))
        measured[name] = round(parabola_minimum(lengths, np.asarray(fitness)), 4)
        trials[name] = {"lengths_m": lengths.tolist(), "mean_fitness": fitness}
    write_json(previous / ARM_LENGTHS_JSON, {"format": _FORMAT, "poses": poses_digest(previous),
                                             "frames": [int(f) for f in wanted], "measured": measured,
                                             "template_m": {name: template[name] for name in names},
                                             "trials": trials})
    return measured
