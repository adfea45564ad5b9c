"""Limb restarts: a limb the frame's search left in the wrong place is found again, within the budget."""

import numpy as np
import pytest
from helpers.search import LIMITS, MASK, rest_start

from mmocap.config import TrackerConfig
from mmocap.plan import joint_parameters, restart_evaluations
from mmocap.search import make_search
from mmocap.skeleton import JOINTS

LEFT_ARM = joint_parameters([JOINTS.index("LShoulder"), JOINTS.index("LElbow")]) & MASK


class _TwoBasins:
    """A left arm with two places to be: a shallow basin at the start (fitness 0.5) and the true one
    1.5 rad away in each of its parameters (fitness 0), wide enough that a uniform draw within the
    joint limits often lands in it; the rest of the body at the start, a bowl."""

    def __init__(self, start):
        self.start = start
        self.truth = start.copy()
        self.truth[LEFT_ARM] = np.clip(start[LEFT_ARM] + 1.5, LIMITS.lower[LEFT_ARM], LIMITS.upper[LEFT_ARM])
        self.evaluated = 0

    def evaluate(self, poses):
        self.evaluated += len(poses)
        rest = ((poses[:, ~LEFT_ARM] - self.start[~LEFT_ARM]) ** 2).sum(axis=1)
        near_start = ((poses[:, LEFT_ARM] - self.start[LEFT_ARM]) ** 2).sum(axis=1) + 0.5
        near_truth = 0.1 * ((poses[:, LEFT_ARM] - self.truth[LEFT_ARM]) ** 2).sum(axis=1)
        return rest + np.minimum(near_start, near_truth)


def _search(evaluator, limb_restarts, evaluations=800):
    tracker = TrackerConfig(evaluations=evaluations, limb_restarts=limb_restarts)
    return make_search(tracker, evaluator, LIMITS.lower, LIMITS.upper, MASK)


def test_a_lost_arm_is_found_again_and_the_frame_spends_exactly_its_budget():
    start = rest_start()
    evaluator = _TwoBasins(start)
    for seed in range(10):
        alone = _search(evaluator, 0).optimize(start, seed=seed)
        assert alone.fitness > 0.45  # the frame's search stays in the basin it started in
        evaluator.evaluated = 0
        result = _search(evaluator, 16).optimize(start, seed=seed)
        assert result.evaluations == 800 == evaluator.evaluated
        assert result.fitness < 0.45  # in the true basin: 0.1 d^2 < 0.45 there, at least 0.5 in the other
        np.testing.assert_allclose(result.pose[~LEFT_ARM], start[~LEFT_ARM], atol=0.05)  # no other limb is moved


def test_a_tracked_pose_is_never_made_worse_and_the_seed_repeats_it():
    start = rest_start()
    evaluator = _TwoBasins(start)
    evaluator.truth = start.copy()  # one basin: nothing lost, nothing a draw could find
    first = _search(evaluator, 8).optimize(start, seed=5)
    again = _search(evaluator, 8).optimize(start, seed=5)
    np.testing.assert_array_equal(first.pose, again.pose)
    assert first.fitness == pytest.approx(float(evaluator.evaluate(first.pose[None])[0]))
    assert first.fitness <= float(evaluator.evaluate(start[None])[0])


def test_the_budget_names_the_key_when_restarts_leave_the_search_too_little():
    assert restart_evaluations(16) == 128
    with pytest.raises(ValueError, match="limb_restarts: 100 draws per limb spend 800 of the 800"):
        TrackerConfig(evaluations=800, limb_restarts=100)
    with pytest.raises(ValueError, match="limb_restarts: give at least 4"):
        TrackerConfig(limb_restarts=2)
    assert TrackerConfig(limb_restarts=0).limb_restarts == 0
