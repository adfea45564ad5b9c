"""Limb restarts: after a frame's search, each limb tried again from anywhere within its joint limits.

A search started at the previous frame's pose looks near it. A limb that the search lost (on a
plate-free background, an arm held inside the trunk's silhouette while the subject's is raised)
stays lost: the silhouettes it leaves unexplained lie outside any step of the search. So after
the frame's search (:class:`LimbRestarts` wraps either), for each limb in turn, its upper two
joints (shoulder and elbow, hip and knee) are drawn ``samples`` times uniformly within their
joint limits with the rest of the body held at the best pose so far; the best draw is searched
locally for ``samples`` more evaluations over the same parameters, and the outcome replaces the
limb only where its fitness is lower than the pose's and, with an evaluator that counts pixels
per camera, where most of the cameras whose term it changes (Eq. 6) find it better. A limb found
again explains the person in every camera that sees it; a plate-free background's false
foreground lies on other rays in each camera, and a limb sent into it fits better in one or two
cameras and worse in the rest. The restarts spend ``4 * 2 * samples`` evaluations, taken from
the search's budget (and two pixel counts per limb that passed the fitness test). Off by default:
on the synthetic recordings they find lost arms and send sound ones astray about as often
(docs/recordings.md, "Limb restarts").
"""

from __future__ import annotations

import time

import numpy as np

from mmocap.kernels.base import camera_fitness
from mmocap.plan import LOCAL_GENERATIONS, RESTARTED_LIMBS, joint_parameters, restart_evaluations
from mmocap.search.base import FrameResult, StageOptimizer, StageProblem
from mmocap.search.stage import run_stage
from mmocap.skeleton import JOINTS

#: The local search's step sizes are the tracker's times this: a draw lands farther from the limb
#: than a frame's move.
LOCAL_SIGMA_SCALE = 2.0


def limb_masks(dof_mask: np.ndarray) -> list[np.ndarray]:
    """The parameters each restarted limb draws and searches, ``(51,) bool`` each: those of
    :data:`mmocap.plan.RESTARTED_LIMBS` that ``dof_mask`` frees, limbs with none left out."""
    masks = [joint_parameters([JOINTS.index(name) for name in limb]) & np.asarray(dof_mask, dtype=bool)
             for limb in RESTARTED_LIMBS]
    return [mask for mask in masks if mask.any()]


class LimbRestarts:
    """A frame's search followed by a restart of each limb (see the module).

    Parameters
    ----------
    search : FlatSearch or HierarchicalSearch
        The frame's search, built with the budget less :func:`mmocap.plan.restart_evaluations` of
        ``samples`` and the limbs.
    evaluator : FitnessEvaluator or object with ``evaluate``
        ``evaluate(poses (P, 51)) -> (P,)``, the search's fitness; where it also has ``counts``
        and ``foreground`` (:class:`mmocap.kernels.base.FitnessEvaluator`), the cameras vote.
    lower, upper : (51,) float64
        Bounds (the joint limits the draws are made within).
    sigma : (51,) float64
        The tracker's step sizes.
    limbs : list of (51,) bool
        Each limb's parameters (:func:`limb_masks`).
    samples : int
        Draws per limb, and the local search's budget after them (at least 4).
    optimizer : StageOptimizer
        The local search's population method (``tracker.optimizer``).
    """

    def __init__(self, search, evaluator, lower, upper, sigma, limbs, samples: int, optimizer: StageOptimizer):
        self.search, self.fitness, self.optimizer = search, evaluator.evaluate, optimizer
        self.evaluator = evaluator if hasattr(evaluator, "counts") else None
        self.lower = np.asarray(lower, dtype=np.float64)
        self.upper = np.asarray(upper, dtype=np.float64)
        self.sigma = np.asarray(sigma, dtype=np.float64) * LOCAL_SIGMA_SCALE
        self.samples = int(samples)
        self.population = max(2, self.samples // LOCAL_GENERATIONS)
        self.limbs = list(limbs)
        self.evaluations = search.evaluations + restart_evaluations(self.samples, len(self.limbs))

    def optimize(self, start: np.ndarray, seed: int) -> FrameResult:
        """The search from ``start`` (51,), then the restarts, all seeded by ``seed``; see :class:`FrameResult`."""
        result = self.search.optimize(start, seed)
        rng = np.random.default_rng([seed, 1])  # a stream apart from the search's own
        best, best_f = result.pose, result.fitness
        fitness_seconds, optimizer_seconds, spent = result.fitness_seconds, result.optimizer_seconds, result.evaluations
        for mask in self.limbs:
            t0 = time.perf_counter()
            draws = np.tile(best, (self.samples, 1))
            draws[:, mask] = rng.uniform(self.lower[mask], self.upper[mask], (self.samples, int(mask.sum())))
            t = time.perf_counter()
            values = np.asarray(self.fitness(draws), dtype=np.float64)
            fitness_seconds += time.perf_counter() - t
            optimizer_seconds += t - t0
            drawn = draws[int(np.argmin(values))]
            problem = StageProblem(self.fitness, drawn, mask, self.lower, self.upper, self.sigma, self.samples,
                                   self.population)
            outcome = run_stage(self.optimizer, problem, rng)
            fitness_seconds += outcome.fitness_seconds
            optimizer_seconds += outcome.optimizer_seconds
            spent += self.samples + outcome.evaluations
            found, found_f = (outcome.pose, outcome.fitness) if outcome.fitness <= values.min() else (drawn, values.min())
            if found_f < best_f and self._cameras_agree(best, found):
                best, best_f = found, float(found_f)
        return FrameResult(best, best_f, spent, fitness_seconds, optimizer_seconds)

    def _cameras_agree(self, pose: np.ndarray, other: np.ndarray) -> bool:
        """Whether most of the cameras whose Eq. 6 term ``other`` (51,) changes from ``pose``'s find it
        lower (True without pixel counts)."""
        if self.evaluator is None:
            return True
        terms = camera_fitness(*self.evaluator.counts(np.stack([pose, other])), self.evaluator.foreground)
        changed = np.abs(terms[1] - terms[0]) > 1e-12
        return 2 * int(np.count_nonzero(changed & (terms[1] < terms[0]))) > int(np.count_nonzero(changed))
