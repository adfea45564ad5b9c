"""Runs against the same runs made otherwise: each run folder of one set against its namesake in another.

Usage::

    python scripts/paired_runs.py NEW_FOLDER OLD_FOLDER [--names NEW OLD] [--out FILE]

Every run folder in ``NEW_FOLDER`` that has a namesake in ``OLD_FOLDER`` (both finished, with ground
truth) gives one Markdown row: the two mean errors and their difference, and where the runs are
refined (a ``previous-pass`` folder) their first passes' too. Then the mean, median and worst run
of each set and the sign test over the pairs (ties left out).

With ``--fitness``, also each run's mean fitness (poses.csv) and what a run that tracked both ways
and kept the one of lower mean fitness would give, with how often that is the better of the two.
The fitnesses compare only where both runs fit the same masks with the same body (two ways of
searching one refined pass, say).

    python scripts/paired_runs.py NEW_FOLDER OLD_FOLDER --fitness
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


def _fitness(folder: Path) -> float:
    return float(pd.read_csv(folder / "poses.csv", usecols=["fitness"])["fitness"].mean())


def pair_rows(new: Path, old: Path, fitness: bool = False) -> list[dict]:
    """One row per run folder of ``new`` with a namesake in ``old`` (with ``fitness``, their mean fitnesses)."""
    rows = []
    for folder in sorted(p for p in new.iterdir() if (p / "run.json").is_file()):
        other = old / folder.name
        if not (other / "run.json").is_file():
            continue
        if any(json.loads((f / "run.json").read_text(encoding="utf-8")).get("status") != "complete" for f in (folder, other)):
            print(f"{folder.name}: not finished in both sets; left out", file=sys.stderr)
            continue
        row = {"run": folder.name, "new_mm": _error(folder), "old_mm": _error(other)}
        if fitness:
            row.update(new_fitness=_fitness(folder), old_fitness=_fitness(other))
        if (folder / PREVIOUS_PASS / "run.json").is_file() and (other / PREVIOUS_PASS / "run.json").is_file():
            row.update(new_first_mm=_error(folder / PREVIOUS_PASS), old_first_mm=_error(other / PREVIOUS_PASS))
        rows.append(row)
    if not rows:
        raise SystemExit(f"error: no run folder of {new} has a finished namesake in {old}")
    return rows


def markdown(rows: list[dict], names: tuple[str, str], fitness: bool = False) -> str:
    table = pd.DataFrame(rows)
    first = "new_first_mm" in table
    new, old = names
    head = f"| run | {old} mm | {new} mm | difference mm |" + (f" {old}, first pass mm | {new}, first pass mm |" if first else "")
    if fitness:
        head += f" {old} fitness | {new} fitness | lower fitness mm |"
        table["picked_mm"] = np.where(table.new_fitness < table.old_fitness, table.new_mm, table.old_mm)
    columns = 3 + 2 * first + 3 * fitness
    lines = [head, "| --- |" + " ---: |" * columns]
    for row in table.itertuples():
        line = f"| {row.run} | {row.old_mm:.1f} | {row.new_mm:.1f} | {row.new_mm - row.old_mm:+.1f} |"
        if first:
            line += "".join(f" {v:.1f} |" if np.isfinite(v) else " |" for v in (row.old_first_mm, row.new_first_mm))
        if fitness:
            line += f" {row.old_fitness:.5f} | {row.new_fitness:.5f} | {row.picked_mm:.1f} |"
        lines.append(line)
    for label, reduce in (("**mean**", np.mean), ("median", np.median), ("worst run", np.max)):
        line = f"| {label} | {reduce(table.old_mm):.1f} | {reduce(table.new_mm):.1f} | |" + (" | |" if first else "")
        lines.append(line + (f" | | {reduce(table.picked_mm):.1f} |" if fitness else ""))
    text = "\n".join(lines) + "\n\n" + sign_test(table.new_mm - table.old_mm, new, old) + "\n"
    if fitness:
        better = int((table.picked_mm == np.minimum(table.new_mm, table.old_mm)).sum())
        text += f"\nThe run of lower mean fitness is the one of lower error in {better} of {len(table)} pairs\n"
    return text


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("new", type=Path, help="the folder of the runs made the new way")
    parser.add_argument("old", type=Path, help="the folder of the same runs made the old way")
    parser.add_argument("--names", nargs=2, default=("new", "old"), metavar=("NEW", "OLD"),
                        help="what to call the two sets in the table")
    parser.add_argument("--fitness", action="store_true",
                        help="add each run's mean fitness and the error of the run of lower mean fitness")
    parser.add_argument("--out", type=Path, help="write the table here instead of printing it")
    args = parser.parse_args(argv)
    text = markdown(pair_rows(args.new, args.old, args.fitness), tuple(args.names), args.fitness)
    if args.out is None:
        print(text)
    else:
        write_text(args.out, text)


if __name__ == "__main__":
    main()
