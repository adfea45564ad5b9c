"""Which runs without keypoints the doubtful-fit caution flags, against their ground-truth error.

Usage::

    python scripts/fit_doubt.py RUN_FOLDER [RUN_FOLDER ...] [--out results/recordings/fit_doubt.md]

For every run folder without keypoints (``quality.csv``'s ``keypoint_px`` empty) that has ground
truth (``errors.csv``), one row: the mean silhouette IoU, whether :func:`mmocap.quality.cautions`
flags it (lost, or doubtful below :data:`mmocap.quality.POOR_FIT_IOU`), and the mean error. The rows
are sorted by IoU, so the table shows how far the IoU alone tells a good run from a wrong one. A
refined run (``background.refine_passes`` in its run.json) is marked: its masks are fitted around its first
pass's body, so they agree with that body whether it is right or not; where its first pass is
committed (``previous-pass/``), that pass's mean IoU is what the caution judges, as ``mmocap track``
does, and otherwise its own.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import pandas as pd

from mmocap.atomic import write_text
from mmocap.inputs import PREVIOUS_PASS
from mmocap.quality import cautions


def run_row(folder: Path) -> dict | None:
    """The row of one run folder, or None for a run with keypoints or without ground truth."""
    quality, errors = folder / "quality.csv", folder / "errors.csv"
    if not quality.is_file() or not errors.is_file():
        return None
    table, error = pd.read_csv(quality), pd.read_csv(errors)["error_mm"]
    if table["keypoint_px"].notna().any() or error.isna().all():
        return None
    iou = float(table["iou"].mean())
    first = folder / PREVIOUS_PASS / "quality.csv"  # a refined run's first pass, where it is committed
    first_iou = float(pd.read_csv(first)["iou"].mean()) if first.is_file() else float("nan")
    flags = cautions(len(table), int(table["lost"].sum()), iou, float("nan"), first_iou)
    flag = "lost" if flags and flags[0].startswith("most frames") else "doubtful" if flags else ""
    record = json.loads((folder / "run.json").read_text(encoding="utf-8"))
    # What the run made (refine_passes: auto depends on the sequence); older records say it in the config.
    refinements = record.get("background_refinements", record["config"]["background"].get("refine_passes"))
    name = folder.name
    if "__arm-" in name:  # a sweep's run: its sequence and arm, and the sweep it is in
        name = f"{name.split('__')[0]}, {name.split('__arm-')[1].split('__')[0]} arm of {folder.parent.parent.name}"
    return {"run": name, "refined": bool(refinements), "iou": iou, "first_iou": first_iou, "flag": flag,
            "error_mm": float(error.mean())}


def markdown(rows: list[dict]) -> str:
    lines = ["| run | mean IoU | first pass's mean IoU | flagged | mean error (mm) |", "| --- | ---: | ---: | --- | ---: |"]
    for row in sorted(rows, key=lambda r: r["iou"]):
        name = row["run"] + (" (refined)" if row["refined"] else "")
        first = "" if row["first_iou"] != row["first_iou"] else f"{row['first_iou']:.3f}"
        lines.append(f"| {name} | {row['iou']:.3f} | {first} | {row['flag']} | {row['error_mm']:.1f} |")
    return "\n".join(lines) + "\n"


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("runs", nargs="+", type=Path, help="run folders (those with keypoints are left out)")
    parser.add_argument("--out", type=Path, help="also write the table to this markdown file")
    args = parser.parse_args(argv)
    rows = [row for row in map(run_row, args.runs) if row is not None]
    if not rows:
        parser.error("no run folder without keypoints and with ground truth")
    table = markdown(rows)
    print(table, end="")
    if args.out:
        write_text(args.out, table)


if __name__ == "__main__":
    main()
