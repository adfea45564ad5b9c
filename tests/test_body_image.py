"""The body's silhouette in the raw image: the kernels' rasterisation, through the lens."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from test_export import fake_sequence, write_run_folder

from mmocap.body_image import silhouettes
from mmocap.kernels.base import Scene, projection_parameters
from mmocap.kernels.reference import render_silhouette


@pytest.fixture
def run(tmp_path):
    body, _, poses = write_run_folder(tmp_path / "run")
    return body, poses, fake_sequence(body, poses)


def _iou(a, b) -> float:
    return np.count_nonzero(a & b) / np.count_nonzero(a | b)


def test_silhouette_is_the_trackers_without_distortion(run):
    body, poses, sequence = run
    cameras = [dataclasses.replace(cam, dist=np.zeros(5)) for cam in sequence.cameras]
    scene = Scene.from_body(body, cameras)
    for pose in poses[[0, 5]]:
        params = projection_parameters(pose[None], scene)
        ours = silhouettes(body, cameras, pose)
        for c in range(len(cameras)):
            reference = render_silhouette(params, scene, 0, c)
            assert np.count_nonzero(reference) > 500
            # Positions in float64 here, float32 in the kernels: a few boundary pixels may differ.
            assert np.count_nonzero(ours[c] ^ reference) <= 0.005 * np.count_nonzero(reference)


def test_silhouette_lies_on_the_distorted_image(run):
    body, poses, sequence = run
    camera = sequence.cameras[0]
    assert camera.dist[0] < -0.1
    pose = poses[3].copy()
    pose[1] += 1.0  # off the optical axis, where barrel distortion moves the image most
    (distorted,) = silhouettes(body, [camera], pose)
    (pinhole,) = silhouettes(body, [dataclasses.replace(camera, dist=np.zeros(5))], pose)
    assert _iou(distorted, pinhole) < 0.9  # the lens visibly moves it
    # Undistorting the raw-image silhouette (nearest neighbour, so a little loss) gives the pinhole one.
    assert _iou(camera.undistort_mask(distorted), pinhole) > 0.92
