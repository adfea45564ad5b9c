"""What the search tests share: each stage optimiser as the config builds it, seeded stage problems
on a quadratic bowl that records its calls, and an optimiser wrapper that records what it is
asked and told."""

from __future__ import annotations

import numpy as np

from mmocap import skeleton
from mmocap.config import TrackerConfig
from mmocap.search import make_optimizer
from mmocap.search.base import StageProblem

MASK = skeleton.DEFAULT_DOF_MASK
LIMITS = skeleton.load_joint_limits()

OPTIMIZER_CONFIGS = {
    "cmaes": {"optimizer": "cmaes"},
    "cmaes-numpy": {"optimizer": "cmaes", "cmaes": {"covariance": "diagonal", "implementation": "numpy"}},
    "pso": {"optimizer": "pso"},
    "de": {"optimizer": "de"},
    "apf": {"optimizer": "apf"},
}
"""Every stage optimiser by name: pycma's CMA-ES, the lean sep-CMA-ES, PSO, DE and APF, as
``tracker`` sections."""


def optimizer(name: str, search: str = "flat"):
    """The stage optimiser ``name`` (:data:`OPTIMIZER_CONFIGS`) with the config's defaults, as ``search`` builds it."""
    return make_optimizer(TrackerConfig.model_validate(dict(OPTIMIZER_CONFIGS[name], search=search)))


def counting(target: np.ndarray):
    """A quadratic bowl around ``target`` (51,) and the list of every batch it is given."""
    calls: list[np.ndarray] = []

    def fitness(poses):
        calls.append(poses.copy())
        return ((poses - target) ** 2).sum(axis=1)

    return fitness, calls


def rest_start() -> np.ndarray:
    """The rest pose standing at (0.5, 0.2, 1.0), inside the joint limits."""
    return LIMITS.clip(skeleton.rest_pose([0.5, 0.2, 1.0]))


def stage(fitness, evaluations: int, population: int, active=MASK, start=None, sigma: float = 0.06) -> StageProblem:
    """A stage within the joint limits from ``start`` (the rest pose when None), steps 2 cm and ``sigma`` rad."""
    start = rest_start() if start is None else start
    steps = np.full(51, sigma)
    steps[:3] = 0.02
    return StageProblem(fitness, LIMITS.clip(start), active, LIMITS.lower, LIMITS.upper, steps, evaluations, population)


def left_arm() -> np.ndarray:
    """The free parameters of the left arm, ``(51,) bool``: a stage of the default 6-step hierarchy."""
    from mmocap.plan import BODY_PARTS, joint_parameters

    return joint_parameters([skeleton.JOINTS.index(name) for name in BODY_PARTS["left-arm"]]) & MASK


class Recorder:
    """A stage optimiser wrapped to record each generation it asks for and each it is told.

    With ``clock`` (an object whose ``now`` the test's fake ``time.perf_counter`` reads), every
    ``ask`` takes ``ask_s`` seconds on it and every ``tell`` ``tell_s``.
    """

    def __init__(self, inner, clock=None, ask_s: float = 0.0, tell_s: float = 0.0):
        self.inner, self.clock, self.ask_s, self.tell_s = inner, clock, ask_s, tell_s
        self.asked: list[np.ndarray] = []
        self.told: list[np.ndarray] = []

    def start(self, space, rng):
        self.search = self.inner.start(space, rng)
        return self

    def ask(self):
        candidates = self.search.ask()
        self.asked.append(np.array(candidates, copy=True))
        if self.clock is not None:
            self.clock.now += self.ask_s
        return candidates

    def tell(self, values):
        self.told.append(np.array(values, copy=True))
        if self.clock is not None:
            self.clock.now += self.tell_s
        self.search.tell(values)
