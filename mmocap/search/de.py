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

from mmocap.config import DeConfig
from mmocap.search.stage import Subspace


class De:
    """DE/rand/1/bin: see :class:`mmocap.search.base.StageOptimizer`.

    Parameters
    ----------
    options : DeConfig
        ``tracker.de``: ``f``, the differential weight F, and ``cr``, the crossover probability CR.
    """

    def __init__(self, options: DeConfig):
        self.f, self.cr = options.f, options.cr

    def start(self, space: Subspace, rng: np.random.Generator) -> DePopulation:
        return DePopulation(self, space, rng)


class DePopulation:
    """One stage's members: ``problem.population`` of them, the start pose and the others drawn
    around it with the step sizes (:meth:`mmocap.search.stage.Subspace.around_start`); each ``ask``
    after the first proposes one trial per member."""

    def __init__(self, de: De, space: Subspace, rng: np.random.Generator):
        self.de, self.space, self.rng = de, space, rng
        n = space.problem.population
        self.x = space.around_start(n, rng)
        self.values: np.ndarray | None = None
        self.trial = self.x
        # Below four members the three donors cannot all differ from each other and from the
        # member; they then repeat (n = 2: the mutant is the other member), so any population runs.
        self.donor_columns = np.arange(3) % max(n - 1, 1)
        self.rows = np.arange(n)

    def ask(self) -> np.ndarray:
        if self.values is None:
            return self.x  # the first generation: the members themselves
        x, rows, rng, space = self.x, self.rows, self.rng, self.space
        n, dimension = x.shape
        keys = rng.random((n, n))
        keys[rows, rows] = np.inf  # a member is never its own donor
        donors = np.argsort(keys, axis=1)[:, self.donor_columns]
        mutant = x[donors[:, 0]] + self.de.f * (x[donors[:, 1]] - x[donors[:, 2]])
        mutant = np.where(mutant < space.lower, (x + space.lower) / 2, mutant)
        mutant = np.where(mutant > space.upper, (x + space.upper) / 2, mutant)
        cross = rng.random((n, dimension)) < self.de.cr
        cross[rows, rng.integers(dimension, size=n)] = True
        self.trial = np.where(cross, mutant, x)
        return self.trial

    def tell(self, values: np.ndarray) -> None:
        if self.values is None:
            self.values = values.copy()
            return
        better = values <= self.values
        self.x[better] = self.trial[better]
        self.values[better] = values[better]
