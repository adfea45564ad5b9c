"""The silhouette fitness plus the 2-D keypoint term."""

from __future__ import annotations

import numpy as np
import pytest

from mmocap.body import load_body
from mmocap.camera import humaneva_like_rig
from mmocap.keypoint_fitness import SCALE_SHARE, KeypointFitness
from mmocap.keypoints import LIMB_JOINTS, MODELS
from mmocap.skeleton import rest_pose

NAMES = MODELS["BODY_25B"]


class Silhouettes:
    """A stand-in for the kernels' evaluator: a constant fitness, and a record of what it was told."""

    def __init__(self):
        self.static = None

    def evaluate(self, poses):
        return np.full(len(poses), 0.25)

    def set_static(self, pose, joints):
        self.static = (pose, joints)


@pytest.fixture(scope="module")
def scene():
    body = load_body(1000)
    cameras = humaneva_like_rig()[:3]
    pose = rest_pose([0.1, -0.2, body.rest_pivots[0, 2]])
    pose[5] = 0.4
    markers = body.markers(pose[None])[0]
    observed = np.full((len(cameras), len(NAMES), 3), np.nan)
    for c, cam in enumerate(cameras):
        for joint, key in LIMB_JOINTS.items():
            observed[c, NAMES.index(key), :2] = cam.project(markers[body.marker_names.index(joint)][None])[0]
            observed[c, NAMES.index(key), 2] = 0.9
    return body, cameras, pose, observed


def test_the_term_is_zero_on_the_detections_and_grows_with_the_distance_until_it_is_capped(scene):
    body, cameras, pose, observed = scene
    fitness = KeypointFitness(Silhouettes(), body, cameras, "BODY_25B", weight=0.5)
    fitness.set_keypoints(observed)
    moved = np.repeat(pose[None], 4, axis=0)
    moved[:, 0] += [0.0, 0.01, 0.03, 2.0]  # the body slides along x
    cost = fitness.keypoint_cost(moved)
    assert cost[0] == pytest.approx(0.0, abs=1e-6)  # through the lens: undistorted detections, pinhole projection
    assert 0 < cost[1] < cost[2] < cost[3] == pytest.approx(1.0)  # a far pose costs as much as a missing one
    np.testing.assert_allclose(fitness.evaluate(moved), 0.25 + 0.5 * cost)
    spread = np.ptp(cameras[0].project(body.markers(pose[None])[0][[body.marker_names.index(j) for j in LIMB_JOINTS]]),
                    axis=0)[1]
    assert fitness.scales[0] == pytest.approx(SCALE_SHARE * spread, rel=0.02)  # a tenth of the subject's height


def test_unseen_joints_do_not_count_and_the_rest_is_the_silhouette_evaluators(scene):
    body, cameras, pose, observed = scene
    base = Silhouettes()
    fitness = KeypointFitness(base, body, cameras, "BODY_25B", weight=1.0)
    partial = observed.copy()
    partial[1:] = np.nan  # only camera 0 sees the subject
    fitness.set_keypoints(partial)
    assert np.isnan(fitness.targets[1:]).all()
    assert fitness.keypoint_cost(pose[None])[0] == pytest.approx(0.0, abs=1e-6)
    fitness.set_static(pose, ["LElbow"])
    assert base.static[1] == ["LElbow"]  # hierarchical stages still reach the kernels
    none = KeypointFitness(Silhouettes(), body, cameras, "BODY_25B", weight=0.0)
    none.set_keypoints(observed)
    assert none.evaluate(pose[None])[0] == 0.25
