"""The arms refined runs measured from the silhouettes, against the ground truth's and the template's.

For each run folder (a refined run whose previous pass holds ``arm_lengths.json``): the upper arm
and forearm it measured, the template's at the subject's height, the ground truth's (the median
over frames of its joint centres' distances, where the recording has ground truth) and the
measurement's error, in a markdown table.

    python scripts/arm_lengths.py results/recordings/arm-lengths/* --out results/recordings/arm_lengths.md
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

from mmocap import atomic
from mmocap.arm_lengths import ARM_LENGTHS_JSON, MEASURED
from mmocap.errors import MmocapError

COLUMNS = ("run", "scale", *(f"{name} {kind} m" for name in MEASURED for kind in ("measured", "template", "truth")),
           "measured error mm", "template error mm")


def run_row(folder: Path) -> dict:
    """One run's row: its measurement (``previous-pass/arm_lengths.json``) and the ground truth's
    lengths (None without ground truth). MmocapError when the run measured no arm."""
    from mmocap.datasets.recording import open_recording
    from mmocap.keypoints import segment_lengths
    from mmocap.run_folder import read_run_json

    path = folder / "previous-pass" / ARM_LENGTHS_JSON
    if not path.is_file():
        raise MmocapError("measured no arm (not a refined run, or its arms were known)", source=path)
    record = json.loads(path.read_text())
    root = ((read_run_json(folder) or {}).get("config") or {}).get("sequence", {}).get("root")
    if root is None:
        raise MmocapError("no run.json naming the recording it tracked", source=folder / "run.json")
    joints = open_recording(Path(root), keypoints=False).joints
    truth = segment_lengths(joints) if np.isfinite(joints).any() else {}
    row = {"run": folder.name, "scale": record["scale"]}
    measured_error, template_error = [], []
    for name in MEASURED:
        row[f"{name} measured m"] = record["measured"].get(name)
        row[f"{name} template m"] = record["template_m"].get(name)
        row[f"{name} truth m"] = truth.get(name)
        if truth.get(name) is not None and name in record["measured"]:
            measured_error.append(abs(record["measured"][name] - truth[name]))
            template_error.append(abs(record["template_m"][name] - truth[name]))
    row["measured error mm"] = 1000 * float(np.mean(measured_error)) if measured_error else None
    row["template error mm"] = 1000 * float(np.mean(template_error)) if template_error else None
    return row


def table(rows: list[dict]) -> str:
    """The markdown table of ``rows``, with the mean error of those with ground truth."""

    def cell(column, value):
        if value is None:
            return ""
        if isinstance(value, str):
            return value
        return f"{value:.1f}" if column.endswith(" mm") else f"{value:.3f}"  # millimetres, else metres or a scale

    lines = ["| " + " | ".join(COLUMNS) + " |", "| " + " | ".join(["---"] + ["---:"] * (len(COLUMNS) - 1)) + " |"]
    lines += ["| " + " | ".join(cell(c, row[c]) for c in COLUMNS) + " |" for row in rows]
    scored = [row for row in rows if row["measured error mm"] is not None]
    if scored:
        mean = {c: float(np.mean([row[c] for row in scored])) for c in ("measured error mm", "template error mm")}
        lines.append("| **mean** |" + " |" * (len(COLUMNS) - 3) + f" **{mean['measured error mm']:.1f}** | "
                     f"{mean['template error mm']:.1f} |")
    return "\n".join(lines) + "\n"


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("runs", nargs="+", type=Path, help="refined run folders")
    parser.add_argument("--out", type=Path, help="write the table here (else print it)")
    args = parser.parse_args(argv)
    try:
        text = table([run_row(folder) for folder in args.runs])
    except MmocapError as error:
        print(f"error: {error}", file=sys.stderr)
        return 2
    if args.out is None:
        print(text, end="")
    else:
        atomic.write_text(args.out, text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
