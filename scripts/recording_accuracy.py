"""Accuracy of tracked recordings against their own triangulated keypoints (no ground truth needed).

For each run folder: the mean distance (mm) of the fitted body's 12 limb joints (hips, knees,
ankles, shoulders, elbows, wrists) to the subject's keypoints triangulated from all cameras
(:func:`mmocap.keypoints.triangulate_subject`), per joint and over the frames where a joint was
triangulated, with the run's quality figures (silhouette IoU, keypoint pixels, lost frames) and
time per frame (over every pass of a refined run); one Markdown table row per run. The keypoints must be the recording's own
(``pose/``), so runs made with ``sequence.keypoints: false`` are scored against them too.

    python scripts/recording_accuracy.py results/recordings/pose2sim-demo-* results/recordings/*/previous-pass

A refined run's previous pass (``background.refine_passes``) is a run folder of its own, named
``<run>/previous-pass`` in the table. ``--joint lwrist`` prints instead one joint's distance
frame by frame (every ``--every`` frames), a column per run: where a limb is lost, and whether
it is found again. ``--reference FOLDER`` scores against another recording's
keypoints: a recording laid out again as anipose or FreeMoCap lay it out
(``scripts/relayout_recording.py``) against the original's, in the same world.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np
import pandas as pd

from mmocap.datasets.recording import open_recording
from mmocap.inputs import PREVIOUS_PASS, all_passes_ms_per_frame, open_run
from mmocap.keypoints import LIMB_JOINTS, humaneva_joints
from mmocap.skeleton import PARAM_NAMES


def limb_distances(folder: Path, reference: Path | None = None) -> tuple[np.ndarray, dict, float]:
    """``(F, 12)`` distances (mm, NaN where a joint has no triangulated keypoint), the run's record
    and its time per frame over every pass (a refined run's previous passes included); against the
    keypoints of the ``reference`` recording when given, else of the run's own."""
    inputs = open_run(folder)
    config, body = inputs.config, inputs.body
    spec = config.sequence
    # Scored against the keypoints even when the run did not use them.
    if reference is None:
        scored = open_recording(spec.root, cameras=spec.cameras, image_scale=spec.image_scale, calibration=spec.calibration)
    else:
        scored = open_recording(reference, image_scale=spec.image_scale)
    poses = pd.read_csv(folder / "poses.csv")
    joints = humaneva_joints(scored.triangulated()[0], scored.keypoints.model)
    index = [body.marker_names.index(name) for name in LIMB_JOINTS]
    markers = body.markers(poses[list(PARAM_NAMES)].to_numpy())[:, index]
    truth = joints[poses["frame"].to_numpy() - int(scored.frames[0])][:, index]
    record = json.loads((folder / "run.json").read_text())
    summary = record["summary"]
    every_pass = all_passes_ms_per_frame(config, summary["fitness_ms_per_frame"], summary["frame_ms_per_frame"])[1]
    return np.linalg.norm(markers - truth, axis=2) * 1000.0, record, every_pass


#: The joints' names for ``--joint``, in the order of the distances' columns.
JOINT_NAMES = tuple(LIMB_JOINTS)


def joint_table(runs: dict[str, np.ndarray], frames: np.ndarray, joint: str, every: int) -> str:
    """A markdown table of one joint's distance (mm) at ``frames[::every]`` (the frames of
    ``(F, 12)`` distances, ``(F,) int``), a column per run of ``runs`` (name -> distances); an
    empty cell where the joint has no keypoint. ``joint`` is one of :data:`JOINT_NAMES`."""
    column = JOINT_NAMES.index(joint)
    lines = ["| frame | " + " | ".join(runs) + " |", "| ---: |" + " ---: |" * len(runs)]
    for row in range(0, len(frames), every):
        cells = ["" if np.isnan(d[row, column]) else f"{d[row, column]:.0f}" for d in runs.values()]
        lines.append(f"| {int(frames[row])} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def _run_name(folder: Path) -> str:
    return f"{folder.parent.name}/{folder.name}" if folder.name == PREVIOUS_PASS else folder.name


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("runs", nargs="+", type=Path, help="run folders of recordings with keypoints")
    parser.add_argument("--reference", type=Path, help="score against this recording's keypoints instead")
    parser.add_argument("--joint", choices=JOINT_NAMES, help="print this joint's distance frame by frame instead")
    parser.add_argument("--every", type=int, default=5, help="with --joint: every this many frames (default 5)")
    args = parser.parse_args()
    if args.every < 1:
        parser.error(f"--every: must be at least 1, got {args.every}")
    if args.joint is not None:
        runs, frames = {}, None
        for folder in args.runs:
            runs[_run_name(folder)] = limb_distances(folder, args.reference)[0]
            frames = pd.read_csv(folder / "poses.csv")["frame"].to_numpy() if frames is None else frames
        if len({len(d) for d in runs.values()}) > 1:
            parser.error("--joint: the runs track different frames")
        print(joint_table(runs, frames, args.joint, args.every))
        return
    print("| run | working image | keypoints in the fitness | limb joints, mean mm | worst frame mm | per joint mm "
          "(lsho lelb lwri rsho relb rwri lhip lkne lank rhip rkne rank) | IoU | keypoint px | lost | ms / frame |")
    print("| --- | ---: | --- | ---: | ---: | --- | ---: | ---: | ---: | ---: |")
    for folder in args.runs:
        distances, record, every_pass = limb_distances(folder, args.reference)
        summary, config = record["summary"], record["config"]
        per_frame = np.nanmean(distances, axis=1)
        joints = " ".join(f"{v:.0f}" for v in np.nanmean(distances, axis=0))
        keypoints = config["sequence"]["keypoints"]
        used = "no" if not keypoints else "start only" if config["tracker"].get("keypoint_weight") == 0 else "yes"
        kp = summary.get("keypoint_px_mean")
        size = "x".join(map(str, next(iter(record["images"].values()))))
        name = _run_name(folder)
        print(f"| {name} | {size} | {used} | {np.nanmean(distances):.1f} | {np.nanmax(per_frame):.1f} | {joints} "
              f"| {summary['iou_mean']:.3f} | {'' if kp is None else f'{kp:.1f}'} | {summary['lost_frames']} "
              f"| {'' if every_pass is None else f'{every_pass:.0f}'} |")


if __name__ == "__main__":
    main()
