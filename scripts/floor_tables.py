"""The error floor: what the realism knobs do to our errors, as docs/paper.md shows it.

Usage::

    python scripts/floor_tables.py [--check]

Reads only committed files: the run folders of ``results/floor/all`` (configs/sweep_floor.yaml:
both knobs, four budgets), ``results/floor/knobs`` (configs/sweep_floor_knobs.yaml: neither and
each knob alone at 1500, the 13,695-vertex body), the 27,393-vertex runs of ``results/paper``
(the knobs off, on the machine that ran the paper sweep; frames 6-35 of them), each run's
``errors.csv`` (joint-centre error) and ``run.json``, ``results/floor/markers.csv`` (the marker
error, ``scripts/floor_markers.py``) and ``results/paper/paper_numbers.yaml`` (the paper's own
means). It writes ``results/floor/floor.md`` (the tables) and ``docs/images/floor_plateau.png``
(the figure); ``scripts/paper_tables.py`` puts the same values into docs/paper.md (its drift test
covers them). ``--check`` writes nothing and exits 1 when floor.md is not what the runs give.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np
import pandas as pd
import yaml

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from mmocap.errors import MmocapError  # noqa: E402
from mmocap.run_folder import read_errors  # noqa: E402

RESULTS = ROOT / "results"
FLOOR = RESULTS / "floor"
FIGURE = ROOT / "docs" / "images" / "floor_plateau.png"
TABLES = FLOOR / "floor.md"
FIRST_FRAME, LAST_FRAME = 6, 35
BUDGETS = (500, 1500, 3000, 5000)
VERTICES = 27393
TARGET_MM, WORST_TARGET_MM = 25.0, 50.0
"""The issue's aim with every knob on at 1500 evaluations: mean joint error and worst run."""
SIGNIFICANT = 0.05
#: (arm in a floor sweep or results/paper) -> (search, knobs) of the study.
_ARMS = {
    ("floor/all", "default"): ("default", "both"), ("floor/all", "flat-cmaes"): ("flat-cmaes", "both"),
    ("paper", "default"): ("default", "none, other machine"), ("paper", "flat-cmaes"): ("flat-cmaes", "none, other machine"),
    ("floor/knobs", "none-default"): ("default", "none"), ("floor/knobs", "none-flat-cmaes"): ("flat-cmaes", "none"),
    ("floor/knobs", "mismatch-default"): ("default", "subject"),
    ("floor/knobs", "mismatch-flat-cmaes"): ("flat-cmaes", "subject"),
    ("floor/knobs", "calibration-default"): ("default", "calibration"),
    ("floor/knobs", "calibration-flat-cmaes"): ("flat-cmaes", "calibration"),
    ("floor/knobs", "all-default-13695"): ("default", "both"),
}


