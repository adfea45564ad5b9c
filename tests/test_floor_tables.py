"""scripts/floor_tables.py: the error-floor study's tables come from the committed runs and cannot drift.

The page's floor section is checked by tests/test_paper_tables.py (the same values); here the
study's own tables (results/floor/floor.md), its design and its refusals. The mutants
``floor-*`` of scripts/mutants.py edit a marker row and an errors.csv row of a floor run.
"""

from __future__ import annotations

from pathlib import Path

import pandas as pd
import pytest
from script_modules import load_script

from mmocap.errors import MmocapError

ROOT = Path(__file__).resolve().parent.parent
RESULTS = ROOT / "results"

floor_tables = load_script("floor_tables")


@pytest.fixture(scope="module")
def runs():
    return floor_tables.load_runs()


def test_the_committed_floor_tables_are_what_the_runs_give():
    assert floor_tables.main(["--check"]) == 0, "results/floor/floor.md is stale: run python scripts/floor_tables.py"


def test_the_aims_cell_and_the_knobs_hold_all_eighteen_sequence_seed_blocks(runs):
    kept = floor_tables.common_blocks(runs)
    at_1500 = kept[kept["evaluations"] == 1500].groupby(["search", "knobs", "vertices"])
    assert (at_1500.size() == 18).all()
    # At every budget the compared cells hold the same blocks, and at least two seeds' worth.
    for _, at_budget in kept.groupby("evaluations"):
        blocks = {key: frozenset(zip(cell["sequence"], cell["seed"])) for key, cell in at_budget.groupby(["search", "knobs"])}
        assert len(set(blocks.values())) == 1 and len(next(iter(blocks.values()))) >= 12
    both = runs[runs["knobs"] == "both"]
    assert sorted(both[both["vertices"] == 27393]["evaluations"].unique()) == [500, 1500, 3000, 5000]
    assert set(runs[runs["evaluations"] == 1500]["knobs"]) == {"none", "subject", "calibration", "both",
                                                               "none, other machine"}


def test_a_run_without_its_marker_rows_is_refused(tmp_path):
    (tmp_path / "floor").mkdir()
    for name in ("floor/all", "floor/knobs", "paper"):
        (tmp_path / name).symlink_to(RESULTS / name)
    markers = pd.read_csv(RESULTS / "floor" / "markers.csv")
    first = markers["run"].iloc[0]
    markers[markers["run"] != first].to_csv(tmp_path / "floor" / "markers.csv", index=False)
    with pytest.raises(MmocapError, match="no marker error for every frame"):
        floor_tables.load_runs(tmp_path)


def test_the_signed_rank_test_is_scipys_two_sided_exact_one():
    # Eight pairs, every difference positive: the exact two-sided p is 2 / 2**8.
    a = pd.Series([3.0, 4, 5, 6, 7, 8, 9, 10])
    assert floor_tables.wilcoxon_p(a, a - pd.Series([0.1, 0.2, 0.3, 0.4, 0.5, 0.6, 0.7, 0.8])) == pytest.approx(2 / 256)
