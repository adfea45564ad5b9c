"""Normal clusters of the ``simd`` strategies: the vertex layout their cone culling reads.

Each joint's vertices are split into clusters of similar normals (:func:`cluster_layout`); a
cluster whose normal cone faces away from the camera holds no vertex the camera sees, and
:func:`cull_clusters` skips it whole (a conservative test: it never drops a visible vertex). The
clusters of a joint are ordered so that a camera's culled clusters lie in few runs, each
cluster is padded to a multiple of :data:`LANES` vertices for the vectorised projection loop,
and each joint gets the bounding box of its vertices for the count box.
"""

from __future__ import annotations

from typing import NamedTuple

import numba
import numpy as np

from mmocap.kernels.base import Scene
from mmocap.kernels.bits import row_view
from mmocap.skeleton import N_JOINTS

# Clusters are padded to a multiple of LANES vertices (float32 lanes of a 256-bit vector), so
# that the vectorised loop never falls into its scalar remainder.
LANES = 8
# About this many vertices per cluster: fewer, larger clusters have wider normal cones and cull
# less; more, smaller ones cost a cone test and a loop start each, and more padding.
CLUSTER_SIZE = 64


@numba.njit(cache=True, error_model="numpy")
def cull_clusters(cones, k0, k1, cl, away):
    """Flag the clusters ``k0:k1`` none of whose vertices can face a camera at ``cl`` (3,) float32.

    ``cones`` (9, K) float64, per cluster: centre ``o`` (3), unit axis ``a`` (3), ``cos θ``,
    ``sin θ`` of the normals' half-angle, and ``ρ'``. For a unit normal within θ of ``a``,
    ``max n·d = |d| cos(φ - θ) = (a·d) cos θ + |a × d| sin θ`` with ``d = c - o``; a vertex at
    ``v`` within ``ρ`` of ``o`` faces the camera only if ``n·(c - v) > 0``, and
    ``n·(c - v) <= n·d + |n| ρ``. ``ρ'`` folds in the normals' float32 lengths and a margin
    that covers the float32 rounding of the per-vertex test. ``away`` (>= k1 - k0,) bool, out.
    A simple loop over structure-of-arrays rows: it vectorises like the ``simd`` projection loop.
    """
    ox, oy, oz = row_view(cones, 0, k0, k1), row_view(cones, 1, k0, k1), row_view(cones, 2, k0, k1)
    ax, ay, az = row_view(cones, 3, k0, k1), row_view(cones, 4, k0, k1), row_view(cones, 5, k0, k1)
    cos_t, sin_t, rho = row_view(cones, 6, k0, k1), row_view(cones, 7, k0, k1), row_view(cones, 8, k0, k1)
    c0, c1, c2 = np.float64(cl[0]), np.float64(cl[1]), np.float64(cl[2])
    for i in range(ox.shape[0]):
        d0, d1, d2 = c0 - ox[i], c1 - oy[i], c2 - oz[i]
        along = ax[i] * d0 + ay[i] * d1 + az[i] * d2
        dd = d0 * d0 + d1 * d1 + d2 * d2
        rest = dd - along * along
        across = np.sqrt(rest if rest > 0.0 else 0.0)
        away[i] = along * cos_t[i] + across * sin_t[i] + rho[i] + 1e-6 * np.sqrt(dd) < 0.0


def _fibonacci_sphere(n: int) -> np.ndarray:
    """``n`` roughly evenly spread unit vectors, ``(n, 3) float64``."""
    i = np.arange(n) + 0.5
    z = 1.0 - 2.0 * i / n
    phi = np.pi * (3.0 - np.sqrt(5.0)) * i
    r = np.sqrt(1.0 - z * z)
    return np.stack([r * np.cos(phi), r * np.sin(phi), z], axis=1)


def _normal_clusters(unit: np.ndarray, k: int) -> tuple[np.ndarray, np.ndarray]:
    """Split unit normals ``(n, 3)`` into ``k`` groups: ``(k, 3)`` centres and ``(n,)`` labels.

    Spherical k-means (Lloyd) seeded with an even spread of directions: tighter cones than the
    seeds alone cull about 5 % more vertices.
    """
    directions = _fibonacci_sphere(k)
    label = np.argmax(unit @ directions.T, axis=1)
    for _ in range(10):
        sums = np.zeros_like(directions)
        np.add.at(sums, label, unit)
        length = np.linalg.norm(sums, axis=1)
        directions = np.where(length[:, None] > 0, sums / np.maximum(length, 1e-30)[:, None], directions)
        label = np.argmax(unit @ directions.T, axis=1)
    return directions, label


