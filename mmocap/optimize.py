"""CMA-ES per frame, with pycma's explicit ask/tell loop. The only module that imports ``cma``.

The optimiser searches only the active parameters of the DOF mask, inside the joint limits,
with per-coordinate initial step sizes (metres for the translation, radians for rotations), and
spends exactly the given budget of fitness evaluations per frame. Randomness comes from a local
``numpy.random.Generator``: pycma would otherwise seed and draw from NumPy's global state.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass

import cma
import numpy as np

from mmocap.errors import MmocapError

# pycma options that keep it silent and file-free: no outcmaes* logs, no signals file, no
# display, and no seeding of the global NumPy state (a NaN seed skips it; see CMAOptions).
_QUIET_OPTIONS = {
    "verbose": -9,
    "verb_log": 0,
    "verb_disp": 0,
    "verb_time": False,
    "signals_filename": "",
    "seed": np.nan,
    # Eigendecompose C every 5 generations, not every one: Hansen's lazy update; at D = 39 this
    # cuts pycma's ask/tell from ~0.64 to ~0.45 ms per generation on the 2-core machine.
    "updatecovwait": 5,
}

# Bounds are enforced here, not by pycma's BoundTransform, which costs ~0.3 ms per generation:
# a candidate is evaluated at its projection onto the box and told a quadratic penalty for the
# distance it lies outside (in units of each parameter's range), so CMA-ES is steered back inside.
_BOUND_PENALTY = 1.0


@dataclass(frozen=True)
class FrameResult:
    """The outcome of one frame's search.

    Attributes
    ----------
    pose : (51,) float64
        Best pose found.
    fitness : float
        Its fitness (Eq. 7).
    evaluations : int
        Fitness evaluations spent (exactly the budget).
    fitness_seconds, optimizer_seconds : float
        Wall time inside the fitness calls and inside pycma's ask/tell.
    """

    pose: np.ndarray
    fitness: float
    evaluations: int
    fitness_seconds: float
    optimizer_seconds: float


class FrameOptimizer:
    """CMA-ES over the active pose parameters, one independent run per frame.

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
    population : int, optional
        CMA-ES lambda; pycma's default ``4 + 3 ln(D)`` when omitted.
    """

    def __init__(
        self,
        fitness: Callable[[np.ndarray], np.ndarray],
        lower: np.ndarray,
        upper: np.ndarray,
        active: np.ndarray,
        sigma: np.ndarray,
        evaluations: int,
        population: int | None = None,
    ):
        self.fitness = fitness
        self.active = np.asarray(active, dtype=bool)
        self.lower = np.asarray(lower, dtype=np.float64)
        self.upper = np.asarray(upper, dtype=np.float64)
        self.sigma = np.asarray(sigma, dtype=np.float64)
        n_active = int(self.active.sum())
        self.population = population if population is not None else 4 + int(3 * np.log(n_active))
        if evaluations < self.population:
            raise MmocapError(
                f"must be at least the population size ({self.population}), got {evaluations}", source="tracker.evaluations"
            )
        if self.population < 2:
            raise MmocapError(f"must be at least 2, got {self.population}", source="tracker.population")
        self.evaluations = int(evaluations)

    def optimize(self, start: np.ndarray, seed: int) -> FrameResult:
        """Search from ``start`` (51,) with a generator seeded by ``seed``; see :class:`FrameResult`."""
        rng = np.random.default_rng(seed)
        start = np.clip(np.asarray(start, dtype=np.float64), self.lower, self.upper)
        lower, upper = self.lower[self.active], self.upper[self.active]
        sigma = self.sigma[self.active]
        x0 = start[self.active]
        span = upper - lower
        options = dict(
            _QUIET_OPTIONS,
            popsize=self.population,
            CMA_stds=sigma / sigma.max(),
            randn=lambda *shape: rng.standard_normal(shape),
        )
        t0 = time.perf_counter()
        es = cma.CMAEvolutionStrategy(x0, float(sigma.max()), options)
        optimizer_seconds = time.perf_counter() - t0
        fitness_seconds = 0.0
        spent = 0
        best_x, best_f = x0, np.inf
        poses = np.tile(start, (self.population, 1))

        def evaluate(candidates: list[np.ndarray]) -> np.ndarray:
            """Fitness of the candidates' projections into the bounds, plus the bound penalty."""
            nonlocal fitness_seconds, spent, best_x, best_f
            raw = np.asarray(candidates)
            inside = np.clip(raw, lower, upper)
            batch = poses[: len(candidates)]
            batch[:, self.active] = inside
            t = time.perf_counter()
            values = np.asarray(self.fitness(batch), dtype=np.float64)
            fitness_seconds += time.perf_counter() - t
            spent += len(candidates)
            i = int(np.argmin(values))
            if values[i] < best_f:
                best_f, best_x = float(values[i]), inside[i].copy()
            return values + _BOUND_PENALTY * (((raw - inside) / span) ** 2).sum(axis=1)

        while spent + self.population <= self.evaluations:
            t = time.perf_counter()
            candidates = es.ask()
            optimizer_seconds += time.perf_counter() - t
            values = evaluate(candidates)
            t = time.perf_counter()
            es.tell(candidates, values.tolist())
            optimizer_seconds += time.perf_counter() - t
        remainder = self.evaluations - spent
        if remainder:
            # The budget is exact: the last partial generation is sampled and evaluated but
            # not told, since CMA-ES updates need a full population.
            t = time.perf_counter()
            candidates = es.ask()[:remainder]
            optimizer_seconds += time.perf_counter() - t
            evaluate(candidates)
        pose = start.copy()
        pose[self.active] = best_x
        return FrameResult(pose, best_f, spent, fitness_seconds, optimizer_seconds)
