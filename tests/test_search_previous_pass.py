"""A refined pass's search tries the previous pass's pose, whole and limb by limb, within the budget."""

import numpy as np
import pytest
from helpers.search import LIMITS, MASK, rest_start

from mmocap.config import TrackerConfig
from mmocap.plan import joint_parameters
from mmocap.search import make_search
from mmocap.search.previous_pass import EVALUATIONS
from mmocap.skeleton import JOINTS

LEFT_ARM = joint_parameters([JOINTS.index(name) for name in ("LShoulder", "LElbow", "LWrist")]) & MASK


class _LostArm:
    """A bowl around ``truth`` whose left arm sits 1.5 rad from the search's start, and a shallower
    bowl at the start (fitness 0.5 there): a search from the start stays in the shallow one."""

    def __init__(self, start):
        self.start = start
        self.truth = start.copy()
        self.truth[LEFT_ARM] = np.clip(start[LEFT_ARM] + 1.5, LIMITS.lower[LEFT_ARM], LIMITS.upper[LEFT_ARM])
        self.evaluated = 0

    def evaluate(self, poses):
        poses = np.atleast_2d(poses)
        self.evaluated += len(poses)
        rest = ((poses[:, ~LEFT_ARM] - self.truth[~LEFT_ARM]) ** 2).sum(axis=1)
        near_start = ((poses[:, LEFT_ARM] - self.start[LEFT_ARM]) ** 2).sum(axis=1) + 0.5
        near_truth = ((poses[:, LEFT_ARM] - self.truth[LEFT_ARM]) ** 2).sum(axis=1)
        return rest + np.minimum(near_start, near_truth)


class _Check:
    """The check fitness on the previous pass's masks: ``set_masks`` takes the fitness those masks give."""

    def set_masks(self, masks):
        self.fitness = masks

    def evaluate(self, poses):
        return self.fitness(np.atleast_2d(poses))


def _search(evaluator, previous_pass: bool, evaluations: int = 400):
    return make_search(TrackerConfig(evaluations=evaluations), evaluator, LIMITS.lower, LIMITS.upper, MASK,
                       previous_pass_check=_Check() if previous_pass else None)


def test_an_arm_the_search_lost_is_taken_from_the_previous_pass_within_the_budget():
    start = rest_start()
    fitness = _LostArm(start)
    alone = _search(fitness, False).optimize(start, seed=0)
    assert alone.fitness >= 0.5  # the search stays in the shallow bowl at its start
    search = _search(fitness, True)
    prior = start.copy()  # the previous pass found the arm but not the rest of the body
    prior[LEFT_ARM] = fitness.truth[LEFT_ARM]
    prior[~LEFT_ARM & MASK] += 0.3
    agreeing = _LostArm(start)  # the previous pass's masks agree with the refined ones
    search.set_prior(prior, agreeing.evaluate)
    fitness.evaluated = 0
    result = search.optimize(start, seed=0)
    assert result.evaluations == fitness.evaluated + agreeing.evaluated == 400
    np.testing.assert_allclose(result.pose[LEFT_ARM], fitness.truth[LEFT_ARM])  # the arm is the prior's
    assert result.fitness < 0.1  # and the rest the search's, better than the prior's
    assert result.fitness == pytest.approx(fitness.evaluate(result.pose)[0])
    # Where the previous pass's own masks prefer the search's arm (the refined masks favour what that
    # pass fitted, a lost arm too), its arm is not taken.
    search.set_prior(prior, lambda poses: -_LostArm(start).evaluate(poses))
    assert search.optimize(start, seed=0).fitness >= 0.5


def test_a_worse_previous_pass_changes_nothing():
    start = rest_start()
    fitness = _LostArm(start)
    alone = make_search(TrackerConfig(evaluations=400 - EVALUATIONS), fitness, LIMITS.lower, LIMITS.upper,
                        MASK).optimize(start, seed=3)
    search = _search(fitness, True)
    search.set_prior(start + 0.5 * MASK, _LostArm(start).evaluate)
    result = search.optimize(start, seed=3)
    np.testing.assert_array_equal(result.pose, alone.pose)  # the same search, with EVALUATIONS fewer
    assert result.evaluations == 400
    search.set_prior(None, None)  # a frame the previous pass did not track: the search alone
    assert search.optimize(start, seed=3).evaluations == 400 - EVALUATIONS
