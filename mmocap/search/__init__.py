"""Per-frame pose searches: ``flat`` (one stage over the 39 free parameters) and
``hierarchical`` (the body part by part, :mod:`mmocap.search.hierarchy`), behind one interface:
``search.optimize(start (51,), seed) -> FrameResult``, exactly ``tracker.evaluations`` fitness
evaluations per frame, all randomness from the seed. Either runs its stages with the stage
optimiser ``tracker.optimizer`` names (:data:`OPTIMIZERS`), every one of them driven by
:func:`mmocap.search.stage.run_stage`.
"""

from __future__ import annotations

from typing import get_args

import numpy as np

from mmocap.config import TrackerConfig
from mmocap.plan import make_plan
from mmocap.search.base import AskTell, FrameResult, StageOptimizer, StageOutcome, StageProblem
from mmocap.search.flat import FlatSearch
from mmocap.search.hierarchy import HierarchicalSearch
from mmocap.search.stage import Subspace, run_stage

SEARCHES: tuple[str, ...] = get_args(TrackerConfig.model_fields["search"].annotation)
OPTIMIZERS: tuple[str, ...] = get_args(TrackerConfig.model_fields["optimizer"].annotation)

__all__ = ["OPTIMIZERS", "SEARCHES", "AskTell", "FlatSearch", "FrameResult", "HierarchicalSearch", "StageOptimizer",
           "StageOutcome", "StageProblem", "Subspace", "cmaes_optimizer", "make_optimizer", "make_search", "run_stage"]


def make_search(tracker: TrackerConfig, evaluator, lower: np.ndarray, upper: np.ndarray, dof_mask: np.ndarray,
                previous_pass_check=None):
    """The search ``tracker`` asks for, over ``evaluator``'s fitness. With ``previous_pass_check``
    (in a refined pass with ``tracker.previous_pass``: the same fitness, to be set on the previous
    pass's masks) it is followed by the previous pass's pose
    (:class:`mmocap.search.previous_pass.PreviousPassPose`, its evaluations taken from the budget)."""
    if previous_pass_check is not None:
        from mmocap.search.previous_pass import EVALUATIONS, PreviousPassPose

        within = tracker.model_copy(update={"evaluations": tracker.evaluations - EVALUATIONS})
        return PreviousPassPose(make_search(within, evaluator, lower, upper, dof_mask), evaluator, previous_pass_check)
    sigma = np.full(len(lower), tracker.sigma_rotation)
    sigma[:3] = tracker.sigma_translation
    optimizer = make_optimizer(tracker)
    samples = tracker.limb_restarts
    if samples:
        from mmocap.search.restarts import LimbRestarts, limb_masks, restart_evaluations

        limbs = limb_masks(dof_mask)
        tracker = tracker.model_copy(update={"evaluations": tracker.evaluations - restart_evaluations(samples, len(limbs))})
    if tracker.search == "flat":
        search = FlatSearch(evaluator.evaluate, lower, upper, dof_mask, sigma, tracker.evaluations,
                            tracker.flat_population(int(np.count_nonzero(dof_mask))), optimizer)
    else:
        search = HierarchicalSearch(evaluator, lower, upper, sigma, make_plan(tracker, dof_mask), optimizer)
    if not samples:
        return search
    return LimbRestarts(search, evaluator, lower, upper, sigma, limbs, samples, optimizer)


def make_optimizer(tracker: TrackerConfig) -> StageOptimizer:
    """The stage optimiser ``tracker.optimizer`` names, with its options (``tracker.pso`` ...)."""
    if tracker.optimizer == "pso":
        from mmocap.search.pso import Pso

        return Pso(tracker.pso)
    if tracker.optimizer == "de":
        from mmocap.search.de import De

        return De(tracker.de)
    if tracker.optimizer == "apf":
        from mmocap.search.apf import Apf

        return Apf(tracker.apf)
    return cmaes_optimizer(tracker.cmaes, tracker.search)


def cmaes_optimizer(cmaes, search: str) -> StageOptimizer:
    """The CMA-ES a ``tracker.cmaes`` section (a ``CmaesConfig``) asks for in ``search``: pycma's
    own loop, or the NumPy sep-CMA-ES loop that sends the same candidates."""
    if cmaes.implementation == "numpy":
        from mmocap.search.sep_cmaes import SepCmaEs

        return SepCmaEs(active=cmaes.active_in(search))
    from mmocap.search.cmaes import CmaEs  # imports pycma only when a search is built

    return CmaEs(cmaes.pycma_options(search))
