"""The hierarchical search: the body searched part by part, each part a small stage with the rest held
(the plan of its stages, budgets and populations: :mod:`mmocap.plan`).

A *hierarchy* is an ordered list of stages, each a set of joints whose free parameters one stage
optimiser (``tracker.optimizer``) searches while every other parameter stays at the best pose so far; its
descendants move with it, so only they are rasterised per candidate (``set_static`` of the
evaluator). The hierarchy can be run in several passes and be followed by a full-body
refinement; it spends at most ``hierarchy_evaluations`` a frame, the rest of a larger budget
going to that refinement (a torso stage with a large budget twists the spine to cover limbs held
at the previous frame's angles, which only a stage over the whole body undoes). Every frame
spends exactly its budget: one evaluation of the start pose (so that a stage that finds nothing
better leaves the pose as it was) and the rest split over the stages by their shares (by default
each stage's number of free parameters), largest remainders first.
"""

from __future__ import annotations

import time

import numpy as np

from mmocap.plan import PlannedStage
from mmocap.search.base import FrameResult, StageOptimizer, StageProblem
from mmocap.search.stage import run_stage


class HierarchicalSearch:
    """The per-frame search stage by stage, with sub-tree rendering where the evaluator has it.

    Parameters
    ----------
    evaluator : FitnessEvaluator or callable
        ``evaluate(poses)`` (or a plain ``(P, 51) -> (P,)`` callable); its ``set_static`` and
        ``clear_static``, if it has them, are called around each stage.
    lower, upper : (51,) float64
        Bounds.
    sigma : (51,) float64
        Initial step size per parameter (times each stage's ``sigma_scale``).
    stages : list of PlannedStage
        From :func:`plan_stages`.
    optimizer : StageOptimizer
        The population method of every stage (``tracker.optimizer``: :func:`mmocap.search.make_optimizer`).
    """

    def __init__(self, evaluator, lower, upper, sigma, stages: list[PlannedStage], optimizer: StageOptimizer):
        self.fitness = evaluator.evaluate if hasattr(evaluator, "evaluate") else evaluator
        self._set_static = getattr(evaluator, "set_static", None)
        self._clear_static = getattr(evaluator, "clear_static", None)
        self.lower = np.asarray(lower, dtype=np.float64)
        self.upper = np.asarray(upper, dtype=np.float64)
        self.sigma = np.asarray(sigma, dtype=np.float64)
        self.stages = list(stages)
        self.evaluations = 1 + sum(stage.evaluations for stage in self.stages)
        self.optimizer = optimizer

    def optimize(self, start: np.ndarray, seed: int) -> FrameResult:
        """Search from ``start`` (51,) with a generator seeded by ``seed``; see :class:`FrameResult`."""
        rng = np.random.default_rng(seed)
        best = np.clip(np.asarray(start, dtype=np.float64), self.lower, self.upper)
        t = time.perf_counter()
        best_f = float(self.fitness(best[None])[0])
        fitness_seconds, optimizer_seconds, spent = time.perf_counter() - t, 0.0, 1
        try:
            for stage in self.stages:
                t = time.perf_counter()
                if self._set_static is not None:
                    self._set_static(best, stage.joints)
                fitness_seconds += time.perf_counter() - t
                problem = StageProblem(self.fitness, best, stage.active, self.lower, self.upper,
                                       self.sigma * stage.sigma_scale, stage.evaluations, stage.population)
                outcome = run_stage(self.optimizer, problem, rng)
                fitness_seconds += outcome.fitness_seconds
                optimizer_seconds += outcome.optimizer_seconds
                spent += outcome.evaluations
                if outcome.fitness < best_f:
                    best, best_f = outcome.pose, outcome.fitness
        finally:
            if self._clear_static is not None:
                self._clear_static()
        return FrameResult(best, best_f, spent, fitness_seconds, optimizer_seconds)
