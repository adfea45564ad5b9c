"""scripts/hidden_errors.py: where a keypoint-free first pass's masks are wrong."""

from __future__ import annotations

import pytest
from script_modules import load_script

hidden_errors = load_script("hidden_errors")


def test_every_true_pixel_is_found_or_missed_and_the_whole_cylinder_hides_more(tiny_recording):
    from plate_priors import true_silhouettes

    from mmocap.datasets.recording import open_recording

    recording = open_recording(tiny_recording, keypoints=False)
    rows = hidden_errors.error_counts(tiny_recording, 10, [])
    assert [name for name, _, _ in rows] == [cam.name for cam in recording.cameras]
    truth = true_silhouettes(tiny_recording, recording.cameras[0])
    _, counts, hidden = rows[0]
    assert counts[0] + counts[3] + counts[4] == sum(int(truth[int(n)].sum()) for n in recording.frames[::10])
    assert counts[0] > 0 and 0 < hidden < truth[int(recording.frames[0])].size
    cylinder = hidden_errors.error_counts(tiny_recording, 10, ["core_prior=false"])
    assert cylinder[0][2] > hidden  # the whole cylinder leaves more of the room unseen


def test_a_folder_without_true_silhouettes_is_refused(tmp_path):
    with pytest.raises(SystemExit, match="no ground_truth/silhouettes"):
        hidden_errors.main([str(tmp_path)])
