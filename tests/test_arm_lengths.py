"""The arms measured from silhouettes (mmocap.arm_lengths): on masks drawn from a body with long
arms, the candidate of the true length explains them best."""

from __future__ import annotations

import numpy as np
import pytest
from scenes import small_rig

from mmocap.arm_lengths import arm_search_fitness, parabola_minimum
from mmocap.body import load_body, skeleton_measurements
from mmocap.config import TrackerConfig
from mmocap.kernels import make_evaluator
from mmocap.kernels.base import Scene, projection_parameters
from mmocap.kernels.reference import render_silhouette
from mmocap.plan import joint_parameters
from mmocap.search import make_optimizer
from mmocap.skeleton import JOINTS, load_joint_limits

VERTICES = 900


def test_the_parabola_finds_a_minimum_between_candidates_and_stops_at_the_ends():
    x = np.array([0.20, 0.23, 0.26, 0.29, 0.32])
    assert parabola_minimum(x, (x - 0.245) ** 2) == pytest.approx(0.245)
    assert parabola_minimum(x, (x - 0.40) ** 2) == pytest.approx(0.32)  # beyond the candidates: the last


def _raised_arm_poses(body, rng, frames: int) -> np.ndarray:
    poses = np.zeros((frames, 51))
    poses[:, :3] = body.rest_pivots[0]
    poses[:, 5] = rng.uniform(-np.pi, np.pi, frames)  # any heading
    arms = joint_parameters([JOINTS.index(name) for name in ("LShoulder", "LElbow", "RShoulder", "RElbow")])
    poses[:, arms] = rng.normal(scale=0.7, size=(frames, int(arms.sum())))
    limits = load_joint_limits()
    return np.clip(poses, limits.lower, limits.upper)


@pytest.mark.parametrize("seed", [0, 1, 2, 3, 4])
def test_masks_of_long_arms_are_explained_best_by_arms_of_their_length(seed):
    rng = np.random.default_rng(seed)
    height, true_upper_arm = 1.78, 0.30  # the template's at 1.78 m is 0.243
    truth = load_body(VERTICES, subject={"height": height, "upper_arm": true_upper_arm}, seed=seed)
    cameras = small_rig(120, 90, 4)
    poses = _raised_arm_poses(truth, rng, 10)
    scene = Scene.from_body(truth, cameras)
    params = projection_parameters(poses, scene)
    masks = [np.stack([render_silhouette(params, scene, p, c) for c in range(len(cameras))]).astype(bool)
             for p in range(len(poses))]
    # The search starts where a pass with the template's arms left them: near, not at, the pose.
    arms = joint_parameters([JOINTS.index(name) for name in ("LShoulder", "LElbow", "RShoulder", "RElbow")])
    starts = poses.copy()
    starts[:, arms] += rng.normal(scale=0.05, size=(len(poses), int(arms.sum())))
    limits = load_joint_limits()
    tracker = TrackerConfig()
    sigma = np.full(51, tracker.sigma_rotation)
    template = skeleton_measurements(load_body(VERTICES, subject={"height": height}, seed=seed))["upper_arm"]
    lengths = np.round(template * np.array([0.9, 1.0, 1.1, 1.2, 1.3]), 4)
    fitness = []
    for length in lengths:
        body = load_body(VERTICES, subject={"height": height, "upper_arm": float(length)}, seed=seed)
        evaluator = make_evaluator("simd", body, cameras)
        fitness.append(arm_search_fitness(evaluator, masks, starts, limits.lower, limits.upper, sigma,
                                          make_optimizer(tracker)))
    measured = parabola_minimum(lengths, np.asarray(fitness))
    assert abs(measured - true_upper_arm) < 0.02, (lengths, fitness)
    assert abs(measured - true_upper_arm) < abs(template - true_upper_arm) / 3


def test_a_measurement_is_read_only_from_the_poses_it_was_made_from(tmp_path):
    import json

    from mmocap.arm_lengths import ARM_LENGTHS_JSON, poses_digest, read_arm_lengths
    from mmocap.errors import MmocapError

    (tmp_path / "poses.csv").write_text("frame,fitness\n1,0.1\n")
    with pytest.raises(MmocapError, match="arm_lengths.json: the arm lengths of this refined run are not measured yet"):
        read_arm_lengths(tmp_path)
    record = {"format": 3, "poses": poses_digest(tmp_path), "measured": {"upper_arm": 0.27},
              "template_m": {"upper_arm": 0.243}}
    (tmp_path / ARM_LENGTHS_JSON).write_text(json.dumps(record))
    assert read_arm_lengths(tmp_path) == {"upper_arm": 0.27}
    (tmp_path / "poses.csv").write_text("frame,fitness\n1,0.2\n")  # the pass tracked again
    with pytest.raises(MmocapError, match="measured from another previous pass"):
        read_arm_lengths(tmp_path)
