"""scripts/refinement_gain.py: refined runs against their own first passes."""

from __future__ import annotations

import json

import pytest
from script_modules import load_script

refinement_gain = load_script("refinement_gain")


def _run(folder, root: str, first_mm: float, refined_mm: float):
    for path, error, iou in ((folder, refined_mm, 0.85), (folder / "previous-pass", first_mm, 0.5)):
        path.mkdir(parents=True)
        record = {"status": "complete", "config": {"sequence": {"root": root}},
                  "summary": {"mean_error_mm": error, "iou_mean": iou}}
        (path / "run.json").write_text(json.dumps(record))
    return folder


def test_each_refined_run_is_set_against_its_first_pass_with_a_sign_test(tmp_path, capsys):
    runs = [_run(tmp_path / "a", "data/sequences/recordings/S1_Gestures", 44.3, 30.0),
            _run(tmp_path / "b", "data/sequences-seed1/recordings/S1_Gestures", 80.0, 72.9),
            _run(tmp_path / "c", "data/sequences-seed2/recordings/S3_Gestures", 136.7, 143.7)]
    refinement_gain.main([str(r) for r in runs] + ["--out", str(tmp_path / "gain.md")])
    lines = (tmp_path / "gain.md").read_text().splitlines()
    assert lines[2] == "| sequences/S1_Gestures | 44.3 | 30.0 | -14.3 | 0.500 | 0.850 |"
    assert lines[3].startswith("| sequences-seed1/S1_Gestures | 80.0 | 72.9 | -7.1 |")  # the seeds' sequences apart
    assert lines[5] == "| **mean** | 87.0 | 82.2 | | | |" and lines[7] == "| worst run | 136.7 | 143.7 | | | |"
    assert lines[-1].endswith("better in 2, worse in 1, two-sided p = 1")
    assert capsys.readouterr().out.splitlines() == lines


def test_a_run_that_was_not_refined_is_refused(tmp_path):
    plain = tmp_path / "plain"
    plain.mkdir()
    with pytest.raises(SystemExit, match="no previous-pass/run.json; is this a refined run"):
        refinement_gain.main([str(plain)])
