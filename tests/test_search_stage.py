"""The stage driver's contract, kept by every stage optimiser behind it: cmaes (pycma), cmaes-numpy
(the lean sep-CMA-ES), pso, de and apf: the budget spent exactly, the last generation cut and
not told, bounds, seeds, the best candidate and the timing split; and the subspace's bound penalty."""

from __future__ import annotations

import types

import numpy as np
import pytest
from helpers.search import LIMITS, MASK, OPTIMIZER_CONFIGS, Recorder, counting, left_arm, optimizer, rest_start, stage

from mmocap.search import stage as stage_module
from mmocap.search.apf import layer_sizes
from mmocap.search.base import StageProblem
from mmocap.search.stage import BOUND_PENALTY, Subspace, run_stage

NAMES = tuple(OPTIMIZER_CONFIGS)


@pytest.mark.parametrize("name", NAMES)
@pytest.mark.parametrize("evaluations", [200, 203, 20])
def test_spends_exactly_the_budget_in_whole_generations_the_last_one_cut(name, evaluations):
    fitness, calls = counting(rest_start())
    outcome = run_stage(optimizer(name), stage(fitness, evaluations, 20), np.random.default_rng(0))
    sizes = [len(batch) for batch in calls]
    assert sum(sizes) == evaluations == outcome.evaluations
    if name == "apf":  # layers of at least a population each: 203 = 21 + 21 + 21 + 20 * 7
        assert sizes == layer_sizes(evaluations, 20, 10) and min(sizes) >= 20
    else:  # generations of the population, the last one cut to what is left
        assert sizes[:-1] == [20] * (len(sizes) - 1) and sizes[-1] == evaluations - 20 * (len(sizes) - 1)


@pytest.mark.parametrize("name", NAMES)
@pytest.mark.parametrize("evaluations", [203, 200])
def test_the_last_generation_is_its_asked_candidates_cut_to_the_budget_and_is_not_told(name, evaluations):
    fitness, calls = counting(rest_start())
    recorder = Recorder(optimizer(name))
    run_stage(recorder, stage(fitness, evaluations, 20), np.random.default_rng(1))
    assert len(recorder.asked) == len(calls) and len(recorder.told) == len(calls) - 1
    lower, upper = LIMITS.lower[MASK], LIMITS.upper[MASK]
    for asked, evaluated in zip(recorder.asked, calls, strict=True):
        np.testing.assert_array_equal(evaluated[:, MASK], np.clip(asked[: len(evaluated)], lower, upper))
    for told, evaluated in zip(recorder.told, calls, strict=False):
        assert len(told) == len(evaluated)  # every told generation is whole
    if name != "apf" and evaluations == 203:
        assert len(recorder.asked[-1]) == 20 and len(calls[-1]) == 3  # asked whole, cut to the 3 left


@pytest.mark.parametrize("name", NAMES)
def test_told_values_are_the_fitness_of_the_candidates_inside_the_bounds(name):
    # Well inside the limits (start and steps small), nothing is clipped: each generation is told
    # its fitness as the evaluator computed it.
    fitness, calls = counting(LIMITS.clip(rest_start() + 0.02))
    recorder = Recorder(optimizer(name))
    run_stage(recorder, stage(fitness, 100, 20, left_arm(), sigma=0.01), np.random.default_rng(2))
    for told, evaluated in zip(recorder.told, calls, strict=False):
        np.testing.assert_array_equal(told, fitness(evaluated))


@pytest.mark.parametrize("name", NAMES)
def test_stays_inside_the_bounds_and_holds_the_inactive_parameters(name):
    active = left_arm()
    start = LIMITS.clip(rest_start() + 0.3)
    start[active] = LIMITS.upper[active] - 0.01  # steps of 0.5 rad from here leave the bounds
    fitness, calls = counting(start + 10.0)  # and the optimum lies outside them
    outcome = run_stage(optimizer(name), stage(fitness, 300, 12, active, start, sigma=0.5), np.random.default_rng(1))
    every = np.concatenate(calls)
    assert np.all(every >= LIMITS.lower) and np.all(every <= LIMITS.upper)
    assert np.any(every[:, active] == LIMITS.upper[active])  # candidates put back on the bound, not past it
    np.testing.assert_array_equal(every[:, ~active], np.broadcast_to(start[~active], (len(every), int((~active).sum()))))
    # The outcome is a pose that was evaluated, with the fitness it was evaluated at (no penalty).
    assert np.all(outcome.pose >= LIMITS.lower) and np.all(outcome.pose <= LIMITS.upper)
    np.testing.assert_array_equal(outcome.pose[~active], start[~active])
    assert outcome.fitness == fitness(outcome.pose[None])[0]


@pytest.mark.parametrize("name", NAMES)
def test_the_same_seed_repeats_and_another_differs_without_global_state(name):
    target = LIMITS.clip(rest_start() + 0.05)

    def run(seed):
        fitness, calls = counting(target)
        outcome = run_stage(optimizer(name), stage(fitness, 150, 14, left_arm()), np.random.default_rng(seed))
        return outcome.pose, np.concatenate(calls)

    np.random.seed(1)
    state = np.random.get_state()[1].copy()
    pose, candidates = run(7)
    np.testing.assert_array_equal(np.random.get_state()[1], state)  # nothing drawn from NumPy's global generator
    np.random.seed(2)
    again = run(7)
    np.testing.assert_array_equal(again[0], pose)
    np.testing.assert_array_equal(again[1], candidates)
    other = run(8)
    assert not np.array_equal(other[0], pose) and not np.array_equal(other[1], candidates)


