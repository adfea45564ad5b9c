"""Reading runs.csv: every bad value is one line naming the file, the line and the column, and nothing is written."""

import pandas as pd
import pytest
from test_report import _runs_frame

from mmocap.errors import MmocapError
from mmocap.report import load_runs, write_report


@pytest.mark.parametrize(
    ("edit", "message"),
    [
        (lambda f: f.drop(columns="mean_error_mm"), "missing column 'mean_error_mm'"),
        (lambda f: f.assign(mean_error_mm=["big"] + list(f["mean_error_mm"][1:])), "column 'mean_error_mm': line 2 has 'big'"),
        (
            lambda f: f.assign(vertices=[13695.5] + list(f["vertices"][1:])),
            "column 'vertices': line 2 has '13695.5', not an integer",
        ),
        (lambda f: f.assign(status="failed"), "no complete run"),
    ],
)
def test_bad_runs_csv_names_the_file_and_column_and_writes_nothing(tmp_path, edit, message):
    edit(_runs_frame(status_failed=False)).to_csv(tmp_path / "runs.csv", index=False)
    with pytest.raises(MmocapError, match=message) as error:
        write_report(tmp_path)
    assert str(tmp_path / "runs.csv") in str(error.value) and "\n" not in str(error.value)
    assert not (tmp_path / "report").exists()


def test_missing_input_is_one_clear_line(tmp_path):
    with pytest.raises(MmocapError, match="no such file"):
        load_runs(tmp_path / "nowhere.csv")


def _write(tmp_path, frame: pd.DataFrame) -> None:
    frame.to_csv(tmp_path / "runs.csv", index=False)


def _one_line_and_nothing_written(tmp_path, message: str) -> str:
    """The report's error on tmp_path/runs.csv: it matches ``message``, names the file, is one line; no report folder."""
    with pytest.raises(MmocapError, match=message) as error:
        write_report(tmp_path)
    text = str(error.value)
    assert text.startswith(f"{tmp_path / 'runs.csv'}: ") and "\n" not in text
    assert not (tmp_path / "report").exists()
    return text


def _set(frame: pd.DataFrame, row: int, column: str, value) -> pd.DataFrame:
    frame = frame.astype({column: object})
    frame.loc[row, column] = value
    return frame


# -- errors and times that cannot be ---------------------------------------------------------------


@pytest.mark.parametrize(
    ("column", "value", "what"),
    [
        ("mean_error_mm", "-50", "not an error in mm"),  # a negative distance
        ("mean_error_mm", "-0.001", "not an error in mm"),
        ("mean_error_mm", "inf", "not an error in mm"),
        ("mean_error_mm", "-inf", "not an error in mm"),
        ("mean_error_mm", "1e400", "not an error in mm"),  # overflows a float: infinite
        ("eval_ms_per_frame", "-3.5", "not a time"),
        ("eval_ms_per_frame", "inf", "not a time"),
        ("frame_ms_per_frame", "-100", "not a positive time"),
        ("frame_ms_per_frame", "0", "not a positive time"),
        ("frame_ms_per_frame", "inf", "not a positive time"),
    ],
)
def test_a_negative_or_infinite_error_or_time_is_refused(tmp_path, column, value, what):
    _write(tmp_path, _set(_runs_frame(status_failed=False), 4, column, value))
    text = _one_line_and_nothing_written(tmp_path, f"column '{column}': line 6 has '{value}', {what}")
    assert text.endswith("fix or remove that row")


def test_a_negative_error_would_have_driven_the_recommendation(tmp_path):
    # The same runs with one -50 mm run: its configuration's mean would drop far below the others
    # and take the recommendation; the report refuses the file instead of averaging it in.
    frame = _runs_frame(status_failed=False)
    _write(tmp_path, frame)
    assert "Recommended: **ev1500 v13695**" in write_report(tmp_path, tmp_path / "good").read_text()
    _write(tmp_path, _set(frame, 0, "mean_error_mm", -50.0))
    _one_line_and_nothing_written(tmp_path, "line 2 has '-50.0', not an error in mm")


def test_a_zero_error_is_a_perfect_run_not_a_fault(tmp_path):
    _write(tmp_path, _set(_runs_frame(status_failed=False), 0, "mean_error_mm", 0.0))
    assert load_runs(tmp_path).table.loc[0, "mean_error_mm"] == 0.0


def test_the_error_of_a_failed_run_is_not_read(tmp_path):
    # A failed run's row carries no figures (or leftovers); only complete runs are checked.
    frame = _runs_frame(status_failed=True)
    _write(tmp_path, _set(frame, len(frame) - 1, "mean_error_mm", "-50"))
    assert load_runs(tmp_path).excluded == 1


# -- counts ------------------------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("column", "value", "lowest"),
    [
        ("evaluations", "1e20", 1),  # was ev-9223372036854775808: past int64
        ("evaluations", "1e400", 1),  # was a traceback: an infinite count
        ("evaluations", "9007199254740993", 1),  # 2**53 + 1: not exact as a float
        ("evaluations", "0", 1),
        ("vertices", "-13695", 1),
        ("seed", "-1", 0),
        ("seed", "inf", 0),
        ("frames", "-60", 0),
    ],
)
def test_a_count_out_of_range_is_refused(tmp_path, column, value, lowest):
    _write(tmp_path, _set(_runs_frame(status_failed=False), 2, column, value))
    _one_line_and_nothing_written(
        tmp_path, f"column '{column}': line 4 has '{value}', not an integer from {lowest} to 9007199254740992"
    )


