"""Write docs/paper.md from its template, the paper's own numbers and the committed paper sweep.

Usage::

    python scripts/paper_tables.py [--sweep results/paper] [--check]

The page is generated whole: ``scripts/paper_page.md`` is its text, with ``{{name}}`` wherever a
number or a table goes, and every such value comes from one of two places:

- the paper's numbers (its Tables 1-3, ranks, hardware, recommendation), typed in once into
  ``results/paper/paper_numbers.yaml``;
- the committed runs: each run folder's ``run.json`` (config, times), ``errors.csv`` (the
  per-frame errors) and ``poses.csv`` (per-frame times) under ``results/paper/runs/``, and for
  the section on the error floor those of ``results/floor/`` with its ``markers.csv``
  (``scripts/floor_tables.py``, whose values the page takes).

Before the page, the script rebuilds the sweep's runs.csv from the run folders (each row's error
is the mean of its errors.csv, each errors.csv row's error the mean of its joints, the times are
its run.json's) and the report from that (``mmocap.report.write_report``, into a temporary
folder), and stops when runs.csv or the committed ``results/paper/report/`` is not what the run
folders give. ``--check`` writes nothing and exits 1 when anything differs, the page included
(the drift test, ``tests/test_paper_tables.py``).
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import tempfile
from pathlib import Path

import numpy as np
import pandas as pd
import yaml

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
sys.path.insert(0, str(Path(__file__).resolve().parent))

import floor_tables  # noqa: E402

from mmocap.errors import MmocapError  # noqa: E402
from mmocap.report import friedman_ranks, pareto_front, recommend, write_report  # noqa: E402
from mmocap.run_folder import read_errors  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
SWEEP = ROOT / "results" / "paper"
NUMBERS = "paper_numbers.yaml"
TEMPLATE = Path(__file__).resolve().parent / "paper_page.md"
PAGE = ROOT / "docs" / "paper.md"
ARMS = ("flat-cmaes", "default")
"""The arms of configs/sweep_paper.yaml, as the report's subfolders name them."""
SIGNIFICANT = 0.05
"""The level below which the page calls a test's difference significant."""
RESULT_COLUMNS = ("sequence", "vertices", "evaluations", "strategy", "seed", "frames", "mean_error_mm",
                  "eval_ms_per_frame", "frame_ms_per_frame", "fps", "status")
"""The runs.csv columns a run folder gives (the others, arm and run_folder, are the grid's)."""
REPORT_TABLES = ("table3_errors.csv", "times.csv", "pareto.csv", "report.md")


# -- the paper's numbers --------------------------------------------------------------------------


def load_paper_numbers(path: Path) -> dict:
    """The paper's numbers, checked for the shapes the page needs.

    Parameters
    ----------
    path : Path
        ``paper_numbers.yaml``.

    Returns
    -------
    dict
        As in the file; ``table3.errors_m`` is {sequence: 12 errors in metres}, the configurations
        ``vertices`` outermost, ``evaluations`` inside.

    Raises
    ------
    MmocapError
        Naming the file and the key whose value is missing or of another length.
    """
    try:
        numbers = yaml.safe_load(path.read_text())
    except (OSError, yaml.YAMLError) as error:
        raise MmocapError(f"cannot read: {str(error).splitlines()[0]}", source=path) from None
    if not isinstance(numbers, dict):
        raise MmocapError("not a mapping of the paper's numbers", source=path)
    n = len(numbers["vertices"]) * len(numbers["evaluations"])
    table3 = numbers["table3"]
    lengths = {f"table3.errors_m.{s}": row for s, row in table3["errors_m"].items()}
    lengths |= {"table3.average_m": table3["average_m"], "table3.friedman_ranks": table3["friedman_ranks"]}
    for key, values in lengths.items():
        if len(values) != n:
            raise MmocapError(f"{key}: {len(values)} values, not one per configuration ({n})", source=path)
    strategies = numbers["table1"]["strategies"]
    for i, row in enumerate(numbers["table1"]["rows"]):
        for part in ("frame", "solutions"):
            if len(row[part]) != len(strategies):
                raise MmocapError(f"table1.rows[{i}].{part}: {len(row[part])} values, not one per strategy", source=path)
    return numbers


def paper_configurations(numbers: dict) -> list[tuple[int, int]]:
    """(vertices, evaluations) of the paper's 12 configurations, in its tables' order."""
    return [(v, e) for v in numbers["vertices"] for e in numbers["evaluations"]]


