"""The hierarchical search: the body searched part by part, each part a small stage with the rest held.

A *hierarchy* is an ordered list of stages, each a set of joints whose free parameters one stage
optimiser (``tracker.optimizer``) searches while every other parameter stays at the best pose so far; its
descendants move with it, so only they are rasterised per candidate (``set_static`` of the
evaluator). The hierarchy can be run in several passes and be followed by a full-body
refinement; it spends at most ``hierarchy_evaluations`` a frame, the rest of a larger budget
going to that refinement (a torso stage with a large budget twists the spine to cover limbs held
at the previous frame's angles, which only a stage over the whole body undoes). Every frame
spends exactly its budget: one evaluation of the start pose (so that a stage that finds nothing
better leaves the pose as it was) and the rest split over the stages by their shares (by default
each stage's number of free parameters), largest remainders first.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np

from mmocap.config import StageConfig, TrackerConfig, default_population
from mmocap.errors import MmocapError
from mmocap.search.base import FrameResult, StageOptimizer, StageProblem
from mmocap.search.stage import run_stage
from mmocap.skeleton import JOINTS, N_PARAMS

BODY_PARTS: dict[str, tuple[str, ...]] = {
    "left-arm": ("LShoulder", "LElbow", "LWrist"),
    "right-arm": ("RShoulder", "RElbow", "RWrist"),
    "left-leg": ("LHip", "LKnee", "LAnkle"),
    "right-leg": ("RHip", "RKnee", "RAnkle"),
    "head": ("Neck",),
    "left-forearm": ("LElbow", "LWrist"),
}
"""Named stages of the built-in hierarchies (and the moving sets ``mmocap bench --moving`` times)."""

BUILTIN_HIERARCHIES: dict[str, tuple[tuple[str, ...], ...]] = {
    # Root and spine; neck; left arm; right arm; left leg; right leg.
    "6-step": (("Root", "BottomSpine", "UpperSpine"), BODY_PARTS["head"], BODY_PARTS["left-arm"], BODY_PARTS["right-arm"],
               BODY_PARTS["left-leg"], BODY_PARTS["right-leg"]),  # fmt: skip
    # The same with the torso in three and each limb's upper and lower part apart.
    "12-step": (
        ("Root",), ("BottomSpine",), ("UpperSpine",), BODY_PARTS["head"],
        ("LShoulder",), BODY_PARTS["left-forearm"], ("RShoulder",), ("RElbow", "RWrist"),
        ("LHip",), ("LKnee", "LAnkle"), ("RHip",), ("RKnee", "RAnkle"),
    ),  # fmt: skip
}


@dataclass(frozen=True)
class PlannedStage:
    """A stage ready to run: joint indices, searched parameters (51,) bool, budget, population, step factor."""

    joints: tuple[int, ...]
    active: np.ndarray
    evaluations: int
    population: int
    sigma_scale: float


def joint_parameters(joints) -> np.ndarray:
    """The parameters of joint indices ``joints``, ``(51,) bool``: their rotations, and the
    translation with the Root."""
    mask = np.zeros(N_PARAMS, dtype=bool)
    for j in joints:
        mask[3 + 3 * j : 6 + 3 * j] = True
        if j == 0:
            mask[:3] = True
    return mask


def builtin_stages(name: str) -> tuple[StageConfig, ...]:
    """The stages of a built-in hierarchy, each with the config's defaults (a share by free
    parameters, the step sizes as they are, ``tracker.stage_population``); MmocapError naming
    ``tracker.hierarchy`` if unknown."""
    if name not in BUILTIN_HIERARCHIES:
        raise MmocapError(f"unknown hierarchy {name!r}; built-ins are {', '.join(BUILTIN_HIERARCHIES)}, or give a list of stages",
                          source="tracker.hierarchy")  # fmt: skip
    return tuple(StageConfig(joints=list(joints)) for joints in BUILTIN_HIERARCHIES[name])


def plan_stages(
    stages: tuple[StageConfig, ...],
    evaluations: int,
    dof_mask: np.ndarray,
    passes: int = 1,
    refine: float = 0.0,
    refine_population: int | None = None,
    stage_population: int | None = None,
    hierarchy_evaluations: int | None = None,
) -> list[PlannedStage]:
    """Check a hierarchy and split a frame's budget over its stages.

    Parameters
    ----------
    stages : tuple of StageConfig
        One pass, in order (``tracker.hierarchy``'s stages, or :func:`builtin_stages`).
    evaluations : int
        The frame's budget; one evaluation goes to the start pose.
    dof_mask : (51,) bool
        The free parameters.
    passes : int
        Times the hierarchy is run.
    refine : float
        Share of the budget (0 <= refine < 1) for a last stage over every free parameter.
    refine_population : int, optional
        That stage's population (pycma's default for 39 parameters when omitted).
    stage_population : int, optional
        The population of stages that give none (pycma's default ``4 + 3 ln D`` when None).
        Unlike a stage's own population it gives way to a small budget: such a stage gets
        ``max(2, min(stage_population, budget))``, so that small budgets still run and large ones
        spend fewer, larger generations (each costs pycma ~0.5 ms whatever its size).
    hierarchy_evaluations : int, optional
        Most evaluations the hierarchy's stages spend (all passes together); what the budget has
        beyond it goes to the full-body refinement
        (:meth:`mmocap.config.TrackerConfig.refinement_share`). None: no cap.

    Returns
    -------
    list of PlannedStage
        In the order they run; their budgets add up to ``evaluations - 1``.

    Raises
    ------
    MmocapError
        Naming ``tracker.hierarchy`` (unknown joint, a joint in two stages, no free parameter,
        shares given for some stages only or not adding up to 1), ``tracker.refine`` or
        ``tracker.evaluations`` (a stage's budget below its population).
    """
    key = "tracker.hierarchy"
    if not stages:
        raise MmocapError("give at least one stage", source=key)
    seen: dict[str, int] = {}
    masks = []
    for number, spec in enumerate(stages, start=1):
        if not spec.joints:
            raise MmocapError(f"stage {number} has no joints", source=key)
        for name in spec.joints:
            if name not in JOINTS:
                raise MmocapError(f"stage {number}: unknown joint {name!r}; joints are {', '.join(JOINTS)}", source=key)
            if name in seen:
                where = f"stages {seen[name]} and {number}" if seen[name] != number else f"stage {number} twice"
                raise MmocapError(f"joint {name} is in {where}; a joint can be in one stage of a pass", source=key)
            seen[name] = number
        mask = joint_parameters([JOINTS.index(name) for name in spec.joints]) & dof_mask
        if not mask.any():
            raise MmocapError(f"stage {number} ({', '.join(spec.joints)}) has no free parameter", source=key)
        masks.append(mask)
    given = [spec.share is not None for spec in stages]
    if any(given) and not all(given):
        raise MmocapError("give a share to every stage or to none (none: shares by free parameters)", source=key)
    if all(given):
        shares = np.array([spec.share for spec in stages], dtype=np.float64)
        if np.any(shares <= 0) or abs(shares.sum() - 1.0) > 1e-6:
            raise MmocapError(f"stage shares must be positive and add up to 1, got {shares.sum():.6g}", source=key)
    else:
        shares = np.array([mask.sum() for mask in masks], dtype=np.float64)
        shares /= shares.sum()
    if not 0.0 <= refine < 1.0:
        raise MmocapError(f"must be within [0, 1), got {refine}", source="tracker.refine")
    if hierarchy_evaluations is not None and hierarchy_evaluations < 1:
        raise MmocapError(f"must be at least 1, got {hierarchy_evaluations}", source="tracker.hierarchy_evaluations")
    refine = TrackerConfig.refinement_share(evaluations, refine, hierarchy_evaluations)
    weights = [share * (1.0 - refine) / passes for _ in range(passes) for share in shares]
    if refine > 0:
        weights.append(refine)
    budgets = _split(evaluations - 1, np.array(weights))
    planned = []
    for i, budget in enumerate(budgets):
        if i < passes * len(stages):
            spec, mask = stages[i % len(stages)], masks[i % len(stages)]
            joints = tuple(JOINTS.index(name) for name in spec.joints)
            population = spec.population or _fitted(stage_population, int(mask.sum()), budget)
            sigma_scale = spec.sigma_scale
            label = f"stage {i % len(stages) + 1} ({', '.join(spec.joints)})"
        else:
            joints, mask = tuple(range(len(JOINTS))), np.asarray(dof_mask, dtype=bool)
            population = _fitted(refine_population, int(mask.sum()), budget)
            sigma_scale, label = 1.0, "the full-body refinement"
        if population < 2:
            raise MmocapError(f"{label}: population must be at least 2, got {population}", source=key)
        if budget < population:
            raise MmocapError(f"must be at least the population of every stage: {label} gets {budget} evaluations, "
                              f"fewer than its population {population}; raise the budget or give the stage a larger share",
                              source="tracker.evaluations")  # fmt: skip
        planned.append(PlannedStage(joints, mask, int(budget), int(population), float(sigma_scale)))
    return planned


def _fitted(population: int | None, dimension: int, budget: int) -> int:
    """A default population that fits the budget: pycma's default for ``dimension`` when
    ``population`` is None, else ``population`` cut to the budget (at least 2)."""
    if population is None:
        return default_population(dimension)
    return max(2, min(population, budget))


def _split(total: int, weights: np.ndarray) -> list[int]:
    """``total`` split in proportion to ``weights``: floors, then the largest remainders (first on ties)."""
    exact = total * weights / weights.sum()
    budgets = np.floor(exact).astype(int)
    order = np.argsort(-(exact - budgets), kind="stable")
    budgets[order[: total - budgets.sum()]] += 1
    return budgets.tolist()


class HierarchicalSearch:
    """The per-frame search stage by stage, with sub-tree rendering where the evaluator has it.

    Parameters
    ----------
    evaluator : FitnessEvaluator or callable
        ``evaluate(poses)`` (or a plain ``(P, 51) -> (P,)`` callable); its ``set_static`` and
        ``clear_static``, if it has them, are called around each stage.
    lower, upper : (51,) float64
        Bounds.
    sigma : (51,) float64
        Initial step size per parameter (times each stage's ``sigma_scale``).
    stages : list of PlannedStage
        From :func:`plan_stages`.
    optimizer : StageOptimizer
        The population method of every stage (``tracker.optimizer``: :func:`mmocap.search.make_optimizer`).
    """

    def __init__(self, evaluator, lower, upper, sigma, stages: list[PlannedStage], optimizer: StageOptimizer):
        self.fitness = evaluator.evaluate if hasattr(evaluator, "evaluate") else evaluator
        self._set_static = getattr(evaluator, "set_static", None)
        self._clear_static = getattr(evaluator, "clear_static", None)
        self.lower = np.asarray(lower, dtype=np.float64)
        self.upper = np.asarray(upper, dtype=np.float64)
        self.sigma = np.asarray(sigma, dtype=np.float64)
        self.stages = list(stages)
        self.evaluations = 1 + sum(stage.evaluations for stage in self.stages)
        self.optimizer = optimizer

    def optimize(self, start: np.ndarray, seed: int) -> FrameResult:
        """Search from ``start`` (51,) with a generator seeded by ``seed``; see :class:`FrameResult`."""
        rng = np.random.default_rng(seed)
        best = np.clip(np.asarray(start, dtype=np.float64), self.lower, self.upper)
        t = time.perf_counter()
        best_f = float(self.fitness(best[None])[0])
        fitness_seconds, optimizer_seconds, spent = time.perf_counter() - t, 0.0, 1
        try:
            for stage in self.stages:
                t = time.perf_counter()
                if self._set_static is not None:
                    self._set_static(best, stage.joints)
                fitness_seconds += time.perf_counter() - t
                problem = StageProblem(self.fitness, best, stage.active, self.lower, self.upper,
                                       self.sigma * stage.sigma_scale, stage.evaluations, stage.population)  # fmt: skip
                outcome = run_stage(self.optimizer, problem, rng)
                fitness_seconds += outcome.fitness_seconds
                optimizer_seconds += outcome.optimizer_seconds
                spent += outcome.evaluations
                if outcome.fitness < best_f:
                    best, best_f = outcome.pose, outcome.fitness
        finally:
            if self._clear_static is not None:
                self._clear_static()
        return FrameResult(best, best_f, spent, fitness_seconds, optimizer_seconds)
