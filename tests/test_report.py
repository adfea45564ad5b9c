"""The sweep report: Friedman ranks and test, Pareto fronts, the recommendation, bad runs.csv files."""

import math

import numpy as np
import pandas as pd
import pytest

from mmocap.errors import MmocapError
from mmocap.report import (
    friedman_ranks,
    load_runs,
    pareto_front,
    recommend,
    write_report,
)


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


# The paper's Table 3 (errors in m; columns 27393, 20544, 13695 vertices x 500, 1500, 3000, 5000
# evaluations) and Table 1's "CPU threads SSE" frame times (ms) of the same configurations.
PAPER_TABLE3 = """
0.0323 0.0317 0.0318 0.0310 0.0377 0.0390 0.0371 0.0381 0.0387 0.0386 0.0392 0.0394
0.0830 0.0486 0.0447 0.0428 0.0742 0.0541 0.0428 0.0467 0.0642 0.0550 0.0437 0.0442
0.0784 0.0571 0.0498 0.0500 0.0833 0.0750 0.0669 0.0673 0.0828 0.0714 0.0730 0.0599
0.0696 0.0508 0.0376 0.0372 0.0716 0.0437 0.0383 0.0354 0.0640 0.0479 0.0504 0.0378
0.0468 0.0379 0.0373 0.0372 0.0609 0.0393 0.0412 0.0393 0.0613 0.0400 0.0400 0.0397
0.1118 0.0730 0.0682 0.0665 0.1179 0.0799 0.0690 0.0675 0.1125 0.0981 0.0811 0.0787
"""
PAPER_RANKS = [9.50, 4.83, 2.83, 1.50, 10.67, 7.33, 4.83, 4.50, 10.50, 8.00, 7.50, 6.00]
PAPER_TIMES = [332, 941, 1869, 3119, 283, 858, 1690, 2799, 226, 672, 1341, 2203]


def test_paper_table3_ranks_and_recommended_configuration():
    columns = [f"ev{e} v{v}" for v in (27393, 20544, 13695) for e in (500, 1500, 3000, 5000)]
    errors = pd.DataFrame([[float(x) for x in line.split()] for line in PAPER_TABLE3.split("\n") if line], columns=columns)
    ranks, statistic, pvalue = friedman_ranks(errors)
    # The printed table is rounded to 0.1 mm, which makes three ties the paper's full-precision
    # errors did not have (s1 walking, s3 gestures twice); each shifts two ranks by 1/12.
    assert ranks.to_numpy() == pytest.approx(PAPER_RANKS, abs=0.09)
    untied = [0, 1, 2, 4, 8, 11]
    assert ranks.to_numpy()[untied] == pytest.approx(np.array(PAPER_RANKS)[untied], abs=0.005)
    assert statistic > 40 and pvalue < 1e-4
    time_ranks, _, _ = friedman_ranks(pd.DataFrame([PAPER_TIMES] * 6, columns=columns))
    points = np.c_[time_ranks, ranks]
    # the paper's recommendation from Fig. 4: 1500 evaluations, 27393 vertices
    assert columns[recommend(points, pareto_front(points))] == "ev1500 v27393"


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


@pytest.mark.parametrize("order", [[0, 1, 2, 3], [3, 2, 1, 0], [2, 1, 0, 3]])
def test_a_tie_for_the_recommendation_goes_to_the_faster_configuration(order):
    # Times 100..110 ms and errors 20..30 mm scale to (0, 1), (0.3, 0.4), (0.4, 0.3), (1, 0): the
    # middle two are both 0.5 from utopia, exactly (the same floats, swapped). The rule gives the
    # tie to the faster one, 103 ms, in whatever order the front lists them.
    points = np.array([[100.0, 30.0], [103.0, 24.0], [104.0, 23.0], [110.0, 20.0]])
    assert pareto_front(points) == [0, 1, 2, 3]
    assert recommend(points, order) == 1


