"""Single-thread ablations of the ``simd`` kernel, timed in CPU time (robust on a shared machine).

Usage::

    python scripts/bench_kernels.py [--vertices 27393] [--repeats 15]

``mmocap bench`` reports wall-clock medians of every strategy; this script explains ``simd``:
it times ``naive``, ``simd`` and ``simd`` with cone culling turned off (one cluster per joint) on
``mmocap bench``'s scene, interleaving the variants so that load from other processes hits them
alike, and prints how many vertices the cone test keeps and how many vectorised loops it starts.
Times are process CPU time per (pose, camera) evaluation, minimum and median over the repeats.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from mmocap.bench import bench_scene  # noqa: E402
from mmocap.kernels import make_evaluator  # noqa: E402
from mmocap.kernels.base import projection_parameters  # noqa: E402
from mmocap.kernels.clusters import cull_clusters  # noqa: E402


def culling_stats(evaluator, params) -> tuple[float, float]:
    """Mean vertices kept (padding included) and vectorised loops started per (pose, camera)."""
    layout = evaluator.layout
    kept = loops = 0
    n_poses, n_cameras = params.patch.shape[:2]
    for p in range(n_poses):
        for c in range(n_cameras):
            for j in range(16):
                k0, k1 = layout.joint_cluster[j], layout.joint_cluster[j + 1]
                away = np.zeros(max(k1 - k0, 1), dtype=bool)
                cull_clusters(layout.cones, k0, k1, params.cam_local[p, c, j], away)
                sizes = np.diff(layout.cluster_start[k0:k1 + 1])
                kept += int(sizes[~away[: k1 - k0]].sum())
                loops += int(np.sum(np.diff(np.concatenate([[1], away[: k1 - k0].astype(int)])) == -1))
    tasks = n_poses * n_cameras
    return kept / tasks, loops / tasks


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--vertices", type=int, default=27393)
    parser.add_argument("--repeats", type=int, default=15)
    args = parser.parse_args()
    body, cameras, masks, poses = bench_scene(args.vertices, 640, 480, 7, 15, seed=0)
    variants = {
        "naive": make_evaluator("naive", body, cameras),
        "simd": make_evaluator("simd", body, cameras),
        "simd, no cone culling": make_evaluator("simd", body, cameras, cluster_size=10**9),
    }
    params = projection_parameters(poses, variants["simd"].scene)
    times: dict[str, list[float]] = {name: [] for name in variants}
    for evaluator in variants.values():
        evaluator.set_masks(masks)
        evaluator.counts(poses)  # compile or load from the cache
    for _ in range(args.repeats):
        for name, evaluator in variants.items():
            start = time.process_time()
            evaluator._counts(params)
            times[name].append(time.process_time() - start)
    tasks = poses.shape[0] * len(cameras)
    print(f"{args.vertices} vertices, 640x480, 7 cameras, population 15; CPU us per (pose, camera), min / median")
    for name, samples in times.items():
        print(f"  {name:24s} {min(samples) / tasks * 1e6:8.1f} / {np.median(samples) / tasks * 1e6:8.1f}")
    for name in ("simd", "simd, no cone culling"):
        kept, loops = culling_stats(variants[name], params)
        print(f"  {name}: {kept:.0f} of {body.n_vertices} vertices kept, {loops:.0f} vectorised loops per (pose, camera)")


if __name__ == "__main__":
    main()
