"""pycma's sep-CMA-ES (``CMA_diagonal: True``) as a lean NumPy generation loop.

In the flat search pycma spends most of its time in its own Python per generation and per
candidate (argument checks, archives, genotype look-ups), which inside the tracker costs more than
its arithmetic. For sep-CMA-ES, where the covariance is a diagonal, that arithmetic is a handful
of vector operations, so this module runs them itself: pycma's algorithm, not a variant of it.

Everything that is a choice comes from pycma: one ``CMAEvolutionStrategy`` per (dimension,
population, active) gives the recombination weights (negative ones included), the evolution-path
and learning-rate constants and the step-size damping, and each generation applies pycma 4.6's
update in the same order and with the same floating-point expressions, for the options the
tracker gives it (no bounds or transformation handed to pycma, no injected or mirrored samples,
cumulative step-size adaptation, ``CMA_cmean: 1``). ``tests/test_search_sep_cmaes.py`` checks,
generation by generation, that it sends exactly the candidates that pycma sends.
"""

from __future__ import annotations

from dataclasses import dataclass

import cma  # imported with the search, not in a frame's time: its import takes most of a second
import numpy as np
from cma.utilities.math import Mh

from mmocap.errors import MmocapError
from mmocap.search.cmaes import evaluated_options
from mmocap.search.stage import Subspace


@dataclass(frozen=True)
class _Constants:
    """pycma's sep-CMA-ES constants for one (dimension, population, active)."""

    mu: int
    positive_weights: np.ndarray  # (mu,) the mean's recombination weights
    weights: tuple  # (population,) pycma's list of floats, the negative ones finalised
    mueff: float
    cc: float
    c1: float
    cmu: float
    cs: float
    damps: float
    chi_n: float


def _pycma_constants(dimension: int, population: int, active: bool) -> _Constants:
    """Read the constants off a pycma run told once: pycma finalises its negative weights and
    initialises its step-size adaptation in the first ``tell``."""
    options = dict(evaluated_options(dimension, population, (("CMA_active", active), ("CMA_diagonal", True))))
    rng = np.random.default_rng(0)
    options["randn"] = lambda *shape: rng.standard_normal(shape)
    es = cma.CMAEvolutionStrategy(np.zeros(dimension), 1.0, options)
    es.tell(es.ask(), [float(i) for i in range(population)])
    sp = es.sp
    if sp.lam_mirr or sp.cmean != 1 or type(es.adapt_sigma).__name__ != "CMAAdaptSigmaCSA":
        raise MmocapError(f"numpy reproduces pycma 4.6's sep-CMA-ES, not this pycma {cma.__version__}'s; use pycma",
                          source="tracker.cmaes.implementation")
    return _Constants(
        mu=int(sp.weights.mu),
        positive_weights=np.asarray(sp.weights.positive_weights, dtype=np.float64),
        weights=tuple(sp.weights(population)),
        mueff=sp.weights.mueff,
        cc=sp.cc_sep,
        c1=sp.c1_sep,
        cmu=sp.cmu_sep,
        cs=es.adapt_sigma.cs,
        damps=es.adapt_sigma.damps,
        chi_n=Mh.chiN(dimension),
    )


_CONSTANTS: dict[tuple[int, int, bool], _Constants] = {}


def constants(dimension: int, population: int, active: bool) -> _Constants:
    """pycma's constants for a sep-CMA-ES run, computed once per (dimension, population, active)."""
    key = (dimension, population, active)
    if key not in _CONSTANTS:
        _CONSTANTS[key] = _pycma_constants(*key)
    return _CONSTANTS[key]


class SepCmaEs:
    """pycma's sep-CMA-ES in NumPy: see :class:`mmocap.search.base.StageOptimizer`.

    Parameters
    ----------
    active : bool
        pycma's ``CMA_active``: negative recombination weights in the variance update
        (:meth:`mmocap.config.CmaesConfig.active_in`).
    """

    def __init__(self, active: bool):
        self.active = bool(active)

    def start(self, space: Subspace, rng: np.random.Generator) -> SepCmaEsState:
        return SepCmaEsState(self.active, space, rng)


class SepCmaEsState:
    """One stage's sep-CMA-ES: pycma's state after
    ``CMAEvolutionStrategy(start, max(sigma), {"CMA_stds": sigma / max(sigma), "CMA_diagonal": True})``,
    with its ask and its tell."""

    def __init__(self, active: bool, space: Subspace, rng: np.random.Generator):
        self.rng = rng
        self.population = space.problem.population
        self.n = n = len(space.start)
        self.k = k = constants(n, self.population, active)
        self.mean = space.start.astype(np.float64)
        self.sigma = float(space.sigma.max())
        self.scaling = space.sigma / space.sigma.max()
        self.ps = np.zeros(n)
        self.pc = np.zeros(n)
        self.cmu_weights = [k.cmu * w for w in k.weights]
        self.sqrt_cs = np.sqrt(k.cs * (2 - k.cs))
        self.iteration = 0

    def ask(self) -> np.ndarray:
        # pycma's GaussStandardConstant sample scaled by its DiagonalDecoding.
        self.candidates = self.mean + self.sigma * (self.scaling * self.rng.standard_normal((self.population, self.n)))
        return self.candidates

    def tell(self, values: np.ndarray) -> None:
        # As pycma 4.6's CMAEvolutionStrategy.tell for these options (its cmean of 1 left out).
        k, n, sigma, scaling = self.k, self.n, self.sigma, self.scaling
        self.iteration += 1
        pop = self.candidates[np.argsort(values)]
        mean_old = self.mean
        self.mean = np.dot(k.positive_weights, pop[: k.mu])
        step = self.mean - mean_old
        # cumulative step-size adaptation's path, and the stall of the rank-one update (hsig)
        self.ps *= 1 - k.cs
        self.ps += self.sqrt_cs * (step / scaling * (k.mueff**0.5 / sigma))
        hsig = np.sum(self.ps**2) / (1 - (1 - k.cs) ** (2 * self.iteration)) / n - 1 < 1 + 4.0 / (n + 1)
        c1a = k.c1 * (1 - (1 - hsig**2) * k.cc * (2 - k.cc))
        self.pc = (1 - k.cc) * self.pc + hsig * ((k.cc * (2 - k.cc) * k.mueff) ** 0.5 / sigma) * step / scaling
        # the diagonal's multiplicative update (pycma's DiagonalDecoding.update)
        weights = np.log(2) * np.asarray([c1a, *self.cmu_weights])
        z2 = np.asarray([self.pc, *((pop - mean_old) / (sigma * scaling))]) ** 2
        self.scaling = scaling * np.exp((np.dot(weights, z2) - sum(weights)) / 2)
        s = (np.sqrt(np.sum(np.square(self.ps))) / k.chi_n - 1) * (k.cs / k.damps)
        self.sigma = sigma * np.exp(min(max(s, -1), 1))
