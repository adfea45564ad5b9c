"""Reports of sweeps whose runs differ in a key that is reported apart (the search).

The paper ranks the configurations (evaluations, vertices) of one search against each other.
A sweep over ``tracker.search`` as well holds two such studies: ranking all 24 configurations
together would answer another question (a Friedman test over 23 degrees of freedom, a front
that mixes the searches). So each value of a :data:`GROUP_COLUMNS` column gets its own report
(:func:`mmocap.report.writer.write_one`) in a subfolder named by the value, and the top report.md
(:func:`write_index`) links them, sets their mean errors and times side by side and gives the
Pareto front over every configuration of every search, the one place where they are compared.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd

from mmocap import atomic
from mmocap.errors import MmocapError
from mmocap.report.runs import Runs, configuration_labels
from mmocap.report.statistics import Analysis, pareto_front, recommend
from mmocap.report.text import folder_name, format_mm, friedman_line, markdown_table

GROUP_COLUMNS = ("tracker.search", "arm")
"""runs.csv columns (grid keys) whose values are reported apart, each in its own subfolder: the
search and the arm (:data:`mmocap.sweep_spec.ARM_KEY`), a set of keys the sweep file names."""


@dataclass(frozen=True)
class ReportGroup:
    """The runs of one value of the group columns, labelled without them.

    ``folder`` is the subfolder's name, ``title`` says which runs these are (``tracker.search =
    flat``), and ``labels`` maps each configuration label here to its label among all the runs.
    """

    folder: str
    title: str
    runs: Runs
    labels: dict[str, str]


def split_runs(runs: Runs) -> list[ReportGroup]:
    """One :class:`ReportGroup` per value of the :data:`GROUP_COLUMNS` that vary.

    Configurations keep their order (:attr:`Runs.configurations`) and their other labels; the
    count of runs left out (failed, pending) stays with the top report, which says it.

    Parameters
    ----------
    runs : Runs

    Returns
    -------
    list of ReportGroup
        In the order the values first appear; empty when no group column varies (the report is
        then one report).

    Raises
    ------
    MmocapError
        A value is empty (its report would be written over the top one), or two values give one
        folder name (``x.y`` and ``x_y``: one report would be written over the other); the error
        names runs.csv, the lines and the column.
    """
    keys = [column for column in GROUP_COLUMNS if column in runs.extra]
    if not keys:
        return []
    others = tuple(column for column in runs.extra if column not in keys)
    table = runs.table
    values = table[keys].apply(lambda row: tuple(value.strip() for value in row), axis=1)
    _check_folder_names(values, keys, runs.source)
    groups = []
    for value in dict.fromkeys(values):
        part = table[values == value].copy()
        full = part["configuration"]
        part["configuration"] = configuration_labels(part, others, runs.several_strategies)
        labels = dict(zip(part["configuration"], full))
        order = {label: i for i, label in enumerate(runs.configurations)}
        configurations = sorted(labels, key=lambda label: order[labels[label]])
        title = ", ".join(f"{key} = {v}" for key, v in zip(keys, value))
        part_runs = Runs(part, runs.source, 0, configurations, runs.several_strategies, others)
        groups.append(ReportGroup(group_folder(value), title, part_runs, labels))
    return groups


def group_folder(value: tuple[str, ...]) -> str:
    """The subfolder of one value of the group columns: each part made a folder name, joined by ``__``."""
    return "__".join(folder_name(v) for v in value)


def _check_folder_names(values: pd.Series, keys: list[str], source) -> None:
    """Every group value names its own, non-empty subfolder."""
    columns = " and ".join(repr(key) for key in keys)
    for row, value in values.items():
        if any(v == "" for v in value):
            key = keys[[v == "" for v in value].index(True)]
            raise MmocapError(
                f"column {key!r}: line {row + 2} is empty, but each value of {columns} gets a report folder of its name: "
                f"give that run its {key}",
                source=source,
            )
    first: dict[str, tuple[int, tuple[str, ...]]] = {}
    for row, value in values.sort_index().items():
        seen = first.setdefault(group_folder(value), (row, value))
        if seen[1] != value:
            raise MmocapError(
                f"column {columns}: {' / '.join(seen[1])!r} (line {seen[0] + 2}) and {' / '.join(value)!r} (line {row + 2}) "
                f"would both be report folder {group_folder(value)!r}: rename one of them",
                source=source,
            )


def _combined(analyses: dict[str, tuple[ReportGroup, Analysis]]) -> tuple[pd.DataFrame, list[int]]:
    """Every configuration of every group (by its full label): group, keys, mean error and time,
    whether it is on the raw front of all of them and the one recommended there; and that front."""
    parts = []
    for group, analysis in analyses.values():
        configs = analysis.configs[["evaluations", "vertices", "strategy", "error_mm", "frame_ms", "eval_ms", "fps"]]
        parts.append(configs.assign(group=group.title, within=configs.index).rename(index=group.labels))
    table = pd.concat(parts)
    points = table[["frame_ms", "error_mm"]].to_numpy()
    front = pareto_front(points)
    best = recommend(points, front)
    table["front_raw"] = [i in front for i in range(len(table))]
    table["recommended_raw"] = [i == best for i in range(len(table))]
    return table, front


def write_index(runs: Runs, analyses: dict[str, tuple[ReportGroup, Analysis]], out: Path) -> Path:
    """Write the top report.md and ``groups.csv`` of a sweep reported group by group.

    Parameters
    ----------
    runs : Runs
        All the runs (:func:`mmocap.report.runs.load_runs`).
    analyses : dict
        Subfolder name -> (its :class:`ReportGroup`, its :class:`mmocap.report.statistics.Analysis`), whose
        reports are already written into ``out/<subfolder>/``.
    out : Path
        The report folder.

    Returns
    -------
    Path
        The top report.md.
    """
    combined, front = _combined(analyses)
    atomic.write_text(out / "groups.csv", combined.to_csv(index_label="configuration"))
    groups = [group for group, _ in analyses.values()]
    excluded = f" {runs.excluded} run(s) not complete (failed or pending) are left out." if runs.excluded else ""
    lines = [
        "# Sweep report",
        f"From `{runs.source}`: {len(runs.table)} complete runs, {runs.table['sequence'].nunique()} sequences.{excluded}",
        (
            f"The runs differ in {', '.join(f'`{c}`' for c in GROUP_COLUMNS if c in runs.extra)}: each value has its own "
            "report, whose Table 3, Friedman ranks and test, times and Pareto fronts rank only its configurations "
            "against each other (as the paper does for its one search)."
        ),
    ]
    for folder, (group, analysis) in analyses.items():
        names = analysis.configs.index
        test = friedman_line("the errors", analysis.error_test, len(analysis.blocks), len(analysis.configs))
        best = f"on raw means **{names[analysis.best_raw]}**"
        if analysis.best_ranks is not None:
            best += f", on ranks (Fig. 4) **{names[analysis.best_ranks]}**"
        lines.append(f"- [{group.title}]({folder}/report.md): {test} Recommended: {best}.")
    within = list(dict.fromkeys(combined["within"]))
    rows = []
    for label in within:
        cells = [label]
        for group in groups:
            match = combined[(combined["within"] == label) & (combined["group"] == group.title)]
            cells += ["", ""] if match.empty else [format_mm(match["error_mm"].iloc[0]), format_mm(match["frame_ms"].iloc[0])]
        rows.append(cells)
    header = ["configuration"] + [f"{group.folder} {what}" for group in groups for what in ("mm", "ms/frame")]
    best = int(np.flatnonzero(combined["recommended_raw"])[0])
    lines += [
        "## Side by side",
        "Mean error (mm) over the sequences each report averages, and mean time per frame (ms).",
        markdown_table(header, rows),
        "## Pareto front over every configuration",
        "On mean time per frame and mean error, over the configurations of every report, the front is "
        + ", ".join(combined.index[i] for i in front)
        + f".\n\nRecommended: **{combined.index[best]}** ({combined['error_mm'].iloc[best]:.1f} mm, "
        f"{combined['frame_ms'].iloc[best]:.1f} ms/frame), by the rule of the reports.",
    ]
    report = out / "report.md"
    atomic.write_text(report, "\n\n".join(line.rstrip("\n") for line in lines) + "\n")
    return report
