"""scripts/transfer_masks.py: the first pass's masks with and without the floor transfer."""

from __future__ import annotations

import re

import pytest
from script_modules import load_script

transfer_masks = load_script("transfer_masks")


def test_a_recordings_masks_are_scored_both_ways_against_its_true_silhouettes(tiny_recording, tmp_path):
    transfer_masks.main([str(tiny_recording), "--step", "10", "--out", str(tmp_path / "masks.md")])
    lines = (tmp_path / "masks.md").read_text().splitlines()
    row = lines[4]
    assert row.startswith(f"| {tiny_recording.parent.parent.name}/{tiny_recording.name} |")
    scores = [float(v) for v in re.findall(r"\d\.\d{3}", row)]
    assert len(scores) == 6 and all(0.0 <= v <= 1.0 for v in scores)
    assert scores[0] > 0.2 and scores[3] > 0.2  # both find the person
    assert lines[-1].startswith("| **mean** |")


def test_a_folder_without_true_silhouettes_is_refused(tmp_path):
    with pytest.raises(SystemExit, match="no ground_truth/silhouettes"):
        transfer_masks.main([str(tmp_path)])
