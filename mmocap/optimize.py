"""The flat per-frame search, kept importable here: see :mod:`mmocap.search`."""

from mmocap.search.base import FrameResult
from mmocap.search.flat import FrameOptimizer

__all__ = ["FrameOptimizer", "FrameResult"]
