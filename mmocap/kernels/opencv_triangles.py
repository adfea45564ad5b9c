"""The ``opencv-triangles`` strategy: the peer a user would write with OpenCV, for benchmarks only.

It renders the body as a triangle mesh instead of vertex patches: NumPy rigid skinning and
projection of the skinned mesh, back-face culling by the sign of each projected triangle's area,
``cv2.fillConvexPoly`` per front-facing triangle into a byte image, then full-image counts
(``cv2.countNonZero`` of the image and of its XOR with the mask).

One ``cv2.fillPoly`` call with all triangles would be faster, but it fills by the even-odd rule:
where two triangles overlap (an arm in front of the torso) the overlap is left empty. Hence the
per-triangle loop, which is what a user who checked the result would write.

Its counts do **not** match the ``numpy`` reference (a different rasteriser draws a different
silhouette); only its speed is comparable. It is not in ``STRATEGIES``, so the tracker never uses it.
"""

from __future__ import annotations

import cv2
import numpy as np
import trimesh.remesh

from mmocap.body import load_skinned_mesh
from mmocap.kernels.base import MIN_DEPTH, FitnessEvaluator, ProjectionParameters
from mmocap.skeleton import N_JOINTS

# Sub-pixel bits of the polygon vertices given to OpenCV (coordinates are scaled by 2**SHIFT).
SHIFT = 4
# Projected coordinates are clipped to this many pixels before the integer conversion;
# OpenCV clips the polygons to the image.
_COORD_LIMIT = 1e5


def rigid_mesh(mesh, n_vertices: int):
    """The skinned mesh subdivided to about ``n_vertices`` vertices, each rigidly on one joint.

    Largest triangles are split first (``trimesh.remesh.subdivide`` on a subset of faces,
    whole-mesh passes while they still fit); skinning weights are interpolated at the new
    vertices and each vertex follows its largest-weight joint. A mesh already finer than
    ``n_vertices`` is used as it is.

    Parameters
    ----------
    mesh : SkinnedMesh
    n_vertices : int

    Returns
    -------
    local : (V, 3) float64
        Vertex positions relative to their joint's rest pivot, grouped by joint.
    joint_start : (17,) int64
        Vertices of joint j are ``joint_start[j]:joint_start[j + 1]``.
    faces : (T, 3) int64
        Triangles (counter-clockwise seen from outside) indexing ``local``.
    """
    vertices = np.asarray(mesh.rest_vertices, dtype=np.float64)
    faces = np.asarray(mesh.faces, dtype=np.int64)
    weights = np.zeros((len(vertices), N_JOINTS))
    np.add.at(weights, (np.arange(len(vertices))[:, None], mesh.weight_joint), mesh.weight_value)
    while len(vertices) < n_vertices:
        full = trimesh.remesh.subdivide(vertices, faces, vertex_attributes={"w": weights})
        if len(full[0]) > n_vertices:
            break
        vertices, faces, weights = full[0], full[1], full[2]["w"]
    if len(vertices) < n_vertices:
        edges = vertices[faces[:, [1, 2, 0]]] - vertices[faces]
        order = np.argsort(-np.linalg.norm(np.cross(edges[:, 0], edges[:, 1]), axis=1))
        low, high = 0, len(faces)  # bisect on how many of the largest faces to split
        while high - low > 1:
            mid = (low + high) // 2
            count = len(trimesh.remesh.subdivide(vertices, faces, face_index=order[:mid])[0])
            low, high = (mid, high) if count <= n_vertices else (low, mid)
        split = trimesh.remesh.subdivide(vertices, faces, face_index=order[:low], vertex_attributes={"w": weights})
        vertices, faces, weights = split[0], split[1], split[2]["w"]
    joint = np.argmax(weights, axis=1)
    order = np.argsort(joint, kind="stable")
    rank = np.empty_like(order)
    rank[order] = np.arange(len(order))
    local = vertices[order] - np.asarray(mesh.rest_pivots)[joint[order]]
    joint_start = np.searchsorted(joint[order], np.arange(N_JOINTS + 1)).astype(np.int64)
    return local, joint_start, rank[faces]


