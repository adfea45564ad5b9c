"""scripts/recording_accuracy.py: one joint's distance frame by frame, a column per run."""

from __future__ import annotations

import numpy as np
from script_modules import load_script

recording_accuracy = load_script("recording_accuracy")


def test_one_joint_frame_by_frame_shows_where_a_limb_is_lost_and_found():
    frames = np.arange(1, 12)
    found = np.full((11, 12), 40.0)
    found[:4, 2] = 300.0  # the left wrist wrong for the first frames, then found
    lost = np.full((11, 12), 40.0)
    lost[5:, 5] = 350.0  # the right wrist lost from frame 6 on
    lost[10, 5] = np.nan  # no keypoint there
    table = recording_accuracy.joint_table({"seed0": found, "seed1": lost}, frames, "lwrist", 5).splitlines()
    assert table[0] == "| frame | seed0 | seed1 |"
    assert table[2:] == ["| 1 | 300 | 40 |", "| 6 | 40 | 40 |", "| 11 | 40 | 40 |"]
    right = recording_accuracy.joint_table({"seed1": lost}, frames, "rwrist", 5).splitlines()
    assert right[2:] == ["| 1 | 40 |", "| 6 | 350 |", "| 11 |  |"]
