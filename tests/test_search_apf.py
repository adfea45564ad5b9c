"""The annealed particle filter: its annealing weights, its layers and their narrowing diffusion."""

from __future__ import annotations

import numpy as np
import pytest
from helpers.search import counting, left_arm, optimizer, rest_start, stage

from mmocap.search.apf import annealing_weights, layer_sizes
from mmocap.search.stage import run_stage


def test_apf_weights_keep_the_survival_rate_and_its_diffusion_narrows():
    values = np.random.default_rng(0).random(150) * 0.02 + 0.3
    for survival in (0.2, 0.5, 0.8):
        weights = annealing_weights(values, survival)
        assert weights.sum() == pytest.approx(1.0)
        assert weights.sum() ** 2 / (len(values) * (weights**2).sum()) == pytest.approx(survival, abs=0.01)
        assert np.all(np.diff(weights[np.argsort(values)]) <= 0)  # the fitter, the heavier
    np.testing.assert_array_equal(annealing_weights(np.full(5, 0.4), 0.5), np.full(5, 0.2))
    fitness, calls = counting(rest_start())
    run_stage(optimizer("apf"), stage(fitness, 400, 20, left_arm()), np.random.default_rng(2))
    spreads = [batch[:, left_arm()].std(axis=0).mean() for batch in calls]
    assert len(spreads) == 10 and spreads[-1] < 0.3 * spreads[0]


def test_apf_layers_split_the_budget_exactly_and_give_way_to_small_budgets():
    assert layer_sizes(1500, 20, 10) == [150] * 10
    assert layer_sizes(1503, 20, 10) == [151, 151, 151] + [150] * 7
    assert layer_sizes(115, 20, 10) == [23] * 5  # a neck stage: 5 layers of at least a population
    assert layer_sizes(20, 20, 10) == [20]