class OpenCVTrianglesEvaluator(FitnessEvaluator):
    """``opencv-triangles``: NumPy skinning + ``cv2.fillConvexPoly`` per triangle + full-image counts.

    Benchmark peer only: its ``|M|`` and ``|M ∩ F|`` come from a triangle rasteriser and differ
    from the reference's vertex patches (see the module docstring).

    Parameters
    ----------
    body : BodyModel
        Gives the vertex count to subdivide the mesh to, and the skeleton.
    cameras : list of Camera
    mesh : SkinnedMesh, optional
        The triangle mesh; ``mmocap.body.load_skinned_mesh()`` when omitted.
    """

    name = "opencv-triangles"

    def __init__(self, body, cameras, mesh=None):
        super().__init__(body, cameras)
        mesh = load_skinned_mesh() if mesh is None else mesh
        local, self._joint_start, self._faces = rigid_mesh(mesh, body.n_vertices)
        self._local = np.hstack([local, np.ones((len(local), 1))])  # homogeneous, (V, 4)
        self._image = np.zeros((self.scene.height, self.scene.width), dtype=np.uint8)

    @property
    def n_triangles(self) -> int:
        return int(self._faces.shape[0])

    @property
    def n_mesh_vertices(self) -> int:
        return int(self._local.shape[0])

    def _load_masks(self, masks: np.ndarray) -> None:
        self._masks = masks

    def _counts(self, params: ProjectionParameters):
        n_poses, n_cameras = params.patch.shape[:2]
        model = np.zeros((n_poses, n_cameras), dtype=np.int64)
        overlap = np.zeros((n_poses, n_cameras), dtype=np.int64)
        chi = params.chi.astype(np.float64).reshape(n_poses, n_cameras, N_JOINTS, 3, 4)
        homogeneous = np.empty((self._local.shape[0], 3))
        for p in range(n_poses):
            for c in range(n_cameras):
                for j in range(N_JOINTS):
                    block = slice(self._joint_start[j], self._joint_start[j + 1])
                    homogeneous[block] = self._local[block] @ chi[p, c, j].T
                m = self._render(homogeneous)
                model[p, c] = m
                # |M xor F| = |M| + |F| - 2 |M ∩ F|.
                xor = cv2.countNonZero(cv2.bitwise_xor(self._image, self._masks[c]))
                overlap[p, c] = (m + self.foreground[c] - xor) // 2
        return model, overlap

    def _render(self, homogeneous: np.ndarray) -> int:
        """Fill the front-facing triangles of projected ``(V, 3)`` points into ``self._image``; return |M|."""
        image = self._image
        image[:] = 0
        depth = homogeneous[:, 2]
        with np.errstate(divide="ignore", invalid="ignore"):
            points = homogeneous[:, :2] / depth[:, None]
        points = np.clip(np.nan_to_num(points), -_COORD_LIMIT, _COORD_LIMIT)
        corners = points[self._faces]  # (T, 3, 2)
        a, b = corners[:, 1] - corners[:, 0], corners[:, 2] - corners[:, 0]
        # Counter-clockwise from outside appears clockwise in the image (its y axis points down):
        # a front face has a negative signed area there. Triangles touching the camera plane are dropped.
        front = (a[:, 0] * b[:, 1] - a[:, 1] * b[:, 0] < 0) & (depth[self._faces] > MIN_DEPTH).all(axis=1)
        fixed = np.round(corners[front] * (1 << SHIFT)).astype(np.int32)
        for triangle in fixed:
            cv2.fillConvexPoly(image, triangle, 1, lineType=cv2.LINE_8, shift=SHIFT)
        return cv2.countNonZero(image)
