"""scripts/switch_masks.py: the first pass's masks with a background setting off and on."""

from __future__ import annotations

import re

import pytest
from script_modules import load_script

switch_masks = load_script("switch_masks")


def test_a_recordings_masks_are_scored_both_ways_against_its_true_silhouettes(tiny_recording, tmp_path):
    switch_masks.main([str(tiny_recording), "--step", "10", "--out", str(tmp_path / "masks.md")])
    lines = (tmp_path / "masks.md").read_text().splitlines()
    assert "floor_transfer off" in lines[2] and "hidden pixels reached" in lines[2]
    row = lines[4]
    assert row.startswith(f"| {tiny_recording.parent.parent.name}/{tiny_recording.name} |")
    scores = [float(v) for v in re.findall(r"\d\.\d{3}", row)]
    assert len(scores) == 6 and all(0.0 <= v <= 1.0 for v in scores)
    assert scores[0] > 0.2 and scores[3] > 0.2  # both find the person
    assert lines[-1].startswith("| **mean** |")


def test_another_setting_is_switched_with_the_others_as_set(tiny_recording, tmp_path):
    switch_masks.main([str(tiny_recording), "--key", "core_prior", "--set", "floor_transfer=false", "--step", "10",
                       "--out", str(tmp_path / "masks.md")])
    lines = (tmp_path / "masks.md").read_text().splitlines()
    assert "with floor_transfer=false" in lines[0] and "core_prior off" in lines[2] and "reached" not in lines[2]
    scores = [float(v) for v in re.findall(r"\d\.\d{3}", lines[4])]
    assert len(scores) == 6 and scores[0] > 0.2 and scores[3] > 0.2


def test_a_folder_without_true_silhouettes_or_a_key_that_is_not_a_switch_is_refused(tmp_path):
    with pytest.raises(SystemExit, match="no ground_truth/silhouettes"):
        switch_masks.main([str(tmp_path)])
    with pytest.raises(SystemExit, match="--key hidden_noise: not a true/false background setting"):
        switch_masks.main([str(tmp_path), "--key", "hidden_noise"])
