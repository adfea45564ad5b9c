"""Writing a sweep's report folder: report.md, the CSV tables and the PNG figures, each atomically."""

from __future__ import annotations

from pathlib import Path

from mmocap import atomic
from mmocap.errors import MmocapError
from mmocap.report import figures
from mmocap.report.groups import split_runs, write_index
from mmocap.report.runs import Runs, load_runs, per_frame_errors
from mmocap.report.statistics import Analysis, analyse
from mmocap.report.text import folder_name, report_text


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
        For an unusable runs.csv (see :func:`mmocap.report.runs.load_runs` and
        :func:`mmocap.report.groups.split_runs`); nothing is written then.

    Notes
    -----
    Runs that differ in a column of :data:`mmocap.report.groups.GROUP_COLUMNS` (``tracker.search``,
    ``arm``) get one report per value, in ``out/<value>/``, and a top report.md that links them,
    sets them side by side and gives the front over all of them (:mod:`mmocap.report.groups`).
    """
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
        From :func:`mmocap.report.runs.load_runs` (or one group of them) and
        :func:`mmocap.report.statistics.analyse`.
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
    curves, error_note = per_frame_errors(runs)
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
    names = ["fig3_fps.png", "pareto_time_error.png"]
    # Through the module, so that a test can watch every figure written.
    figures.save_figure(figures.fps_figure(configs), out / names[0])
    figures.save_figure(
        figures.front_figure(configs, "frame_ms", "error_mm", analysis.front_raw, analysis.best_raw,
                             ("time per frame (ms)", "mean error (mm)"), "Time against error, raw means"),
        out / names[1],
    )
    if analysis.front_ranks is not None:
        names.append("fig4_pareto_ranks.png")
        figures.save_figure(
            figures.front_figure(configs, "time_rank", "error_rank", analysis.front_ranks, analysis.best_ranks,
                                 ("rank (time)", "rank (error)"), "Time against error, Friedman ranks (Fig. 4)"),
            out / names[-1],
        )
    for sequence, curve in curves.items():
        names.append(f"errors_{folder_name(sequence)}.png")
        figures.save_figure(figures.errors_figure(sequence, curve), out / names[-1])
    report = out / "report.md"
    atomic.write_text(report, report_text(runs, analysis, names, error_note, title))
    return report
