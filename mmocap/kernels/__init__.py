"""Fitness strategies behind one contract (:class:`mmocap.kernels.base.FitnessEvaluator`).

Strategy modules are imported only when asked for, so that choosing ``numpy`` never compiles
numba kernels and no strategy imports numba.cuda unless a GPU strategy is chosen. What is known
about each strategy (its device, whether only ``mmocap bench`` runs it, whether it renders only
the moving joints of a partial search) is written once, in :data:`REGISTRY`; every list of
strategy names is derived from it.
"""

from __future__ import annotations

import importlib
from dataclasses import dataclass

from mmocap.errors import MmocapError


@dataclass(frozen=True)
class StrategyInfo:
    """One fitness strategy.

    Attributes
    ----------
    name : str
    module, class_name : str
        Where its evaluator class lives (imported on first use).
    device : {"cpu", "gpu"}
    bench_only : bool
        Not exact against the reference, so only ``mmocap bench`` runs it, never the tracker.
    subtree : bool
        Implements sub-tree rendering (``set_static``: only the moving joints are rasterised);
        the others render every candidate in full, with the same counts.
    """

    name: str
    module: str
    class_name: str
    device: str = "cpu"
    bench_only: bool = False
    subtree: bool = False


# Order: the paper's Table 1 columns, then the benchmark-only peer.
REGISTRY: dict[str, StrategyInfo] = {
    info.name: info
    for info in (
        StrategyInfo("numpy", "mmocap.kernels.reference", "NumpyEvaluator", subtree=True),
        StrategyInfo("naive", "mmocap.kernels.naive", "NaiveEvaluator", subtree=True),
        StrategyInfo("simd", "mmocap.kernels.simd", "SimdEvaluator", subtree=True),
        StrategyInfo("threads", "mmocap.kernels.naive", "ThreadsEvaluator", subtree=True),
        StrategyInfo("threads-simd", "mmocap.kernels.simd", "ThreadsSimdEvaluator", subtree=True),
        StrategyInfo("cuda", "mmocap.kernels.cuda", "CudaEvaluator", device="gpu"),
        StrategyInfo("multi-cuda", "mmocap.kernels.cuda", "MultiCudaEvaluator", device="gpu"),
        StrategyInfo("opencv-triangles", "mmocap.kernels.opencv_triangles", "OpenCVTrianglesEvaluator", bench_only=True),
    )
}
STRATEGIES: tuple[str, ...] = tuple(name for name, info in REGISTRY.items() if not info.bench_only)
"""Strategies the tracker can use; all return the reference's exact counts."""
BENCH_STRATEGIES: tuple[str, ...] = tuple(REGISTRY)
"""Everything ``mmocap bench`` can measure, including the ``opencv-triangles`` peer."""
GPU_STRATEGIES: tuple[str, ...] = tuple(name for name, info in REGISTRY.items() if info.device == "gpu")
CPU_STRATEGIES: tuple[str, ...] = tuple(name for name in STRATEGIES if REGISTRY[name].device == "cpu")
"""Tracker strategies that need no GPU."""
SUBTREE_STRATEGIES: tuple[str, ...] = tuple(name for name in STRATEGIES if REGISTRY[name].subtree)
"""Tracker strategies that rasterise only the moving joints after ``set_static``."""


def check_strategy(name: str, allowed: tuple[str, ...] = STRATEGIES) -> str:
    """Return ``name`` if it is a known strategy, else raise MmocapError listing the choices."""
    if name not in allowed:
        raise MmocapError(f"unknown strategy {name!r}; choose one of {', '.join(allowed)}", source="strategy")
    return name


def evaluator_class(name: str):
    """The evaluator class of strategy ``name`` (imports its module)."""
    info = REGISTRY[check_strategy(name, BENCH_STRATEGIES)]
    return getattr(importlib.import_module(info.module), info.class_name)


def make_evaluator(name: str, body, cameras, **options):
    """Build strategy ``name`` for a body and its cameras; see :class:`FitnessEvaluator`."""
    return evaluator_class(name)(body, cameras, **options)
