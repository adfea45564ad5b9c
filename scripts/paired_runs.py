"""Runs against the same runs made otherwise: each run folder of one set against its namesake in another.

Usage::

    python scripts/paired_runs.py NEW_FOLDER OLD_FOLDER [--names NEW OLD] [--out FILE]

Every run folder in ``NEW_FOLDER`` that has a namesake in ``OLD_FOLDER`` (both finished, with ground
truth) gives one Markdown row: the two mean errors and their difference, and where the runs are
refined (a ``previous-pass`` folder) their first passes' too. Then the mean, median and worst run
of each set and the sign test over the pairs (ties left out).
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
from refinement_gain import _summary  # noqa: E402

from mmocap.atomic import write_text  # noqa: E402
from mmocap.inputs import PREVIOUS_PASS  # noqa: E402


def _error(folder: Path) -> float:
    return _summary(folder)["summary"]["mean_error_mm"]


def pair_rows(new: Path, old: Path) -> list[dict]:
    """One row per run folder of ``new`` with a namesake in ``old``."""
    rows = []
    for folder in sorted(p for p in new.iterdir() if (p / "run.json").is_file()):
        other = old / folder.name
        if not (other / "run.json").is_file():
            continue
        if any(json.loads((f / "run.json").read_text(encoding="utf-8")).get("status") != "complete" for f in (folder, other)):
            print(f"{folder.name}: not finished in both sets; left out", file=sys.stderr)
            continue
        row = {"run": folder.name, "new_mm": _error(folder), "old_mm": _error(other)}
        if (folder / PREVIOUS_PASS / "run.json").is_file() and (other / PREVIOUS_PASS / "run.json").is_file():
            row.update(new_first_mm=_error(folder / PREVIOUS_PASS), old_first_mm=_error(other / PREVIOUS_PASS))
        rows.append(row)
    if not rows:
        raise SystemExit(f"error: no run folder of {new} has a finished namesake in {old}")
    return rows


def markdown(rows: list[dict], names: tuple[str, str]) -> str:
    table = pd.DataFrame(rows)
    first = "new_first_mm" in table
    new, old = names
    head = f"| run | {old} mm | {new} mm | difference mm |" + (f" {old}, first pass mm | {new}, first pass mm |" if first else "")
    lines = [head, "| --- |" + " ---: |" * (5 if first else 3)]
    for row in table.itertuples():
        line = f"| {row.run} | {row.old_mm:.1f} | {row.new_mm:.1f} | {row.new_mm - row.old_mm:+.1f} |"
        if first:
            line += "".join(f" {v:.1f} |" if np.isfinite(v) else " |" for v in (row.old_first_mm, row.new_first_mm))
        lines.append(line)
    for label, reduce in (("**mean**", np.mean), ("median", np.median), ("worst run", np.max)):
        lines.append(f"| {label} | {reduce(table.old_mm):.1f} | {reduce(table.new_mm):.1f} | |" + (" | |" if first else ""))
    return "\n".join(lines) + "\n\n" + sign_test(table.new_mm - table.old_mm, new, old) + "\n"


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("new", type=Path, help="the folder of the runs made the new way")
    parser.add_argument("old", type=Path, help="the folder of the same runs made the old way")
    parser.add_argument("--names", nargs=2, default=("new", "old"), metavar=("NEW", "OLD"),
                        help="what to call the two sets in the table")
    parser.add_argument("--out", type=Path, help="write the table here instead of printing it")
    args = parser.parse_args(argv)
    text = markdown(pair_rows(args.new, args.old), tuple(args.names))
    if args.out is None:
        print(text)
    else:
        write_text(args.out, text)


if __name__ == "__main__":
    main()
