"""The normal clusters of the ``simd`` strategies: every vertex kept, only back-facing ones culled."""

from __future__ import annotations

import numpy as np
from scenes import small_rig

from mmocap.body import load_body
from mmocap.kernels.base import Scene
from mmocap.kernels.clusters import LANES, cluster_layout, cull_clusters


def test_cluster_layout_keeps_every_vertex_and_culls_only_back_facing_ones():
    scene = Scene.from_body(load_body(3000), small_rig())
    soa, joint_cluster, cluster_start, cones = cluster_layout(scene, cluster_size=40)[:4]
    assert np.all(np.diff(cluster_start) % LANES == 0)
    real = np.isfinite(soa[6])
    original = np.stack([scene.vx, scene.vy, scene.vz, scene.nx, scene.ny, scene.nz, scene.ndotv])
    assert real.sum() == original.shape[1]
    np.testing.assert_array_equal(np.unique(soa[:, real], axis=1), np.unique(original, axis=1))
    rng = np.random.default_rng(1)
    culled = 0
    for _ in range(200):
        # Cameras near and far, in the joints' local frames.
        cam = (rng.normal(size=3) * rng.choice([0.3, 1.0, 5.0, 50.0])).astype(np.float32)
        away = np.zeros(cones.shape[1], dtype=bool)
        cull_clusters(cones, 0, cones.shape[1], cam, away)
        for j in range(16):
            for k in range(joint_cluster[j], joint_cluster[j + 1]):
                if away[k]:
                    culled += 1
                    block = soa[:, cluster_start[k]:cluster_start[k + 1]]
                    facing = ((block[3] * cam[0] + block[4] * cam[1]) + block[5] * cam[2]) > block[6]
                    assert not facing.any()
    assert culled > 0
