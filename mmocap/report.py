"""The paper's section-6 analysis of a sweep: Table 3, Friedman ranks, timing, Pareto fronts, figures.

Input is a runs.csv (a sweep's, or any table with its columns); a *configuration* is a distinct
(evaluations, vertices) pair, plus the strategy when several ran and any other column that varies;
seeds are averaged. Runs of several searches are reported search by search (:mod:`mmocap.report_groups`). Sequences
are the Friedman test's blocks and configurations its treatments; lower error (and lower time)
ranks first, ties get averaged ranks.

Outputs, all written atomically into one folder: ``report.md``, ``table3_errors.csv``,
``times.csv``, ``pareto.csv``, ``fig3_fps.png``, ``fig4_pareto_ranks.png``,
``pareto_time_error.png`` and ``errors_<sequence>.png`` (per-frame errors, when the run folders
are there to read).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd

from mmocap import atomic
from mmocap.errors import MmocapError
from mmocap.sweep import RUNS_COLUMNS

_REQUIRED = {"sequence", "vertices", "evaluations", "strategy", "seed", "mean_error_mm", "frame_ms_per_frame"}
REQUIRED_COLUMNS = tuple(column for column in RUNS_COLUMNS if column in _REQUIRED)
"""The :data:`mmocap.sweep.RUNS_COLUMNS` a runs.csv must have; the others (``frames``,
``eval_ms_per_frame``, ``fps``, ``status``, ``run_folder``, ``message``) are used when present (a
missing ``status`` means every row is a complete run)."""
_INTEGER_COLUMNS = ("vertices", "evaluations", "seed")
_KNOWN_COLUMNS = frozenset(RUNS_COLUMNS)
_NUMBER_COLUMNS = ("mean_error_mm", "frame_ms_per_frame")
RECOMMENDATION_RULE = (
    "each axis is scaled to [0, 1] over all configurations (min-max), and the recommended configuration is "
    "the front point nearest the utopia point (0, 0) in that square; a tie goes to the faster one"
)


# -- statistics -----------------------------------------------------------------------------------


def friedman_ranks(table: pd.DataFrame) -> tuple[pd.Series, float, float]:
    """Friedman average ranks and test of a blocks × treatments table (lower value = better rank).

    Parameters
    ----------
    table : DataFrame
        One row per block (sequence), one column per treatment (configuration), no missing values.

    Returns
    -------
    avg_ranks : Series
        Mean over blocks of each treatment's rank within the block (1 = lowest value; ties get
        the average of the ranks they span, as ``scipy.stats.rankdata``).
    statistic, pvalue : float
        ``scipy.stats.friedmanchisquare`` (tie-corrected chi-square, k - 1 degrees of freedom);
        NaN when there are fewer than 3 treatments or 2 blocks, or every block is all ties.
    """
    from scipy.stats import friedmanchisquare, rankdata

    values = table.to_numpy(dtype=float)
    if values.size == 0 or np.isnan(values).any():
        raise ValueError("friedman_ranks needs a complete, non-empty blocks x treatments table")
    avg_ranks = pd.Series(rankdata(values, axis=1).mean(axis=0), index=table.columns, name="rank")
    n_blocks, n_treatments = values.shape
    if n_treatments < 3 or n_blocks < 2 or all(np.all(row == row[0]) for row in values):
        return avg_ranks, math.nan, math.nan
    statistic, pvalue = friedmanchisquare(*values.T)
    return avg_ranks, float(statistic), float(pvalue)


def pareto_front(points: np.ndarray) -> list[int]:
    """Indices of the non-dominated rows of ``points`` (every objective minimised).

    A point dominates another when it is no worse in every objective and better in at least
    one (the paper's definition); equal points do not dominate each other. The indices are
    sorted by the first objective, then the second, so that they link up as a front.
    """
    points = np.asarray(points, dtype=float)
    front = [i for i, p in enumerate(points) if not any(np.all(q <= p) and np.any(q < p) for j, q in enumerate(points) if j != i)]
    return sorted(front, key=lambda i: tuple(points[i]))


def recommend(points: np.ndarray, front: list[int]) -> int:
    """The front point nearest the utopia point after scaling each objective to [0, 1].

    Parameters
    ----------
    points : array (n, 2)
        (time, error) of every configuration, both minimised.
    front : list of int
        :func:`pareto_front` of ``points``.

    Returns
    -------
    int
        Index into ``points``; see :data:`RECOMMENDATION_RULE`. An axis on which every point is
        equal scales to 0.
    """
    points = np.asarray(points, dtype=float)
    low, span = points.min(axis=0), np.ptp(points, axis=0)
    scaled = (points - low) / np.where(span > 0, span, 1.0)
    return min(front, key=lambda i: (float(np.hypot(*scaled[i])), points[i, 0]))


# -- the input ------------------------------------------------------------------------------------


@dataclass(frozen=True)
class Runs:
    """The complete runs of a runs.csv, with a ``configuration`` label column, and where they came from."""

    table: pd.DataFrame
    source: Path
    excluded: int
    configurations: list[str]
    several_strategies: bool
    extra: tuple[str, ...] = ()  # the other runs.csv columns that vary: part of every configuration's label


def _numbers(frame: pd.DataFrame, column: str, source: Path, integer: bool, required: bool) -> pd.Series:
    text = frame[column].str.strip()
    values = pd.to_numeric(text, errors="coerce")
    bad = values.isna() & (text != "" if not required else True)
    if integer:
        bad |= values.notna() & (values != values.round())
    if bad.any():
        row = int(bad.idxmax())
        raise MmocapError(
            f"column {column!r}: line {row + 2} has {frame.at[row, column]!r}, not {'an integer' if integer else 'a number'}",
            source=source,
        )
    return values.astype("int64") if integer else values.astype(float)


def load_runs(path: str | Path) -> Runs:
    """Read and check a runs.csv (or a sweep folder holding one); keep its complete runs.

    Raises
    ------
    MmocapError
        One line naming the file and the column at fault: no such file, a missing column, a
        value that is not a number, no complete run.
    """
    path = Path(path)
    source = path / "runs.csv" if path.is_dir() else path
    try:
        frame = pd.read_csv(source, dtype=str, keep_default_na=False)
    except FileNotFoundError:
        raise MmocapError("no such file (give a sweep folder or a runs.csv)", source=source) from None
    except (OSError, UnicodeDecodeError, pd.errors.ParserError, pd.errors.EmptyDataError) as error:
        raise MmocapError(f"not a readable CSV: {str(error).splitlines()[0] if str(error) else error}", source=source) from None
    for column in REQUIRED_COLUMNS:
        if column not in frame.columns:
            raise MmocapError(f"missing column {column!r} (a runs.csv needs {', '.join(REQUIRED_COLUMNS)})", source=source)
    frame["sequence"] = frame["sequence"].str.strip()
    frame["strategy"] = frame["strategy"].str.strip()
    complete = frame["status"].str.strip() == "complete" if "status" in frame.columns else pd.Series(True, index=frame.index)
    used = frame[complete].copy()
    if used.empty:
        raise MmocapError("no complete run to report on", source=source)
    for column in _INTEGER_COLUMNS + _NUMBER_COLUMNS:
        used[column] = _numbers(used, column, source, column in _INTEGER_COLUMNS, required=True)
    for column in ("frames", "eval_ms_per_frame", "fps"):
        if column in used.columns:
            used[column] = _numbers(used, column, source, column == "frames", required=False)
    if not np.isfinite(used["frame_ms_per_frame"]).all() or (used["frame_ms_per_frame"] <= 0).any():
        row = int((~np.isfinite(used["frame_ms_per_frame"]) | (used["frame_ms_per_frame"] <= 0)).idxmax())
        raise MmocapError(f"column 'frame_ms_per_frame': line {row + 2} is not a positive time", source=source)
    used["fps"] = 1000.0 / used["frame_ms_per_frame"]
    if "eval_ms_per_frame" not in used.columns:
        used["eval_ms_per_frame"] = np.nan
    strategies = list(dict.fromkeys(used["strategy"]))
    several = len(strategies) > 1
    used["strategy_order"] = used["strategy"].map({name: i for i, name in enumerate(strategies)})
    used = used.sort_values(["vertices", "evaluations", "strategy_order"], ascending=[False, True, True], kind="stable")
    # Other columns (a sweep writes one per extra grid key, e.g. tracker.population) that vary
    # between runs are part of the configuration too.
    extra = tuple(c for c in frame.columns if c not in _KNOWN_COLUMNS and used[c].str.strip().nunique() > 1)
    used["configuration"] = configuration_labels(used, extra, several)
    configurations = list(dict.fromkeys(used["configuration"]))
    return Runs(used.drop(columns="strategy_order").sort_index(), source, int((~complete).sum()), configurations, several, extra)


def configuration_labels(table: pd.DataFrame, extra: tuple[str, ...], several: bool) -> list[str]:
    """``ev<evaluations> v<vertices>``, the strategy when ``several``, then ``column=value`` of each ``extra`` column, per row."""
    return [
        f"ev{e} v{v}" + (f" {s}" if several else "") + "".join(f" {c}={table.at[i, c].strip()}" for c in extra)
        for i, e, v, s in zip(table.index, table["evaluations"], table["vertices"], table["strategy"])
    ]


# -- tables ---------------------------------------------------------------------------------------


def sequence_table(runs: Runs, column: str) -> pd.DataFrame:
    """Sequences × configurations of ``column`` averaged over seeds (NaN where a pair did not run)."""
    sequences = list(dict.fromkeys(runs.table["sequence"]))
    table = runs.table.groupby(["sequence", "configuration"])[column].mean().unstack("configuration")
    return table.reindex(index=sequences, columns=runs.configurations)


@dataclass(frozen=True)
class Analysis:
    """Everything the report shows, computed from :class:`Runs`."""

    errors: pd.DataFrame  # sequences × configurations, mm
    blocks: list[str]  # the sequences every configuration ran on: the Friedman blocks and the averages
    configs: pd.DataFrame  # one row per configuration: keys, means, ranks, front flags
    error_test: tuple[float, float]
    time_test: tuple[float, float]
    front_raw: list[int]
    front_ranks: list[int] | None
    best_raw: int
    best_ranks: int | None


def analyse(runs: Runs) -> Analysis:
    """Table 3, the time table, Friedman ranks of error and time, and both Pareto fronts."""
    errors = sequence_table(runs, "mean_error_mm")
    times = sequence_table(runs, "frame_ms_per_frame")
    blocks = [s for s in errors.index if errors.loc[s].notna().all()]
    # Averages over different sets of sequences are not comparable, so they use the complete blocks.
    rows = blocks or list(errors.index)
    keys = runs.table.drop_duplicates("configuration").set_index("configuration")
    configs = keys.loc[runs.configurations, ["evaluations", "vertices", "strategy"]].copy()
    configs["error_mm"] = errors.loc[rows].mean()
    configs["frame_ms"] = times.loc[rows].mean()
    fitness = sequence_table(runs, "eval_ms_per_frame")
    configs["eval_ms"] = fitness.loc[rows].mean()
    configs["fps"] = 1000.0 / configs["frame_ms"]
    configs["runs"] = runs.table.groupby("configuration").size()
    error_test = time_test = (math.nan, math.nan)
    if blocks:
        configs["error_rank"], *error_test = friedman_ranks(errors.loc[blocks])
        configs["time_rank"], *time_test = friedman_ranks(times.loc[blocks])
    raw = configs[["frame_ms", "error_mm"]].to_numpy()
    front_raw = pareto_front(raw)
    front_ranks = best_ranks = None
    if blocks:
        ranked = configs[["time_rank", "error_rank"]].to_numpy()
        front_ranks = pareto_front(ranked)
        best_ranks = recommend(ranked, front_ranks)
        configs["front_ranks"] = [i in front_ranks for i in range(len(configs))]
    configs["front_raw"] = [i in front_raw for i in range(len(configs))]
    return Analysis(
        errors,
        blocks,
        configs,
        tuple(error_test),
        tuple(time_test),
        front_raw,
        front_ranks,
        recommend(raw, front_raw),
        best_ranks,
    )


# -- figures --------------------------------------------------------------------------------------


def _save(figure, path: Path) -> None:
    with atomic.atomic_path(path) as tmp:
        figure.savefig(tmp, format="png", dpi=120, bbox_inches="tight")


def _front_figure(configs: pd.DataFrame, x: str, y: str, front: list[int], best: int, labels: tuple[str, str], title: str):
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


def _fps_figure(configs: pd.DataFrame):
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


def _per_frame_errors(runs: Runs) -> tuple[dict[str, pd.DataFrame], str]:
    """Per sequence, frames × configurations of errors.csv's error_mm averaged over seeds, and a note."""
    if "run_folder" not in runs.table.columns:
        return {}, "runs.csv has no run_folder column, so per-frame errors are not plotted."
    from mmocap.run_folder import read_errors

    curves: dict[str, list[pd.Series]] = {}
    missing = 0
    for _, row in runs.table.iterrows():
        folder = Path(str(row["run_folder"]).strip())
        folder = folder if folder.is_absolute() else runs.source.parent / folder
        try:
            errors = read_errors(folder)
        except MmocapError:
            errors = None
        if errors is None:
            missing += 1
            continue
        series = pd.Series(errors.error_mm, index=errors.frames, name=row["configuration"])
        curves.setdefault(row["sequence"], []).append(series)
    tables = {
        sequence: pd.concat(series, axis=1).T.groupby(level=0).mean().T.reindex(columns=runs.configurations)
        .dropna(axis=1, how="all")
        for sequence, series in curves.items()
    }  # fmt: skip
    note = f"{missing} run folder(s) had no readable errors.csv and are left out of the per-frame plots." if missing else ""
    if not tables:
        note = "No run folder with an errors.csv was found, so per-frame errors are not plotted."
    return tables, note


def _errors_figure(sequence: str, table: pd.DataFrame):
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


# -- the report -----------------------------------------------------------------------------------


def _markdown(header: list[str], rows: list[list[str]]) -> str:
    lines = ["| " + " | ".join(header) + " |", "|" + "|".join(" --- " for _ in header) + "|"]
    return "\n".join(lines + ["| " + " | ".join(row) + " |" for row in rows]) + "\n"


def _test_line(name: str, test: tuple[float, float], n_blocks: int, n_configs: int) -> str:
    if math.isnan(test[0]):
        reason = "all configurations tie in every sequence"
        if n_configs < 3 or n_blocks < 2:
            reason = f"it needs at least 3 configurations and 2 sequences; here there are {n_configs} and {n_blocks}"
        return f"Friedman test on {name}: not computed ({reason})."
    return (
        f"Friedman test on {name}: chi-square = {test[0]:.3f} (df = {n_configs - 1}), p = {test[1]:.3g}, "
        f"over {n_blocks} sequences."
    )


def _describe(configs: pd.DataFrame, i: int) -> str:
    row = configs.iloc[i]
    return f"**{configs.index[i]}** ({row['error_mm']:.1f} mm, {row['frame_ms']:.1f} ms/frame, {row['fps']:.2f} FPS)"


def _fmt(value: float) -> str:
    return "" if pd.isna(value) else f"{value:.1f}"


def _report_text(runs: Runs, analysis: Analysis, figures: list[str], error_note: str, title: str = "") -> str:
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
    table_rows = [[sequence] + [_fmt(v) for v in errors.loc[sequence]] for sequence in errors.index]
    table_rows.append(["**average**"] + [_fmt(v) for v in configs["error_mm"]])
    if blocks:
        table_rows.append(["**rank**"] + [f"{v:.2f}" for v in configs["error_rank"]])
    blocks_text.append(_markdown(["sequence"] + list(configs.index), table_rows))
    dropped = [s for s in errors.index if s not in blocks]
    if blocks and dropped:
        blocks_text.append(
            f"Sequences not run with every configuration ({', '.join(dropped)}) are left out of the average and the ranks."
        )
    if not blocks:
        blocks_text.append("No sequence was run with every configuration, so there are no ranks and no Friedman test.")
    else:
        blocks_text.append(
            _test_line("the errors", analysis.error_test, len(blocks), len(configs))
            + "\n\n"
            + _test_line("the times per frame", analysis.time_test, len(blocks), len(configs))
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
                cells += [f"{row['frame_ms']:.1f} ({_fmt(row['eval_ms']) or 'n/a'})", f"{row['fps']:.2f}"]
        time_rows.append([str(vertices), str(evaluations)] + cells)
    header = ["vertices", "evaluations"] + [f"{s} {what}" for s in strategies for what in ("ms", "FPS")]
    blocks_text += [
        _markdown(header, time_rows),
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


def _safe_name(text: str) -> str:
    return "".join(c if c.isalnum() or c in "-_" else "_" for c in text)


def write_report(runs_csv_or_folder: str | Path, out: str | Path | None = None) -> Path:
    """Write the report of a sweep: report.md, CSV tables and PNG figures.

    Parameters
    ----------
    runs_csv_or_folder : path
        A runs.csv, or a sweep folder holding one. Run folders (the ``run_folder`` column,
        relative to the runs.csv) are read for the per-frame error plots when they exist.
    out : path, optional
        The report folder; default ``report/`` beside the runs.csv.

    Returns
    -------
    Path
        The report.md written.

    Raises
    ------
    MmocapError
        For an unusable runs.csv (see :func:`load_runs`); nothing is written then.

    Notes
    -----
    Runs that differ in a column of :data:`mmocap.report_groups.GROUP_COLUMNS` (``tracker.search``)
    get one report per value, in ``out/<value>/``, and a top report.md that links them, sets them
    side by side and gives the front over all of them (:mod:`mmocap.report_groups`).
    """
    from mmocap.report_groups import split_runs, write_index

    runs = load_runs(runs_csv_or_folder)
    groups = split_runs(runs)
    out = runs.source.parent / "report" if out is None else Path(out)
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as error:
        raise MmocapError(f"cannot create the report folder: {error.strerror}", source=out) from None
    if not groups:
        return write_one(runs, analyse(runs), out)
    analyses = {group.folder: (group, analyse(group.runs)) for group in groups}
    for folder, (group, analysis) in analyses.items():
        write_one(group.runs, analysis, out / folder, title=group.title)
    return write_index(runs, analyses, out)


def write_one(runs: Runs, analysis: Analysis, out: Path, title: str = "") -> Path:
    """Write the report of one set of configurations (every file of :func:`write_report`) into ``out``.

    Parameters
    ----------
    runs, analysis
        From :func:`load_runs` (or one group of them) and :func:`analyse`.
    out : Path
        The report folder, created when missing.
    title : str
        Added to report.md's heading (the group the runs are).

    Returns
    -------
    Path
        The report.md written.
    """
    out.mkdir(parents=True, exist_ok=True)
    curves, error_note = _per_frame_errors(runs)
    configs = analysis.configs
    table = analysis.errors.copy()
    table.loc["average"] = configs["error_mm"]
    if analysis.blocks:
        table.loc["rank"] = configs["error_rank"]
    atomic.write_text(out / "table3_errors.csv", table.to_csv(index_label="sequence"))
    atomic.write_text(
        out / "times.csv", configs[["vertices", "evaluations", "strategy", "frame_ms", "eval_ms", "fps", "runs"]].to_csv()
    )
    pareto = configs.assign(recommended_raw=[i == analysis.best_raw for i in range(len(configs))])
    if analysis.best_ranks is not None:
        pareto["recommended_ranks"] = [i == analysis.best_ranks for i in range(len(configs))]
    atomic.write_text(out / "pareto.csv", pareto.to_csv())
    figures = ["fig3_fps.png", "pareto_time_error.png"]
    _save(_fps_figure(configs), out / figures[0])
    _save(
        _front_figure(configs, "frame_ms", "error_mm", analysis.front_raw, analysis.best_raw,
                      ("time per frame (ms)", "mean error (mm)"), "Time against error, raw means"),
        out / figures[1],
    )  # fmt: skip
    if analysis.front_ranks is not None:
        figures.append("fig4_pareto_ranks.png")
        _save(
            _front_figure(configs, "time_rank", "error_rank", analysis.front_ranks, analysis.best_ranks,
                          ("rank (time)", "rank (error)"), "Time against error, Friedman ranks (Fig. 4)"),
            out / figures[-1],
        )  # fmt: skip
    for sequence, curve in curves.items():
        figures.append(f"errors_{_safe_name(sequence)}.png")
        _save(_errors_figure(sequence, curve), out / figures[-1])
    report = out / "report.md"
    atomic.write_text(report, _report_text(runs, analysis, figures, error_note, title))
    return report
