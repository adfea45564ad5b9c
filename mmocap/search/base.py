"""What every search shares: a stage problem, its outcome, a frame's result, the optimiser protocol.

A frame's search is a sequence of *stages*: each searches some of the pose parameters (its
``active`` mask) from a start pose, with the others held, for an exact number of fitness
evaluations. The flat search is one stage over every free parameter; the hierarchical search
runs one stage per body part. A stage optimiser (:class:`StageOptimizer`: CMA-ES, PSO, DE or the
annealed particle filter, ``tracker.optimizer``) is ask/tell, as pycma's: it proposes generations
of candidates and is told their fitness, and one driver (:func:`mmocap.search.stage.run_stage`)
runs every optimiser on a :class:`StageProblem`, spends its budget and returns a
:class:`StageOutcome`.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import TYPE_CHECKING, Protocol

import numpy as np

if TYPE_CHECKING:
    from mmocap.search.stage import Subspace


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
    spent and the wall time inside the fitness calls and outside them (the optimiser's)."""

    pose: np.ndarray
    fitness: float
    evaluations: int
    fitness_seconds: float
    optimizer_seconds: float


class AskTell(Protocol):
    """One stage's search in progress, as pycma's ``CMAEvolutionStrategy``.

    ``ask`` proposes the next generation, ``(n, D) float64`` over the stage's ``D`` active
    parameters (``n >= 1``; the driver may evaluate only its first ones, when the budget has fewer
    evaluations left, and then tells nothing more); ``tell`` gives the fitness ``(n,) float64`` of
    every candidate of the last ``ask``, in order.
    """

    def ask(self) -> np.ndarray: ...

    def tell(self, values: np.ndarray) -> None: ...


class StageOptimizer(Protocol):
    """A population method with its options: ``start`` begins one stage's search (:class:`AskTell`).

    It must draw its randomness only from ``rng`` (resumed runs repeat it) and reads the stage
    from ``space`` (its start, bounds, step sizes, population and budget).
    """

    def start(self, space: Subspace, rng: np.random.Generator) -> AskTell: ...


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
