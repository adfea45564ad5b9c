import numpy as np
import pytest

from mmocap import skeleton
from mmocap.errors import MmocapError
from mmocap.optimize import FrameOptimizer


def _problem(seed=0):
    limits = skeleton.load_joint_limits()
    rng = np.random.default_rng(seed)
    target = skeleton.rest_pose([0.5, 0.2, 1.0])
    target[skeleton.DEFAULT_DOF_MASK] += rng.normal(scale=0.05, size=39)
    target = limits.clip(target)
    sigma = np.where(np.arange(51) < 3, 0.05, 0.1)
    return limits, target, sigma


def _calls(target):
    calls = []

    def fitness(poses):
        calls.append(poses.copy())
        return ((poses - target) ** 2).sum(axis=1)

    return fitness, calls


def test_spends_exactly_the_budget_and_improves():
    limits, target, sigma = _problem()
    fitness, calls = _calls(target)
    optimizer = FrameOptimizer(fitness, limits.lower, limits.upper, skeleton.DEFAULT_DOF_MASK, sigma, 500, 14)
    start = target.copy()
    start[skeleton.DEFAULT_DOF_MASK] += 0.05
    result = optimizer.optimize(start, seed=1)
    assert result.evaluations == 500 == sum(len(c) for c in calls)
    assert result.fitness < 0.5 * fitness(start[None])[0]


def test_masked_parameters_never_move_and_bounds_hold():
    limits, target, sigma = _problem()
    fitness, calls = _calls(target + 10.0)  # the optimum lies outside the limits
    optimizer = FrameOptimizer(fitness, limits.lower, limits.upper, skeleton.DEFAULT_DOF_MASK, sigma, 300, 15)
    start = target.copy()
    result = optimizer.optimize(start, seed=2)
    every = np.concatenate(calls)
    held = ~skeleton.DEFAULT_DOF_MASK
    np.testing.assert_array_equal(every[:, held], np.broadcast_to(start[held], (len(every), 12)))
    assert np.all(every >= limits.lower) and np.all(every <= limits.upper)
    assert np.all(result.pose >= limits.lower) and np.all(result.pose <= limits.upper)


def test_seeded_runs_ignore_numpy_global_state():
    limits, target, sigma = _problem()
    fitness, _ = _calls(target)
    optimizer = FrameOptimizer(fitness, limits.lower, limits.upper, skeleton.DEFAULT_DOF_MASK, sigma, 300, 15)
    np.random.seed(1)
    first = optimizer.optimize(target, seed=7).pose
    state = np.random.get_state()[1].copy()
    np.random.seed(2)
    second = optimizer.optimize(target, seed=7).pose
    np.testing.assert_array_equal(first, second)
    np.random.seed(1)
    optimizer.optimize(target, seed=7)
    np.testing.assert_array_equal(np.random.get_state()[1], state)  # pycma drew nothing globally


def test_writes_no_files(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    limits, target, sigma = _problem()
    fitness, _ = _calls(target)
    FrameOptimizer(fitness, limits.lower, limits.upper, skeleton.DEFAULT_DOF_MASK, sigma, 100, 10).optimize(target, seed=0)
    assert list(tmp_path.iterdir()) == []


def test_budget_below_population_is_rejected():
    limits, target, sigma = _problem()
    with pytest.raises(MmocapError, match="tracker.evaluations"):
        FrameOptimizer(lambda p: p[:, 0], limits.lower, limits.upper, skeleton.DEFAULT_DOF_MASK, sigma, 5, 15)


def test_first_generation_spreads_each_parameter_by_its_own_step_size():
    # Wide bounds so that no candidate is clipped; steps differ by parameter and by unit: 1 cm
    # for Tx, 5 cm for Ty and Tz, 0.3 rad for the rotations, 0.05 rad for two of them.
    active = skeleton.DEFAULT_DOF_MASK
    lower, upper = np.full(51, -100.0), np.full(51, 100.0)
    sigma = np.full(51, 0.3)
    sigma[:3] = [0.01, 0.05, 0.05]
    sigma[[6, 7]] = 0.05
    start = np.zeros(51)
    fitness, calls = _calls(np.zeros(51))
    population = 400
    FrameOptimizer(fitness, lower, upper, active, sigma, population, population).optimize(start, seed=3)
    first = calls[0]
    assert first.shape == (population, 51)
    spread = first.std(axis=0)[active]
    # CMA-ES draws x0 + sigma_i N(0, 1) per coordinate in its first generation; with 400
    # samples the measured spread is within 15 % of sigma_i (about 4 standard errors).
    np.testing.assert_allclose(spread, sigma[active], rtol=0.15)
    # ... centred on the start: each mean within 4 standard errors of it.
    assert np.all(np.abs(first.mean(axis=0)[active] - start[active]) < 4 * sigma[active] / np.sqrt(population))