def load_runs(results: Path = RESULTS) -> pd.DataFrame:
    """One row per run of the study: search, knobs, sequence, seed, evaluations, vertices, joint and
    marker error (mm, means over frames 6-35), frame time (ms, run.json) and machine.

    Runs a stopped sweep has not run yet are left out (:func:`common_blocks` pairs what is there).

    Raises
    ------
    MmocapError
        A run failed, a run folder's file is missing or unreadable, an errors.csv row's error is
        not the mean of its joints, a run does not hold frames 6-35, or markers.csv has no rows
        for a run.
    """
    markers_path = results / "floor" / "markers.csv"
    if not markers_path.is_file():
        raise MmocapError("no such file (python scripts/floor_markers.py writes it)", source=markers_path)
    markers = pd.read_csv(markers_path)
    marker_means = markers[markers["frame"].between(FIRST_FRAME, LAST_FRAME)].groupby("run")["marker_error_mm"]
    marker_means = marker_means.agg(["mean", "size"])
    rows, failed = [], []
    for sweep in ("floor/all", "floor/knobs", "paper"):
        grid = pd.read_csv(results / sweep / "runs.csv", dtype=str, keep_default_na=False)
        for _, row in grid.iterrows():
            if (sweep, row["arm"]) not in _ARMS or (sweep == "paper" and int(row["vertices"]) != VERTICES):
                continue
            if row["status"] == "failed":
                failed.append(row["run_folder"])
            if row["status"] != "complete":  # not run yet (a stopped sweep) or failed
                continue
            folder = results / sweep / row["run_folder"]
            try:
                record = json.loads((folder / "run.json").read_text())
            except (OSError, ValueError) as error:
                raise MmocapError(f"cannot read: {error}", source=folder / "run.json") from None
            errors = read_errors(folder)
            if errors is None:
                raise MmocapError("no errors.csv", source=folder)
            if not np.allclose(np.nanmean(errors.per_joint_mm, axis=1), errors.error_mm, rtol=1e-12, atol=0.0, equal_nan=True):
                raise MmocapError("a row's error_mm is not the mean of its joints' errors", source=folder / "errors.csv")
            keep = (errors.frames >= FIRST_FRAME) & (errors.frames <= LAST_FRAME)
            if keep.sum() != LAST_FRAME - FIRST_FRAME + 1:
                raise MmocapError(f"holds {keep.sum()} of frames {FIRST_FRAME}-{LAST_FRAME}", source=folder / "errors.csv")
            run = str(folder.relative_to(results))
            if run not in marker_means.index or marker_means.loc[run, "size"] != keep.sum():
                raise MmocapError(f"has no marker error for every frame of {run}; run python scripts/floor_markers.py",
                                  source=markers_path)
            config, search_knobs = record["config"], _ARMS[(sweep, row["arm"])]
            rows.append({
                "search": search_knobs[0], "knobs": search_knobs[1], "sweep": sweep, "arm": row["arm"],
                "sequence": config["sequence"]["name"], "seed": config["tracker"]["seed"],
                "evaluations": config["tracker"]["evaluations"], "vertices": config["body"]["vertices"],
                "joint": float(np.nanmean(errors.error_mm[keep])), "marker": float(marker_means.loc[run, "mean"]),
                "frame_ms": record["summary"]["frame_ms_per_frame"], "cpu": record["machine"]["cpu"],
            })
    if failed:
        raise MmocapError(f"{len(failed)} run(s) failed, e.g. {failed[0]}: rerun the sweep (it retries them)")
    return pd.DataFrame(rows)


def _paired(runs: pd.DataFrame, a: dict, b: dict, column: str) -> tuple[pd.Series, pd.Series]:
    """The two selections' ``column``, paired by sequence and seed (the blocks)."""
    def pick(where):
        chosen = runs
        for key, value in where.items():
            chosen = chosen[chosen[key] == value]
        return chosen.set_index(["sequence", "seed"])[column]
    left, right = pick(a), pick(b)
    both = left.index.intersection(right.index)
    return left[both], right[both]


def wilcoxon_p(a: pd.Series, b: pd.Series) -> float:
    """Two-sided Wilcoxon signed-rank test of paired samples (scipy's exact test for n <= 50)."""
    from scipy.stats import wilcoxon

    return float(wilcoxon(a.to_numpy(), b.to_numpy()).pvalue)


def _markdown(header: list[str], rows: list[list[str]]) -> str:
    lines = ["| " + " | ".join(header) + " |", "| --- |" + " ---: |" * (len(header) - 1)]
    return "\n".join(lines + ["| " + " | ".join(row) + " |" for row in rows])


def _p(value: float) -> str:
    return f"{value:.2g}" if value < 0.001 else f"{value:.3f}"


def common_blocks(runs: pd.DataFrame) -> pd.DataFrame:
    """``runs`` cut, budget by budget, to the sequence-seed blocks every cell of that budget holds,
    so that each comparison is paired (a sweep stopped part way has run some seeds only)."""
    kept = []
    for _, at_budget in runs.groupby("evaluations"):
        cells = at_budget.groupby(["search", "knobs", "vertices"])
        shared = set.intersection(*(set(zip(cell["sequence"], cell["seed"])) for _, cell in cells))
        kept.append(at_budget[[block in shared for block in zip(at_budget["sequence"], at_budget["seed"])]])
    return pd.concat(kept)


