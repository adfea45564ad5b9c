"""scripts/start_choice.py: how the keypoint-free start chose its heading, read from runs made."""

from __future__ import annotations

import json

import numpy as np
import pytest
from script_modules import load_script

from mmocap.body import MARKER_NAMES
from mmocap.datasets.recording import open_recording
from mmocap.first_pose import hip_heading

start_choice = load_script("start_choice")


def _run(folder, recording, heading_deg: float, gap: float):
    folder.mkdir(parents=True)
    choice = {"hypotheses": 8, "frames": 6, "chosen": {"heading_deg": heading_deg, "mean_fitness": 0.2},
              "runner_up": {"heading_deg": (heading_deg + 170.0) % 360.0, "mean_fitness": 0.2 + gap},
              "heading_gap_deg": 170.0, "fitness_gap": gap}
    (folder / "run.json").write_text(json.dumps({"status": "complete", "config": {"sequence": {"root": str(recording)}},
                                                 "start_choice": choice}))


def test_runs_already_made_are_scored_against_their_recordings_truth(tiny_recording, tmp_path):
    truth = open_recording(tiny_recording, keypoints=False).joints[5]
    true_heading = np.degrees(hip_heading(truth, MARKER_NAMES)) % 360.0
    _run(tmp_path / "right" / "previous-pass", tiny_recording, (true_heading + 350.0) % 360.0, 0.03)
    _run(tmp_path / "turned", tiny_recording, (true_heading + 180.0) % 360.0, 0.001)
    out = tmp_path / "choice.md"
    start_choice.main(["--read", str(tmp_path / "right" / "previous-pass"), str(tmp_path / "turned"), "--out", str(out)])
    lines = out.read_text().splitlines()
    assert lines[2] == "| turned | 170 | 0.0010 | 180 |"  # least fitness gap first
    assert lines[3] == "| right/previous-pass | 170 | 0.0300 | 10 |"


def test_a_run_without_a_start_choice_is_named(tmp_path):
    (tmp_path / "run").mkdir()
    (tmp_path / "run" / "run.json").write_text(json.dumps({"status": "complete"}))
    with pytest.raises(SystemExit, match="run: no run.json with a start_choice"):
        start_choice.main(["--read", str(tmp_path / "run")])