@pytest.mark.parametrize("name", NAMES)
def test_a_stage_quadratic_ends_well_below_its_start_and_returns_its_best_candidate(name):
    active = left_arm()  # 6 parameters, a hierarchical stage of the default 6-step
    start = rest_start()
    target = start.copy()
    target[active] += np.random.default_rng(3).normal(scale=0.06, size=int(active.sum()))  # a frame's motion
    target = LIMITS.clip(target)
    fitness, calls = counting(target)
    outcome = run_stage(optimizer(name), stage(fitness, 400, 20, active, start), np.random.default_rng(4))
    assert outcome.fitness < 0.25 * fitness(start[None])[0]
    every = np.concatenate(calls)
    values = ((every - target) ** 2).sum(axis=1)
    assert outcome.fitness == values.min()
    np.testing.assert_array_equal(outcome.pose, every[np.argmin(values)])


@pytest.mark.parametrize("name", NAMES)
def test_the_first_generation_spreads_each_parameter_by_its_own_step_size(name):
    # Wide bounds so that no candidate is clipped; steps differ by parameter and by unit: 1 cm
    # for Tx, 5 cm for Ty and Tz, 0.3 rad for the rotations, 0.05 rad for two of them.
    wide = np.full(51, 100.0)
    sigma = np.full(51, 0.3)
    sigma[:3] = [0.01, 0.05, 0.05]
    sigma[[6, 7]] = 0.05
    start = np.zeros(51)
    fitness, calls = counting(np.ones(51))
    population = 400
    run_stage(optimizer(name), StageProblem(fitness, start, MASK, -wide, wide, sigma, 2 * population, population),
              np.random.default_rng(5))
    first = calls[0]
    assert first.shape == (population, 51)
    if name in ("pso", "de", "apf"):  # the start itself first, so that a stage never ends worse than it began
        np.testing.assert_array_equal(first[0], start)
        first = first[1:]
    # Draws of start + sigma_i N(0, 1) per coordinate: with ~400 samples the measured spread is
    # within 15 % of sigma_i (about 4 standard errors), each mean within 4 standard errors of the start.
    draws = first[:, MASK]
    np.testing.assert_allclose(draws.std(axis=0), sigma[MASK], rtol=0.15)
    assert np.all(np.abs(draws.mean(axis=0) - start[MASK]) < 4 * sigma[MASK] / np.sqrt(len(draws)))


class _Clock:
    """A fake ``time.perf_counter``: only the fitness and the recorder's ask and tell move it."""

    def __init__(self):
        self.now = 1000.0

    def perf_counter(self):
        return self.now


@pytest.mark.parametrize("name", NAMES)
def test_the_fitness_time_and_the_optimizer_time_split_the_stage_on_a_fake_clock(name, monkeypatch):
    clock = _Clock()
    monkeypatch.setattr(stage_module, "time", types.SimpleNamespace(perf_counter=clock.perf_counter))
    bowl, _ = counting(rest_start())

    def fitness(poses):
        clock.now += 0.25  # a quarter of a second per call, whatever its size
        return bowl(poses)

    recorder = Recorder(optimizer(name), clock, ask_s=0.5, tell_s=0.125)
    outcome = run_stage(recorder, stage(fitness, 203, 20), np.random.default_rng(0))
    generations = len(recorder.asked)
    assert outcome.fitness_seconds == 0.25 * generations
    assert outcome.optimizer_seconds == 0.5 * generations + 0.125 * len(recorder.told)


@pytest.mark.parametrize("name", NAMES)
def test_writes_no_files(name, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    fitness, _ = counting(rest_start())
    run_stage(optimizer(name), stage(fitness, 100, 10), np.random.default_rng(0))
    assert list(tmp_path.iterdir()) == []


def test_candidates_outside_the_bounds_are_evaluated_on_them_and_told_a_penalty():
    # One parameter in [-1, 1] (a span of 2); candidates inside, 0.5 past the upper bound and 2
    # past the lower one are evaluated at 0.5, 1 and -1, and told (distance / span)^2 more.
    calls = []

    def fitness(poses):
        calls.append(poses.copy())
        return poses[:, 0] * 10.0

    problem = StageProblem(fitness, np.zeros(2), np.array([True, False]), np.array([-1.0, -1.0]), np.array([1.0, 1.0]),
                           np.full(2, 0.1), 3, 3)
    space = Subspace(problem)
    values = space.evaluate(np.array([[0.5], [1.5], [-3.0]]))
    np.testing.assert_array_equal(calls[0], [[0.5, 0.0], [1.0, 0.0], [-1.0, 0.0]])
    np.testing.assert_array_equal(values, [5.0, 10.0 + BOUND_PENALTY * 0.0625, -10.0 + BOUND_PENALTY * 1.0])
    # The best is the evaluated pose, on the bound, with its fitness without the penalty.
    assert (space.best_f, space.spent, space.left) == (-10.0, 3, 0)
    np.testing.assert_array_equal(space.best_pose(), [-1.0, 0.0])