def paper_table3_mm(numbers: dict) -> pd.DataFrame:
    """The paper's Table 3 in mm: sequences × (vertices, evaluations)."""
    errors = numbers["table3"]["errors_m"]
    columns = pd.MultiIndex.from_tuples(paper_configurations(numbers), names=["vertices", "evaluations"])
    return pd.DataFrame([np.array(row) * 1000.0 for row in errors.values()], index=list(errors), columns=columns)


def paper_frame_ms(numbers: dict, strategy: str, part: str = "frame") -> dict[tuple[int, int], float]:
    """One strategy's Table 1 times (ms) per (vertices, evaluations)."""
    column = numbers["table1"]["strategies"].index(strategy)
    return {(row["vertices"], row["evaluations"]): row[part][column] for row in numbers["table1"]["rows"]}


# -- the runs, rebuilt from their folders ---------------------------------------------------------


def rebuild_runs(sweep: Path) -> tuple[pd.DataFrame, pd.DataFrame]:
    """runs.csv as the run folders give it, and what else the page reads from them.

    Parameters
    ----------
    sweep : Path
        The sweep folder: its runs.csv names the runs (their arm and folder), and each run
        folder's files give the rest.

    Returns
    -------
    runs : DataFrame
        runs.csv's rows and columns, the :data:`RESULT_COLUMNS` read from the run folders: the
        config and times from run.json, the frames and mean error from errors.csv.
    details : DataFrame
        Per run: arm, sequence, vertices, evaluations, seed, error (mm), run.json's masks,
        fitness, optimiser, other and frame ms per frame, ``resumed_from`` and the mean frame time
        over every row of poses.csv (``all_frames_ms``).

    Raises
    ------
    MmocapError
        A run folder's file is missing or unreadable, or an errors.csv row's error is not the
        mean of its joints.
    """
    if not (sweep / "runs.csv").is_file():
        raise MmocapError("no such file (run mmocap sweep configs/sweep_paper.yaml first)", source=sweep / "runs.csv")
    grid = pd.read_csv(sweep / "runs.csv", dtype=str, keep_default_na=False)
    runs, details = grid.copy(), []
    for i, row in grid.iterrows():
        folder = sweep / row["run_folder"]
        try:
            record = json.loads((folder / "run.json").read_text())
        except (OSError, ValueError) as error:
            raise MmocapError(f"cannot read: {error}", source=folder / "run.json") from None
        config, summary = record["config"], record["summary"]
        errors = read_errors(folder)
        if errors is None:
            raise MmocapError("no errors.csv", source=folder)
        joints = np.nanmean(errors.per_joint_mm, axis=1)
        wrong = ~np.isclose(joints, errors.error_mm, rtol=1e-12, atol=0.0, equal_nan=True)
        if wrong.any():
            frame = int(errors.frames[np.argmax(wrong)])
            raise MmocapError(f"frame {frame}: error_mm is not the mean of the joints' errors", source=folder / "errors.csv")
        frame_ms = pd.read_csv(folder / "poses.csv", usecols=["frame_ms"])["frame_ms"]
        values = {
            "sequence": config["sequence"]["name"], "vertices": config["body"]["vertices"],
            "evaluations": config["tracker"]["evaluations"], "strategy": config["tracker"]["strategy"],
            "seed": config["tracker"]["seed"], "frames": len(errors.frames),
            "mean_error_mm": float(np.nanmean(errors.error_mm)), "eval_ms_per_frame": summary["fitness_ms_per_frame"],
            "frame_ms_per_frame": summary["frame_ms_per_frame"], "fps": summary["fps"], "status": record["status"],
        }
        for column, value in values.items():
            runs.at[i, column] = repr(value) if isinstance(value, float) else str(value)
        details.append({
            "arm": row["arm"], "run": Path(row["run_folder"]).name, "sequence": values["sequence"],
            "vertices": values["vertices"], "evaluations": values["evaluations"], "seed": values["seed"],
            "error": values["mean_error_mm"], "masks": summary["masks_ms_per_frame"], "fitness": summary["fitness_ms_per_frame"],
            "optimizer": summary["optimizer_ms_per_frame"], "other": summary["other_ms_per_frame"],
            "frame": summary["frame_ms_per_frame"], "resumed_from": summary["resumed_from"], "all_frames_ms": frame_ms.mean(),
            "cpu": record["machine"]["cpu"], "cores": record["machine"]["cores"],
            "numba": record["machine"]["versions"]["numba"], "first_frame": config["sequence"]["first_frame"],
            "last_frame": config["sequence"]["last_frame"],
        })
    return runs, pd.DataFrame(details)