def test_the_largest_count_is_read_exactly(tmp_path):
    _write(tmp_path, _set(_runs_frame(status_failed=False), 0, "seed", str(2**53)))
    assert load_runs(tmp_path).table.loc[0, "seed"] == 2**53


# -- rows that are one run ---------------------------------------------------------------------------


def test_two_rows_of_one_run_are_refused_not_averaged(tmp_path):
    frame = _runs_frame(status_failed=False)
    # Line 9 repeats line 2's run (S1_Walking, 500 evaluations, seed 0) with another error.
    _write(tmp_path, pd.concat([frame.iloc[:7], frame.iloc[[0]].assign(mean_error_mm=90.0), frame.iloc[7:]]))
    _one_line_and_nothing_written(
        tmp_path, r"lines 2 and 9 are the same run \(sequence S1_Walking, ev500 v13695, seed 0\): keep one of them"
    )


def test_runs_that_differ_in_an_extra_column_are_not_the_same_run(tmp_path):
    # Two populations of one (sequence, budget, seed) are two configurations, not a repeated run.
    frame = _runs_frame(status_failed=False)
    _write(tmp_path, pd.concat([frame.assign(**{"tracker.population": 14}), frame.assign(**{"tracker.population": 20})]))
    assert len(load_runs(tmp_path).configurations) == 6


def test_a_failed_attempt_beside_the_complete_run_is_not_a_repeat(tmp_path):
    frame = _runs_frame(status_failed=False)
    _write(tmp_path, pd.concat([frame, frame.iloc[[0]].assign(status="failed", mean_error_mm="")]))
    assert load_runs(tmp_path).excluded == 1


# -- a file cut while written or copied --------------------------------------------------------------


def _cut(tmp_path, keep: int) -> str:
    """runs.csv cut after ``keep`` characters of its text."""
    _runs_frame(status_failed=False).to_csv(tmp_path / "runs.csv", index=False)
    text = (tmp_path / "runs.csv").read_text()
    (tmp_path / "runs.csv").write_text(text[:keep])
    return text


def test_a_file_cut_in_its_last_row_says_so_and_which_line(tmp_path):
    text = _runs_frame(status_failed=False).to_csv(index=False)
    last_row = text.rstrip("\n").rindex("\n") + 1
    # Cut in the middle of the last row's fields (its status and run_folder gone): was "not complete".
    _cut(tmp_path, last_row + 40)
    message = _one_line_and_nothing_written(tmp_path, "the file ends in the middle of line 19")
    assert "no end of line" in message and "copy it again from the sweep folder, or rerun mmocap sweep" in message


@pytest.mark.parametrize("into_row", [1, 25, 60])
def test_a_cut_anywhere_in_the_last_row_is_found(tmp_path, into_row):
    text = _runs_frame(status_failed=False).to_csv(index=False)
    last_row = text.rstrip("\n").rindex("\n") + 1
    _cut(tmp_path, last_row + into_row)
    _one_line_and_nothing_written(tmp_path, "the file ends in the middle of line 19 \\(\\d+ of the header's 12 fields")


def test_a_cut_in_the_status_field_is_an_unknown_status(tmp_path):
    # Cut inside the last field but one: every field is there, the status reads "compl".
    text = _runs_frame(status_failed=False).to_csv(index=False)
    _cut(tmp_path, text.rindex("complete") + len("compl"))
    (tmp_path / "runs.csv").write_text((tmp_path / "runs.csv").read_text() + ",")
    _one_line_and_nothing_written(tmp_path, "column 'status': line 19 has 'compl', not one of complete, failed, pending")


def test_a_short_row_in_the_middle_is_named(tmp_path):
    lines = _runs_frame(status_failed=False).to_csv(index=False).split("\n")
    lines[3] = ",".join(lines[3].split(",")[:5])
    (tmp_path / "runs.csv").write_text("\n".join(lines))
    _one_line_and_nothing_written(tmp_path, "line 4 has 5 fields, the header 12: fix or remove that row")


def test_a_whole_file_without_its_last_end_of_line_is_read(tmp_path):
    text = _runs_frame(status_failed=False).to_csv(index=False)
    (tmp_path / "runs.csv").write_text(text.rstrip("\n"))
    assert len(load_runs(tmp_path).table) == 18


def test_the_report_command_exits_2_with_the_one_line(tmp_path):
    import subprocess
    import sys

    _write(tmp_path, _set(_runs_frame(status_failed=False), 0, "evaluations", "1e20"))
    run = subprocess.run([sys.executable, "-m", "mmocap", "report", str(tmp_path)], capture_output=True, text=True)
    assert run.returncode == 2 and run.stdout == ""
    assert run.stderr.strip().splitlines() == [
        f"error: {tmp_path / 'runs.csv'}: column 'evaluations': line 2 has '1e20', not an integer from 1 to 9007199254740992: "
        "fix or remove that row"
    ]
    assert not (tmp_path / "report").exists()
