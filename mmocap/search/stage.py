"""One stage's run: its searched subspace and the driver that runs every stage optimiser on it.

The optimisers work on the ``D`` active parameters only (``(n, D)`` arrays); :class:`Subspace`
puts each candidate into a full pose that agrees with the start elsewhere, counts the
evaluations, times the fitness calls and keeps the best. :func:`run_stage` runs an ask/tell
optimiser (:class:`mmocap.search.base.StageOptimizer`) on a stage: it owns the budget (exactly
the stage's evaluations, a last generation larger than what is left cut to it), the bounds (a
candidate is evaluated at its projection onto them) and the timing.
"""

from __future__ import annotations

import time

import numpy as np

from mmocap.search.base import StageOptimizer, StageOutcome, StageProblem

# Bounds are enforced here, not by pycma's BoundTransform (~0.3 ms per generation): a candidate
# is evaluated at its projection onto the box and told a quadratic penalty for the distance it
# lies outside (in units of each parameter's range), so that CMA-ES is steered back inside. PSO,
# DE and APF keep their candidates inside, so that they are told their fitness alone.
BOUND_PENALTY = 1.0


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
    fitness_seconds : float
        Wall time inside ``problem.fitness`` so far.
    best_x : (D,) float64
        The best candidate so far (the start before any evaluation), ``best_f`` its fitness.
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

    @property
    def left(self) -> int:
        return self.problem.evaluations - self.spent

    def around_start(self, n: int, rng: np.random.Generator) -> np.ndarray:
        """A first population ``(n, D) float64`` centred on the start: the start itself (so a stage
        never ends worse than it began), then ``n - 1`` draws ``start + sigma N(0, 1)`` clipped into the bounds."""
        x = self.start + self.sigma * rng.standard_normal((n, len(self.start)))
        x[0] = self.start
        return np.clip(x, self.lower, self.upper)

    def evaluate(self, raw: np.ndarray) -> np.ndarray:
        """Fitness ``(n,) float64`` of candidates ``raw (n, D)`` (``n`` at most what is left of the budget).

        Each is evaluated at its projection onto the bounds (which is what is kept as the best),
        and told that fitness plus ``BOUND_PENALTY`` times the squared distance outside in units
        of each bound's span.
        """
        inside = np.clip(raw, self.lower, self.upper)
        if len(self._poses) < len(inside):
            self._poses = np.tile(self.problem.start, (len(inside), 1))
        batch = self._poses[: len(inside)]
        batch[:, self._columns] = inside
        t = time.perf_counter()
        values = np.asarray(self.problem.fitness(batch), dtype=np.float64)
        self.fitness_seconds += time.perf_counter() - t
        self.spent += len(inside)
        i = int(np.argmin(values))
        if values[i] < self.best_f:
            self.best_f, self.best_x = float(values[i]), inside[i].copy()
        outside = raw - inside
        if outside.any():  # most generations lie inside the joint limits: no penalty to add
            values = values + BOUND_PENALTY * ((outside / self._span) ** 2).sum(axis=1)
        return values

    def best_pose(self) -> np.ndarray:
        """The best candidate so far as a full pose ``(51,) float64``."""
        pose = self.problem.start.copy()
        pose[self.active] = self.best_x
        return pose


def run_stage(optimizer: StageOptimizer, problem: StageProblem, rng: np.random.Generator) -> StageOutcome:
    """Run ``optimizer`` on ``problem`` for exactly its budget, drawing only from ``rng``.

    Generations are asked for and evaluated until the budget is spent: a generation larger than
    what is left is cut to its first candidates, and the last generation, cut or not, is not told
    (nothing would use what it teaches; CMA-ES could not learn from a cut one).

    Parameters
    ----------
    optimizer : StageOptimizer
        The population method, e.g. :func:`mmocap.search.make_optimizer` of a tracker config.
    problem : StageProblem
        The stage: fitness, start, active parameters, bounds, step sizes, budget and population.
    rng : numpy.random.Generator
        The only source of randomness.

    Returns
    -------
    StageOutcome
        The best candidate evaluated, as a full pose; the evaluations (``problem.evaluations``);
        the wall time inside the fitness calls, and the rest of the stage's wall time (set-up,
        ``ask``, ``tell``, the bookkeeping here) as the optimiser's.
    """
    t0 = time.perf_counter()
    space = Subspace(problem)
    search = optimizer.start(space, rng)
    while space.left > 0:
        candidates = search.ask()
        values = space.evaluate(candidates[: space.left])
        if space.left == 0:
            break
        search.tell(values)
    optimizer_seconds = time.perf_counter() - t0 - space.fitness_seconds
    return StageOutcome(space.best_pose(), space.best_f, space.spent, space.fitness_seconds, optimizer_seconds)