def runs_csv_differences(runs: pd.DataFrame, sweep: Path) -> list[str]:
    """Where the committed runs.csv is not what the run folders give (one line per cell, at most 5)."""
    committed = pd.read_csv(sweep / "runs.csv", dtype=str, keep_default_na=False)
    lines = []
    for column in RESULT_COLUMNS:
        ours, theirs = runs[column], committed[column]
        numeric = pd.to_numeric(theirs, errors="coerce")
        same = (ours == theirs) | (numeric.notna() & (pd.to_numeric(ours, errors="coerce") == numeric))
        lines += [f"runs.csv line {i + 2}, {column}: {theirs[i]} where {committed.at[i, 'run_folder']} gives {ours[i]}"
                  for i in np.flatnonzero(~same)]
    return lines[:5]


def write_rebuilt_report(runs: pd.DataFrame, sweep: Path, folder: Path) -> Path:
    """The report of the rebuilt runs, written into ``folder/report`` (the runs.csv beside it)."""
    table = runs.assign(run_folder=[str((sweep / name).resolve()) for name in runs["run_folder"]])
    table.to_csv(folder / "runs.csv", index=False)
    write_report(folder / "runs.csv", folder / "report")
    return folder / "report"


def report_differences(ours: Path, committed: Path, source: str) -> list[str]:
    """The report files (tables and report.md) that differ between two report folders.

    ``source`` is the runs.csv path the committed report.md names; ours names another.
    """
    names = sorted({p.relative_to(ours) for p in ours.rglob("*") if p.name in REPORT_TABLES}
                   | {p.relative_to(committed) for p in committed.rglob("*") if p.name in REPORT_TABLES})
    lines = []
    for name in names:
        if not (ours / name).is_file() or not (committed / name).is_file():
            lines.append(f"{name}: in one report only")
            continue
        text = (ours / name).read_text().replace(f"`{ours.parent / 'runs.csv'}`", f"`{source}`")
        if text != (committed / name).read_text():
            lines.append(f"{committed / name} is not what the run folders give")
    return lines


# -- the page's values ----------------------------------------------------------------------------


def _p(value: float) -> str:
    return f"{value:.2g}"


def _thousands(vertices: int) -> str:
    return f"{vertices:,}"


def _label(vertices: int, evaluations: int) -> str:
    return f"ev{evaluations} v{vertices}"


def _names(labels) -> str:
    return ", ".join(labels) if len(labels) else "none"


def _words(vertices: int, evaluations: int) -> str:
    return f"{evaluations} evaluations with {_thousands(vertices)} vertices"


def _markdown(header: list[str], rows: list[list[str]], right_from: int = 1) -> str:
    rule = "| " + " | ".join("---" if i < right_from else "---:" for i in range(len(header))) + " |"
    return "\n".join(["| " + " | ".join(header) + " |", rule] + ["| " + " | ".join(row) + " |" for row in rows])


def _friedman_over(details: pd.DataFrame, treatment: str, column: str = "error") -> tuple[pd.Series, float, int]:
    """Mean ``column`` per ``treatment`` value and the Friedman p-value over the sequence × seed blocks."""
    table = details.pivot_table(index=["sequence", "seed"], columns=treatment, values=column)
    _, _, pvalue = friedman_ranks(table)
    return table.mean(), pvalue, len(table)


def _sign_test(paired: pd.Series) -> tuple[int, int, float]:
    """Runs where the difference is negative, runs that differ, two-sided sign-test p-value."""
    from scipy.stats import binomtest

    better, differ = int((paired < 0).sum()), int((paired != 0).sum())
    return better, differ, binomtest(better, differ).pvalue if differ else 1.0


