"""The first frame's start without ground truth: the keypoint fit, the visual hull and its headings."""

from __future__ import annotations

import numpy as np
import pytest

from mmocap import first_pose
from mmocap.body import load_body
from mmocap.camera import humaneva_like_rig
from mmocap.datasets.recording import open_recording
from mmocap.overlay import silhouettes
from mmocap.skeleton import rest_pose


def test_the_capture_area_holds_where_the_cameras_look():
    cameras = humaneva_like_rig()[:3]  # C1, C2, C3 on one side: their centres' box alone misses the volume's centre
    lo, hi = first_pose.capture_area(cameras)
    assert np.all(lo < [0.0, 0.0]) and np.all(hi > [0.0, 0.0])
    centres = np.array([cam.center[:2] for cam in cameras])
    assert np.all(lo <= centres.min(axis=0)) and np.all(hi >= centres.max(axis=0))


def test_the_visual_hull_of_a_body_stands_where_the_body_stands():
    body = load_body(2000)
    cameras = [cam for cam in humaneva_like_rig(width=160, height=120)]
    pose = rest_pose([0.6, -0.4, body.rest_pivots[0, 2]])
    masks = silhouettes(body, cameras, pose)
    pinhole = [cam.__class__(cam.name, cam.K, np.zeros(5), cam.R, cam.t, cam.width, cam.height) for cam in cameras]
    points = first_pose.visual_hull(masks, cameras, distort=True)
    assert len(points) > 50
    np.testing.assert_allclose(np.median(points[:, :2], axis=0), [0.6, -0.4], atol=0.08)
    assert points[:, 2].max() == pytest.approx(1.7, abs=0.15)  # up to the top of the head
    assert len(first_pose.visual_hull(masks, pinhole, distort=False)) < len(points)  # the raw masks need the lens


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

    config = load_track_config(None, ["sequence.source=recording", "sequence.keypoints=false", "output.mask_cache=false",
                                      "body.vertices=2000"], {"sequence.root": (tiny_recording, "test")})
    inputs = open_inputs(config)
    starts = inputs.first_poses()
    assert starts.shape == (8, 51)
    np.testing.assert_allclose(starts[:, 5], first_pose.HEADINGS)  # the Root's heading, all else the rest pose
    truth = inputs.sequence.joints[0, inputs.body.marker_names.index("pelvis")]
    np.testing.assert_allclose(starts[0, :2], truth[:2], atol=0.15)  # where the silhouettes meet
    assert np.all(starts[:, 6:] == 0)
