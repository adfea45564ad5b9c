"""scripts/tracking_tables.py writes docs/tracking.md's measured figures from the committed sweeps, and they cannot drift."""

from __future__ import annotations

import json
from pathlib import Path

import pandas as pd
import pytest
from script_modules import load_script

from mmocap.errors import MmocapError

ROOT = Path(__file__).resolve().parent.parent

tracking_tables = load_script("tracking_tables")


def test_the_published_page_holds_what_the_committed_sweeps_give(capsys):
    assert tracking_tables.main(["--check"]) == 0, capsys.readouterr().err


def test_the_default_block_pairs_the_runs_of_one_sequence_and_seed():
    # From runs.csv alone: at 1500 evaluations and 27,393 vertices the default beats the paper's
    # search in every one of the 18 (sequence, seed) pairs.
    runs = pd.read_csv(ROOT / "results" / "paper" / "runs.csv")
    runs = runs[(runs["evaluations"] == 1500) & (runs["vertices"] == 27393)]
    errors = runs.pivot_table(index=["sequence", "seed"], columns="arm", values="mean_error_mm")
    assert len(errors) == 18 and (errors["default"] < errors["flat-cmaes"]).all()
    block = tracking_tables.default_block()
    assert "the default against flat CMA-ES over the paired runs: better in 18, worse in 0" in block
    assert f"| **flat PSO from a constant-velocity start (the default)** | {errors['default'].mean():.1f} |" in block


def test_blocks_are_replaced_and_nothing_else(tmp_path):
    a, b = ("<!-- generated:a -->\n", "<!-- /generated:a -->\n"), ("<!-- generated:b -->\n", "<!-- /generated:b -->\n")
    page = f"intro 1\n{a[0]}old\ntext\n{a[1]}middle 2\n{b[0]}{b[1]}"
    filled = tracking_tables.fill_blocks(page, {"a": "new", "b": "\n| x |\n"})
    assert filled == f"intro 1\n{a[0]}new\n{a[1]}middle 2\n{b[0]}| x |\n{b[1]}"
    assert tracking_tables.fill_blocks(filled, {"a": "new", "b": "| x |"}) == filled


@pytest.mark.parametrize(
    ("page", "message"),
    [
        ("<!-- generated:a -->\n<!-- /generated:a -->\n", "block <!-- generated:b --> is missing"),
        ("<!-- generated:a -->\n<!-- /generated:a -->\n<!-- generated:b -->\n", "block <!-- generated:b --> has no end marker"),
        ("<!-- generated:a -->\n<!-- /generated:a -->\n<!-- generated:b -->\n<!-- /generated:b -->\n<!-- generated:c -->\n",
         "block <!-- generated:c --> is not filled"),
    ],
)
def test_a_block_missing_or_unknown_is_one_line(page, message):
    with pytest.raises(MmocapError, match=message):
        tracking_tables.fill_blocks(page, {"a": "x", "b": "y"})


def test_a_sweep_run_on_two_machines_is_refused(tmp_path):
    for name, cpu in (("one", "AMD EPYC"), ("two", "Intel(R) Xeon(R) Processor")):
        (tmp_path / "runs" / name).mkdir(parents=True)
        (tmp_path / "runs" / name / "run.json").write_text(json.dumps({"machine": {"cpu": cpu, "cores": 2}}))
    with pytest.raises(MmocapError, match="the runs name 2 machines, not one"):
        tracking_tables.machine(tmp_path)
    (tmp_path / "runs" / "two" / "run.json").write_text(json.dumps({"machine": {"cpu": "AMD EPYC", "cores": 2}}))
    assert tracking_tables.machine(tmp_path) == "AMD EPYC, 2 cores"


def test_the_lean_sweeps_committed_report_is_what_its_runs_give(tmp_path):
    from mmocap.report import write_report

    lean = ROOT / "results" / "sweeps" / "cmaes_lean"
    write_report(lean, tmp_path / "report")

    def texts(folder: Path) -> list[Path]:
        return sorted(p.relative_to(folder) for p in folder.rglob("*") if p.suffix in (".csv", ".md"))

    names = texts(lean / "report")
    assert names == texts(tmp_path / "report")
    for name in names:
        ours = (tmp_path / "report" / name).read_text().replace(f"`{lean / 'runs.csv'}`", "`results/sweeps/cmaes_lean/runs.csv`")
        assert ours == (lean / "report" / name).read_text(), name
