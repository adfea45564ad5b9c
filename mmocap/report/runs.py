"""Reading a sweep's runs.csv for the report, and the per-frame errors of its run folders.

A *configuration* is a distinct (evaluations, vertices) pair, plus the strategy when several
ran and any other column that varies; seeds are averaged. :func:`load_runs` checks every value
the report uses and stops at the first that is wrong with one line naming the file, the line
and the column (an :class:`mmocap.errors.MmocapError`), before anything is written.
"""

from __future__ import annotations

import csv
import io
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd

from mmocap.errors import MmocapError
from mmocap.runs_columns import RUNS_COLUMNS

_REQUIRED = {"sequence", "vertices", "evaluations", "strategy", "seed", "mean_error_mm", "frame_ms_per_frame"}
REQUIRED_COLUMNS = tuple(column for column in RUNS_COLUMNS if column in _REQUIRED)
"""The :data:`mmocap.runs_columns.RUNS_COLUMNS` a runs.csv must have; the others (``frames``,
``eval_ms_per_frame``, ``fps``, ``status``, ``run_folder``, ``message``) are used when present (a
missing ``status`` means every row is a complete run)."""
STATUSES = ("complete", "failed", "pending")
"""The values a sweep writes in ``status``."""
LOWEST_COUNT = {"vertices": 1, "evaluations": 1, "seed": 0, "frames": 0}
"""The smallest value of each integer column."""
LARGEST_COUNT = 2**53
"""The largest integer a runs.csv may hold: the CSV's numbers are read as float64, which is exact
up to here (and int64, which the counts become, holds it)."""
_KNOWN_COLUMNS = frozenset(RUNS_COLUMNS)
_FIX = "fix or remove that row"


@dataclass(frozen=True)
class Runs:
    """The complete runs of a runs.csv, with a ``configuration`` label column, and where they came from.

    ``excluded`` counts the runs left out (failed or pending), ``configurations`` are the labels in
    report order, ``several_strategies`` says whether the labels name the strategy, and ``extra``
    are the other runs.csv columns that vary (part of every configuration's label).
    """

    table: pd.DataFrame
    source: Path
    excluded: int
    configurations: list[str]
    several_strategies: bool
    extra: tuple[str, ...] = ()


def check_whole_rows(text: str, source: Path) -> None:
    """Stop at a row with fewer fields than the header: a file cut while written or copied.

    Parameters
    ----------
    text : str
        The runs.csv's text.
    source : Path
        Named in the error.

    Raises
    ------
    MmocapError
        The last row is short and has no end of line (the file is cut), or a row is short.
    """
    reader = csv.reader(io.StringIO(text))
    short, last_line = None, 0
    try:
        header = next(reader, [])
        for row in reader:
            if row:
                last_line = reader.line_num
                if short is None and len(row) < len(header):
                    short = (reader.line_num, len(row))
    except csv.Error as error:
        raise MmocapError(f"not a readable CSV: line {reader.line_num}: {error}", source=source) from None
    if short is None:
        return
    line, fields = short
    if line == last_line and not text.endswith(("\n", "\r")):
        raise MmocapError(
            f"the file ends in the middle of line {line} ({fields} of the header's {len(header)} fields, no end of line): "
            "it was cut while written or copied; copy it again from the sweep folder, or rerun mmocap sweep to rewrite it",
            source=source,
        )
    raise MmocapError(
        f"line {line} has {fields} fields, the header {len(header)}: {_FIX}, or rerun mmocap sweep to rewrite the file",
        source=source,
    )


def _numbers(frame: pd.DataFrame, column: str, source: Path, integer: bool, required: bool) -> pd.Series:
    """``column`` as int64 or float64; an unparsable (or, ``required``, empty) field, a fraction in
    an integer column, or a count out of its range is an error naming the line."""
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
    if integer:
        lowest = LOWEST_COUNT[column]
        out = values.notna() & ~values.between(lowest, LARGEST_COUNT)
        if out.any():
            row = int(out.idxmax())
            raise MmocapError(
                f"column {column!r}: line {row + 2} has {frame.at[row, column]!r}, not an integer from {lowest} to "
                f"{LARGEST_COUNT}: {_FIX}",
                source=source,
            )
        return values.astype("Int64" if values.isna().any() else "int64")
    return values.astype(float)


def _check_range(values: pd.Series, frame: pd.DataFrame, column: str, source: Path, positive: bool, what: str) -> None:
    """Every value present is finite and not negative (``positive``: above 0), or an error naming the line."""
    bad = values.notna() & (~np.isfinite(values) | ((values <= 0) if positive else (values < 0)))
    if bad.any():
        row = int(bad.idxmax())
        raise MmocapError(f"column {column!r}: line {row + 2} has {frame.at[row, column]!r}, not {what}: {_FIX}", source=source)


def _check_statuses(frame: pd.DataFrame, source: Path) -> None:
    unknown = ~frame["status"].str.strip().isin(STATUSES)
    if unknown.any():
        row = int(unknown.idxmax())
        raise MmocapError(
            f"column 'status': line {row + 2} has {frame.at[row, 'status']!r}, not one of {', '.join(STATUSES)}: {_FIX}",
            source=source,
        )


