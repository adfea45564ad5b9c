"""A refined pass's search that also tries the previous pass's pose, whole and limb by limb.

A refined pass (``background.refine_passes``) tracks again, on masks fitted around the previous
pass's body. Where that pass was right and this one loses a limb (an arm swung into the trunk's
silhouette on a frame where the masks are poor), a search that starts from the last frame's pose
does not find the limb again: on seed-1 S1_Gestures, from frame 200 on, the previous pass's
poses fit the refined masks better than the refined pass's own, whose left wrist is 400 mm off.
So after each frame's search (:class:`PreviousPassPose` wraps it) the previous pass's pose of the
frame is tried, then each limb of it in turn (shoulder to wrist, hip to ankle) in the best pose
so far, and kept where it fits better both the refined masks and the previous pass's own. Both:
the refined masks were fitted around the previous pass's body and favour it, a lost arm
included, and a refined pass that takes the previous pass's pose wherever the refined masks
alone prefer it follows that pass into its mistakes (seed-2 S3_Gestures, whose first pass lost
the right arm: 75.2 mm against 50.9 with the search alone; with both masks asked, 49.6). It costs
:data:`EVALUATIONS` evaluations a frame, taken from the search's budget.
"""

from __future__ import annotations

import time

import numpy as np

from mmocap.plan import joint_parameters
from mmocap.search.base import FrameResult
from mmocap.skeleton import JOINTS

#: The limbs taken from the previous pass's pose one at a time, whole chains: a limb the search
#: lost is off from its shoulder or hip down.
LIMBS = (("LShoulder", "LElbow", "LWrist"), ("RShoulder", "RElbow", "RWrist"),
         ("LHip", "LKnee", "LAnkle"), ("RHip", "RKnee", "RAnkle"))
#: Evaluations a frame: the whole pose, then each limb, on both masks, and the search's best on the
#: previous pass's masks.
EVALUATIONS = 2 * (1 + len(LIMBS)) + 1


class PreviousPassPose:
    """A frame's search followed by the previous pass's pose (see the module).

    Parameters
    ----------
    search : FlatSearch, HierarchicalSearch or LimbRestarts
        The frame's search, built with the budget less :data:`EVALUATIONS`.
    evaluator : object with ``evaluate``
        ``evaluate(poses (P, 51)) -> (P,)``, the search's fitness on the refined masks.
    check : object with ``evaluate``
        The same fitness on the previous pass's masks (:meth:`set_prior` gives it each frame's).
    """

    def __init__(self, search, evaluator, check):
        self.search, self.fitness, self.check = search, evaluator.evaluate, check
        self.evaluations = search.evaluations + EVALUATIONS
        self.limbs = [joint_parameters([JOINTS.index(name) for name in limb]) for limb in LIMBS]
        self.prior: np.ndarray | None = None

    def set_prior(self, pose: np.ndarray | None, masks) -> None:
        """The previous pass's pose (51,) of the frame the next :meth:`optimize` searches (None where
        it has none) and its masks of the frame (``(C, H, W) bool``, for ``check``)."""
        self.prior = None if pose is None else np.asarray(pose, dtype=np.float64)
        if self.prior is not None:
            self.check.set_masks(masks)

    def optimize(self, start: np.ndarray, seed: int) -> FrameResult:
        """The search from ``start`` (51,) seeded by ``seed``, then the prior's pose and limbs; see :class:`FrameResult`."""
        result = self.search.optimize(start, seed)
        if self.prior is None:  # a frame the previous pass did not track: the search's alone
            return result
        t0 = time.perf_counter()
        best, best_f = result.pose, float(result.fitness)
        best_check = float(self.check.evaluate(best[None])[0])
        for mask in [None, *self.limbs]:  # the whole pose, then each limb of it in the best pose so far
            candidate = self.prior if mask is None else np.where(mask, self.prior, best)
            value, checked = float(self.fitness(candidate[None])[0]), float(self.check.evaluate(candidate[None])[0])
            if value < best_f and checked < best_check:
                best, best_f, best_check = candidate.copy(), value, checked
        return FrameResult(best, best_f, result.evaluations + EVALUATIONS,
                           result.fitness_seconds + time.perf_counter() - t0, result.optimizer_seconds)
