"""What every search shares: a stage problem, its outcome, a frame's result, the optimiser protocol.

A frame's search is a sequence of *stages*: each searches some of the pose parameters (its
``active`` mask) from a start pose, with the others held, for an exact number of fitness
evaluations. The flat search is one stage over every free parameter; the hierarchical search
runs one stage per body part. A stage optimiser (:class:`StageOptimizer`: CMA-ES, PSO, DE or the
annealed particle filter, ``tracker.optimizer``) sees only a :class:`StageProblem` and returns a
:class:`StageOutcome`.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Protocol

import numpy as np

# Bounds are enforced by the stage optimisers, not by pycma's BoundTransform (~0.3 ms per
# generation): a candidate is evaluated at its projection onto the box and told a quadratic
# penalty for the distance it lies outside (in units of each parameter's range), so the search
# is steered back inside.
BOUND_PENALTY = 1.0


@dataclass(frozen=True)
class StageProblem:
    """One stage of a frame's search.

    Attributes
    ----------
    fitness : callable
        ``(P, 51) float64 -> (P,) float64``.
    start : (51,) float64
        Start pose, inside the bounds; parameters outside ``active`` keep its values.
    active : (51,) bool
        The parameters this stage searches.
    lower, upper : (51,) float64
        Bounds.
    sigma : (51,) float64
        Initial step size per parameter.
    evaluations : int
        Exact number of fitness evaluations to spend.
    population : int
        Candidates per generation.
    """

    fitness: Callable[[np.ndarray], np.ndarray]
    start: np.ndarray
    active: np.ndarray
    lower: np.ndarray
    upper: np.ndarray
    sigma: np.ndarray
    evaluations: int
    population: int


@dataclass(frozen=True)
class StageOutcome:
    """The best candidate a stage evaluated (``pose`` (51,) float64, ``fitness``), the evaluations it
    spent and the wall time inside the fitness calls and inside the optimiser itself."""

    pose: np.ndarray
    fitness: float
    evaluations: int
    fitness_seconds: float
    optimizer_seconds: float


class StageOptimizer(Protocol):
    """A population method that solves one :class:`StageProblem` with exactly its budget.

    ``run`` must draw its randomness only from ``rng`` (resumed runs repeat it) and must call
    ``problem.fitness`` only on poses inside the bounds that agree with ``problem.start`` outside
    ``problem.active``.
    """

    def run(self, problem: StageProblem, rng: np.random.Generator) -> StageOutcome: ...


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
        Wall time inside the fitness calls (with the sub-tree set-up) and inside the optimiser.
    """

    pose: np.ndarray
    fitness: float
    evaluations: int
    fitness_seconds: float
    optimizer_seconds: float


def default_population(n_active: int) -> int:
    """pycma's default population ``4 + floor(3 ln D)`` for ``D`` searched parameters."""
    return 4 + int(3 * np.log(n_active))
