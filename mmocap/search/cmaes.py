"""CMA-ES as a stage optimiser, with pycma's explicit ask/tell loop. With ``sep_cmaes`` (pycma's
constants for its NumPy loop), the only module that imports ``cma``.

It searches the stage's active parameters inside their bounds with per-coordinate initial step
sizes, and spends exactly the stage's budget. Randomness comes from the generator it is given:
pycma would otherwise seed and draw from NumPy's global state.
"""

from __future__ import annotations

import time

import cma
import numpy as np

from mmocap.search.base import StageOutcome, StageProblem
from mmocap.search.population import Subspace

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


def _evaluated_options(dimension: int, population: int, extra: tuple) -> dict:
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
    """CMA-ES (pycma) on one stage: see :class:`mmocap.search.base.StageOptimizer`.

    Parameters
    ----------
    options : dict, optional
        Further pycma options, e.g. ``{"CMA_active": False}``.
    """

    def __init__(self, options: dict | None = None):
        self.options = dict(options or {})

    def run(self, problem: StageProblem, rng: np.random.Generator) -> StageOutcome:
        stage = Subspace(problem)
        sigma = stage.sigma
        population = problem.population
        options = dict(
            _evaluated_options(len(stage.start), population, tuple(sorted(self.options.items()))),
            CMA_stds=sigma / sigma.max(),
            randn=lambda *shape: rng.standard_normal(shape),
        )
        t0 = time.perf_counter()
        es = cma.CMAEvolutionStrategy(stage.start, float(sigma.max()), options)
        # pycma files every candidate it sends, keyed by a hash of its bytes, to find its genotype
        # again in ``tell``. Ours are never transformed (no bounds, scaling or integer variables
        # are given to pycma), so genotype and phenotype are one vector: its no-op archive and
        # ``check_points=False`` (no repair of "unknown" candidates: none is) give the same search
        # for 16 % less of pycma's time in a flat frame (docs/tracking.md; tests/test_search_cmaes.py
        # checks that the candidates are the same).
        es.sent_solutions = cma.evolution_strategy.get_CMASolutionDict(False)()
        optimizer_seconds = time.perf_counter() - t0
        while stage.left >= population:
            t = time.perf_counter()
            candidates = es.ask()
            optimizer_seconds += time.perf_counter() - t
            values = stage.evaluate_clipped(np.array(candidates))
            t = time.perf_counter()
            es.tell(candidates, values.tolist(), check_points=False)
            optimizer_seconds += time.perf_counter() - t
        if stage.left:
            # The budget is exact: the last partial generation is sampled and evaluated but
            # not told, since CMA-ES updates need a full population.
            t = time.perf_counter()
            candidates = es.ask()[: stage.left]
            optimizer_seconds += time.perf_counter() - t
            stage.evaluate_clipped(np.array(candidates))
        return StageOutcome(stage.best_pose(), stage.best_f, stage.spent, stage.fitness_seconds, optimizer_seconds)
