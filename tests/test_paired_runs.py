"""scripts/paired_runs.py: runs against their namesakes made otherwise."""

from __future__ import annotations

import json

import pytest
from script_modules import load_script

paired_runs = load_script("paired_runs")


def _run(folder, error_mm: float, first_mm: float | None = None, status: str = "complete", fitness: float | None = None):
    folder.mkdir(parents=True)
    (folder / "run.json").write_text(json.dumps({"status": status, "summary": {"mean_error_mm": error_mm}}))
    if fitness is not None:
        (folder / "poses.csv").write_text(f"frame,fitness\n1,{fitness - 0.01}\n2,{fitness + 0.01}\n")
    if first_mm is not None:
        _run(folder / "previous-pass", first_mm)


def test_each_run_is_set_against_its_namesake_with_a_sign_test(tmp_path, capsys):
    new, old = tmp_path / "new", tmp_path / "old"
    _run(new / "s0-S1_Gestures", 27.1, 42.8)
    _run(old / "s0-S1_Gestures", 30.0, 44.3)
    _run(new / "s0-S3_Gestures", 150.0, 140.0)
    _run(old / "s0-S3_Gestures", 144.9, 136.7)
    _run(new / "s1-S2_Gestures", 14.0, 25.0)
    _run(old / "s1-S2_Gestures", 14.6, 25.5)
    _run(new / "only-new", 10.0)  # no namesake: left out
    _run(new / "unfinished", 10.0, status="running")
    _run(old / "unfinished", 12.0)
    paired_runs.main([str(new), str(old), "--names", "transferred", "filled", "--out", str(tmp_path / "t.md")])
    lines = (tmp_path / "t.md").read_text().splitlines()
    assert lines[0] == "| run | filled mm | transferred mm | difference mm | filled, first pass mm | transferred, first pass mm |"
    assert lines[2] == "| s0-S1_Gestures | 30.0 | 27.1 | -2.9 | 44.3 | 42.8 |"
    assert len(lines) == 2 + 3 + 3 + 2  # three pairs, their summary rows, the sign test
    assert lines[-1].endswith("better in 2, worse in 1, two-sided p = 1")
    assert "unfinished: not finished in both sets; left out" in capsys.readouterr().err


def test_sets_without_a_pair_are_refused(tmp_path):
    _run(tmp_path / "new" / "a", 10.0)
    (tmp_path / "old").mkdir()
    with pytest.raises(SystemExit, match="no run folder of .* has a finished namesake"):
        paired_runs.main([str(tmp_path / "new"), str(tmp_path / "old")])


def test_the_run_of_lower_mean_fitness_is_what_tracking_both_ways_would_keep(tmp_path):
    new, old = tmp_path / "new", tmp_path / "old"
    _run(new / "a", 20.0, fitness=0.07)  # the new way fits better and is better
    _run(old / "a", 30.0, fitness=0.08)
    _run(new / "b", 75.0, fitness=0.092)  # the old way fits better and is better
    _run(old / "b", 51.0, fitness=0.086)
    _run(new / "c", 40.0, fitness=0.09)  # the new way fits better but is worse
    _run(old / "c", 35.0, fitness=0.10)
    paired_runs.main([str(new), str(old), "--fitness", "--out", str(tmp_path / "t.md")])
    lines = (tmp_path / "t.md").read_text().splitlines()
    assert lines[0].endswith("| old fitness | new fitness | lower fitness mm |")
    assert lines[2] == "| a | 30.0 | 20.0 | -10.0 | 0.08000 | 0.07000 | 20.0 |"
    assert lines[3].endswith("| 51.0 |") and lines[4].endswith("| 40.0 |")
    assert lines[5] == "| **mean** | 38.7 | 45.0 | | | | 37.0 |"
    assert lines[-1] == "The run of lower mean fitness is the one of lower error in 2 of 3 pairs"
