"""The report's figures: FPS against evaluations (Fig. 3), the Pareto fronts (Fig. 4) and per-frame errors.

Each function builds a matplotlib ``Figure`` (the object API, no pyplot state) from the report's
tables; :func:`save_figure` writes one atomically.
"""

from __future__ import annotations

from pathlib import Path

import pandas as pd

from mmocap import atomic


def save_figure(figure, path: Path) -> None:
    """Write ``figure`` as a PNG (120 dpi, tight box) to ``path``, atomically."""
    with atomic.atomic_path(path) as tmp:
        figure.savefig(tmp, format="png", dpi=120, bbox_inches="tight")


def front_figure(configs: pd.DataFrame, x: str, y: str, front: list[int], best: int, labels: tuple[str, str], title: str):
    """Every configuration by ``x`` and ``y``, the front linked, the recommended one circled.

    Parameters
    ----------
    configs : DataFrame
        One row per configuration (:attr:`mmocap.report.statistics.Analysis.configs`).
    x, y : str
        Its columns on the axes (``frame_ms`` and ``error_mm``, or ``time_rank`` and ``error_rank``).
    front : list of int
        Row positions of the front, in the order they link up.
    best : int
        Row position of the recommended configuration.
    labels : (str, str)
        The axis labels.
    title : str

    Returns
    -------
    matplotlib.figure.Figure
    """
    from matplotlib.figure import Figure

    figure = Figure(figsize=(6.4, 4.8))
    axes = figure.add_subplot()
    markers = dict(zip(sorted(configs["vertices"].unique(), reverse=True), "os^Dvp*h"))
    for (vertices, strategy), group in configs.groupby(["vertices", "strategy"], sort=False):
        label = f"{vertices} vertices" + (f", {strategy}" if configs["strategy"].nunique() > 1 else "")
        axes.scatter(group[x], group[y], marker=markers[vertices], s=45, label=label)
    for _, row in configs.iterrows():
        axes.annotate(f"{row['evaluations']}", (row[x], row[y]), textcoords="offset points", xytext=(4, 4), fontsize=7)
    axes.plot(configs[x].iloc[front], configs[y].iloc[front], "k-", lw=1, label="Pareto front")
    axes.scatter(
        configs[x].iloc[[best]], configs[y].iloc[[best]], s=220, facecolors="none", edgecolors="red", label="recommended"
    )
    axes.set_xlabel(labels[0])
    axes.set_ylabel(labels[1])
    axes.set_title(title, fontsize=10)
    axes.legend(fontsize=7)
    return figure


def fps_figure(configs: pd.DataFrame):
    """FPS against evaluations, one line per (strategy, vertex count) (the paper's Fig. 3).

    Parameters
    ----------
    configs : DataFrame
        One row per configuration, with ``evaluations``, ``vertices``, ``strategy`` and ``fps``.

    Returns
    -------
    matplotlib.figure.Figure
    """
    from matplotlib.figure import Figure

    figure = Figure(figsize=(6.4, 4.8))
    axes = figure.add_subplot()
    styles = dict(zip(sorted(configs["vertices"].unique(), reverse=True), ("-", "--", ":", "-.")))
    for (strategy, vertices), group in configs.groupby(["strategy", "vertices"], sort=False):
        group = group.sort_values("evaluations")
        axes.plot(
            group["evaluations"], group["fps"], styles.get(vertices, "-"), marker="o", label=f"{strategy}, {vertices} vertices"
        )
    axes.set_xlabel("evaluations per frame")
    axes.set_ylabel("FPS")
    axes.set_title("FPS against evaluations (Fig. 3)", fontsize=10)
    axes.set_ylim(bottom=0)
    axes.legend(fontsize=7)
    return figure


def errors_figure(sequence: str, table: pd.DataFrame):
    """One sequence's per-frame error, one line per configuration.

    Parameters
    ----------
    sequence : str
    table : DataFrame
        (frames, configurations) float64, mm (:func:`mmocap.report.runs.per_frame_errors`).

    Returns
    -------
    matplotlib.figure.Figure
    """
    from matplotlib.figure import Figure

    figure = Figure(figsize=(7.2, 4.0))
    axes = figure.add_subplot()
    for column in table.columns:
        axes.plot(table.index, table[column], lw=1, label=column)
    axes.set_xlabel("frame")
    axes.set_ylabel("error (mm, Eq. 8, mean over seeds)")
    axes.set_title(f"{sequence}: per-frame error", fontsize=10)
    axes.legend(fontsize=7, ncol=2)
    return figure
