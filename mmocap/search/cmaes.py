"""CMA-ES as a stage optimiser, with pycma's explicit ask/tell loop. With ``sep_cmaes`` (pycma's
constants for its NumPy loop), the only module that imports ``cma``.

It searches the stage's active parameters with per-coordinate initial step sizes, its samples
projected onto the bounds and penalised outside them by :func:`mmocap.search.stage.run_stage`.
Randomness comes from the generator it is given: pycma would otherwise seed and draw from NumPy's
global state.
"""

from __future__ import annotations

import cma
import numpy as np

from mmocap.search.stage import Subspace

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


def evaluated_options(dimension: int, population: int, extra: tuple) -> dict:
    """pycma's full option set for a dimension and population, with its string defaults
    (``"4 + 3 * np.log(N)"``, ...) evaluated once: evaluating them is most of the cost of
    building a CMAEvolutionStrategy (~2/3), which the hierarchical search does for every stage of
    every frame. Values that pycma would not evaluate (numbers) are passed through unchanged, so
    the search is the same as with the raw options.
    """
    key = (dimension, population, extra)
    if key not in _OPTIONS_CACHE:
        options = cma.CMAOptions(dict(_QUIET_OPTIONS, **dict(extra), popsize=population)).complement()
        options.evalall({"N": dimension, "dim": dimension})
        _OPTIONS_CACHE[key] = dict(options)
    return _OPTIONS_CACHE[key]


_OPTIONS_CACHE: dict[tuple, dict] = {}


class CmaEs:
    """CMA-ES (pycma): see :class:`mmocap.search.base.StageOptimizer`.

    Parameters
    ----------
    options : dict
        pycma options beyond its defaults, e.g. ``{"CMA_active": False}``
        (:meth:`mmocap.config.CmaesConfig.pycma_options`).
    """

    def __init__(self, options: dict):
        self.options = dict(options)

    def start(self, space: Subspace, rng: np.random.Generator) -> PycmaStrategy:
        return PycmaStrategy(self.options, space, rng)


class PycmaStrategy:
    """One stage's ``cma.CMAEvolutionStrategy``, from the start with per-coordinate initial step
    sizes (the largest as pycma's sigma, the ratios as its ``CMA_stds``)."""

    def __init__(self, extra: dict, space: Subspace, rng: np.random.Generator):
        sigma = space.sigma
        options = dict(
            evaluated_options(len(space.start), space.problem.population, tuple(sorted(extra.items()))),
            CMA_stds=sigma / sigma.max(),
            randn=lambda *shape: rng.standard_normal(shape),
        )
        self.es = cma.CMAEvolutionStrategy(space.start, float(sigma.max()), options)
        # pycma files every candidate it sends, keyed by a hash of its bytes, to find its genotype
        # again in ``tell``. Ours are never transformed (no bounds, scaling or integer variables
        # are given to pycma), so genotype and phenotype are one vector: its no-op archive and
        # ``check_points=False`` (no repair of "unknown" candidates: none is) give the same search
        # for 16 % less of pycma's time in a flat frame (docs/tracking.md; tests/test_search_cmaes.py
        # checks that the candidates are the same).
        self.es.sent_solutions = cma.evolution_strategy.get_CMASolutionDict(False)()
        self.asked: list[np.ndarray] = []

    def ask(self) -> np.ndarray:
        self.asked = self.es.ask()
        return np.array(self.asked)

    def tell(self, values: np.ndarray) -> None:
        self.es.tell(self.asked, values.tolist(), check_points=False)
