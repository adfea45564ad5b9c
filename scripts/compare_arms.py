"""A sweep's arms side by side against one of them: accuracy, paired runs, Friedman test, time split.

Usage::

    python scripts/compare_arms.py results/sweeps/cmaes_variants --against full
    python scripts/compare_arms.py results/sweeps/recordings --against keypoints --previous-passes

For a sweep whose arms share one configuration (sequence × seed runs of each arm), it prints two
markdown tables. Accuracy: each sequence's mean error over the seeds, then the mean, median and
worst run, how many runs (same sequence and seed) are better than the reference arm's, the median
of those paired differences, and the Friedman average rank of each arm over the sequences (the
test itself below the table, as ``mmocap report`` computes it; with two arms, which that test
cannot compare, the sign test over the paired runs instead). Time: the medians over the runs of
``run.json``'s split of a frame (fitness, optimiser, bookkeeping, frame, in ms) and of the share
of the optimiser plus bookkeeping in the frame. Only complete runs count; an arm that misses a run
of the reference is compared on the runs both have. With ``--previous-passes``, the previous pass
of each refined run (``background.refine_passes``: its ``previous-pass`` folder, the same run on the
background before it was refined) is an arm of its own, ``<arm> (first pass)``; a refined run's
times are those of its last pass, and the whole run costs its passes together.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np
import pandas as pd

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from mmocap.report import friedman_ranks  # noqa: E402


def _row(arm: str, run, error: float, summary: dict, every_pass: float) -> dict:
    return {"arm": arm, "sequence": run.sequence, "seed": run.seed, "error": error,
            "fitness": summary["fitness_ms_per_frame"], "optimizer": summary["optimizer_ms_per_frame"],
            "bookkeeping": summary["other_ms_per_frame"], "frame": summary["frame_ms_per_frame"], "every pass": every_pass}


def load_arm_runs(folder: Path, previous_passes: bool = False) -> pd.DataFrame:
    """One row per complete run of the sweep in ``folder``: arm, sequence, seed, error and time split;
    with ``previous_passes``, one more per refined run's complete previous pass."""
    runs = pd.read_csv(folder / "runs.csv")
    if "arm" not in runs.columns:
        raise SystemExit(f"error: {folder / 'runs.csv'}: no arm column; this sweep has no arms")
    rows = []
    for run in runs[runs["status"] == "complete"].itertuples():
        summary = json.loads((folder / run.run_folder / "run.json").read_text())["summary"]
        # runs.csv's time per frame is what the run cost: a refined run's includes its previous passes'.
        rows.append(_row(run.arm, run, run.mean_error_mm, summary, run.frame_ms_per_frame))
        previous = folder / run.run_folder / "previous-pass" / "run.json"
        if previous_passes and previous.is_file():
            record = json.loads(previous.read_text())
            if record.get("status") == "complete":
                rows.append(_row(f"{run.arm} (first pass)", run, record["summary"]["mean_error_mm"], record["summary"],
                                 record["summary"]["frame_ms_per_frame"]))
    table = pd.DataFrame(rows)
    if table.empty:
        raise SystemExit(f"error: {folder / 'runs.csv'}: no complete runs")
    table["share"] = (table["optimizer"] + table["bookkeeping"]) / table["frame"] * 100
    return table


