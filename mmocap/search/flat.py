"""The flat search: one stage optimiser run over every free parameter per frame (the paper's tracker)."""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from mmocap.errors import MmocapError
from mmocap.search.base import FrameResult, StageOptimizer, StageProblem
from mmocap.search.stage import run_stage


class FlatSearch:
    """One stage over the active pose parameters, one independent run per frame.

    Parameters
    ----------
    fitness : callable
        ``(P, 51) float64 -> (P,) float64``, e.g. ``FitnessEvaluator.evaluate``.
    lower, upper : (51,) float64
        Bounds of every parameter; inactive parameters are held at their start value.
    active : (51,) bool
        The DOF mask.
    sigma : (51,) float64
        Initial step size per parameter.
    evaluations : int
        Exact budget of fitness evaluations per frame.
    population : int
        Candidates per generation (:meth:`mmocap.config.TrackerConfig.flat_population`).
    optimizer : StageOptimizer
        The population method (``tracker.optimizer``: :func:`mmocap.search.make_optimizer`).
    """

    def __init__(
        self,
        fitness: Callable[[np.ndarray], np.ndarray],
        lower: np.ndarray,
        upper: np.ndarray,
        active: np.ndarray,
        sigma: np.ndarray,
        evaluations: int,
        population: int,
        optimizer: StageOptimizer,
    ):
        self.fitness = fitness
        self.active = np.asarray(active, dtype=bool)
        self.lower = np.asarray(lower, dtype=np.float64)
        self.upper = np.asarray(upper, dtype=np.float64)
        self.sigma = np.asarray(sigma, dtype=np.float64)
        if evaluations < population:
            raise MmocapError(f"must be at least the population size ({population}), got {evaluations}",
                              source="tracker.evaluations")
        if population < 2:
            raise MmocapError(f"must be at least 2, got {population}", source="tracker.population")
        self.population = int(population)
        self.evaluations = int(evaluations)
        self.optimizer = optimizer

    def optimize(self, start: np.ndarray, seed: int) -> FrameResult:
        """Search from ``start`` (51,) with a generator seeded by ``seed``; see :class:`FrameResult`."""
        rng = np.random.default_rng(seed)
        start = np.clip(np.asarray(start, dtype=np.float64), self.lower, self.upper)
        problem = StageProblem(self.fitness, start, self.active, self.lower, self.upper, self.sigma, self.evaluations,
                               self.population)
        outcome = run_stage(self.optimizer, problem, rng)
        return FrameResult(outcome.pose, outcome.fitness, outcome.evaluations, outcome.fitness_seconds, outcome.optimizer_seconds)