def _runs_frame(status_failed: bool = True) -> pd.DataFrame:
    rows = []
    errors = {500: 60.0, 1500: 45.0, 5000: 40.0}
    for s, sequence in enumerate(["S1_Walking", "S2_Walking", "S3_Gestures"]):
        for evaluations, error in errors.items():
            for seed in (0, 1):
                frame_ms = evaluations * 0.2 + seed
                rows.append({
                    "sequence": sequence, "vertices": 13695, "evaluations": evaluations, "strategy": "threads-simd",
                    "seed": seed, "frames": 10, "mean_error_mm": error + s + seed, "eval_ms_per_frame": 0.9 * frame_ms,
                    "frame_ms_per_frame": frame_ms, "fps": 1000 / frame_ms, "status": "complete", "run_folder": "",
                })  # fmt: skip
    if status_failed:
        rows.append({**rows[0], "seed": 2, "mean_error_mm": "", "frame_ms_per_frame": "", "status": "failed"})
    return _check_invariants(pd.DataFrame(rows))


def _check_invariants(frame: pd.DataFrame) -> pd.DataFrame:
    """``frame`` after checking what a runs.csv written by a sweep always holds, so that fixtures stay real.

    Complete runs: the fitness time is part of the frame time, FPS is 1000 / frame time, errors
    are positive.
    """
    complete = frame[frame["status"] == "complete"] if "status" in frame else frame
    frame_ms = complete["frame_ms_per_frame"].astype(float)
    if "eval_ms_per_frame" in complete:
        assert (complete["eval_ms_per_frame"].astype(float) <= frame_ms).all()
    if "fps" in complete:
        np.testing.assert_allclose(complete["fps"].astype(float), 1000.0 / frame_ms)
    assert (complete["mean_error_mm"].astype(float) > 0).all()
    return frame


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
    for name in (
        "table3_errors.csv",
        "times.csv",
        "pareto.csv",
        "fig3_fps.png",
        "fig4_pareto_ranks.png",
        "pareto_time_error.png",
    ):
        assert (tmp_path / "report" / name).stat().st_size > 0
    table = pd.read_csv(tmp_path / "report" / "table3_errors.csv", index_col="sequence")
    assert table.loc["average", "ev500 v13695"] == pytest.approx(61.5)
    pareto = pd.read_csv(tmp_path / "report" / "pareto.csv", index_col=0)
    assert pareto["front_raw"].all() and pareto.loc["ev1500 v13695", "recommended_ranks"]
    # Table 1: frame times 0.2 ms per evaluation (+ 0.5 ms, the seeds' mean), fitness 90 % of it.
    times = pd.read_csv(tmp_path / "report" / "times.csv", index_col=0)
    np.testing.assert_allclose(times["frame_ms"], [100.5, 300.5, 1000.5])
    np.testing.assert_allclose(times["eval_ms"], 0.9 * times["frame_ms"])
    np.testing.assert_allclose(times["fps"], [1000 / 100.5, 1000 / 300.5, 1000 / 1000.5])
    assert times["runs"].tolist() == [6, 6, 6]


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


def test_several_strategies_are_separate_configurations_and_time_columns(tmp_path):
    frame = _runs_frame(status_failed=False)
    # cuda: every time 10x shorter (fitness time included, or it would exceed the frame time).
    fast = _check_invariants(frame.assign(
        strategy="cuda", frame_ms_per_frame=frame["frame_ms_per_frame"] / 10, eval_ms_per_frame=frame["eval_ms_per_frame"] / 10,
        fps=frame["fps"] * 10,
    ))  # fmt: skip
    pd.concat([frame, fast]).to_csv(tmp_path / "runs.csv", index=False)
    text = write_report(tmp_path).read_text()
    assert "| sequence | ev500 v13695 threads-simd | ev500 v13695 cuda | ev1500 v13695 threads-simd |" in text
    assert "| vertices | evaluations | threads-simd ms | threads-simd FPS | cuda ms | cuda FPS |" in text
    assert "| 13695 | 500 | 100.5 (90.5) | 9.95 | 10.1 (9.0) | 99.50 |" in text
    # equal errors, cuda 10x faster: only the cuda configurations are on the raw front
    pareto = pd.read_csv(tmp_path / "report" / "pareto.csv", index_col=0)
    assert pareto.index[pareto["front_raw"]].tolist() == [f"ev{e} v13695 cuda" for e in (500, 1500, 5000)]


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