def _sweep_order(unit: np.ndarray, label: np.ndarray, directions: np.ndarray) -> np.ndarray:
    """The used direction bins of one joint, in an order that keeps culled clusters together.

    A camera culls the clusters whose normals lie in a cap facing away from it. Most of a limb's
    or the torso's normals are perpendicular to its long axis (the normals' least-spread
    direction), and a cap meets that circle of normals in one arc: sorting the bins by azimuth
    around the axis, in bands of elevation, keeps each camera's culled and kept clusters in a
    few long runs, so the ``simd`` kernels start few vectorised loops.
    """
    axis = np.linalg.eigh(unit.T @ unit)[1][:, 0]
    helper = np.eye(3)[np.argmin(np.abs(axis))]
    e1 = np.cross(axis, helper)
    e1 /= np.linalg.norm(e1)
    e2 = np.cross(axis, e1)
    used = np.unique(label)
    d = directions[used]
    band = np.floor((np.arcsin(np.clip(d @ axis, -1, 1)) + np.pi / 2) / (np.pi / 4))
    return used[np.lexsort((np.arctan2(d @ e2, d @ e1), band))]


class Layout(NamedTuple):
    """The ``simd`` kernels' view of a body: vertices reordered into clusters of similar normals.

    Attributes
    ----------
    soa : (7, M) float32
        Rows vx, vy, vz, nx, ny, nz, ndotv; clusters contiguous, joints in order.
    joint_cluster : (17,) int64
        Clusters of joint j are ``joint_cluster[j]:joint_cluster[j + 1]``.
    cluster_start : (K + 1,) int64
        Vertices of cluster k are ``cluster_start[k]:cluster_start[k + 1]`` of ``soa``; each
        cluster is padded to a multiple of LANES with vertices that never face the camera
        (zero normal, ``ndotv = +inf``).
    cones : (9, K) float64
        Per cluster the bound read by :func:`cull_clusters`: centre, axis, cos θ, sin θ, ρ'.
    corners : (16, 24) float64
        The 8 corners (x, y, z) of each joint's vertex bounding box (local frame), for the ``simd`` kernels' joint boxes.
    """

    soa: np.ndarray
    joint_cluster: np.ndarray
    cluster_start: np.ndarray
    cones: np.ndarray
    corners: np.ndarray


def cluster_layout(scene: Scene, cluster_size: int = CLUSTER_SIZE) -> Layout:
    """Reorder each joint's vertices into clusters of similar normals, for cone culling.

    Each joint's unit normals are split into ``ceil(n_j / cluster_size)`` groups
    (:func:`_normal_clusters`); a cluster's cone bounds its normals and a sphere its positions.
    """
    rows = [scene.vx, scene.vy, scene.vz, scene.nx, scene.ny, scene.nz, scene.ndotv]
    columns, cones, sizes, joint_cluster = [], [], [], [0]
    corners = np.zeros((N_JOINTS, 24))
    for j in range(N_JOINTS):
        start, stop = scene.joint_start[j], scene.joint_start[j + 1]
        if stop > start:
            normals = np.stack([scene.nx[start:stop], scene.ny[start:stop], scene.nz[start:stop]], axis=1).astype(np.float64)
            points = np.stack([scene.vx[start:stop], scene.vy[start:stop], scene.vz[start:stop]], axis=1).astype(np.float64)
            length = np.linalg.norm(normals, axis=1)
            unit = normals / np.maximum(length, 1e-30)[:, None]
            directions, label = _normal_clusters(unit, -(-(stop - start) // cluster_size))
            low, high = points.min(axis=0), points.max(axis=0)
            corners[j] = np.where(np.array([[(k >> axis) & 1 for axis in range(3)] for k in range(8)]), high, low).ravel()
            for b in _sweep_order(unit, label, directions):
                members = np.flatnonzero(label == b)
                axis = unit[members].sum(axis=0)
                axis /= max(np.linalg.norm(axis), 1e-30)
                cos_t = float(np.clip((unit[members] @ axis).min(), -1.0, 1.0))
                center = (points[members].min(axis=0) + points[members].max(axis=0)) / 2
                rho = np.linalg.norm(points[members] - center, axis=1).max()
                if cos_t <= 1e-6 or length[members].min() < 0.5:
                    # A cone of 90 degrees or more (or degenerate normals) never culls.
                    cone = [*center, 0.0, 0.0, 0.0, 0.0, 0.0, np.inf]
                else:
                    # Unit-length bound scaled for the float32 normals: n·d <= min|n| * (unit bound)
                    # when that is negative, and |n| ρ <= max|n| ρ; 1 mm covers float32 rounding.
                    shrink = length[members].min()
                    cone = [*center, *axis, cos_t * shrink, np.sqrt(1 - cos_t**2) * shrink,
                            rho * length[members].max() + 1e-3]
                padded = -(-len(members) // LANES) * LANES
                block = np.zeros((7, padded), dtype=np.float32)
                block[6] = np.inf
                block[:, : len(members)] = np.stack([row[start:stop][members] for row in rows])
                columns.append(block)
                cones.append(cone)
                sizes.append(padded)
        joint_cluster.append(len(cones))
    return Layout(soa=np.ascontiguousarray(np.concatenate(columns, axis=1)),
                  joint_cluster=np.array(joint_cluster, dtype=np.int64),
                  cluster_start=np.concatenate([[0], np.cumsum(sizes)]).astype(np.int64),
                  cones=np.ascontiguousarray(np.array(cones, dtype=np.float64).reshape(-1, 9).T), corners=corners)

