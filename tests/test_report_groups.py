"""Sweeps reported group by group (one report per search or arm), and group values that cannot be folders."""

import numpy as np
import pandas as pd
import pytest
from test_report import _check_invariants

from mmocap.errors import MmocapError
from mmocap.report import write_report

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
                        })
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
                    for e in PAPER_EVALUATIONS]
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
    from mmocap.report import figures as report_figures

    figures = {}
    save = report_figures.save_figure
    monkeypatch.setattr(report_figures, "save_figure",
                        lambda figure, path: (figures.__setitem__(f"{path.parent.name}/{path.name}", figure),
                                              save(figure, path)))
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


def _two_arms(first: str, second: str) -> pd.DataFrame:
    frame = _paper_grid_frame()
    frame = frame[frame["tracker.search"] == "flat"].drop(columns="tracker.search")
    return pd.concat([frame.assign(arm=first), frame.assign(arm=second)], ignore_index=True)


@pytest.mark.parametrize(("first", "second", "folder"), [("x.y", "x_y", "x_y"), ("paper arm", "paper/arm", "paper_arm")])
def test_group_values_that_would_share_a_folder_are_refused(tmp_path, first, second, folder):
    # One report would be written over the other: one group would vanish from the report.
    _two_arms(first, second).to_csv(tmp_path / "runs.csv", index=False)
    with pytest.raises(MmocapError) as error:
        write_report(tmp_path)
    rows = 6 * 12 * 3  # the first arm's runs: its first line is 2, the second arm's 2 + rows
    assert str(error.value) == (
        f"{tmp_path / 'runs.csv'}: column 'arm': {first!r} (line 2) and {second!r} (line {2 + rows}) would both be "
        f"report folder {folder!r}: rename one of them"
    )
    assert not (tmp_path / "report").exists()


def test_group_values_with_distinct_folders_each_get_theirs(tmp_path):
    # '+' becomes '_' and '-' stays: "a+b" and "a-b" are two folders, both written.
    _two_arms("a+b", "a-b").to_csv(tmp_path / "runs.csv", index=False)
    text = write_report(tmp_path).read_text()
    assert (tmp_path / "report" / "a_b" / "report.md").is_file() and (tmp_path / "report" / "a-b" / "report.md").is_file()
    assert "[arm = a+b](a_b/report.md)" in text and "[arm = a-b](a-b/report.md)" in text


def test_an_empty_group_value_is_refused(tmp_path):
    # Its report would go to report/ itself and be overwritten by the index.
    frame = _two_arms("paper", "ours")
    frame.loc[7, "arm"] = ""
    frame.to_csv(tmp_path / "runs.csv", index=False)
    with pytest.raises(MmocapError) as error:
        write_report(tmp_path)
    assert str(error.value) == (
        f"{tmp_path / 'runs.csv'}: column 'arm': line 9 is empty, but each value of 'arm' gets a report folder of its "
        "name: give that run its arm"
    )
    assert not (tmp_path / "report").exists()


def test_two_group_columns_that_join_into_one_folder_are_refused(tmp_path):
    # (tracker.search, arm) = ("a__b", "c") and ("a", "b__c") both join to "a__b__c".
    frame = _paper_grid_frame()
    frame = frame[frame["tracker.search"] == "flat"]
    first, second = {"tracker.search": "a__b", "arm": "c"}, {"tracker.search": "a", "arm": "b__c"}
    both = pd.concat([frame.assign(**first), frame.assign(**second)], ignore_index=True)
    both.to_csv(tmp_path / "runs.csv", index=False)
    with pytest.raises(MmocapError, match=r"'a__b / c' \(line 2\) and 'a / b__c' \(line 218\) would both be report folder "
                                          r"'a__b__c'"):
        write_report(tmp_path)
