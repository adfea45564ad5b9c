"""Each stage optimiser's own time per generation, with a fitness that costs next to nothing.

Usage::

    python scripts/optimizer_overhead.py [--population 20] [--generations 30] [--repeats 21]
    python scripts/optimizer_overhead.py --frame [--evaluations 1500] [--repeats 21]

Every optimiser (CMA-ES as the hierarchical search runs it, PSO, DE, APF) solves one stage of
``population x generations`` evaluations over 7 parameters (the first seven free ones, a
hierarchical stage's size) and over all 39, on a quadratic bowl (one NumPy expression per
batch). Its ``optimizer_seconds`` (everything outside the fitness calls, its set-up included)
over the generations is its time per generation; APF runs ``generations`` layers, so that each
layer has ``population`` particles. The optimisers take turns in every repeat, so that load from
other processes hits them alike; the table has the medians (µs per generation) and each one's
ratio to CMA-ES at the same dimension.

With ``--frame`` it times what CMA-ES costs a frame of the flat search instead: one stage of
``--evaluations`` over all 39 parameters for each ``tracker.cmaes`` variant (full, passive,
diagonal, and diagonal with ``implementation: numpy``) at populations 20, 40 and 60, in ms, with
the ratio to full CMA-ES at population 20, BLAS held to one thread as ``mmocap track`` holds it.
Inside the tracker pycma costs more (likely the kernels evicting its working set from the
caches), so this is the least a frame can spend in it.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from mmocap import skeleton  # noqa: E402
from mmocap.config import ApfConfig, CmaesConfig, DeConfig, PsoConfig  # noqa: E402
from mmocap.search import cmaes_optimizer, run_stage  # noqa: E402
from mmocap.search.apf import Apf  # noqa: E402
from mmocap.search.base import StageProblem  # noqa: E402
from mmocap.search.de import De  # noqa: E402
from mmocap.search.pso import Pso  # noqa: E402


def optimizers(generations: int) -> dict:
    """The optimisers timed, by the name the table gives them."""
    return {
        # Plain CMA, as the hierarchical search runs it: active CMA (the flat search's) costs about
        # the same per generation but, near a noiseless bowl's optimum, drives a variance below zero.
        "cmaes": cmaes_optimizer(CmaesConfig(), "hierarchical"),
        "pso": Pso(PsoConfig()),
        "de": De(DeConfig()),
        "apf": Apf(ApfConfig(layers=generations)),
    }


def stage(active: np.ndarray, population: int, generations: int) -> StageProblem:
    """A stage over ``active`` (51,) bool from the rest pose, on a quadratic bowl a frame's motion away."""
    limits = skeleton.load_joint_limits()
    start = limits.clip(skeleton.rest_pose([0.5, 0.2, 1.0]))
    target = limits.clip(start + 0.05)
    sigma = np.full(51, 0.06)
    sigma[:3] = 0.02
    return StageProblem(lambda poses: ((poses - target) ** 2).sum(axis=1), start, active, limits.lower, limits.upper,
                        sigma, population * generations, population)


CMAES_VARIANTS = {
    "full": CmaesConfig(),
    "passive": CmaesConfig(active=False),
    "diagonal": CmaesConfig(covariance="diagonal"),
    "diagonal, numpy": CmaesConfig(covariance="diagonal", implementation="numpy"),
}
"""The ``tracker.cmaes`` sections timed, in the flat search."""


def frame_table(evaluations: int, repeats: int, populations=(20, 40, 60)) -> None:
    """Print pycma's ms per flat frame for each variant and population (medians over the repeats)."""
    times = {(name, population): [] for name in CMAES_VARIANTS for population in populations}
    for repeat in range(repeats + 1):
        for population in populations:
            problem = stage(skeleton.DEFAULT_DOF_MASK, population, 1)
            problem = StageProblem(problem.fitness, problem.start, problem.active, problem.lower, problem.upper,
                                   problem.sigma, evaluations, population)
            for name, section in CMAES_VARIANTS.items():
                outcome = run_stage(cmaes_optimizer(section, "flat"), problem, np.random.default_rng(repeat))
                if repeat:  # the first round warms caches
                    times[(name, population)].append(outcome.optimizer_seconds * 1e3)
    print(f"CMA-ES's own ms for {evaluations} evaluations over 39 parameters, median of {repeats}\n")
    print("| variant | " + " | ".join(f"population {p}" for p in populations) + " |")
    print("| --- |" + " ---: |" * len(populations))
    base = np.median(times[("full", populations[0])])
    for name in CMAES_VARIANTS:
        cells = [f"{np.median(times[(name, p)]):.1f} ({np.median(times[(name, p)]) / base:.2f})" for p in populations]
        print(f"| {name} | " + " | ".join(cells) + " |")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--population", type=int, default=20)
    parser.add_argument("--generations", type=int, default=30)
    parser.add_argument("--repeats", type=int, default=21)
    parser.add_argument("--frame", action="store_true", help="pycma's ms per flat frame for each tracker.cmaes variant")
    parser.add_argument("--evaluations", type=int, default=1500, help="with --frame: evaluations per frame")
    args = parser.parse_args()
    if args.frame:
        from threadpoolctl import threadpool_limits

        with threadpool_limits(limits=1, user_api="blas"):  # as mmocap track runs pycma
            frame_table(args.evaluations, args.repeats)
        return
    first_seven = np.zeros(51, dtype=bool)
    first_seven[np.flatnonzero(skeleton.DEFAULT_DOF_MASK)[:7]] = True  # the root and a spine rotation: a stage's size
    masks = {7: first_seven, 39: skeleton.DEFAULT_DOF_MASK}
    named = optimizers(args.generations)
    times = {(name, d): [] for name in named for d in masks}
    for repeat in range(args.repeats + 1):
        for d, mask in masks.items():
            problem = stage(mask, args.population, args.generations)
            for name, optimizer in named.items():
                outcome = run_stage(optimizer, problem, np.random.default_rng(repeat))
                if repeat:  # the first round warms caches (pycma's option defaults, NumPy's dispatch)
                    times[(name, d)].append(outcome.optimizer_seconds / args.generations * 1e6)
    print(f"population {args.population}, {args.generations} generations, median of {args.repeats} (µs per generation)\n")
    print("| optimizer | D = 7 | / cmaes | D = 39 | / cmaes |")
    print("| --- | ---: | ---: | ---: | ---: |")
    base = {d: np.median(times[("cmaes", d)]) for d in masks}
    for name in named:
        cells = []
        for d in masks:
            median = np.median(times[(name, d)])
            cells += [f"{median:.0f}", f"{median / base[d]:.2f}"]
        print(f"| {name} | " + " | ".join(cells) + " |")


if __name__ == "__main__":
    main()