def test_report_figures_show_the_fps_the_front_and_the_recommendation(tmp_path, monkeypatch):
    from mmocap import report

    figures = {}
    save = report._save
    monkeypatch.setattr(report, "_save", lambda figure, path: (figures.__setitem__(path.name, figure), save(figure, path)))
    _runs_frame().to_csv(tmp_path / "runs.csv", index=False)
    write_report(tmp_path / "runs.csv")
    # Fig. 3: one curve, FPS = 1000 / mean frame time (0.2 ms per evaluation + 0.5 ms).
    axes = figures["fig3_fps.png"].axes[0]
    (curve,) = axes.get_lines()
    np.testing.assert_array_equal(curve.get_xdata(), [500, 1500, 5000])
    np.testing.assert_allclose(curve.get_ydata(), [1000 / 100.5, 1000 / 300.5, 1000 / 1000.5])
    assert (axes.get_xlabel(), axes.get_ylabel()) == ("evaluations per frame", "FPS")
    # Raw front: every configuration, linked in time order; errors 61.5, 46.5, 41.5 mm (mean of
    # sequences and seeds); the recommendation circles ev1500.
    axes = figures["pareto_time_error.png"].axes[0]
    (front,) = [line for line in axes.get_lines() if line.get_label() == "Pareto front"]
    np.testing.assert_allclose(front.get_xdata(), [100.5, 300.5, 1000.5])
    np.testing.assert_allclose(front.get_ydata(), [61.5, 46.5, 41.5])
    (recommended,) = [c for c in axes.collections if c.get_label() == "recommended"]
    np.testing.assert_allclose(recommended.get_offsets(), [[300.5, 46.5]])
    assert (axes.get_xlabel(), axes.get_ylabel()) == ("time per frame (ms)", "mean error (mm)")
    # Fig. 4: on ranks, (time rank, error rank) = (1, 3), (2, 2), (3, 1).
    axes = figures["fig4_pareto_ranks.png"].axes[0]
    (front,) = [line for line in axes.get_lines() if line.get_label() == "Pareto front"]
    np.testing.assert_allclose(np.c_[front.get_xdata(), front.get_ydata()], [[1, 3], [2, 2], [3, 1]])
    (recommended,) = [c for c in axes.collections if c.get_label() == "recommended"]
    np.testing.assert_allclose(recommended.get_offsets(), [[2, 2]])


def test_the_recommendation_is_the_euclidean_nearest_to_utopia():
    # Scaled: (0, 1), (0.1, 0.8), (0.5, 0.45), (1, 0). Euclidean distances 1, 0.806, 0.673, 1:
    # the third. (The L1 distance would pick the second: 0.9 < 0.95.)
    points = np.array([[100.0, 30.0], [101.0, 28.0], [105.0, 24.5], [110.0, 20.0]])
    assert recommend(points, pareto_front(points)) == 2


# -- the paper's grid: 6 sequences x 4 evaluations x 3 vertex counts x 2 searches x 3 seeds ----------

PAPER_EVALUATIONS = (500, 1500, 3000, 5000)
PAPER_VERTICES = (27393, 20544, 13695)
# Mean errors (mm) by hand, [evaluations][vertices]: flat improves with evaluations and vertices;
# the hierarchical search is best at 1500 and worse beyond, so its ranks run in another order.
FLAT_MM = [[50, 62, 74], [40, 52, 64], [30, 42, 54], [20, 32, 44]]
HIERARCHICAL_MM = [[25, 27, 29], [20, 22, 24], [30, 32, 34], [35, 37, 39]]
MS_PER_EVALUATION = {27393: 0.2, 20544: 0.15, 13695: 0.14}