def paper_values(numbers: dict) -> dict[str, str]:
    """The values of the page that come from the paper's numbers alone."""
    configurations = paper_configurations(numbers)
    table3 = paper_table3_mm(numbers)
    average = np.array(numbers["table3"]["average_m"]) * 1000.0
    ranks = np.array(numbers["table3"]["friedman_ranks"])
    recomputed, statistic, pvalue = friedman_ranks(table3)
    best_rank = int(np.argmin(ranks))
    strategies = numbers["table1"]["strategies"]
    # Every strategy of Table 1 orders the 12 configurations' frame times alike, so one gives the time ranks.
    times = paper_frame_ms(numbers, "CPU threads+SSE")
    time_ranks = pd.Series([times[c] for c in configurations]).rank().to_numpy()
    points = np.c_[time_ranks, ranks]
    front = pareto_front(points)
    best = configurations[recommend(points, front)]
    recommended = (numbers["recommended"]["vertices"], numbers["recommended"]["evaluations"])
    by_vertices = {e: [average[configurations.index((v, e))] for v in numbers["vertices"]] for e in numbers["evaluations"]}
    spreads = [max(row) - min(row) for e, row in by_vertices.items() if e != numbers["evaluations"][0]]
    blocks = pd.DataFrame(
        {v: [table3.at[s, (v, e)] for s in table3.index for e in numbers["evaluations"]] for v in numbers["vertices"]}
    )
    _, _, vertex_p = friedman_ranks(blocks)
    rows = [[s] + [f"{x:.1f}" for x in table3.loc[s]] for s in table3.index]
    rows.append(["**average**"] + [f"**{x:.1f}**" for x in average])
    rows.append(["Friedman rank"] + [f"{x:.2f}" for x in ranks])
    header = ["sequence"] + [f"v{v} ev{e}" for v, e in configurations]
    table1_rows = []
    naive = strategies[0]
    for row in numbers["table1"]["rows"]:
        for part in ("frame", "solutions"):
            cells = [str(row[part][0])] + [f"{x} ({row[part][0] / x:.1f}×)" for x in row[part][1:]]
            table1_rows.append([str(row["vertices"]), str(row["evaluations"]), part] + cells)
    table2_rows = [[r["method"], f"{r['projection']:.5f}", f"{r['xor']:.5f}", f"{r['total']:.5f}",
                    "" if r["speedup"] is None else f"{r['speedup']:.2f}×"] for r in numbers["table2"]]
    fig3 = numbers["fig3_fps"]
    return {
        "paper_hardware": numbers["hardware"],
        "paper_seeds": str(numbers["seeds"]),
        "paper_cameras": str(numbers["cameras"]),
        "paper_sequences": str(len(table3)),
        "paper_configurations": str(len(configurations)),
        "paper_strategies": str(len(strategies)),
        "paper_evaluations": ", ".join(map(str, numbers["evaluations"][:-1])) + f" and {numbers['evaluations'][-1]}",
        "paper_vertices": ", ".join(map(_thousands, numbers["vertices"][:-1])) + f" and {_thousands(numbers['vertices'][-1])}",
        "paper_recommended": _words(*recommended),
        "paper_table3": _markdown(header, rows),
        "paper_friedman": f"χ² = {statistic:.1f}, df {len(configurations) - 1}, p = {_p(pvalue)}",
        "paper_rank_error": f"{np.abs(recomputed.to_numpy() - ranks).max():.2f}",
        "paper_best_rank": f"{_words(*configurations[best_rank])} (rank {ranks[best_rank]:.2f})",
        "paper_best_rank_is_lowest_error": "also has" if int(np.argmin(average)) == best_rank else "does not have",
        "paper_rank_front": "; ".join(_words(*configurations[i]) for i in front),
        "paper_rank_recommended": _words(*best) + (", the paper's choice" if best == recommended else ", not the paper's choice"),
        "paper_vertex_spread": f"{min(spreads):.1f}-{max(spreads):.1f}",
        "paper_vertex_budgets": ", ".join(map(str, numbers["evaluations"][1:])),
        "paper_at_recommended": " / ".join(f"{x:.1f}" for x in by_vertices[recommended[1]]),
        "paper_vertex_test": f"p = {_p(vertex_p)} over {len(blocks)} sequence × budget blocks",
        "paper_vertex_verdict": "significant" if vertex_p < SIGNIFICANT else "not significant",
        "paper_table1": _markdown(["vertices", "evaluations", "time"] + strategies, table1_rows, right_from=3)
        .replace("| --- | --- | --- |", "| ---: | ---: | --- |", 1),
        "paper_naive": naive,
        "paper_table2": _markdown(["method", "projection", "XOR", "total", "speed-up"], table2_rows),
        "paper_fig3": (f"up to {fig3['GPUs']} FPS with GPUs at {numbers['evaluations'][0]} evaluations, against "
                       f"{fig3['CPU naive']} FPS for the naive CPU code and {fig3['CPU threads+SSE']} FPS for CPU threads+SSE"),
    }