def _check_one_row_per_run(used: pd.DataFrame, source: Path) -> None:
    """Two complete rows of one (sequence, configuration, seed) would be averaged as if they were two seeds."""
    key = ["sequence", "configuration", "seed"]
    repeated = used.duplicated(key, keep=False)
    if repeated.any():
        first = used[repeated].sort_index().iloc[0]
        lines = [i + 2 for i in used.index[repeated & (used[key] == first[key]).all(axis=1)]]
        raise MmocapError(
            f"lines {' and '.join(map(str, sorted(lines)))} are the same run (sequence {first['sequence']}, "
            f"{first['configuration']}, seed {first['seed']}): keep one of them, a sweep writes each run once",
            source=source,
        )


def load_runs(path: str | Path) -> Runs:
    """Read and check a runs.csv (or a sweep folder holding one); keep its complete runs.

    Parameters
    ----------
    path : str or Path
        A runs.csv, or the sweep folder holding it.

    Returns
    -------
    Runs

    Raises
    ------
    MmocapError
        One line naming the file, and the line and column at fault: no such file, a file cut
        in a row, a missing column, an unknown status, a value that is not a number, a count that
        is not a whole number in its range, a negative or infinite error or time, two rows of one
        run, no complete run.
    """
    path = Path(path)
    source = path / "runs.csv" if path.is_dir() else path
    try:
        text = source.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise MmocapError("no such file (give a sweep folder or a runs.csv)", source=source) from None
    except (OSError, UnicodeDecodeError) as error:
        raise MmocapError(f"not a readable CSV: {str(error).splitlines()[0] if str(error) else error}", source=source) from None
    check_whole_rows(text, source)
    try:
        frame = pd.read_csv(io.StringIO(text), dtype=str, keep_default_na=False)
    except (pd.errors.ParserError, pd.errors.EmptyDataError) as error:
        raise MmocapError(f"not a readable CSV: {str(error).splitlines()[0] if str(error) else error}", source=source) from None
    for column in REQUIRED_COLUMNS:
        if column not in frame.columns:
            raise MmocapError(f"missing column {column!r} (a runs.csv needs {', '.join(REQUIRED_COLUMNS)})", source=source)
    frame["sequence"] = frame["sequence"].str.strip()
    frame["strategy"] = frame["strategy"].str.strip()
    if "status" in frame.columns:
        _check_statuses(frame, source)
    complete = frame["status"].str.strip() == "complete" if "status" in frame.columns else pd.Series(True, index=frame.index)
    used = frame[complete].copy()
    if used.empty:
        raise MmocapError("no complete run to report on", source=source)
    for column in ("vertices", "evaluations", "seed", "mean_error_mm", "frame_ms_per_frame"):
        used[column] = _numbers(used, column, source, column in LOWEST_COUNT, required=True)
    for column in ("frames", "eval_ms_per_frame", "fps"):
        if column in used.columns:
            used[column] = _numbers(used, column, source, column == "frames", required=False)
    _check_range(used["mean_error_mm"], frame, "mean_error_mm", source, False, "an error in mm (finite, not negative)")
    _check_range(used["frame_ms_per_frame"], frame, "frame_ms_per_frame", source, True, "a positive time")
    if "eval_ms_per_frame" in used.columns:
        _check_range(used["eval_ms_per_frame"], frame, "eval_ms_per_frame", source, False, "a time (finite, not negative)")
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
    _check_one_row_per_run(used, source)
    configurations = list(dict.fromkeys(used["configuration"]))
    return Runs(used.drop(columns="strategy_order").sort_index(), source, int((~complete).sum()), configurations, several, extra)


def configuration_labels(table: pd.DataFrame, extra: tuple[str, ...], several: bool) -> list[str]:
    """The configuration label of every row of ``table``.

    Parameters
    ----------
    table : DataFrame
        Rows of a runs.csv with ``evaluations``, ``vertices``, ``strategy`` and the ``extra`` columns.
    extra : tuple of str
        Columns whose ``column=value`` ends the label.
    several : bool
        Whether the label names the strategy.

    Returns
    -------
    list of str
        ``ev<evaluations> v<vertices>``, the strategy when ``several``, then ``column=value`` of each
        ``extra`` column.
    """
    return [
        f"ev{e} v{v}" + (f" {s}" if several else "") + "".join(f" {c}={table.at[i, c].strip()}" for c in extra)
        for i, e, v, s in zip(table.index, table["evaluations"], table["vertices"], table["strategy"])
    ]


def per_frame_errors(runs: Runs) -> tuple[dict[str, pd.DataFrame], str]:
    """The per-frame errors of the run folders, for the report's per-sequence figures.

    Parameters
    ----------
    runs : Runs
        Their ``run_folder`` column (relative to the runs.csv) names the folders read.

    Returns
    -------
    tables : dict
        Sequence -> (frames, configurations) float64 of errors.csv's ``error_mm`` averaged over
        seeds; configurations with no folder left out.
    note : str
        What could not be plotted ("" when every folder was read).
    """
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
    }
    note = f"{missing} run folder(s) had no readable errors.csv and are left out of the per-frame plots." if missing else ""
    if not tables:
        note = "No run folder with an errors.csv was found, so per-frame errors are not plotted."
    return tables, note
