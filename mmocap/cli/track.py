"""``mmocap track``: one sequence from a YAML config, with per-frame poses and errors."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated, Optional

import typer


def track(
    config: Annotated[
        Optional[Path], typer.Argument(help="Track config YAML; the built-in default (configs/default.yaml) when omitted.")
    ] = None,
    set_: Annotated[
        list[str],
        typer.Option("--set", help="Override any config key, e.g. --set tracker.evaluations=500 --set body.vertices=13k."),
    ] = [],
    strategy: Annotated[Optional[str], typer.Option(help="Shortcut for --set tracker.strategy=NAME.")] = None,
    evaluations: Annotated[Optional[int], typer.Option(help="Shortcut for --set tracker.evaluations=N.")] = None,
    out: Annotated[Optional[Path], typer.Option(help="Shortcut for --set output.folder=PATH.")] = None,
    recording: Annotated[Optional[Path], typer.Option(
        help="Track this recording folder (Pose2Sim's videos/ and calibration/, an anipose session or a FreeMoCap "
        "recording; optional pose/ keypoints): shortcut for "
        "--set sequence.source=recording --set sequence.root=PATH.")] = None,
    overwrite: Annotated[bool, typer.Option(help="Start again even if the folder holds a finished or different run.")] = False,
    quiet: Annotated[bool, typer.Option("--quiet", "-q", help="No progress bar and no summary (for batch use).")] = False,
) -> None:
    """Track one sequence and write poses.csv, errors.csv, quality.csv and run.json into the run folder.

    Built-in synthetic sequences are generated on first use (cached under
    data/sequences/); a recording folder (--recording) is tracked without a
    background plate or ground truth. Rerunning the same command resumes after
    the last complete frame.
    """
    from mmocap.config import load_track_config

    # The shortcuts are typed values, applied after the --set items, each blamed on its option.
    shortcuts = {"tracker.strategy": (strategy, "--strategy"), "tracker.evaluations": (evaluations, "--evaluations"),
                 "output.folder": (out, "--out"), "sequence.source": ("recording" if recording else None, "--recording"),
                 "sequence.root": (recording, "--recording")}
    resolved = load_track_config(config, list(set_), {key: item for key, item in shortcuts.items() if item[0] is not None})

    from mmocap.track import run_track

    summary = run_track(resolved, overwrite=overwrite, progress=not quiet)
    if quiet:
        return
    import math

    def ms(value: float) -> str:  # a resumed run that tracked no frame has no time split
        return "n/a" if math.isnan(value) else f"{value:.1f}"

    if summary.ground_truth_frames:
        accuracy = f"mean error {summary.mean_error_mm:.1f} mm (median {summary.median_error_mm:.1f} mm)"
        if not math.isnan(summary.mean_marker_error_mm):  # the paper's error, where the sequence has skin markers
            accuracy += f" at the joint centres, {summary.mean_marker_error_mm:.1f} mm at the skin markers"
        if summary.ground_truth_frames < summary.frames:
            accuracy += f" over the {summary.ground_truth_frames} frames with ground truth"
    else:
        accuracy = "no ground truth, so no error figure"
    keypoints = "" if math.isnan(summary.keypoint_px_mean) else f", keypoints {summary.keypoint_px_mean:.1f} px away"
    quality = (f"silhouette IoU {summary.iou_mean:.2f} (least {summary.iou_min:.2f}){keypoints}, "
               f"{summary.lost_frames} frame(s) lost (quality.csv)")
    from mmocap.inputs import all_passes_ms_per_frame, first_pass_summary, passes_made
    from mmocap.quality import cautions

    first_iou = (first_pass_summary(resolved) or {}).get("iou_mean")
    quality += "".join(f"\n{line}" for line in cautions(summary.frames, summary.lost_frames, summary.iou_mean,
                                                          summary.keypoint_px_mean,
                                                          float("nan") if first_iou is None else first_iou))

    passes = ""
    if passes_made(resolved):
        total = all_passes_ms_per_frame(resolved, summary.fitness_ms_per_frame, summary.frame_ms_per_frame)[1]
        if total is not None and not math.isnan(total):
            passes = f"; {total:.1f} ms with the previous pass(es), which tracked every frame too"
    typer.echo(
        f"\n{summary.frames} frames tracked ({summary.resumed_from} resumed) with {resolved.tracker.strategy}, "
        f"{resolved.tracker.evaluations} evaluations per frame, {resolved.body.vertices} vertices\n"
        f"{accuracy}\n{quality}\n"
        f"per frame {ms(summary.frame_ms_per_frame)} ms = video and masks {ms(summary.masks_ms_per_frame)} "
        f"+ fitness {ms(summary.fitness_ms_per_frame)} + optimizer {ms(summary.optimizer_ms_per_frame)} "
        f"+ bookkeeping {ms(summary.other_ms_per_frame)} "
        f"({summary.fps:.2f} fps){passes}\n"
        f"outputs: {summary.folder / 'poses.csv'}, {summary.folder / 'errors.csv'}, {summary.folder / 'quality.csv'}, "
        f"{summary.folder / 'run.json'}"
    )
