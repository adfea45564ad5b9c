"""The first frame's start without ground truth: the keypoint fit, and the visual hull's headings."""

from __future__ import annotations

import numpy as np
import pytest

from mmocap import first_pose
from mmocap.body import load_body
from mmocap.datasets.recording import open_recording


@pytest.mark.slow
def test_the_keypoint_start_is_near_the_true_first_pose(tiny_recording):
    recording = open_recording(tiny_recording)
    body = load_body(2000, subject=recording.subject)
    start = first_pose.keypoint_start(body, recording, recording.triangulated()[0], 0)
    error = np.linalg.norm(body.markers(start[None])[0] - recording.joints[0], axis=1)
    limbs = [body.marker_names.index(name) for name in ("lknee", "rknee", "lelbow", "relbow", "lankle", "rankle")]
    assert np.mean(error[limbs]) < 0.06  # simulated detections with 2 px of noise at 160 x 120


@pytest.mark.slow
def test_the_keypoint_free_start_stands_at_the_hull_in_every_heading(tiny_recording):
    from mmocap.config import load_track_config
    from mmocap.inputs import open_inputs

    overrides = ["sequence.source=recording", "sequence.keypoints=false", "background.refine_passes=0",
                 "output.mask_cache=false", "body.vertices=2000"]
    config = load_track_config(None, overrides, {"sequence.root": (tiny_recording, "test")})
    inputs = open_inputs(config)
    starts = inputs.first_poses()
    assert starts.shape == (8, 51)
    np.testing.assert_allclose(starts[:, 5], first_pose.HEADINGS)  # the Root's heading, all else the rest pose
    truth = inputs.sequence.joints[0, inputs.body.marker_names.index("pelvis")]
    np.testing.assert_allclose(starts[0, :2], truth[:2], atol=0.15)  # where the silhouettes meet
    assert np.all(starts[:, 6:] == 0)


@pytest.mark.slow
def test_a_refined_run_adds_its_previous_passs_pose_to_the_headings(tiny_recording):
    from mmocap.config import load_track_config
    from mmocap.inputs import open_inputs
    from mmocap.plate import TrackedBody

    overrides = ["sequence.source=recording", "sequence.keypoints=false", "background.refine_passes=0",
                 "output.mask_cache=false", "body.vertices=2000"]
    config = load_track_config(None, overrides, {"sequence.root": (tiny_recording, "test")})
    inputs = open_inputs(config)
    previous = np.zeros((8, 51))
    previous[:, :3] = [0.1, -0.2, 0.95]
    previous[:, 5] = 2.0
    inputs.sequence.tracked_body = TrackedBody(inputs.body, inputs.sequence.cameras, inputs.sequence.frames[:8], previous)
    starts = inputs.first_poses()
    assert starts.shape == (9, 51)
    np.testing.assert_array_equal(starts[0], previous[0])  # the previous pass's first pose first
    np.testing.assert_allclose(starts[1:, 5], first_pose.HEADINGS)  # then the hull's headings
