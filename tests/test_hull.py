"""The visual hull: where a person stands, from silhouettes alone."""

from __future__ import annotations

import numpy as np
import pytest

from mmocap import hull
from mmocap.body import load_body
from mmocap.body_image import silhouettes
from mmocap.camera import humaneva_like_rig
from mmocap.skeleton import rest_pose


def test_the_capture_area_holds_where_the_cameras_look():
    cameras = humaneva_like_rig()[:3]  # C1, C2, C3 on one side: their centres' box alone misses the volume's centre
    lo, hi = hull.capture_area(cameras)
    assert np.all(lo < [0.0, 0.0]) and np.all(hi > [0.0, 0.0])
    centres = np.array([cam.center[:2] for cam in cameras])
    assert np.all(lo <= centres.min(axis=0)) and np.all(hi >= centres.max(axis=0))


def test_the_visual_hull_of_a_body_stands_where_the_body_stands():
    body = load_body(2000)
    cameras = [cam for cam in humaneva_like_rig(width=160, height=120)]
    pose = rest_pose([0.6, -0.4, body.rest_pivots[0, 2]])
    masks = silhouettes(body, cameras, pose)
    pinhole = [cam.__class__(cam.name, cam.K, np.zeros(5), cam.R, cam.t, cam.width, cam.height) for cam in cameras]
    points = hull.visual_hull(masks, cameras, distort=True)
    assert len(points) > 50
    np.testing.assert_allclose(np.median(points[:, :2], axis=0), [0.6, -0.4], atol=0.08)
    assert points[:, 2].max() == pytest.approx(1.7, abs=0.15)  # up to the top of the head
    assert len(hull.visual_hull(masks, pinhole, distort=False)) < len(points)  # the raw masks need the lens
