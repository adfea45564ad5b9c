"""What the stage optimisers share: a stage's searched subspace, its exact-budget fitness calls
with the best candidate so far, and their timing.

The optimisers work on the ``D`` active parameters only (``(n, D)`` arrays); :class:`Subspace`
puts each candidate into a full pose that agrees with the start elsewhere, counts the
evaluations and keeps the best. PSO, DE and APF hand it candidates inside the bounds; CMA-ES
(both loops) hands it its samples as they are, to be clipped and penalised
(:meth:`Subspace.evaluate_clipped`).
"""

from __future__ import annotations

import time

import numpy as np

from mmocap.search.base import BOUND_PENALTY, StageOutcome, StageProblem


class Subspace:
    """A stage's active parameters, with its fitness calls counted, timed and their best kept.

    Parameters
    ----------
    problem : StageProblem

    Attributes
    ----------
    start, lower, upper, sigma : (D,) float64
        The start, bounds and step sizes of the active parameters.
    spent : int
        Evaluations so far.
    left : int
        Evaluations still to spend.
    """

    def __init__(self, problem: StageProblem):
        self.problem = problem
        self.active = problem.active
        self.start = problem.start[problem.active]
        self.lower = problem.lower[problem.active]
        self.upper = problem.upper[problem.active]
        self.sigma = problem.sigma[problem.active]
        self._columns = np.flatnonzero(problem.active)  # integer indices: a faster column write than the mask
        self._span = self.upper - self.lower
        self.spent = 0
        self.fitness_seconds = 0.0
        self.best_x, self.best_f = self.start, np.inf
        self._poses = np.tile(problem.start, (max(problem.population, 1), 1))
        self._t0 = time.perf_counter()

    @property
    def left(self) -> int:
        return self.problem.evaluations - self.spent

    def around_start(self, n: int, rng: np.random.Generator) -> np.ndarray:
        """A first population ``(n, D) float64`` centred on the start: the start itself (so a stage
        never ends worse than it began), then ``n - 1`` draws ``start + sigma N(0, 1)`` clipped into the bounds."""
        x = self.start + self.sigma * rng.standard_normal((n, len(self.start)))
        x[0] = self.start
        return np.clip(x, self.lower, self.upper)

    def evaluate(self, x: np.ndarray) -> np.ndarray:
        """Fitness ``(n,) float64`` of candidates ``x (n, D)`` (inside the bounds, ``n`` at most
        what is left of the budget), with the best one kept."""
        if len(self._poses) < len(x):
            self._poses = np.tile(self.problem.start, (len(x), 1))
        batch = self._poses[: len(x)]
        batch[:, self._columns] = x
        t = time.perf_counter()
        values = np.asarray(self.problem.fitness(batch), dtype=np.float64)
        self.fitness_seconds += time.perf_counter() - t
        self.spent += len(x)
        i = int(np.argmin(values))
        if values[i] < self.best_f:
            self.best_f, self.best_x = float(values[i]), x[i].copy()
        return values

    def evaluate_clipped(self, raw: np.ndarray) -> np.ndarray:
        """CMA-ES's bound handling: the fitness ``(n,) float64`` of the candidates ``raw (n, D)``
        projected into the bounds (the projection is what is evaluated and kept as the best), plus
        ``BOUND_PENALTY`` times the squared distance outside in units of each bound's span."""
        inside = np.clip(raw, self.lower, self.upper)
        values = self.evaluate(inside)
        outside = raw - inside
        if outside.any():  # most generations lie inside the joint limits: no penalty to add
            values = values + BOUND_PENALTY * ((outside / self._span) ** 2).sum(axis=1)
        return values

    def best_pose(self) -> np.ndarray:
        """The best candidate so far as a full pose ``(51,) float64``."""
        pose = self.problem.start.copy()
        pose[self.active] = self.best_x
        return pose

    def outcome(self) -> StageOutcome:
        """The best candidate as a full pose; the optimiser's time is the run's wall time outside the fitness calls."""
        optimizer_seconds = time.perf_counter() - self._t0 - self.fitness_seconds
        return StageOutcome(self.best_pose(), self.best_f, self.spent, self.fitness_seconds, optimizer_seconds)