def _arm_table3(table: pd.DataFrame, numbers: dict) -> str:
    """One arm's Table 3 in the paper's layout, from its table3_errors.csv."""
    order = [_label(v, e) for v, e in paper_configurations(numbers)]
    sequences = [name for name in table.index if name not in ("average", "rank")]
    rows = [[s] + [f"{x:.1f}" for x in table.loc[s, order]] for s in sequences]
    rows.append(["**average**"] + [f"**{x:.1f}**" for x in table.loc["average", order]])
    rows.append(["Friedman rank"] + [f"{x:.2f}" for x in table.loc["rank", order]])
    return _markdown(["sequence"] + [f"v{v} ev{e}" for v, e in paper_configurations(numbers)], rows)


def _arm_friedman(table: pd.DataFrame) -> str:
    blocks = table.drop(index=["average", "rank"])
    _, statistic, pvalue = friedman_ranks(blocks)
    return f"χ² = {statistic:.1f}, df {blocks.shape[1] - 1}, p = {_p(pvalue)} over {len(blocks)} sequences"


def _pareto(arm: str, pareto: pd.DataFrame) -> str:
    best_raw, best_ranks = pareto.index[pareto["recommended_raw"]][0], pareto.index[pareto["recommended_ranks"]][0]
    return (f"- **{arm}**: on mean time and error the front is {_names(pareto.index[pareto['front_raw']])}; "
            f"recommended **{best_raw}**. On ranks (Fig. 4) the front is {_names(pareto.index[pareto['front_ranks']])}; "
            f"recommended **{best_ranks}**.")


def _vertex_effect(details: pd.DataFrame, numbers: dict) -> tuple[str, str]:
    """The vertex count's effect per arm and budget: a table (means and Friedman p) and what is significant."""
    rows, significant = [], []
    for arm in ARMS:
        for evaluations in numbers["evaluations"]:
            part = details[(details["arm"] == arm) & (details["evaluations"] == evaluations)]
            means, pvalue, blocks = _friedman_over(part, "vertices")
            rows.append([arm, str(evaluations)] + [f"{means[v]:.1f}" for v in numbers["vertices"]] + [_p(pvalue)])
            if pvalue < SIGNIFICANT:
                significant.append(f"{arm} at {evaluations} (p = {_p(pvalue)})")
    header = ["arm", "evaluations"] + [f"{_thousands(v)} mm" for v in numbers["vertices"]] + ["Friedman p"]
    verdict = (f"significant (p < {SIGNIFICANT}) only for {', '.join(significant)}" if significant
               else f"significant (p < {SIGNIFICANT}) nowhere")
    return _markdown(header, rows), f"{verdict}, in {len(significant)} of the {len(rows)} arm × budget cells"


def _worst_p(details: pd.DataFrame, numbers: dict, treatment: str, column: str) -> str:
    """The largest Friedman p-value of ``treatment``'s effect on ``column`` over every arm and value of the other key."""
    other = "vertices" if treatment == "evaluations" else "evaluations"
    worst = max(_friedman_over(details[(details["arm"] == arm) & (details[other] == value)], treatment, column)[1]
                for arm in ARMS for value in numbers[other])
    return _p(worst) + ("" if worst < SIGNIFICANT else f", not significant everywhere (p ≥ {SIGNIFICANT} somewhere)")


def _paired(details: pd.DataFrame, column: str, vertices: int, evaluations: int) -> pd.Series:
    """default minus flat-cmaes, per (sequence, seed), of ``column`` at one configuration."""
    part = details[(details["vertices"] == vertices) & (details["evaluations"] == evaluations)]
    table = part.pivot_table(index=["sequence", "seed"], columns="arm", values=column)
    return table["default"] - table["flat-cmaes"]


def _resumed(details: pd.DataFrame, configs: dict[str, pd.DataFrame]) -> str:
    """What the resumed runs' run.json leave out, and the Table 1 cells over all their frames."""
    resumed = details[details["resumed_from"] > 0]
    if resumed.empty:
        return "No run was resumed: every run.json times all of its frames."
    parts = []
    for _, run in resumed.iterrows():
        cell = details[(details["arm"] == run["arm"]) & (details["vertices"] == run["vertices"])
                       & (details["evaluations"] == run["evaluations"])]
        all_frames = cell["frame"].where(cell["resumed_from"] == 0, cell["all_frames_ms"]).mean()
        table1 = configs[run["arm"]].loc[_label(run["vertices"], run["evaluations"]), "frame_ms"]
        parts.append(
            f"`{run['run']}` (resumed after {run['resumed_from']} frames: its run.json times the last "
            f"{run['frames_total'] - run['resumed_from']}, {run['frame']:.0f} ms a frame, where its poses.csv gives "
            f"{run['all_frames_ms']:.0f} over all {run['frames_total']}; its cell, {_thousands(run['vertices'])} vertices and "
            f"{run['evaluations']} evaluations of {run['arm']}, is {table1:.0f} ms above and {all_frames:.0f} over all frames)"
        )
    count = "One run was" if len(parts) == 1 else f"{len(parts)} runs were"
    return (f"{count} resumed after an interruption: " + "; ".join(parts) + ". A resumed run's run.json (and so "
            "runs.csv, the report and the tables above) times only the frames tracked after the resume; its poses and "
            "errors are those of an uninterrupted run (`docs/architecture.md`, \"Run outputs\").")


