"""The paper's section-6 analysis of a sweep: Table 3, Friedman ranks, timing, Pareto fronts, figures.

Input is a runs.csv (a sweep's, or any table with its columns); a *configuration* is a distinct
(evaluations, vertices) pair, plus the strategy when several ran and any other column that varies;
seeds are averaged. Runs of several searches (or arms) are reported search by search
(:mod:`mmocap.report.groups`).

Outputs, all written atomically into one folder: ``report.md``, ``table3_errors.csv``,
``times.csv``, ``pareto.csv``, ``fig3_fps.png``, ``fig4_pareto_ranks.png``,
``pareto_time_error.png`` and ``errors_<sequence>.png`` (per-frame errors, when the run folders
are there to read).

The modules, each importing only those before it: :mod:`~mmocap.report.runs` (reading and
checking runs.csv), :mod:`~mmocap.report.statistics` (ranks, tests, fronts, the analysis),
:mod:`~mmocap.report.figures`, :mod:`~mmocap.report.text` (markdown), :mod:`~mmocap.report.groups`
(one report per search) and :mod:`~mmocap.report.writer` (the report folder).
"""

from mmocap.report.groups import GROUP_COLUMNS, ReportGroup, split_runs, write_index
from mmocap.report.runs import REQUIRED_COLUMNS, Runs, configuration_labels, load_runs, per_frame_errors
from mmocap.report.statistics import RECOMMENDATION_RULE, Analysis, analyse, friedman_ranks, pareto_front, recommend
from mmocap.report.writer import write_one, write_report

__all__ = [
    "GROUP_COLUMNS",
    "RECOMMENDATION_RULE",
    "REQUIRED_COLUMNS",
    "Analysis",
    "ReportGroup",
    "Runs",
    "analyse",
    "configuration_labels",
    "friedman_ranks",
    "load_runs",
    "pareto_front",
    "per_frame_errors",
    "recommend",
    "split_runs",
    "write_index",
    "write_one",
    "write_report",
]