def floor_values(runs: pd.DataFrame, paper_numbers: dict) -> dict[str, str]:
    """The page's ``floor_*`` placeholders: tables and figures of the study, from :func:`load_runs`."""
    runs = common_blocks(runs)
    ours = runs[runs["vertices"] == VERTICES]
    mean = ours.groupby(["search", "knobs", "evaluations"])[["joint", "marker"]].mean()
    paper_27k = dict(zip(paper_numbers["evaluations"], paper_numbers["table3"]["average_m"][:len(BUDGETS)]))

    def cell(search, knobs, budget, column="joint"):
        return f"{mean.loc[(search, knobs, budget), column]:.1f}" if (search, knobs, budget) in mean.index else "-"

    plateau = []
    for budget in BUDGETS:
        plateau.append([f"{budget}", f"{1000 * paper_27k[budget]:.1f}"] + [
            cell(search, knobs, budget, column) for search in ("flat-cmaes", "default")
            for knobs, column in (("none, other machine", "joint"), ("both", "joint"), ("both", "marker"))])
    plateau_table = _markdown(["evaluations", "the paper (markers, HumanEva-I)", "flat-cmaes, no knobs (joints)",
                               "flat-cmaes, both knobs (joints)", "flat-cmaes, both knobs (markers)",
                               "default, no knobs (joints)", "default, both knobs (joints)",
                               "default, both knobs (markers)"], plateau)

    at_1500 = ours[ours["evaluations"] == 1500]
    knob_rows = []
    for knobs in ("none", "subject", "calibration", "both"):
        row = [knobs]
        for search in ("default", "flat-cmaes"):
            chosen = at_1500[(at_1500["search"] == search) & (at_1500["knobs"] == knobs)]
            if knobs == "none":
                test = "-"
            else:
                a, b = _paired(at_1500, {"search": search, "knobs": knobs}, {"search": search, "knobs": "none"}, "joint")
                test = _p(wilcoxon_p(a, b))
            row += [f"{chosen['joint'].mean():.1f}", f"{chosen['marker'].mean():.1f}", f"{chosen['joint'].max():.1f}", test]
        knob_rows.append(row)
    knob_table = _markdown(["knobs", "default: joints", "markers", "worst run", "p against none",
                            "flat-cmaes: joints", "markers", "worst run", "p against none"], knob_rows)

    both = runs[(runs["knobs"] == "both") & (runs["search"] == "default") & (runs["evaluations"] == 1500)]
    big, small = _paired(both, {"vertices": VERTICES}, {"vertices": 13695}, "joint")
    big_ms, small_ms = _paired(both, {"vertices": VERTICES}, {"vertices": 13695}, "frame_ms")
    machine = runs[runs["sweep"] != "paper"]["cpu"].unique()
    here, there = _paired(at_1500[at_1500["search"] == "default"], {"knobs": "none"}, {"knobs": "none, other machine"}, "joint")
    default_both = at_1500[(at_1500["search"] == "default") & (at_1500["knobs"] == "both")]
    flat_both = at_1500[(at_1500["search"] == "flat-cmaes") & (at_1500["knobs"] == "both")]
    values = {
        "floor_plateau_table": plateau_table,
        "floor_knob_table": knob_table,
        "floor_default_joint": f"{default_both['joint'].mean():.1f}",
        "floor_default_marker": f"{default_both['marker'].mean():.1f}",
        "floor_default_worst": f"{default_both['joint'].max():.1f}",
        "floor_default_over_50": f"{int((default_both['joint'] > WORST_TARGET_MM).sum())}",
        "floor_flat_joint": f"{flat_both['joint'].mean():.1f}",
        "floor_flat_marker": f"{flat_both['marker'].mean():.1f}",
        "floor_flat_worst": f"{flat_both['joint'].max():.1f}",
        "floor_runs": f"{len(runs[runs['sweep'] != 'paper'])}",
        "floor_machine": ", ".join(machine),
        "floor_vertices": (f"{big.mean():.1f} mm at {VERTICES:,} vertices against {small.mean():.1f} at 13,695 "
                           f"(Wilcoxon signed-rank over the {len(big)} sequence-seed pairs: p = {_p(wilcoxon_p(big, small))}), "
                           f"{big_ms.median():.0f} against {small_ms.median():.0f} ms a frame (medians)"),
        "floor_machines": (f"{here.mean():.1f} mm here against {there.mean():.1f} there (p = {_p(wilcoxon_p(here, there))}, "
                           f"Wilcoxon signed-rank, {len(here)} pairs)"),
        "floor_budget_500": cell("default", "both", 500), "floor_budget_1500": cell("default", "both", 1500),
        "floor_budget_3000": cell("default", "both", 3000), "floor_budget_5000": cell("default", "both", 5000),
    }
    default_knobbed = ours[(ours["search"] == "default") & (ours["knobs"] == "both")]
    budget_p = wilcoxon_p(*_paired(default_knobbed, {"evaluations": 1500}, {"evaluations": 5000}, "joint"))
    values["floor_budget_p"] = _p(budget_p)
    values["floor_budget_pairs"] = str(len(_paired(default_knobbed, {"evaluations": 1500}, {"evaluations": 5000}, "joint")[0]))
    values["floor_pairs"] = str(len(default_both))
    values["floor_design"] = _design(ours)
    gain = default_knobbed.groupby("evaluations")["joint"].mean()
    values["floor_gain_5000"] = f"{gain[1500] - gain[5000]:.1f}"
    values["floor_gain_3000"] = f"{gain[1500] - gain[3000]:.1f}"
    values["floor_findings"] = _findings(values, at_1500, budget_p, wilcoxon_p(big, small), paper_27k[1500])
    return values


