"""scripts/relayout_recording.py: a Pose2Sim recording laid out as anipose and FreeMoCap lay one out."""

from __future__ import annotations

import numpy as np
import pytest
from script_modules import load_script

relayout = load_script("relayout_recording")


def test_mediapipe_follows_the_person_with_the_most_keypoints_then_the_largest():
    people = np.zeros((2, 3, 25, 3))
    people[0, 0, :4] = [[0, 0, 0.9], [1, 1, 0.9], [0, 1, 0.9], [1, 0, 0.9]]  # frame 1: a small person of 4 points
    people[0, 1, :5] = [[0, 0, 0.9], [9, 9, 0.9], [0, 9, 0.9], [9, 0, 0.9], [5, 5, 0.1]]  # 4 found, a larger box
    people[1, 2, :6, 2] = 0.8  # frame 2: the third person has the most
    chosen = relayout.most_prominent(people)
    np.testing.assert_array_equal(chosen[0], people[0, 1])
    np.testing.assert_array_equal(chosen[1], people[1, 2])


@pytest.mark.slow
def test_the_other_layouts_open_to_the_same_cameras_and_measurements(tiny_recording, tmp_path):
    from mmocap.datasets.recording import open_recording

    original = open_recording(tiny_recording)
    anipose = open_recording(relayout.relayout(tiny_recording, "anipose", tmp_path / "session"))
    freemocap = open_recording(relayout.relayout(tiny_recording, "freemocap", tmp_path / "recording"))
    assert anipose.rig.names == ("A", "B", "C", "D") and freemocap.rig.names == original.rig.names
    assert type(anipose.keypoint_sources[0]).__name__ == "DeepLabCutFile"
    assert type(freemocap.keypoint_sources[0]).__name__ == "MediaPipeCamera"
    assert anipose.subject == pytest.approx(original.subject, abs=1e-9)  # the same detections, confidences and all
    assert freemocap.subject == pytest.approx(original.subject, abs=1e-2)  # no confidences to weigh the cameras by
    np.testing.assert_array_equal(anipose.joints, original.joints)  # the ground truth comes along
