"""scripts/paper_tables.py writes docs/paper.md from the run folders and the paper's numbers, and the page cannot drift.

The drift test rebuilds runs.csv and the report from the committed run folders (run.json,
errors.csv, poses.csv) and the page from them and results/paper/paper_numbers.yaml; the mutants
of scripts/mutants.py (``paper-*``) edit a number of the page, of that file, of a run.json and of
an errors.csv row, and this module must fail on each.
"""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
import yaml
from script_modules import load_script

from mmocap.errors import MmocapError

ROOT = Path(__file__).resolve().parent.parent
PAGE = ROOT / "docs" / "paper.md"
PUBLISHED = ROOT / "results" / "paper"

paper_tables = load_script("paper_tables")


@pytest.fixture(scope="module")
def published():
    """(page, problems, values) as the committed run folders and the paper's numbers give them."""
    return paper_tables.build(PUBLISHED, PAGE.parent)


def test_the_published_page_runs_csv_and_report_are_what_the_run_folders_give(published):
    page, problems, _ = published
    assert problems == []
    assert page == PAGE.read_text(), "docs/paper.md is stale or edited: run python scripts/paper_tables.py"


def test_the_published_page_shows_what_the_runs_hold(published):
    # Figures worked out from the committed files by other means than the script's.
    _, _, values = published
    details = paper_tables.rebuild_runs(PUBLISHED)[1]
    resumed = details[details["resumed_from"] > 0]
    assert sorted(resumed["run"]) == ["S1_Gestures__ev500__v27393__s1__threads-simd__arm-flat-cmaes",
                                      "S1_Walking__ev5000__v13695__s1__threads-simd__arm-flat-cmaes"]
    # The resumed run's Table 1 cell over all frames: its 60 poses.csv rows instead of its run.json.
    cell = details[(details["arm"] == "flat-cmaes") & (details["vertices"] == 13695) & (details["evaluations"] == 5000)]
    walk = PUBLISHED / "runs" / "S1_Walking__ev5000__v13695__s1__threads-simd__arm-flat-cmaes"
    all_frames = pd.read_csv(walk / "poses.csv")["frame_ms"]
    assert len(all_frames) == 60
    mean = (cell["frame"].sum() - json.loads((walk / "run.json").read_text())["summary"]["frame_ms_per_frame"]
            + all_frames.mean()) / len(cell)
    assert f"is 943 ms above and {mean:.0f} over all frames" in values["resumed"] and f"{mean:.0f}" == "966"
    # The masks' time per frame, from every run.json: 0.9-1.3 ms over the configurations.
    masks = [json.loads(p.read_text())["summary"]["masks_ms_per_frame"] for p in (PUBLISHED / "runs").glob("*/run.json")]
    assert 0.5 < min(masks) and values["masks"] == "0.9-1.3"


def test_the_papers_own_numbers_give_its_tables_and_claims():
    values = paper_tables.paper_values(paper_tables.load_paper_numbers(PUBLISHED / "paper_numbers.yaml"))
    # Table 3's averages at 1500 / 3000 / 5000 evaluations: 49.9 / 55.2 / 58.5, 44.9 / 49.2 / 54.6 and
    # 44.1 / 49.0 / 50.0 mm, so the meshes differ by 8.6, 9.7 and 5.9 mm.
    assert values["paper_vertex_spread"] == "5.9-9.7" and values["paper_at_recommended"] == "49.9 / 55.2 / 58.5"
    assert values["paper_recommended"] == "1500 evaluations with 27,393 vertices"
    assert values["paper_rank_recommended"].endswith("the paper's choice")
    # Table 1's speed-ups: naive / strategy, as printed (27393 vertices, 500 evaluations, CPU SSE: 2061 / 1080).
    assert "| 27393 | 500 | frame | 2061 | 1080 (1.9×) | 638 (3.2×) | 332 (6.2×) | 90 (22.9×) |" in values["paper_table1"]


