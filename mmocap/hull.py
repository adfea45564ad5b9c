"""The visual hull of a person's silhouettes: where on the floor the person stands, without keypoints."""

from __future__ import annotations

import numpy as np

#: Grid step (metres) of the visual hull.
HULL_STEP = 0.04
#: A hull point must fall in the silhouette of all cameras but this many.
HULL_MISSES = 1


def capture_area(cameras, margin: float = 1.0) -> tuple[np.ndarray, np.ndarray]:
    """The floor area (``lo, hi``, (2,) metres) a person can be in: the bounding box of the cameras'
    centres and of where their optical axes pass 1 m above the floor, grown by ``margin``."""
    points = []
    for cam in cameras:
        centre, axis = cam.center, cam.R[2]  # the optical axis, world frame
        points.append(centre[:2])
        if abs(axis[2]) > 1e-6:
            along = (1.0 - centre[2]) / axis[2]
            if along > 0:
                points.append((centre + along * axis)[:2])
    points = np.array(points)
    return points.min(axis=0) - margin, points.max(axis=0) + margin


def visual_hull(masks: np.ndarray, cameras, step: float = HULL_STEP, misses: int = HULL_MISSES,
                distort: bool = False) -> np.ndarray:
    """``(N, 3)`` grid points (metres) that fall inside the silhouette of all but ``misses`` cameras.

    The grid spans :func:`capture_area` from the floor to 2.2 m; ``masks (C, H, W) bool`` are
    undistorted (the pinhole ``cameras``), or raw with ``distort`` (the points then projected
    through the lenses).
    """
    lo, hi = capture_area(cameras)
    xs, ys, zs = (np.arange(a, b + step / 2, step) for a, b in ((lo[0], hi[0]), (lo[1], hi[1]), (0.0, 2.2)))
    grid = np.stack(np.meshgrid(xs, ys, zs, indexing="ij"), axis=-1).reshape(-1, 3)
    inside = np.zeros(len(grid), dtype=np.int64)
    for mask, cam in zip(masks, cameras):
        uv = cam.project(grid, distort=distort)
        with np.errstate(invalid="ignore"):
            cols, rows = np.floor(uv[:, 0] + 0.5), np.floor(uv[:, 1] + 0.5)
            seen = (cols >= 0) & (cols < cam.width) & (rows >= 0) & (rows < cam.height)
        hit = np.zeros(len(grid), dtype=bool)
        hit[seen] = mask[rows[seen].astype(np.int64), cols[seen].astype(np.int64)]
        inside += hit
    return grid[inside >= len(cameras) - misses]
