"""The sweep report written whole: report.md, its tables and figures, from hand-made runs.csv files."""

import numpy as np
import pandas as pd
import pytest

from mmocap.report import write_report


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
                })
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
    ))
    pd.concat([frame, fast]).to_csv(tmp_path / "runs.csv", index=False)
    text = write_report(tmp_path).read_text()
    assert "| sequence | ev500 v13695 threads-simd | ev500 v13695 cuda | ev1500 v13695 threads-simd |" in text
    assert "| vertices | evaluations | threads-simd ms | threads-simd FPS | cuda ms | cuda FPS |" in text
    assert "| 13695 | 500 | 100.5 (90.5) | 9.95 | 10.1 (9.0) | 99.50 |" in text
    # equal errors, cuda 10x faster: only the cuda configurations are on the raw front
    pareto = pd.read_csv(tmp_path / "report" / "pareto.csv", index_col=0)
    assert pareto.index[pareto["front_raw"]].tolist() == [f"ev{e} v13695 cuda" for e in (500, 1500, 5000)]


def test_report_figures_show_the_fps_the_front_and_the_recommendation(tmp_path, monkeypatch):
    from mmocap.report import figures as report_figures

    figures = {}
    save = report_figures.save_figure
    monkeypatch.setattr(report_figures, "save_figure", lambda figure, path: (figures.__setitem__(path.name, figure),
                                                                             save(figure, path)))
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


def test_the_report_reads_runs_csv_without_the_sweep_runner():
    # The column names live in mmocap.runs_columns; the report's modules import each other one way only.
    import subprocess
    import sys

    code = (
        "import sys, mmocap.report.groups, mmocap.report.writer; "
        "print([m for m in ('mmocap.sweep', 'mmocap.track', 'dask') if m in sys.modules])"
    )
    assert subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout.strip() == "[]"
