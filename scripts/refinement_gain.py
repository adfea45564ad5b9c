"""Refined runs against their own first passes: what refining the background once gained, per run.

Usage::

    python scripts/refinement_gain.py results/sweeps/recordings-refined/runs/* [--out FILE]

Each argument is a finished run refined once (``background.refine_passes``, ``auto`` without
keypoints) of a recording with ground truth; its ``previous-pass`` folder is the same run on the
background before it was refined, made by the same code. One Markdown row per run: the recording
(its folder and the generator seed's folder above it), both passes' mean error and mean silhouette
IoU, and the difference; then the mean, median and worst run of each pass and the sign test over
the pairs (ties left out).
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np
import pandas as pd

sys.path.insert(0, str(Path(__file__).resolve().parent))

from compare_arms import sign_test  # noqa: E402

from mmocap.atomic import write_text  # noqa: E402
from mmocap.inputs import PREVIOUS_PASS  # noqa: E402


def _summary(folder: Path) -> dict:
    record = json.loads((folder / "run.json").read_text(encoding="utf-8"))
    if record.get("status") != "complete" or record["summary"].get("mean_error_mm") is None:
        raise SystemExit(f"error: {folder / 'run.json'}: not a complete run with ground truth")
    return record


def run_row(folder: Path) -> dict:
    """The row of one refined run folder."""
    if not (folder / PREVIOUS_PASS / "run.json").is_file():
        raise SystemExit(f"error: {folder}: no {PREVIOUS_PASS}/run.json; is this a refined run?")
    refined, first = _summary(folder), _summary(folder / PREVIOUS_PASS)
    root = Path(refined["config"]["sequence"]["root"])
    return {"recording": f"{root.parent.parent.name}/{root.name}", "first_mm": first["summary"]["mean_error_mm"],
            "refined_mm": refined["summary"]["mean_error_mm"], "first_iou": first["summary"]["iou_mean"],
            "refined_iou": refined["summary"]["iou_mean"]}


def markdown(rows: list[dict]) -> str:
    table = pd.DataFrame(rows)
    lines = ["| recording | first pass mm | refined mm | difference mm | first pass IoU | refined IoU |",
             "| --- | ---: | ---: | ---: | ---: | ---: |"]
    for row in table.itertuples():
        lines.append(f"| {row.recording} | {row.first_mm:.1f} | {row.refined_mm:.1f} | {row.refined_mm - row.first_mm:+.1f} | "
                     f"{row.first_iou:.3f} | {row.refined_iou:.3f} |")
    for name, reduce in (("**mean**", np.mean), ("median", np.median), ("worst run", np.max)):
        lines.append(f"| {name} | {reduce(table.first_mm):.1f} | {reduce(table.refined_mm):.1f} | | | |")
    test = sign_test(table.refined_mm - table.first_mm, "refined", "first pass")
    return "\n".join(lines) + "\n\n" + test + "\n"


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("runs", nargs="+", type=Path, help="refined run folders (each with its previous-pass/)")
    parser.add_argument("--out", type=Path, help="also write the table to this markdown file")
    args = parser.parse_args(argv)
    text = markdown([run_row(folder) for folder in args.runs])
    print(text, end="")
    if args.out:
        write_text(args.out, text)


if __name__ == "__main__":
    main()
