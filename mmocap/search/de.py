"""Differential evolution as a stage optimiser: DE/rand/1/bin (Storn & Price 1997, "Differential
evolution - a simple and efficient heuristic for global optimization over continuous spaces",
J. Global Optim. 11).

Each generation every member ``x_i`` gets a trial vector: the mutant ``x_r1 + F (x_r2 - x_r3)``
(three other members, distinct where the population allows) crossed with ``x_i`` coordinate by
coordinate with probability ``CR`` (and at one random coordinate always); the trial replaces
``x_i`` if it is no worse. A mutant coordinate outside the bounds is put halfway between the
member's and the bound it crossed, so trials stay inside without piling up on the bounds.
"""

from __future__ import annotations

import numpy as np

from mmocap.search.base import StageOutcome, StageProblem
from mmocap.search.population import Subspace


class De:
    """DE/rand/1/bin on one stage: see :class:`mmocap.search.base.StageOptimizer`.

    The population is ``problem.population`` members: the start pose and the others drawn around
    it with the step sizes (:meth:`mmocap.search.population.Subspace.around_start`); the last generation makes only as many
    trials as the budget has evaluations left.

    Parameters
    ----------
    f : float
        The differential weight F (0.5).
    cr : float
        The crossover probability CR (0.9).
    """

    def __init__(self, f: float = 0.5, cr: float = 0.9):
        self.f, self.cr = float(f), float(cr)

    def run(self, problem: StageProblem, rng: np.random.Generator) -> StageOutcome:
        space = Subspace(problem)
        n = problem.population
        x = space.around_start(n, rng)
        values = space.evaluate(x)
        dimension = x.shape[1]
        # Below four members the three donors cannot all differ from each other and from the
        # member; they then repeat (n = 2: the mutant is the other member), so any population runs.
        donor_columns = np.arange(3) % max(n - 1, 1)
        rows = np.arange(n)
        while space.left > 0:
            keys = rng.random((n, n))
            keys[rows, rows] = np.inf  # a member is never its own donor
            donors = np.argsort(keys, axis=1)[:, donor_columns]
            mutant = x[donors[:, 0]] + self.f * (x[donors[:, 1]] - x[donors[:, 2]])
            mutant = np.where(mutant < space.lower, (x + space.lower) / 2, mutant)
            mutant = np.where(mutant > space.upper, (x + space.upper) / 2, mutant)
            cross = rng.random((n, dimension)) < self.cr
            cross[rows, rng.integers(dimension, size=n)] = True
            trial = np.where(cross, mutant, x)
            m = min(n, space.left)
            trial_values = space.evaluate(trial[:m])
            better = trial_values <= values[:m]
            x[:m][better] = trial[:m][better]
            values[:m][better] = trial_values[better]
        return space.outcome()
