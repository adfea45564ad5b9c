"""Particle swarm optimisation as a stage optimiser: Clerc & Kennedy's constriction PSO with a
global-best topology (Clerc & Kennedy 2002, "The particle swarm: explosion, stability, and
convergence in a multidimensional complex space", IEEE Trans. Evol. Comput. 6(1)).

Each generation every particle's velocity becomes
``chi * (v + c1 r1 (p - x) + c2 r2 (g - x))`` (``p`` its own best, ``g`` the swarm's, ``r1, r2``
uniform per coordinate), limited per coordinate to ``velocity`` step sizes, and the particle moves
by it; a coordinate that leaves the bounds is clamped to them and its velocity zeroed.
"""

from __future__ import annotations

import numpy as np

from mmocap.search.base import StageOutcome, StageProblem
from mmocap.search.population import Subspace


class Pso:
    """Constriction PSO on one stage: see :class:`mmocap.search.base.StageOptimizer`.

    The swarm is ``problem.population`` particles at rest: the start and the others drawn around
    it with the step sizes (:meth:`mmocap.search.population.Subspace.around_start`); the last
    generation moves only as many particles as the budget has evaluations left.

    Parameters
    ----------
    chi, c1, c2 : float
        Constriction factor and the cognitive and social coefficients (0.7298, 2.05, 2.05).
    velocity : float
        The velocity limit of each coordinate, in units of its step size.
    """

    def __init__(self, chi: float = 0.7298, c1: float = 2.05, c2: float = 2.05, velocity: float = 2.0):
        self.chi, self.c1, self.c2, self.velocity = float(chi), float(c1), float(c2), float(velocity)

    def run(self, problem: StageProblem, rng: np.random.Generator) -> StageOutcome:
        space = Subspace(problem)
        n = problem.population
        x = space.around_start(n, rng)
        v = np.zeros_like(x)
        v_max = self.velocity * space.sigma
        own_best_x, own_best_f = x.copy(), space.evaluate(x)
        while space.left > 0:
            g = own_best_x[np.argmin(own_best_f)]
            r1, r2 = rng.random((2, n, x.shape[1]))
            v = self.chi * (v + self.c1 * r1 * (own_best_x - x) + self.c2 * r2 * (g - x))
            np.clip(v, -v_max, v_max, out=v)
            x = x + v
            outside = (x < space.lower) | (x > space.upper)
            np.clip(x, space.lower, space.upper, out=x)
            v[outside] = 0.0
            m = min(n, space.left)
            values = space.evaluate(x[:m])
            better = values < own_best_f[:m]
            own_best_x[:m][better] = x[:m][better]
            own_best_f[:m][better] = values[better]
        return space.outcome()
