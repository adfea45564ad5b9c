"""The sweep report: Friedman ranks and test, Pareto fronts, the recommendation, bad runs.csv files."""

import math

import numpy as np
import pandas as pd
import pytest

from mmocap.errors import MmocapError
from mmocap.report import friedman_ranks, load_runs, pareto_front, recommend, write_report


def test_friedman_ranks_and_statistic_by_hand():
    # 4 blocks x 3 treatments, one block with a tie (B3: a and b share ranks 2 and 3 -> 2.5 each).
    table = pd.DataFrame(
        {"a": [1.0, 1.0, 2.0, 1.0], "b": [2.0, 3.0, 2.0, 2.0], "c": [3.0, 2.0, 1.0, 3.0]},
        index=["B1", "B2", "B3", "B4"],
    )
    ranks, statistic, pvalue = friedman_ranks(table)
    # rank sums a: 1+1+2.5+1 = 5.5, b: 2+3+2.5+2 = 9.5, c: 3+2+1+3 = 9
    assert ranks.to_dict() == {"a": 1.375, "b": 2.375, "c": 2.25}
    # chi2 = 12 / (n k (k+1)) * sum R^2 - 3 n (k+1) = 0.25 * 201.5 - 48 = 2.375, tie-corrected by
    # 1 - sum(t^3 - t) / (n (k^3 - k)) = 1 - 6 / 96 = 0.9375; df = 2, so p = exp(-chi2 / 2).
    assert statistic == pytest.approx(2.375 / 0.9375)
    assert pvalue == pytest.approx(math.exp(-2.375 / 0.9375 / 2))


def test_friedman_needs_three_treatments_and_two_blocks():
    ranks, statistic, pvalue = friedman_ranks(pd.DataFrame({"a": [1.0, 2.0], "b": [2.0, 1.0]}))
    assert ranks.tolist() == [1.5, 1.5] and math.isnan(statistic) and math.isnan(pvalue)
    ranks, statistic, _ = friedman_ranks(pd.DataFrame({"a": [3.0], "b": [1.0], "c": [2.0]}))
    assert ranks.tolist() == [3.0, 1.0, 2.0] and math.isnan(statistic)
    with pytest.raises(ValueError):
        friedman_ranks(pd.DataFrame({"a": [1.0, np.nan], "b": [2.0, 1.0], "c": [3.0, 3.0]}))


def test_pareto_front_and_recommendation_on_a_hand_made_set():
    points = np.array(
        [
            [1.0, 10.0],  # 0 front: fastest
            [2.0, 6.0],  # 1 front
            [3.0, 6.0],  # 2 dominated by 1 (equal error, slower)
            [4.0, 2.0],  # 3 front
            [5.0, 5.0],  # 4 dominated by 3
            [9.0, 1.0],  # 5 front: most accurate
            [2.0, 6.0],  # 6 equal to 1: neither dominates the other
        ]
    )
    front = pareto_front(points)
    assert front == [0, 1, 6, 3, 5]  # sorted by time, then error: linked as a front
    # scaled to [0, 1]: 0 -> (0, 1), 1 -> (0.125, 0.556), 3 -> (0.375, 0.111), 5 -> (1, 0)
    assert recommend(points, front) == 3
    assert recommend(np.array([[1.0, 1.0], [1.0, 1.0]]), [0, 1]) == 0


def _runs_frame(status_failed: bool = True) -> pd.DataFrame:
    rows = []
    errors = {500: 60.0, 1500: 45.0, 5000: 40.0}
    for s, sequence in enumerate(["S1_Walking", "S2_Walking", "S3_Gestures"]):
        for evaluations, error in errors.items():
            for seed in (0, 1):
                frame_ms = evaluations * 0.2 + seed
                rows.append(
                    dict(sequence=sequence, vertices=13695, evaluations=evaluations, strategy="threads-simd", seed=seed,
                         frames=10, mean_error_mm=error + s + seed, eval_ms_per_frame=0.9 * frame_ms,
                         frame_ms_per_frame=frame_ms, fps=1000 / frame_ms, status="complete", run_folder="")
                )  # fmt: skip
    if status_failed:
        rows.append(dict(rows[0], seed=2, mean_error_mm="", frame_ms_per_frame="", status="failed"))
    return pd.DataFrame(rows)


def test_report_from_a_hand_made_runs_csv(tmp_path):
    _runs_frame().to_csv(tmp_path / "runs.csv", index=False)
    report = write_report(tmp_path / "runs.csv")
    assert report == tmp_path / "report" / "report.md"
    text = report.read_text()
    # ranks: the 5000-evaluation configuration wins every sequence, 500 loses every one
    assert "| **rank** | 3.00 | 2.00 | 1.00 |" in text
    assert "Friedman test on the errors: chi-square = 6.000 (df = 2)" in text
    assert "1 run(s) not complete" in text
    # every configuration is on the front (faster = less accurate); the nearest to utopia is ev1500
    assert "the front is ev500 v13695, ev1500 v13695, ev5000 v13695" in text
    assert "Recommended: **ev1500 v13695**" in text
    assert "per-frame errors are not plotted" in text
    for name in ("table3_errors.csv", "times.csv", "pareto.csv", "fig3_fps.png", "fig4_pareto_ranks.png", "pareto_time_error.png"):
        assert (tmp_path / "report" / name).stat().st_size > 0
    table = pd.read_csv(tmp_path / "report" / "table3_errors.csv", index_col="sequence")
    assert table.loc["average", "ev500 v13695"] == pytest.approx(61.5)
    pareto = pd.read_csv(tmp_path / "report" / "pareto.csv", index_col=0)
    assert pareto["front_raw"].all() and pareto.loc["ev1500 v13695", "recommended_ranks"]


def test_report_notes_what_it_cannot_compute(tmp_path):
    # two configurations, a missing cell, no status or optional columns: ranks but no Friedman test
    frame = _runs_frame(status_failed=False)
    frame = frame[frame["evaluations"] != 5000].drop(columns=["status", "fps", "eval_ms_per_frame", "frames", "run_folder"])
    frame = frame[~((frame["sequence"] == "S3_Gestures") & (frame["evaluations"] == 500))]
    frame.to_csv(tmp_path / "hand.csv", index=False)
    text = write_report(tmp_path / "hand.csv", tmp_path / "out").read_text()
    assert "not computed (it needs at least 3 configurations and 2 sequences; here there are 2 and 2)" in text
    assert "(S3_Gestures) are left out of the average and the ranks" in text
    assert "no run_folder column" in text


@pytest.mark.parametrize(
    ("edit", "message"),
    [
        (lambda f: f.drop(columns="mean_error_mm"), "missing column 'mean_error_mm'"),
        (lambda f: f.assign(mean_error_mm=["big"] + list(f["mean_error_mm"][1:])), "column 'mean_error_mm': line 2 has 'big'"),
        (lambda f: f.assign(vertices=[13695.5] + list(f["vertices"][1:])), "column 'vertices': line 2 has '13695.5', not an integer"),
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
