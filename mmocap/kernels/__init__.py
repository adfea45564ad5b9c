"""Fitness strategies behind one contract (:class:`mmocap.kernels.base.FitnessEvaluator`).

Strategy modules are imported only when asked for, so that choosing ``numpy`` never compiles
numba kernels and no strategy imports numba.cuda unless a GPU strategy is chosen.
"""

from __future__ import annotations

import importlib

from mmocap.errors import MmocapError

# name -> (module, class). Order: the paper's Table 1 columns, then the benchmark-only peer.
_REGISTRY = {
    "numpy": ("mmocap.kernels.reference", "NumpyEvaluator"),
    "naive": ("mmocap.kernels.cpu", "NaiveEvaluator"),
    "simd": ("mmocap.kernels.cpu", "SimdEvaluator"),
    "threads": ("mmocap.kernels.cpu", "ThreadsEvaluator"),
    "threads-simd": ("mmocap.kernels.cpu", "ThreadsSimdEvaluator"),
    "cuda": ("mmocap.kernels.cuda", "CudaEvaluator"),
    "multi-cuda": ("mmocap.kernels.cuda", "MultiCudaEvaluator"),
    "opencv-triangles": ("mmocap.kernels.opencv_triangles", "OpenCVTrianglesEvaluator"),
}
STRATEGIES: tuple[str, ...] = tuple(name for name in _REGISTRY if name != "opencv-triangles")
"""Strategies the tracker can use; all return the reference's exact counts."""
BENCH_STRATEGIES: tuple[str, ...] = tuple(_REGISTRY)
"""Everything ``mmocap bench`` can measure, including the ``opencv-triangles`` peer."""
GPU_STRATEGIES: tuple[str, ...] = ("cuda", "multi-cuda")


def check_strategy(name: str, allowed: tuple[str, ...] = STRATEGIES) -> str:
    """Return ``name`` if it is a known strategy, else raise MmocapError listing the choices."""
    if name not in allowed:
        raise MmocapError(f"unknown strategy {name!r}; choose one of {', '.join(allowed)}", source="strategy")
    return name


def evaluator_class(name: str):
    """The evaluator class of strategy ``name`` (imports its module)."""
    module_name, class_name = _REGISTRY[check_strategy(name, BENCH_STRATEGIES)]
    return getattr(importlib.import_module(module_name), class_name)


def make_evaluator(name: str, body, cameras, **options):
    """Build strategy ``name`` for a body and its cameras; see :class:`FitnessEvaluator`."""
    return evaluator_class(name)(body, cameras, **options)