def test_an_edited_paper_number_changes_the_page(published, tmp_path):
    page, _, values = published
    numbers = yaml.safe_load((PUBLISHED / "paper_numbers.yaml").read_text())
    numbers["table3"]["errors_m"]["S1 walking"][1] = 0.0468  # the paper prints 0.0486
    (tmp_path / "numbers.yaml").write_text(yaml.safe_dump(numbers))
    edited = values | paper_tables.paper_values(paper_tables.load_paper_numbers(tmp_path / "numbers.yaml"))
    assert paper_tables.render(paper_tables.TEMPLATE.read_text(), edited) != page


def test_paper_numbers_of_the_wrong_shape_are_one_line(tmp_path):
    numbers = yaml.safe_load((PUBLISHED / "paper_numbers.yaml").read_text())
    numbers["table3"]["friedman_ranks"] = numbers["table3"]["friedman_ranks"][:11]
    (tmp_path / "numbers.yaml").write_text(yaml.safe_dump(numbers))
    with pytest.raises(MmocapError, match=r"numbers.yaml: table3.friedman_ranks: 11 values, not one per configuration \(12\)"):
        paper_tables.load_paper_numbers(tmp_path / "numbers.yaml")


def test_an_unknown_placeholder_is_one_line():
    with pytest.raises(MmocapError, match=r"line 2: no value \{\{nothing\}\}"):
        paper_tables.render("one\n{{nothing}}\n", {})


# -- the run folders against runs.csv: a copy of the published sweep, one file edited -------------------

RUN = "S1_Gestures__ev1500__v13695__s0__threads-simd__arm-default"


@pytest.fixture
def sweep_copy(tmp_path):
    shutil.copy(PUBLISHED / "runs.csv", tmp_path / "runs.csv")
    shutil.copytree(PUBLISHED / "runs", tmp_path / "runs")
    return tmp_path


def _line_of(run: str) -> int:
    return int(np.flatnonzero(pd.read_csv(PUBLISHED / "runs.csv")["run_folder"] == f"runs/{run}")[0]) + 2


def test_the_copy_agrees_with_its_runs_csv(sweep_copy):
    assert paper_tables.runs_csv_differences(paper_tables.rebuild_runs(sweep_copy)[0], sweep_copy) == []


def test_an_edited_run_json_time_is_found(sweep_copy):
    path = sweep_copy / "runs" / RUN / "run.json"
    record = json.loads(path.read_text())
    record["summary"]["frame_ms_per_frame"] += 10.0
    path.write_text(json.dumps(record))
    differences = paper_tables.runs_csv_differences(paper_tables.rebuild_runs(sweep_copy)[0], sweep_copy)
    assert len(differences) == 1 and differences[0].startswith(f"runs.csv line {_line_of(RUN)}, frame_ms_per_frame: ")


def test_an_edited_errors_row_is_found(sweep_copy):
    # The row's error and its joints edited alike (so the row is consistent): the run's mean moves.
    path = sweep_copy / "runs" / RUN / "errors.csv"
    errors = pd.read_csv(path)
    errors.iloc[3, 1:] += 1.0
    errors.to_csv(path, index=False)
    differences = paper_tables.runs_csv_differences(paper_tables.rebuild_runs(sweep_copy)[0], sweep_copy)
    assert len(differences) == 1 and differences[0].startswith(f"runs.csv line {_line_of(RUN)}, mean_error_mm: ")


def test_an_errors_row_whose_error_is_not_its_joints_mean_is_refused(sweep_copy):
    path = sweep_copy / "runs" / RUN / "errors.csv"
    errors = pd.read_csv(path)
    errors.loc[3, "error_mm"] += 1.0
    errors.to_csv(path, index=False)
    with pytest.raises(MmocapError, match=rf"{RUN}/errors.csv: frame 9: error_mm is not the mean of the joints' errors"):
        paper_tables.rebuild_runs(sweep_copy)


def test_a_folder_without_runs_is_one_line(tmp_path, capsys):
    shutil.copy(PUBLISHED / "paper_numbers.yaml", tmp_path)
    assert paper_tables.main(["--sweep", str(tmp_path), "--page", str(tmp_path / "paper.md"), "--check"]) == 2
    assert capsys.readouterr().err.strip() == (f"error: {tmp_path / 'runs.csv'}: no such file (run mmocap sweep "
                                               "configs/sweep_paper.yaml first)")
    assert not (tmp_path / "paper.md").exists()
