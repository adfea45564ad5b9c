"""The hierarchical search's plan: its stages, their budgets and populations, from the config alone.

A *hierarchy* is an ordered list of stages, each a set of joints whose free parameters one stage
optimiser searches while the rest of the body is held (:mod:`mmocap.search.hierarchy` runs it).
:func:`plan_stages` checks a hierarchy and splits a frame's budget over its stages; the config
checks every plan when it is read (:class:`mmocap.config.TrackerConfig`), so this module sits
below the config and imports neither it nor the search.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from mmocap.errors import MmocapError
from mmocap.skeleton import DEFAULT_DOF_MASK, JOINTS, N_PARAMS

#: The parameters every search and stage tracks by default.
ACTIVE_DOF = int(DEFAULT_DOF_MASK.sum())


def default_population(dimension: int = ACTIVE_DOF) -> int:
    """pycma's default CMA-ES population ``4 + floor(3 ln D)`` for ``D`` searched parameters: 14 for
    the tracked 39, the population of every search or stage given none."""
    return 4 + int(3 * math.log(dimension))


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
               BODY_PARTS["left-leg"], BODY_PARTS["right-leg"]),
    # The same with the torso in three and each limb's upper and lower part apart.
    "12-step": (
        ("Root",), ("BottomSpine",), ("UpperSpine",), BODY_PARTS["head"],
        ("LShoulder",), BODY_PARTS["left-forearm"], ("RShoulder",), ("RElbow", "RWrist"),
        ("LHip",), ("LKnee", "LAnkle"), ("RHip",), ("RKnee", "RAnkle"),
    ),
}


#: The joints each limb restart (``tracker.limb_restarts``, :mod:`mmocap.search.restarts`) draws
#: and searches: the wrist and the ankle stay as tracked (a hand or a foot moves little of a
#: silhouette, and drawn at random would only add noise).
RESTARTED_LIMBS: tuple[tuple[str, ...], ...] = (
    ("LShoulder", "LElbow"), ("RShoulder", "RElbow"), ("LHip", "LKnee"), ("RHip", "RKnee"),
)
#: Generations of a limb restart's local search: its population is its budget over this.
LOCAL_GENERATIONS = 4


def restart_evaluations(samples: int, limbs: int = len(RESTARTED_LIMBS)) -> int:
    """The evaluations a frame's limb restarts spend: ``samples`` draws and as many local ones per limb."""
    return 2 * samples * limbs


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


def hierarchy_capped(evaluations: int, cap: int | None) -> bool:
    """Whether ``hierarchy_evaluations`` (``cap``; None: no cap) splits a hierarchical frame's
    budget of ``evaluations``: one goes to the start pose, and the ``evaluations - 1`` of the
    stages are more than the hierarchy may spend, the rest going to a full-body refinement."""
    return cap is not None and evaluations - 1 > cap

def refinement_share(evaluations: int, refine: float, cap: int | None) -> float:
    """The full-body refinement's share of a hierarchical frame's stages (``evaluations - 1``):
    ``refine``, or where the cap splits the budget (:func:`hierarchy_capped`) at least what the
    hierarchy's stages may not spend, ``1 - cap / (evaluations - 1)``."""
    if not hierarchy_capped(evaluations, cap):
        return refine
    return max(refine, 1.0 - cap / (evaluations - 1))


def plan_stages(
    stages,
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
    stages : sequence of StageConfig
        One pass, in order (``TrackerConfig.stages()``: ``tracker.hierarchy``'s, or a built-in's);
        anything with ``joints``, ``share``, ``sigma_scale`` and ``population``.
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
        (:func:`refinement_share`). None: no cap.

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
    refine = refinement_share(evaluations, refine, hierarchy_evaluations)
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
                              source="tracker.evaluations")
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


def make_plan(tracker, dof_mask: np.ndarray | None = None) -> list[PlannedStage]:
    """The planned stages of a hierarchical ``tracker`` config (a ``TrackerConfig``; MmocapError
    naming the key if bad)."""
    mask = DEFAULT_DOF_MASK if dof_mask is None else dof_mask
    return plan_stages(tracker.stages(), tracker.evaluations, mask, tracker.passes, tracker.refine, tracker.population,
                       tracker.stage_population, tracker.hierarchy_evaluations)