def _design(runs: pd.DataFrame) -> str:
    """Which seeds each budget's cells hold, in words: "the six sequences × seeds 0-2 at ..."."""
    by_seeds: dict[str, list[int]] = {}
    for budget, at_budget in runs.groupby("evaluations"):
        seeds = sorted(at_budget["seed"].unique())
        if len(seeds) == 1:
            label = f"seed {seeds[0]}"
        elif seeds == list(range(seeds[0], seeds[-1] + 1)):
            label = f"seeds {seeds[0]}-{seeds[-1]}"
        else:
            label = "seeds " + ", ".join(map(str, seeds))
        by_seeds.setdefault(label, []).append(int(budget))
    parts = [f"{label} at {', '.join(map(str, budgets))} evaluations" for label, budgets in by_seeds.items()]
    return "the six sequences × " + (parts[0].split(" at ")[0] if len(parts) == 1 else "; ".join(parts))


def _significance(p: float) -> str:
    return "significant" if p < SIGNIFICANT else "not significant"


def _verdict(p: float) -> str:
    return f"{_significance(p)}, p = {_p(p)}"


def _findings(values: dict[str, str], at_1500: pd.DataFrame, budget_p: float, vertices_p: float, paper_m: float) -> str:
    """The study's findings as bullets, each sentence chosen by the numbers it states."""
    met = (float(values["floor_default_joint"]) <= TARGET_MM and values["floor_default_over_50"] == "0")
    rises = []
    for knobs in ("subject", "calibration"):
        for search in ("default", "flat-cmaes"):
            a, b = _paired(at_1500, {"search": search, "knobs": knobs}, {"search": search, "knobs": "none"}, "joint")
            rises.append((knobs, search, float((a - b).mean()), wilcoxon_p(a, b)))
    default_rises = sorted((r for r in rises if r[1] == "default"), key=lambda r: -r[2])
    lines = [
        f"- **Both knobs, 1500 evaluations**: the default tracks to {values['floor_default_joint']} mm at the joint "
        f"centres and {values['floor_default_marker']} mm at the markers, its worst run {values['floor_default_worst']} mm "
        f"({values['floor_default_over_50']} of {values['floor_pairs']} above {WORST_TARGET_MM:.0f} mm): "
        + ("within" if met else "short of") + f" the aim of {TARGET_MM:.0f} mm with no run above {WORST_TARGET_MM:.0f}. "
        f"The paper's search, measured the same way: {values['floor_flat_joint']} and {values['floor_flat_marker']} mm "
        f"(worst {values['floor_flat_worst']}). The paper: {1000 * paper_m:.1f} mm on real HumanEva-I.",
        "- **Which knob makes the floor** (the default): " + "; ".join(
            f"the {knobs} knob adds {rise:+.1f} mm ({_verdict(p)})" for knobs, _, rise, p in default_rises)
        + "; for the paper's search " + "; ".join(
            f"{knobs} {rise:+.1f} mm ({_verdict(p)})" for knobs, search, rise, p in rises if search == "flat-cmaes") + ".",
        f"- **The plateau**: with both knobs the default's joint error is {values['floor_budget_500']}, "
        f"{values['floor_budget_1500']}, {values['floor_budget_3000']} and {values['floor_budget_5000']} mm at 500, "
        f"1500, 3000 and 5000 evaluations; 1500 against 5000 is {_verdict(budget_p)} (Wilcoxon signed-rank, "
        f"{values['floor_budget_pairs']} pairs).",
        f"- **Vertices**, both knobs, the default at 1500: {values['floor_vertices']}: the difference is "
        f"{_significance(vertices_p)}.",
        f"- **The machines**, no knobs, the default at 1500: {values['floor_machines']}.",
    ]
    return "\n".join(lines)


