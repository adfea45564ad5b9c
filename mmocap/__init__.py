"""mmocap: markerless multi-camera human motion capture with CMA-ES and silhouette fitness kernels."""

__version__ = "0.1.0"