def _paper_grid_frame() -> pd.DataFrame:
    """runs.csv of the paper's grid with hand-made figures: every sequence adds the same offset
    (0-5 mm) to every configuration and the seeds add -1, 0, +1 (mm, and ms), so that the ranks
    within every sequence, and the means over seeds, are those of the tables above. Frame time:
    10 ms plus MS_PER_EVALUATION per evaluation, times 0.6 for the hierarchical search."""
    rows = []
    for seed in (0, 1, 2):
        for s, sequence in enumerate(["S1_Gestures", "S1_Walking", "S2_Gestures", "S2_Walking", "S3_Gestures", "S3_Walking"]):
            for v, vertices in enumerate(PAPER_VERTICES):
                for e, evaluations in enumerate(PAPER_EVALUATIONS):
                    for search, errors, factor in (("flat", FLAT_MM, 1.0), ("hierarchical", HIERARCHICAL_MM, 0.6)):
                        frame_ms = 10 + factor * evaluations * MS_PER_EVALUATION[vertices] + (seed - 1)
                        rows.append({
                            "sequence": sequence, "vertices": vertices, "evaluations": evaluations,
                            "strategy": "threads-simd", "seed": seed, "frames": 60,
                            "mean_error_mm": errors[e][v] + s + (seed - 1), "eval_ms_per_frame": 0.8 * frame_ms,
                            "frame_ms_per_frame": frame_ms, "fps": 1000 / frame_ms, "status": "complete",
                            "tracker.search": search, "run_folder": "", "message": "",
                        })  # fmt: skip
    return _check_invariants(pd.DataFrame(rows))


def _column(vertices: int, evaluations: int) -> str:
    return f"ev{evaluations} v{vertices}"


def test_the_paper_grid_is_reported_per_search_with_twelve_configurations_each(tmp_path):
    _paper_grid_frame().to_csv(tmp_path / "runs.csv", index=False)
    report = write_report(tmp_path / "runs.csv")
    order = [_column(v, e) for v in PAPER_VERTICES for e in PAPER_EVALUATIONS]  # the paper's column order
    for search, errors in (("flat", FLAT_MM), ("hierarchical", HIERARCHICAL_MM)):
        folder = tmp_path / "report" / search
        table = pd.read_csv(folder / "table3_errors.csv", index_col="sequence")
        assert list(table.columns) == order and len(table) == 6 + 2  # sequences, average, rank
        # average over sequences: the table's figure plus the mean sequence offset, 2.5 mm
        expected = [errors[PAPER_EVALUATIONS.index(e)][PAPER_VERTICES.index(v)] + 2.5 for v in PAPER_VERTICES
                    for e in PAPER_EVALUATIONS]  # fmt: skip
        np.testing.assert_allclose(table.loc["average"], expected)
        # every sequence orders the 12 configurations alike: rank = place in the sorted errors
        ranks = pd.Series(expected, index=order).rank()
        np.testing.assert_allclose(table.loc["rank"], ranks[order])
        text = (folder / "report.md").read_text()
        assert text.startswith(f"# Sweep report: tracker.search = {search}\n")
        assert "tracker.search=" not in text
        # 12 treatments in full agreement over 6 blocks: chi-square = n (k - 1) = 66, df 11
        assert "Friedman test on the errors: chi-square = 66.000 (df = 11)" in text
        assert "| vertices | evaluations | threads-simd ms | threads-simd FPS |" in text
        for name in ("times.csv", "pareto.csv", "fig3_fps.png", "pareto_time_error.png", "fig4_pareto_ranks.png"):
            assert (folder / name).stat().st_size > 0
    # Raw fronts, worked out from the tables: flat, the three 500s then 27393 vertices at every
    # budget; hierarchical, 500 and 1500 at every vertex count. Scaled to [0, 1] over each
    # search's 12 configurations, ev1500 v27393 (flat: 0.445 from utopia) and ev1500 v20544
    # (hierarchical: 0.197) are nearest.
    flat = pd.read_csv(tmp_path / "report" / "flat" / "pareto.csv", index_col=0)
    assert sorted(flat.index[flat["front_raw"]]) == sorted(
        [_column(v, 500) for v in PAPER_VERTICES] + [_column(27393, e) for e in (1500, 3000, 5000)]
    )
    assert flat.index[flat["recommended_raw"]].tolist() == ["ev1500 v27393"]
    hierarchical = pd.read_csv(tmp_path / "report" / "hierarchical" / "pareto.csv", index_col=0)
    assert sorted(hierarchical.index[hierarchical["front_raw"]]) == sorted(
        _column(v, e) for v in PAPER_VERTICES for e in (500, 1500)
    )
    assert hierarchical.index[hierarchical["recommended_raw"]].tolist() == ["ev1500 v20544"]
    # The top report: both searches side by side, and one front over all 24 configurations,
    # where the hierarchical search's six dominate (flat's best, 20 mm, takes 1010 ms against
    # 190 ms); scaled over all 24, ev500 v27393 hierarchical is nearest to utopia (0.094).
    text = report.read_text()
    assert report == tmp_path / "report" / "report.md"
    assert "[tracker.search = flat](flat/report.md)" in text and "[tracker.search = hierarchical](hierarchical/report.md)" in text
    assert "| configuration | flat mm | flat ms/frame | hierarchical mm | hierarchical ms/frame |" in text
    # On ranks the hierarchical front is (time, error) (1, 6) .. (6, 1): (3, 4) and (4, 3) tie for
    # the nearest, and the tie goes to the faster, ev500 v27393.
    assert "Recommended: on raw means **ev1500 v20544**, on ranks (Fig. 4) **ev500 v27393**." in text
    assert "| ev1500 v27393 | 42.5 | 310.0 | 22.5 | 190.0 |" in text
    groups = pd.read_csv(tmp_path / "report" / "groups.csv", index_col="configuration")
    assert len(groups) == 24
    assert sorted(groups.index[groups["front_raw"]]) == sorted(
        f"{_column(v, e)} tracker.search=hierarchical" for v in PAPER_VERTICES for e in (500, 1500)
    )
    assert groups.index[groups["recommended_raw"]].tolist() == ["ev500 v27393 tracker.search=hierarchical"]