def plot_plateau(runs: pd.DataFrame, paper_numbers: dict, path: Path) -> None:
    """Error against evaluations, with and without the knobs, beside the paper's: one PNG."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from mmocap import atomic

    ours = common_blocks(runs)
    ours = ours[ours["vertices"] == VERTICES]
    mean = ours.groupby(["search", "knobs", "evaluations"])[["joint", "marker"]].mean()
    figure, axes = plt.subplots(figsize=(7.0, 4.2), dpi=110)
    paper = [1000 * value for value in paper_numbers["table3"]["average_m"][:len(BUDGETS)]]
    axes.plot(BUDGETS, paper, "k-o", label="the paper (markers, real HumanEva-I)")
    styles = {"default": "tab:blue", "flat-cmaes": "tab:orange"}
    for search, colour in styles.items():
        for knobs, column, style, label in (("none, other machine", "joint", ":", "no knobs, joints"),
                                            ("both", "joint", "-", "both knobs, joints"),
                                            ("both", "marker", "--", "both knobs, markers")):
            values = [mean.loc[(search, knobs, b), column] if (search, knobs, b) in mean.index else np.nan for b in BUDGETS]
            axes.plot(BUDGETS, values, style, color=colour, marker="o", label=f"{search}, {label}")
    axes.set_xscale("log")
    axes.set_xticks(BUDGETS, [str(b) for b in BUDGETS])
    axes.set_xticks([], minor=True)
    axes.set_xlabel("evaluations per frame")
    axes.set_ylabel("mean error, mm (frames 6-35)")
    axes.set_ylim(bottom=0)
    axes.grid(alpha=0.3)
    axes.legend(fontsize=7, ncol=2, loc="upper right")
    figure.tight_layout()
    with atomic.atomic_path(path) as tmp:
        figure.savefig(tmp, format="png")
    plt.close(figure)


def tables_text(values: dict[str, str]) -> str:
    """results/floor/floor.md: the study's tables, as the page shows them."""
    return (f"# The error floor (generated by scripts/floor_tables.py; do not edit)\n\n"
            f"Mean error (mm) over frames {FIRST_FRAME}-{LAST_FRAME}: {values['floor_design']}; {VERTICES:,} vertices "
            f"unless named.\n\n"
            f"## Error against evaluations\n\n{values['floor_plateau_table']}\n\n"
            f"## Each knob at 1500 evaluations\n\n{values['floor_knob_table']}\n\n"
            f"## Vertices, both knobs, default, 1500 evaluations\n\n{values['floor_vertices']}\n\n"
            f"## The knobs off, here and on the paper sweep's machine (default, 1500)\n\n{values['floor_machines']}\n")


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--check", action="store_true", help="write nothing; exit 1 if floor.md is not what the runs give")
    options = parser.parse_args(argv)
    try:
        runs = load_runs()
        numbers = yaml.safe_load((RESULTS / "paper" / "paper_numbers.yaml").read_text())
        values = floor_values(runs, numbers)
    except MmocapError as error:
        print(f"error: {error}", file=sys.stderr)
        return 2
    text = tables_text(values)
    if options.check:
        same = TABLES.is_file() and TABLES.read_text() == text
        if not same:
            print(f"{TABLES} is not what the run folders give: run python scripts/floor_tables.py", file=sys.stderr)
        return int(not same)
    from mmocap import atomic

    atomic.write_text(TABLES, text)
    plot_plateau(runs, numbers, FIGURE)
    print(f"{TABLES}, {FIGURE}: written from {len(runs)} runs")
    return 0


if __name__ == "__main__":
    sys.exit(main())
