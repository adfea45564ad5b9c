"""scripts/compare_arms.py: a sweep's arms against a reference arm, from runs.csv and run.json."""

from __future__ import annotations

import json
from pathlib import Path

import pandas as pd
import pytest
from script_modules import load_script

compare_arms = load_script("compare_arms")

# arm -> errors (mm) of (S1_Walking seed 0, seed 1, S2_Walking seed 0, seed 1), optimiser ms a frame
ARMS = {"full": ((30, 32, 28, 40), 90.0), "diagonal": ((20, 21, 19, 41), 80.0), "lean": ((25, 24, 27, 30), 40.0)}


def _fake_sweep(tmp_path: Path, missing: tuple[str, str, int] | None = None) -> Path:
    rows = []
    for arm, (errors, optimizer_ms) in ARMS.items():
        cells = zip([("S1_Walking", 0), ("S1_Walking", 1), ("S2_Walking", 0), ("S2_Walking", 1)], errors)
        for (sequence, seed), error in cells:
            folder = f"runs/{sequence}__s{seed}__arm-{arm}"
            status = "failed" if missing == (arm, sequence, seed) else "complete"
            summary = {"fitness_ms_per_frame": 300.0, "optimizer_ms_per_frame": optimizer_ms, "other_ms_per_frame": 5.0,
                       "frame_ms_per_frame": 300.0 + optimizer_ms + 5.0}
            # The sweep's row: a refined arm (lean here) tracked every frame twice.
            passes = 2 if arm == "lean" else 1
            rows.append({"sequence": sequence, "seed": seed, "arm": arm, "mean_error_mm": error, "status": status,
                         "frame_ms_per_frame": passes * summary["frame_ms_per_frame"], "run_folder": folder})
            (tmp_path / folder).mkdir(parents=True)
            (tmp_path / folder / "run.json").write_text(json.dumps({"summary": summary}))
    pd.DataFrame(rows).to_csv(tmp_path / "runs.csv", index=False)
    return tmp_path


def test_arms_are_compared_run_by_run_with_the_reference(tmp_path):
    table = compare_arms.load_arm_runs(_fake_sweep(tmp_path))
    accuracy, test = compare_arms.accuracy_table(table, "full")
    lines = {line.split(" | ")[0].strip("| *"): line for line in accuracy.splitlines()}
    # S2_Walking: mean over its two seeds, per arm in the sweep's order
    assert lines["S2_Walking"] == "| S2_Walking | 34.0 | 30.0 | 28.5 |"
    assert lines["worst run"] == "| worst run | 40.0 | 41.0 | 30.0 |"
    # diagonal beats full on three runs of four (41 > 40 on the last), lean on all four
    assert lines["runs better than full"] == "| runs better than full |  | 3 of 4 | 4 of 4 |"
    assert lines["median difference to full"] == "| median difference to full |  | -9.5 | -6.5 |"
    friedman, *signs = test.splitlines()
    assert friedman.startswith("Friedman test over the 3 arms (2 sequences")
    assert signs == ["Sign test of diagonal against full over the paired runs: better in 3, worse in 1, two-sided p = 0.62",
                     "Sign test of lean against full over the paired runs: better in 4, worse in 0, two-sided p = 0.12"]


def test_two_arms_get_the_sign_test_over_their_paired_runs(tmp_path):
    # Friedman's test cannot compare two arms; their paired runs can: lean beats full in 4 of 4,
    # two-sided p = 2 / 2**4.
    table = compare_arms.load_arm_runs(_fake_sweep(tmp_path))
    _, test = compare_arms.accuracy_table(table[table["arm"] != "diagonal"], "full")
    assert test == ("Sign test of lean against full over the paired runs: "
                    "better in 4, worse in 0, two-sided p = 0.12")


def test_the_time_table_gives_each_arms_share_of_the_frame(tmp_path):
    table = compare_arms.load_arm_runs(_fake_sweep(tmp_path))
    rows = {line.split(" | ")[0].strip("| "): line for line in compare_arms.time_table(table).splitlines()}
    # (40 + 5) / 345 of the frame
    # the last pass's split, and the frame over both passes
    assert rows["lean"] == "| lean | 4 | 300.0 | 40.0 | 5.0 | 345.0 | 13.0 % | 690.0 |"
    assert rows["full"] == "| full | 4 | 300.0 | 90.0 | 5.0 | 395.0 | 24.1 % | 395.0 |"
    # Without a refined arm the column would repeat the frame's: it is left out.
    plain = compare_arms.time_table(table[table["arm"] != "lean"])
    assert "every pass" not in plain and "| full | 4 | 300.0 | 90.0 | 5.0 | 395.0 | 24.1 % |" in plain.splitlines()


def test_a_run_missing_from_an_arm_leaves_that_pair_out(tmp_path):
    table = compare_arms.load_arm_runs(_fake_sweep(tmp_path, missing=("diagonal", "S2_Walking", 1)))
    accuracy, _ = compare_arms.accuracy_table(table, "full")
    assert "| runs better than full |  | 3 of 3 | 4 of 4 |" in accuracy


def test_a_refined_runs_previous_pass_is_an_arm_of_its_own(tmp_path):
    folder = _fake_sweep(tmp_path)
    for run in pd.read_csv(folder / "runs.csv").query("arm == 'lean'").itertuples():
        previous = folder / run.run_folder / "previous-pass"
        previous.mkdir()
        summary = json.loads((folder / run.run_folder / "run.json").read_text())["summary"]
        record = {"status": "complete" if run.seed == 0 else "running", "summary": {**summary, "mean_error_mm": 50.0}}
        (previous / "run.json").write_text(json.dumps(record))
    assert set(compare_arms.load_arm_runs(folder)["arm"]) == set(ARMS)  # only when asked for
    table = compare_arms.load_arm_runs(folder, previous_passes=True)
    first = table[table["arm"] == "lean (first pass)"]
    assert list(first["seed"]) == [0, 0] and (first["error"] == 50.0).all()  # a pass still running does not count


def test_an_unknown_reference_arm_is_one_clear_error(tmp_path, monkeypatch):
    _fake_sweep(tmp_path)
    monkeypatch.setattr("sys.argv", ["compare_arms.py", str(tmp_path), "--against", "paper"])
    with pytest.raises(SystemExit) as exit_info:
        compare_arms.main()
    assert str(exit_info.value) == "error: --against paper: no such arm; the arms are full, diagonal, lean"