def test_the_paper_grid_figures_show_each_search_alone(tmp_path, monkeypatch):
    from mmocap import report

    figures = {}
    save = report._save
    monkeypatch.setattr(report, "_save", lambda figure, path: (figures.__setitem__(f"{path.parent.name}/{path.name}", figure),
                                                               save(figure, path)))  # fmt: skip
    _paper_grid_frame().to_csv(tmp_path / "runs.csv", index=False)
    write_report(tmp_path / "runs.csv")
    for search, factor in (("flat", 1.0), ("hierarchical", 0.6)):
        # Fig. 3: one line per vertex count, four budgets each, FPS = 1000 / (10 + factor x ms per evaluation)
        lines = figures[f"{search}/fig3_fps.png"].axes[0].get_lines()
        assert [line.get_label() for line in lines] == [f"threads-simd, {v} vertices" for v in PAPER_VERTICES]
        for line, vertices in zip(lines, PAPER_VERTICES):
            np.testing.assert_array_equal(line.get_xdata(), PAPER_EVALUATIONS)
            expected = [1000 / (10 + factor * e * MS_PER_EVALUATION[vertices]) for e in PAPER_EVALUATIONS]
            np.testing.assert_allclose(line.get_ydata(), expected)
        # Fig. 4: the 12 configurations of this search only
        axes = figures[f"{search}/fig4_pareto_ranks.png"].axes[0]
        points = [c for c in axes.collections if c.get_label().endswith("vertices")]
        assert sum(len(c.get_offsets()) for c in points) == 12
    assert not [name for name in figures if name.startswith("report/")]  # none at the top, where both searches meet


def test_a_sweep_with_one_search_keeps_one_report(tmp_path):
    frame = _paper_grid_frame()
    frame[frame["tracker.search"] == "flat"].to_csv(tmp_path / "runs.csv", index=False)
    text = write_report(tmp_path / "runs.csv").read_text()
    assert "Friedman test on the errors: chi-square = 66.000 (df = 11)" in text
    assert not (tmp_path / "report" / "flat").exists() and not (tmp_path / "report" / "groups.csv").exists()
