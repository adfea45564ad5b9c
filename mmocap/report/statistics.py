"""The numbers of a sweep's report: Friedman ranks and test, Pareto fronts, the recommendation, Table 3.

Sequences are the Friedman test's blocks and configurations its treatments; lower error (and
lower time) ranks first, ties get averaged ranks. :func:`analyse` computes everything one
report shows from :class:`mmocap.report.runs.Runs`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import pandas as pd

from mmocap.report.runs import Runs

RECOMMENDATION_RULE = (
    "each axis is scaled to [0, 1] over all configurations (min-max), and the recommended configuration is "
    "the front point nearest the utopia point (0, 0) in that square; a tie goes to the faster one"
)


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

    Parameters
    ----------
    points : (n, m) float64

    Returns
    -------
    list of int
    """
    points = np.asarray(points, dtype=float)
    front = [i for i, p in enumerate(points) if not any(np.all(q <= p) and np.any(q < p) for j, q in enumerate(points) if j != i)]
    return sorted(front, key=lambda i: tuple(points[i]))


def recommend(points: np.ndarray, front: list[int]) -> int:
    """The front point nearest the utopia point after scaling each objective to [0, 1].

    Parameters
    ----------
    points : (n, 2) float64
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


def sequence_table(runs: Runs, column: str) -> pd.DataFrame:
    """Sequences × configurations of ``column`` averaged over seeds (NaN where a pair did not run).

    Parameters
    ----------
    runs : Runs
    column : str
        A numeric column of ``runs.table`` (``mean_error_mm``, ``frame_ms_per_frame``, ...).

    Returns
    -------
    DataFrame
        (sequences, configurations) float64, sequences in their first-seen order, configurations
        in :attr:`Runs.configurations` order.
    """
    sequences = list(dict.fromkeys(runs.table["sequence"]))
    table = runs.table.groupby(["sequence", "configuration"])[column].mean().unstack("configuration")
    return table.reindex(index=sequences, columns=runs.configurations)


@dataclass(frozen=True)
class Analysis:
    """Everything the report shows, computed from :class:`mmocap.report.runs.Runs`.

    ``errors`` is sequences × configurations (mm); ``blocks`` the sequences every configuration
    ran on (the Friedman blocks and the rows the averages are taken over); ``configs`` one row per
    configuration (keys, means, ranks, front flags); the tests are (statistic, p-value); the fronts
    and recommendations index ``configs`` (``front_ranks`` and ``best_ranks`` None without blocks).
    """

    errors: pd.DataFrame
    blocks: list[str]
    configs: pd.DataFrame
    error_test: tuple[float, float]
    time_test: tuple[float, float]
    front_raw: list[int]
    front_ranks: list[int] | None
    best_raw: int
    best_ranks: int | None


def analyse(runs: Runs) -> Analysis:
    """Table 3, the time table, Friedman ranks of error and time, and both Pareto fronts.

    Parameters
    ----------
    runs : Runs
        From :func:`mmocap.report.runs.load_runs` (or one group of them).

    Returns
    -------
    Analysis
    """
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
