"""The lean sep-CMA-ES loop: exactly the candidates pycma's sep-CMA-ES sends."""

from __future__ import annotations

import numpy as np
import pytest

from mmocap.search.base import StageProblem
from mmocap.search.cmaes import CmaEs
from mmocap.search.sep_cmaes import SepCmaEs
from mmocap.search.stage import run_stage


def _stage(record: list[np.ndarray], dimension: int, population: int, evaluations: int, steps: bool) -> StageProblem:
    """A seeded bowl over ``dimension`` of ``dimension + 3`` parameters, with bounds tight enough
    that candidates are clipped (the penalty path); ``steps`` rounds the fitness to whole numbers, so that candidates tie
    as the silhouette fitness's pixel counts do."""
    rng = np.random.default_rng(dimension + population)
    size = dimension + 3
    target = rng.normal(scale=0.05, size=size)
    active = np.ones(size, dtype=bool)
    active[[1, 4, 7]] = False

    def fitness(poses: np.ndarray) -> np.ndarray:
        record.append(poses.copy())
        values = ((poses - target) ** 2 * 4e4).sum(axis=1)
        return np.round(values) if steps else values

    return StageProblem(
        fitness=fitness,
        start=rng.normal(scale=0.02, size=size),
        active=active,
        lower=np.full(size, -0.1),
        upper=np.where(np.arange(size) % 2, 0.02, 0.1),
        sigma=np.linspace(0.01, 0.04, size),
        evaluations=evaluations,
        population=population,
    )


@pytest.mark.parametrize(
    "dimension, population, evaluations, active, steps",
    [(6, 8, 83, True, False), (6, 8, 83, False, True), (39, 20, 1500, True, True), (39, 40, 1500, False, False)],
)
def test_sep_cmaes_sends_pycmas_candidates(dimension, population, evaluations, active, steps):
    # The lean loop replaces pycma's own only for speed: each generation's candidates, the
    # clipped ones included, and the outcome must be pycma's, to the last bit.
    ours: list[np.ndarray] = []
    pycmas: list[np.ndarray] = []
    lean = run_stage(SepCmaEs(active=active), _stage(ours, dimension, population, evaluations, steps), np.random.default_rng(5))
    stock = run_stage(CmaEs({"CMA_diagonal": True, "CMA_active": active}),
                      _stage(pycmas, dimension, population, evaluations, steps), np.random.default_rng(5))
    assert len(ours) == len(pycmas) == -(-evaluations // population)
    for generation, (a, b) in enumerate(zip(ours, pycmas, strict=True)):
        np.testing.assert_array_equal(a, b, err_msg=f"generation {generation}")
    assert lean.evaluations == stock.evaluations == evaluations
    assert lean.fitness == stock.fitness
    np.testing.assert_array_equal(lean.pose, stock.pose)
