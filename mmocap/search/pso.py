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

from mmocap.config import PsoConfig
from mmocap.search.stage import Subspace


class Pso:
    """Constriction PSO: see :class:`mmocap.search.base.StageOptimizer`.

    Parameters
    ----------
    options : PsoConfig
        ``tracker.pso``: ``chi``, ``c1``, ``c2`` (the constriction factor and the cognitive and
        social coefficients) and ``velocity`` (each coordinate's velocity limit, in step sizes).
    """

    def __init__(self, options: PsoConfig):
        self.chi, self.c1, self.c2, self.velocity = options.chi, options.c1, options.c2, options.velocity

    def start(self, space: Subspace, rng: np.random.Generator) -> Swarm:
        return Swarm(self, space, rng)


class Swarm:
    """One stage's swarm: ``problem.population`` particles at rest, the start and the others drawn
    around it with the step sizes (:meth:`mmocap.search.stage.Subspace.around_start`), which
    ``ask`` moves a generation at a time."""

    def __init__(self, pso: Pso, space: Subspace, rng: np.random.Generator):
        self.pso, self.space, self.rng = pso, space, rng
        self.x = space.around_start(space.problem.population, rng)
        self.v = np.zeros_like(self.x)
        self.v_max = pso.velocity * space.sigma
        self.own_best_x: np.ndarray | None = None
        self.own_best_f: np.ndarray | None = None

    def ask(self) -> np.ndarray:
        if self.own_best_f is None:
            return self.x  # the first generation, not moved yet
        pso, x = self.pso, self.x
        g = self.own_best_x[np.argmin(self.own_best_f)]
        r1, r2 = self.rng.random((2, *x.shape))
        v = pso.chi * (self.v + pso.c1 * r1 * (self.own_best_x - x) + pso.c2 * r2 * (g - x))
        np.clip(v, -self.v_max, self.v_max, out=v)
        x = x + v
        outside = (x < self.space.lower) | (x > self.space.upper)
        np.clip(x, self.space.lower, self.space.upper, out=x)
        v[outside] = 0.0
        self.x, self.v = x, v
        return x

    def tell(self, values: np.ndarray) -> None:
        if self.own_best_f is None:
            self.own_best_x, self.own_best_f = self.x.copy(), values.copy()
            return
        better = values < self.own_best_f
        self.own_best_x[better] = self.x[better]
        self.own_best_f[better] = values[better]
