"""Differential evolution: small populations, whose donors cannot all differ."""

from __future__ import annotations

import numpy as np
import pytest
from helpers.search import counting, left_arm, optimizer, rest_start, stage

from mmocap.search.stage import run_stage


@pytest.mark.parametrize("population", [2, 3])
def test_de_runs_with_too_few_members_for_distinct_donors(population):
    fitness, calls = counting(rest_start() + 0.02)
    outcome = run_stage(optimizer("de"), stage(fitness, 31, population, left_arm()), np.random.default_rng(0))
    assert sum(len(batch) for batch in calls) == 31 and np.isfinite(outcome.fitness)
    assert outcome.fitness < fitness(rest_start()[None])[0]  # the members still move
