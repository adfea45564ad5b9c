"""An exact number of evenly spread points on a triangle mesh, and the mesh geometry it needs.

:func:`even_samples` draws area-weighted random candidates (4 per wanted point) and thins them
to exactly N by weighted sample elimination (Yuksel, "Sample Elimination for Generating Poisson
Disk Sample Sets", 2015). Triangle areas and vertex normals come from trimesh. The elimination is
written here because no library the project uses does it: trimesh's
``sample.sample_surface_even`` drops candidates closer than a radius and returns however many
survive (fewer than asked), and scipy's ``stats.qmc.PoissonDisk`` fills a hypercube, not a
surface, again without an exact count; the body presets need exact counts (27,393, 20,544,
13,695). The candidates are drawn here too rather than by trimesh's ``sample.sample_surface``,
which returns no barycentric coordinates (the body interpolates normals and skinning weights with
them) and draws another random stream, so every body, and every figure measured with one, would change.
"""

from __future__ import annotations

import math

import numba
import numpy as np
import trimesh
from scipy.sparse import coo_array
from scipy.spatial import cKDTree

CANDIDATES_PER_SAMPLE = 4


def triangle_areas(vertices: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """Areas ``(T,) float64`` of the triangles ``faces (T, 3)`` over ``vertices (V, 3)``."""
    return trimesh.Trimesh(vertices, faces, process=False).area_faces


def vertex_normals(vertices: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """Area-weighted outward unit normals ``(V, 3) float64`` of a mesh wound counter-clockwise from outside.

    trimesh's own ``vertex_normals`` weights the faces by their angle at the vertex; summing the
    unnormalised face cross products (length = twice the area) weights them by area instead.
    """
    mesh = trimesh.Trimesh(vertices, faces, process=False)
    return trimesh.geometry.mean_vertex_normals(len(vertices), faces, mesh.triangles_cross)


def even_samples(vertices: np.ndarray, faces: np.ndarray, n: int, seed: int) -> tuple[np.ndarray, np.ndarray]:
    """``n`` points spread evenly over the surface, as the same ``seed`` always gives them.

    Parameters
    ----------
    vertices : (V, 3) float64
    faces : (T, 3) int64
        Triangles, counter-clockwise seen from outside.
    n : int
        Points wanted, exactly.
    seed : int

    Returns
    -------
    triangle : (n,) int64
        The triangle each point lies on.
    barycentric : (n, 3) float64
        Its barycentric coordinates on that triangle.
    """
    area = triangle_areas(vertices, faces)
    rng = np.random.default_rng(seed)
    m = CANDIDATES_PER_SAMPLE * n
    triangle = np.searchsorted(np.cumsum(area), rng.random(m) * area.sum(), side="right").clip(max=len(faces) - 1)
    root, other = np.sqrt(rng.random(m)), rng.random(m)  # uniform over a triangle
    barycentric = np.stack([1.0 - root, root * (1.0 - other), root * other], axis=1)
    corners = faces[triangle]
    points = np.einsum("mk,mkd->md", barycentric, vertices[corners])
    normals = np.einsum("mk,mkd->md", barycentric, vertex_normals(vertices, faces)[corners])
    normals /= np.linalg.norm(normals, axis=1, keepdims=True)
    keep = _poisson_disk_subset(points, normals, float(area.sum()), n)
    return triangle[keep], barycentric[keep]


def _poisson_disk_subset(points: np.ndarray, normals: np.ndarray, area: float, n: int) -> np.ndarray:
    """Mask keeping ``n`` of the candidate ``points`` as a Poisson-disk set (weighted sample elimination).

    Every candidate is weighted by how crowded its neighbourhood is, and the most crowded one is
    removed until ``n`` remain. ``r_max`` is the disk radius of ``n`` samples packed hexagonally
    over ``area``; alpha = 8, beta = 0.65, gamma = 1.5 are the paper's constants.
    """
    r_max = math.sqrt(area / (2.0 * math.sqrt(3.0) * n))
    r_min = r_max * (1.0 - (n / len(points)) ** 1.5) * 0.65
    pairs = cKDTree(points).query_pairs(2.0 * r_max, output_type="ndarray")
    # Points on surfaces that face each other (fingers, thighs, arm against torso) are close in
    # space but not on the skin: only pairs whose normals agree crowd each other.
    pairs = pairs[np.einsum("nd,nd->n", normals[pairs[:, 0]], normals[pairs[:, 1]]) > 0.0]
    distance = np.linalg.norm(points[pairs[:, 0]] - points[pairs[:, 1]], axis=1)
    weight = (1.0 - np.maximum(distance, 2.0 * r_min) / (2.0 * r_max)) ** 8
    m = len(points)
    rows, columns = np.concatenate([pairs[:, 0], pairs[:, 1]]), np.concatenate([pairs[:, 1], pairs[:, 0]])
    neighbours = coo_array((np.concatenate([weight, weight]), (rows, columns)), shape=(m, m)).tocsr()
    return _eliminate(neighbours.indptr, neighbours.indices, neighbours.data, n)


@numba.njit(cache=True)
def _sift_down(heap, position, weight, i, size):
    """Restore the max-heap order below slot ``i`` of ``heap`` (indices into ``weight``)."""
    item = heap[i]
    while True:
        child = 2 * i + 1
        if child >= size:
            break
        if child + 1 < size and weight[heap[child + 1]] > weight[heap[child]]:
            child += 1
        if weight[heap[child]] <= weight[item]:
            break
        heap[i] = heap[child]
        position[heap[i]] = i
        i = child
    heap[i] = item
    position[item] = i


@numba.njit(cache=True)
def _eliminate(start, neighbour, neighbour_weight, n_keep):
    """Remove the heaviest sample until ``n_keep`` remain; returns the kept mask (m,) bool.

    The neighbours of sample i, in CSR form, are ``neighbour[start[i]:start[i + 1]]`` with
    their pair weights; a sample's weight is the sum over its living neighbours. Weights only
    decrease, so an indexed max-heap with sift-down updates suffices.
    """
    m = start.size - 1
    weight = np.zeros(m)
    for i in range(m):
        for k in range(start[i], start[i + 1]):
            weight[i] += neighbour_weight[k]
    heap = np.arange(m)
    position = np.arange(m)
    for i in range(m // 2 - 1, -1, -1):
        _sift_down(heap, position, weight, i, m)
    alive = np.ones(m, np.bool_)
    size = m
    while size > n_keep:
        top = heap[0]
        alive[top] = False
        size -= 1
        heap[0] = heap[size]
        position[heap[0]] = 0
        _sift_down(heap, position, weight, 0, size)
        for k in range(start[top], start[top + 1]):
            j = neighbour[k]
            if alive[j]:
                weight[j] -= neighbour_weight[k]
                _sift_down(heap, position, weight, position[j], size)
    return alive
