"""The report's markdown: tables, the Friedman test's line, and report.md of one set of configurations."""

from __future__ import annotations

import math

import pandas as pd

from mmocap.report.runs import Runs
from mmocap.report.statistics import RECOMMENDATION_RULE, Analysis


def markdown_table(header: list[str], rows: list[list[str]]) -> str:
    """A markdown table (header, rule, one line per row), ending in a newline."""
    lines = ["| " + " | ".join(header) + " |", "|" + "|".join(" --- " for _ in header) + "|"]
    return "\n".join(lines + ["| " + " | ".join(row) + " |" for row in rows]) + "\n"


def friedman_line(name: str, test: tuple[float, float], n_blocks: int, n_configs: int) -> str:
    """The Friedman test of ``name`` in one sentence, or why it was not computed.

    Parameters
    ----------
    name : str
        What was ranked ("the errors").
    test : (float, float)
        Statistic and p-value (:func:`mmocap.report.statistics.friedman_ranks`), NaN when not computed.
    n_blocks, n_configs : int
        Sequences and configurations of the test.
    """
    if math.isnan(test[0]):
        reason = "all configurations tie in every sequence"
        if n_configs < 3 or n_blocks < 2:
            reason = f"it needs at least 3 configurations and 2 sequences; here there are {n_configs} and {n_blocks}"
        return f"Friedman test on {name}: not computed ({reason})."
    return (
        f"Friedman test on {name}: chi-square = {test[0]:.3f} (df = {n_configs - 1}), p = {test[1]:.3g}, "
        f"over {n_blocks} sequences."
    )


def format_mm(value: float) -> str:
    """One decimal, or "" for a missing value."""
    return "" if pd.isna(value) else f"{value:.1f}"


def folder_name(text: str) -> str:
    """``text`` with every character but letters, digits, ``-`` and ``_`` replaced by ``_`` (a file or folder name)."""
    return "".join(c if c.isalnum() or c in "-_" else "_" for c in text)


def _describe(configs: pd.DataFrame, i: int) -> str:
    row = configs.iloc[i]
    return f"**{configs.index[i]}** ({row['error_mm']:.1f} mm, {row['frame_ms']:.1f} ms/frame, {row['fps']:.2f} FPS)"


def report_text(runs: Runs, analysis: Analysis, figures: list[str], error_note: str, title: str = "") -> str:
    """report.md of one set of configurations.

    Parameters
    ----------
    runs, analysis
        From :func:`mmocap.report.runs.load_runs` (or one group of them) and
        :func:`mmocap.report.statistics.analyse`.
    figures : list of str
        The PNG files beside report.md, linked in this order.
    error_note : str
        What the per-frame figures leave out (:func:`mmocap.report.runs.per_frame_errors`).
    title : str
        Added to the heading (the group the runs are).

    Returns
    -------
    str
    """
    configs, errors, blocks = analysis.configs, analysis.errors, analysis.blocks
    excluded = f" {runs.excluded} run(s) not complete (failed or pending) are left out." if runs.excluded else ""
    blocks_text = [
        "# Sweep report" + (f": {title}" if title else ""),
        (
            f"From `{runs.source}`: {len(runs.table)} complete runs, {len(errors.index)} sequences, {len(configs)} "
            f"configurations (configuration = evaluations, vertices{', strategy' if runs.several_strategies else ''}; "
            f"seeds averaged).{excluded}"
        ),
        "## Error per sequence and configuration (Table 3)",
        "Mean error over frames (Eq. 8) in millimetres, averaged over seeds; rank 1 = lowest error.",
    ]
    table_rows = [[sequence] + [format_mm(v) for v in errors.loc[sequence]] for sequence in errors.index]
    table_rows.append(["**average**"] + [format_mm(v) for v in configs["error_mm"]])
    if blocks:
        table_rows.append(["**rank**"] + [f"{v:.2f}" for v in configs["error_rank"]])
    blocks_text.append(markdown_table(["sequence"] + list(configs.index), table_rows))
    dropped = [s for s in errors.index if s not in blocks]
    if blocks and dropped:
        blocks_text.append(
            f"Sequences not run with every configuration ({', '.join(dropped)}) are left out of the average and the ranks."
        )
    if not blocks:
        blocks_text.append("No sequence was run with every configuration, so there are no ranks and no Friedman test.")
    else:
        blocks_text.append(
            friedman_line("the errors", analysis.error_test, len(blocks), len(configs))
            + "\n\n"
            + friedman_line("the times per frame", analysis.time_test, len(blocks), len(configs))
        )
    blocks_text += ["## Time per frame (Table 1)", "Mean over sequences and seeds: frame time (fitness time) in ms, and FPS."]
    strategies = list(dict.fromkeys(configs["strategy"]))
    time_rows = []
    for (vertices, evaluations), group in configs.groupby(["vertices", "evaluations"], sort=False):
        cells = []
        for strategy in strategies:
            match = group[group["strategy"] == strategy]
            if match.empty:
                cells += ["", ""]
            else:
                row = match.iloc[0]
                cells += [f"{row['frame_ms']:.1f} ({format_mm(row['eval_ms']) or 'n/a'})", f"{row['fps']:.2f}"]
        time_rows.append([str(vertices), str(evaluations)] + cells)
    header = ["vertices", "evaluations"] + [f"{s} {what}" for s in strategies for what in ("ms", "FPS")]
    blocks_text += [
        markdown_table(header, time_rows),
        "## Trade-off: Pareto fronts (Fig. 4)",
        (
            "A configuration is on the front when no other is at least as fast and as accurate and strictly better in "
            f"one. Recommendation rule: {RECOMMENDATION_RULE}."
        ),
        "On mean time per frame and mean error, the front is "
        + ", ".join(configs.index[i] for i in analysis.front_raw)
        + f".\n\nRecommended: {_describe(configs, analysis.best_raw)}.",
    ]
    if analysis.front_ranks is not None:
        row = configs.iloc[analysis.best_ranks]
        blocks_text.append(
            "On Friedman ranks of time and error (as the paper's Fig. 4), the front is "
            + ", ".join(configs.index[i] for i in analysis.front_ranks)
            + f".\n\nRecommended: {_describe(configs, analysis.best_ranks)}, time rank {row['time_rank']:.2f}, "
            f"error rank {row['error_rank']:.2f}."
        )
    blocks_text.append("## Figures")
    blocks_text += [f"![{name}]({name})" for name in figures]
    if error_note:
        blocks_text.append(error_note)
    return "\n\n".join(block.rstrip("\n") for block in blocks_text) + "\n"
