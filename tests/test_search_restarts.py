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
    """A left arm with two places to be: a shallow basin at the start (fitness 0.5) and the other one
    1.5 rad away in each of its parameters (fitness 0 where ``found_by`` is 1 in every camera),
    wide enough that a uniform draw within the joint limits often lands in it; the rest of the body
    at the start, a bowl. Three cameras, each with its term (``counts`` as the kernels give them,
    100 pixels of model and of foreground, Eq. 6 of which is the term); ``offsets`` move the other
    basin's term per camera: ``FALSE_FOREGROUND`` makes it false foreground that one camera holds,
    better in the mean and worse than the start in the two other cameras."""

    FALSE_FOREGROUND = (-1.5, 0.55, 0.55)

    def __init__(self, start, offsets=(0.0, 0.0, 0.0)):
        self.start = start
        self.truth = start.copy()
        self.truth[LEFT_ARM] = np.clip(start[LEFT_ARM] + 1.5, LIMITS.lower[LEFT_ARM], LIMITS.upper[LEFT_ARM])
        self.penalty = np.asarray(offsets, dtype=np.float64)
        self.foreground = np.full(3, 100)
        self.evaluated = 0

    def terms(self, poses):
        rest = ((poses[:, ~LEFT_ARM] - self.start[~LEFT_ARM]) ** 2).sum(axis=1)
        near_start = ((poses[:, LEFT_ARM] - self.start[LEFT_ARM]) ** 2).sum(axis=1) + 0.5
        near_other = 0.1 * ((poses[:, LEFT_ARM] - self.truth[LEFT_ARM]) ** 2).sum(axis=1)
        other = near_other[:, None] + self.penalty[None, :]
        in_start = near_start <= other.mean(axis=1)
        return rest[:, None] + np.where(in_start[:, None], near_start[:, None], other)

    def evaluate(self, poses):
        self.evaluated += len(poses)
        return self.terms(poses).mean(axis=1)

    def counts(self, poses):
        terms = self.terms(np.asarray(poses))
        return np.full(terms.shape, 100.0), 100.0 * (1.0 - terms)  # Eq. 6 of these is the term


class _Fitness:
    """An evaluator with only the fitness (no pixel counts, so no cameras to vote)."""

    def __init__(self, evaluator):
        self.evaluate = evaluator.evaluate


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


def test_a_limb_one_camera_alone_finds_better_is_not_kept():
    start = rest_start()
    false_foreground = _TwoBasins(start, _TwoBasins.FALSE_FOREGROUND)
    for seed in range(5):
        voted = _search(false_foreground, 16).optimize(start, seed=seed)
        assert voted.fitness > 0.45  # the cameras vote the other basin down (0.5 is the start's)
        np.testing.assert_allclose(voted.pose[LEFT_ARM], start[LEFT_ARM], atol=0.3)
    # Without pixel counts the fitness alone decides, and the arm goes where one camera wants it.
    unvoted = [_search(_Fitness(false_foreground), 16).optimize(start, seed=seed) for seed in range(5)]
    assert all(result.fitness < 0.4 for result in unvoted)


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