def accuracy_table(table: pd.DataFrame, reference: str) -> tuple[str, str]:
    """The accuracy table, and the Friedman test line (three arms or more) and each arm's sign test
    against ``reference``, in markdown."""
    arms = list(dict.fromkeys(table["arm"]))
    per_sequence = table.pivot_table(index="sequence", columns="arm", values="error", aggfunc="mean")[arms]
    ranks, statistic, pvalue = friedman_ranks(per_sequence.dropna())
    base = table[table["arm"] == reference].set_index(["sequence", "seed"])["error"]
    lines = ["| sequence | " + " | ".join(arms) + " |", "| --- |" + " ---: |" * len(arms)]
    for sequence, row in per_sequence.iterrows():
        lines.append(f"| {sequence} | " + " | ".join(f"{value:.1f}" for value in row) + " |")
    summary_rows = {"**mean**": [], "median": [], "worst run": [], f"runs better than {reference}": [],
                    f"median difference to {reference}": [], "Friedman rank": []}
    for arm in arms:
        errors = table[table["arm"] == arm].set_index(["sequence", "seed"])["error"]
        paired = (errors - base).dropna()
        summary_rows["**mean**"].append(f"**{errors.mean():.1f}**")
        summary_rows["median"].append(f"{errors.median():.1f}")
        summary_rows["worst run"].append(f"{errors.max():.1f}")
        summary_rows[f"runs better than {reference}"].append("" if arm == reference else f"{(paired < 0).sum()} of {len(paired)}")
        summary_rows[f"median difference to {reference}"].append("" if arm == reference else f"{paired.median():+.1f}")
        summary_rows["Friedman rank"].append(f"{ranks[arm]:.2f}")
    lines += [f"| {name} | " + " | ".join(cells) + " |" for name, cells in summary_rows.items()]
    blocks = len(per_sequence.dropna())
    # Friedman's test (three arms or more) says whether the arms differ; the sign tests, run by run,
    # which of them differs from the reference.
    tests = [sign_test(table[table["arm"] == arm].set_index(["sequence", "seed"])["error"] - base, arm, reference)
             for arm in arms if arm != reference]
    if len(arms) >= 3:
        tests.insert(0, f"Friedman test over the {len(arms)} arms ({blocks} sequences, each arm's mean over the seeds): "
                        f"chi-square = {statistic:.1f} (df {len(arms) - 1}), p = {pvalue:.2g}")
    return "\n".join(lines), "\n".join(tests)


def sign_test(paired: pd.Series, arm: str, reference: str) -> str:
    """The two-sided sign test of ``arm`` against ``reference`` over their paired runs (ties left out)."""
    from scipy.stats import binomtest

    paired = paired.dropna()
    better, worse = int((paired < 0).sum()), int((paired > 0).sum())
    if better + worse == 0:
        return f"Sign test of {arm} against {reference}: no run differs"
    pvalue = binomtest(better, better + worse).pvalue
    return (f"Sign test of {arm} against {reference} over the paired runs: "
            f"better in {better}, worse in {worse}, two-sided p = {pvalue:.2g}")


def time_table(table: pd.DataFrame) -> str:
    """Median time split per arm (the run's last pass), in markdown; where a sweep has refined runs
    (``background.refine_passes``), the frame time over every pass too."""
    refined = not np.allclose(table["every pass"], table["frame"], rtol=1e-6, equal_nan=True)
    lines = ["| arm | runs | fitness | optimiser | bookkeeping | frame | optimiser + bookkeeping |"
             + (" frame, every pass |" if refined else ""),
             "| --- | ---: | ---: | ---: | ---: | ---: | ---: |" + (" ---: |" if refined else "")]
    for arm, runs in table.groupby("arm", sort=False):
        medians = runs[["fitness", "optimizer", "bookkeeping", "frame", "share", "every pass"]].median()
        lines.append(f"| {arm} | {len(runs)} | {medians['fitness']:.1f} | {medians['optimizer']:.1f} | "
                     f"{medians['bookkeeping']:.1f} | {medians['frame']:.1f} | {medians['share']:.1f} % |"
                     + (f" {medians['every pass']:.1f} |" if refined else ""))
    return "\n".join(lines)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("folder", type=Path, help="the sweep folder (holds runs.csv)")
    parser.add_argument("--against", required=True, help="the reference arm")
    parser.add_argument("--previous-passes", action="store_true",
                        help="add each refined run's previous pass (background.refine_passes) as an arm")
    args = parser.parse_args()
    if not (args.folder / "runs.csv").is_file():
        raise SystemExit(f"error: {args.folder / 'runs.csv'}: no such file; is this a sweep folder?")
    table = load_arm_runs(args.folder, args.previous_passes)
    if args.against not in set(table["arm"]):
        raise SystemExit(f"error: --against {args.against}: no such arm; the arms are {', '.join(dict.fromkeys(table['arm']))}")
    accuracy, test = accuracy_table(table, args.against)
    print(f"Mean error (mm) per sequence over the seeds, {args.folder / 'runs.csv'}\n\n{accuracy}\n\n{test}\n")
    print(f"Median ms per frame over each arm's runs (run.json summaries; every pass: runs.csv)\n\n{time_table(table)}")


if __name__ == "__main__":
    main()
