"""CMA-ES as a stage optimiser: the same search as pycma's stock ask/tell loop."""

from __future__ import annotations

import cma
import numpy as np
import pytest

from mmocap.search.base import StageProblem
from mmocap.search.cmaes import CmaEs, evaluated_options
from mmocap.search.stage import run_stage

DIMENSION, POPULATION, EVALUATIONS = 6, 8, 80


def _stage(record: list[np.ndarray]) -> StageProblem:
    """A seeded 6-D quadratic whose bounds are wide enough that no candidate is clipped."""
    target = np.random.default_rng(3).normal(scale=0.05, size=DIMENSION)

    def fitness(poses: np.ndarray) -> np.ndarray:
        record.append(poses.copy())
        return ((poses - target) ** 2).sum(axis=1)

    return StageProblem(
        fitness=fitness,
        start=np.zeros(DIMENSION),
        active=np.ones(DIMENSION, dtype=bool),
        lower=np.full(DIMENSION, -100.0),
        upper=np.full(DIMENSION, 100.0),
        sigma=np.linspace(0.02, 0.06, DIMENSION),
        evaluations=EVALUATIONS,
        population=POPULATION,
    )


def _stock_pycma_candidates(problem: StageProblem, seed: int, extra: dict) -> list[np.ndarray]:
    """The candidates pycma sends with its sent-solutions archive on and its default ``tell``."""
    rng = np.random.default_rng(seed)
    options = dict(
        evaluated_options(DIMENSION, POPULATION, tuple(sorted(extra.items()))),
        CMA_stds=problem.sigma / problem.sigma.max(),
        randn=lambda *shape: rng.standard_normal(shape),
    )
    es = cma.CMAEvolutionStrategy(problem.start, float(problem.sigma.max()), options)
    sent = []
    for _ in range(EVALUATIONS // POPULATION):
        candidates = es.ask()
        sent.append(np.asarray(candidates))
        es.tell(candidates, list(problem.fitness(np.asarray(candidates))))
    return sent


@pytest.mark.parametrize("extra", [{}, {"CMA_active": False}, {"CMA_diagonal": True}], ids=["full", "passive", "diagonal"])
@pytest.mark.parametrize("seed", [0, 1])
def test_cmaes_sends_the_candidates_of_pycmas_stock_loop(seed, extra):
    # The stage optimiser drops pycma's sent-solutions archive for speed; the search must stay
    # pycma's own, generation by generation, so that results match any pycma user's, for each
    # variant that tracker.cmaes can choose.
    ours: list[np.ndarray] = []
    outcome = run_stage(CmaEs(extra), _stage(ours), np.random.default_rng(seed))
    stock = _stock_pycma_candidates(_stage([]), seed, extra)
    assert outcome.evaluations == EVALUATIONS
    assert len(ours) == len(stock)
    for generation, (a, b) in enumerate(zip(ours, stock, strict=True)):
        np.testing.assert_array_equal(a, b, err_msg=f"generation {generation}")