def sweep_values(numbers: dict, runs: pd.DataFrame, details: pd.DataFrame, report: Path, links: Path) -> dict[str, str]:
    """The values of the page that come from the rebuilt runs (:func:`rebuild_runs`) and their ``report``;
    ``links`` is the committed report folder relative to the page."""
    configs = {arm: pd.read_csv(report / arm / "pareto.csv", index_col=0) for arm in ARMS}
    tables = {arm: pd.read_csv(report / arm / "table3_errors.csv", index_col="sequence") for arm in ARMS}
    seeds = sorted(details["seed"].unique())
    first, last = int(details["first_frame"].iloc[0]), int(details["last_frame"].iloc[0])
    details = details.assign(frames_total=[int(f) for f in runs["frames"]])
    hours = (details["frame"] * details["frames_total"]).groupby(details["seed"]).sum() / 3.6e6
    summary_rows, table1_rows = [], []
    paper_average = dict(zip(paper_configurations(numbers), np.array(numbers["table3"]["average_m"]) * 1000.0))
    paper_ranks = dict(zip(paper_configurations(numbers), numbers["table3"]["friedman_ranks"]))
    threads = paper_frame_ms(numbers, "CPU threads+SSE")
    threads_solutions = paper_frame_ms(numbers, "CPU threads+SSE", "solutions")
    gpu, gpu_solutions = paper_frame_ms(numbers, "1 GPU"), paper_frame_ms(numbers, "1 GPU", "solutions")
    for key in paper_configurations(numbers):
        ours = [configs[arm].loc[_label(*key)] for arm in ARMS]
        summary_rows.append([str(key[0]), str(key[1]), f"{paper_average[key]:.1f}", f"{paper_ranks[key]:.2f}", f"{threads[key]}"]
                            + [cell for row in ours for cell in (f"{row['error_mm']:.1f}", f"{row['error_rank']:.2f}",
                                                                 f"{row['frame_ms']:.0f}")])
        table1_rows.append([str(key[0]), str(key[1]), f"{threads[key]}", f"{threads_solutions[key]}", f"{gpu[key]}",
                            f"{gpu_solutions[key]}"] + [cell for row in ours for cell in (f"{row['frame_ms']:.0f}",
                                                                                          f"{row['eval_ms']:.0f}")]
                           + ["not measured"])
    summary_header = (["vertices", "evaluations", "paper mm", "paper rank", "paper ms (threads+SSE)"]
                      + [f"{arm} {what}" for arm in ARMS for what in ("mm", "rank", "ms")])
    table1_header = (["vertices", "evaluations", "paper threads+SSE frame", "paper threads+SSE solutions", "paper 1 GPU frame",
                      "paper 1 GPU solutions"] + [f"{arm} {what}" for arm in ARMS for what in ("frame", "fitness")]
                     + ["cuda (1 GPU) frame"])
    vertex_table, vertex_verdict = _vertex_effect(details, numbers)
    recommended = (numbers["recommended"]["vertices"], numbers["recommended"]["evaluations"])
    at = {arm: configs[arm].loc[_label(*recommended)] for arm in ARMS}
    error_pairs = {key: _sign_test(_paired(details, "error", *key)) for key in paper_configurations(numbers)}
    better, differ, pvalue = error_pairs[recommended]
    fewest = min(b for b, _, _ in error_pairs.values())
    worst_p = max(p for _, _, p in error_pairs.values())
    time_better, time_differ, time_p = _sign_test(_paired(details, "frame", *recommended))
    flat = details[details["arm"] == ARMS[0]]
    cell = flat.groupby(["sequence", "vertices", "evaluations"])["error"]
    gap = flat["error"] - (cell.transform("sum") - flat["error"]) / (cell.transform("count") - 1)
    worst = flat.loc[gap.idxmax()]
    mates = flat[(flat["sequence"] == worst["sequence"]) & (flat["vertices"] == worst["vertices"])
                 & (flat["evaluations"] == worst["evaluations"]) & (flat["seed"] != worst["seed"])]
    spread = details.groupby(["arm", "sequence", "vertices", "evaluations"])["error"].agg(lambda e: e.max() - e.min())
    masks = details.groupby(["arm", "vertices", "evaluations"])["masks"].mean()
    optimiser = {arm: details[details["arm"] == arm].groupby("evaluations")["optimizer"].mean() for arm in ARMS}
    default_1500 = configs["default"][configs["default"]["evaluations"] == recommended[1]]
    figures = []
    for arm in ARMS:
        for name, what in (("fig3_fps.png", "FPS against evaluations (Fig. 3)"),
                           ("fig4_pareto_ranks.png", "ranks of time and error (Fig. 4)"),
                           ("pareto_time_error.png", "time against error")):
            figures.append(f"![{arm}: {what}]({(links / arm / name).as_posix()})")
    groups = pd.read_csv(report / "groups.csv", index_col="configuration")
    reports = {arm: pd.read_csv(report / arm / "pareto.csv", index_col=0) for arm in ARMS}
    error_tests = [friedman_ranks(pd.read_csv(report / arm / "table3_errors.csv", index_col="sequence")
                                 .drop(index=["average", "rank"]))[2] for arm in ARMS]
    return {
        "significant": str(SIGNIFICANT),
        "runs": str(len(runs)),
        "runs_per_seed": str(len(runs) // len(seeds)),
        "failed": "none" if (runs["status"] == "complete").all() else f"{int((runs['status'] != 'complete').sum())}",
        "seeds": ", ".join(map(str, seeds[:-1])) + f" and {seeds[-1]}",
        "seed_range": f"{seeds[0]}-{seeds[-1]}",
        "seed_count": str(len(seeds)),
        "first_frame": str(first),
        "last_frame": str(last),
        "frames": str(last - first + 1),
        "cpu": details["cpu"].iloc[0],
        "cores": str(details["cores"].iloc[0]),
        "numba": details["numba"].iloc[0],
        "hours": f"{hours.sum():.1f}",
        "hours_per_seed": " / ".join(f"{h:.2f}" for h in hours),
        "configs_per_arm": str(len(configs[ARMS[0]])),
        "configs_total": str(sum(len(c) for c in configs.values())),
        "optimizer_flat": " / ".join(f"{x:.0f}" for x in optimiser["flat-cmaes"]),
        "optimizer_default": " / ".join(f"{x:.0f}" for x in optimiser["default"]),
        "budgets": " / ".join(map(str, numbers["evaluations"])),
        "summary": _markdown(summary_header, summary_rows),
        "table3_flat": _arm_table3(tables["flat-cmaes"], numbers),
        "table3_default": _arm_table3(tables["default"], numbers),
        "friedman_flat": _arm_friedman(tables["flat-cmaes"]),
        "friedman_default": _arm_friedman(tables["default"]),
        "friedman_p": " and ".join(_p(p) for p in error_tests),
        "budget_worst_p": _worst_p(details, numbers, "evaluations", "error"),
        "time_budget_p": _worst_p(details, numbers, "evaluations", "frame"),
        "time_vertices_p": _worst_p(details, numbers, "vertices", "frame"),
        "blocks": str(len(details[(details["arm"] == ARMS[0]) & (details["vertices"] == recommended[0])
                                  & (details["evaluations"] == recommended[1])])),
        "vertex_table": vertex_table,
        "vertex_verdict": vertex_verdict,
        "worst_run": (f"`{worst['run']}`, {worst['error']:.1f} mm, against "
                      + " and ".join(f"{e:.1f}" for e in mates.sort_values("seed")["error"]) + " for its other seeds"),
        "seed_spread": f"{spread.max():.1f}",
        "default_1500_ms": " / ".join(f"{x:.0f}" for x in default_1500["frame_ms"]),
        "pareto_flat": _pareto("flat-cmaes", reports["flat-cmaes"]),
        "pareto_default": _pareto("default", reports["default"]),
        "pareto_both": (f"- **both arms**, on mean time and error: the front is {_names(groups.index[groups['front_raw']])}; "
                        f"recommended **{groups.index[groups['recommended_raw']][0]}**."),
        "recommended_raw": " and ".join(f"{arm}: **{reports[arm].index[reports[arm]['recommended_raw']][0]}**" for arm in ARMS),
        "recommended_ranks": " and ".join(f"{arm}: **{reports[arm].index[reports[arm]['recommended_ranks']][0]}**"
                                          for arm in ARMS),
        "default_against_flat": (
            f"{at['flat-cmaes']['error_mm'] / at['default']['error_mm']:.1f} times less error at "
            f"{_words(*recommended)} ({at['default']['error_mm']:.1f} against {at['flat-cmaes']['error_mm']:.1f} mm; "
            f"better in {better} of {differ} paired runs, the same sequence and seed: sign test p = {_p(pvalue)}) in "
            f"{at['default']['frame_ms']:.0f} against {at['flat-cmaes']['frame_ms']:.0f} ms a frame (shorter in "
            f"{time_better} of {time_differ} paired runs, p = {_p(time_p)}). At every configuration the default is better in "
            f"at least {fewest} of {differ} paired runs (sign test p ≤ {_p(worst_p)})"
        ),
        "table1": _markdown(table1_header, table1_rows),
        "masks": f"{masks.min():.1f}-{masks.max():.1f}",
        "resumed": _resumed(details, configs),
        "figures": "\n\n".join(figures),
    }


# -- the page -------------------------------------------------------------------------------------


def render(template: str, values: dict[str, str], source: Path = TEMPLATE) -> str:
    """``template`` with every ``{{name}}`` replaced by ``values[name]``.

    Raises
    ------
    MmocapError
        A name the values do not have, naming the template and the line.
    """
    import re

    def value(match: re.Match) -> str:
        name = match.group(1)
        if name not in values:
            line = template.count("\n", 0, match.start()) + 1
            raise MmocapError(f"line {line}: no value {{{{{name}}}}}", source=source)
        return values[name]

    return re.sub(r"\{\{([a-z0-9_]+)\}\}", value, template)


def build(sweep: Path, page_folder: Path) -> tuple[str, list[str], dict[str, str]]:
    """The page, what in the committed runs.csv and report is not what the run folders give, and the page's values.

    Parameters
    ----------
    sweep : Path
        The paper sweep's folder (runs.csv, runs/, report/, paper_numbers.yaml).
    page_folder : Path
        Where the page lives (its figure links are relative to it).

    Returns
    -------
    page : str
    problems : list of str
        One line per difference; empty when runs.csv and the report are the run folders'.
    values : dict
        Placeholder name -> its text (:func:`paper_values`, :func:`sweep_values`).
    """
    numbers = load_paper_numbers(sweep / NUMBERS)
    runs, details = rebuild_runs(sweep)
    problems = runs_csv_differences(runs, sweep)
    with tempfile.TemporaryDirectory(prefix="paper-report-") as scratch:
        report = write_rebuilt_report(runs, sweep, Path(scratch))
        problems += report_differences(report, sweep / "report", "results/paper/runs.csv")
        links = Path(os.path.relpath(sweep / "report", page_folder))
        values = paper_values(numbers) | sweep_values(numbers, runs, details, report, links)
    values |= floor_tables.floor_values(floor_tables.load_runs(sweep.parent), numbers)
    return render(TEMPLATE.read_text(), values), problems, values


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--sweep", type=Path, default=SWEEP, help="the paper sweep's folder (default %(default)s)")
    parser.add_argument("--page", type=Path, default=PAGE, help="the page to write (default %(default)s)")
    parser.add_argument("--check", action="store_true", help="write nothing; exit 1 if anything is not what the runs give")
    options = parser.parse_args(argv)
    try:
        page, problems, _ = build(options.sweep, options.page.parent)
    except MmocapError as error:
        print(f"error: {error}", file=sys.stderr)
        return 2
    current = options.page.read_text() if options.page.is_file() else ""
    if page != current:
        problems.append(f"{options.page} is not what {TEMPLATE.name}, {NUMBERS} and the run folders give")
    if options.check:
        for line in problems:
            print(line, file=sys.stderr)
        return int(bool(problems))
    if any(not line.startswith(str(options.page)) for line in problems):
        for line in problems:
            print(line, file=sys.stderr)
        print("error: the committed runs.csv or report is not what the run folders give: rerun mmocap report "
              f"{options.sweep} (or the sweep) first", file=sys.stderr)
        return 1
    from mmocap import atomic

    atomic.write_text(options.page, page)
    print(f"{options.page}: written from {TEMPLATE.name}, {NUMBERS} and {options.sweep}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
