"""The flat search: one stage over every free parameter per frame, its start inside the bounds."""

import numpy as np
import pytest
from helpers.search import LIMITS, OPTIMIZER_CONFIGS, counting, optimizer

from mmocap import skeleton
from mmocap.errors import MmocapError
from mmocap.search import FlatSearch

MASK = skeleton.DEFAULT_DOF_MASK


def _problem(seed=0):
    rng = np.random.default_rng(seed)
    target = skeleton.rest_pose([0.5, 0.2, 1.0])
    target[MASK] += rng.normal(scale=0.05, size=39)
    target = LIMITS.clip(target)
    sigma = np.where(np.arange(51) < 3, 0.05, 0.1)
    return target, sigma


def test_spends_exactly_the_budget_and_improves():
    target, sigma = _problem()
    fitness, calls = counting(target)
    search = FlatSearch(fitness, LIMITS.lower, LIMITS.upper, MASK, sigma, 500, 14, optimizer("cmaes"))
    start = target.copy()
    start[MASK] += 0.05
    result = search.optimize(start, seed=1)
    assert result.evaluations == 500 == sum(len(c) for c in calls)
    assert result.fitness < 0.5 * fitness(start[None])[0]
    assert result.fitness == fitness(result.pose[None])[0]
    assert result.fitness_seconds >= 0 and result.optimizer_seconds > 0


@pytest.mark.parametrize("name", OPTIMIZER_CONFIGS)
def test_a_start_outside_the_bounds_is_clipped_and_masked_parameters_never_move(name):
    target, sigma = _problem()
    fitness, calls = counting(target + 10.0)  # the optimum lies outside the limits
    start = target.copy()
    start[[0, 10, 20, 30]] += 10.0  # and so does the start, in some parameters
    result = FlatSearch(fitness, LIMITS.lower, LIMITS.upper, MASK, sigma, 300, 15, optimizer(name)).optimize(start, seed=2)
    every = np.concatenate(calls)
    clipped = LIMITS.clip(start)
    np.testing.assert_array_equal(every[:, ~MASK], np.broadcast_to(clipped[~MASK], (len(every), 12)))
    assert np.all(every >= LIMITS.lower) and np.all(every <= LIMITS.upper)
    assert np.all(result.pose >= LIMITS.lower) and np.all(result.pose <= LIMITS.upper)
    if name in ("pso", "de", "apf"):  # the first candidate is the start, inside the bounds
        np.testing.assert_array_equal(every[0], clipped)


def test_the_seed_gives_the_frames_generator():
    target, sigma = _problem()

    def candidates(seed):
        fitness, calls = counting(target)
        FlatSearch(fitness, LIMITS.lower, LIMITS.upper, MASK, sigma, 100, 20, optimizer("pso")).optimize(target, seed)
        return np.concatenate(calls)

    np.testing.assert_array_equal(candidates(7), candidates(7))
    assert not np.array_equal(candidates(7), candidates(8))


@pytest.mark.parametrize("evaluations,population,key", [(5, 15, "tracker.evaluations"), (5, 1, "tracker.population")])
def test_a_budget_below_the_population_or_a_population_below_two_is_rejected(evaluations, population, key):
    _, sigma = _problem()
    with pytest.raises(MmocapError, match=key):
        FlatSearch(lambda p: p[:, 0], LIMITS.lower, LIMITS.upper, MASK, sigma, evaluations, population, optimizer("pso"))
