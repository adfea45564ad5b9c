"""The synthetic renderer's kernels: triangle coverage, pixel centres, z-buffer, normals, room rays."""

from __future__ import annotations

import cv2
import numpy as np
import pytest
import trimesh

from mmocap.camera import Camera, humaneva_like_rig, look_at_rotation
from mmocap.datasets import raster


def _draw(uv, depth, faces, colors=None, label=1, shape=(8, 10), image=None, zbuf=None, labels=None):
    uv = np.asarray(uv, float)
    colors = np.ones((len(uv), 3), np.float32) if colors is None else np.asarray(colors, np.float32)
    image = np.zeros(shape + (colors.shape[1],), np.float32) if image is None else image
    zbuf = np.full(shape, np.inf) if zbuf is None else zbuf
    labels = np.zeros(shape, np.int32) if labels is None else labels
    raster.rasterize(uv, np.asarray(depth, float), np.asarray(faces, np.int32), colors, label, image, zbuf, labels)
    return image, zbuf, labels


def test_coverage_of_a_right_triangle_counts_pixel_centres_inside_or_on_edges():
    # Vertices on pixel centres (u, v) = (c, r): pixels with c + r <= 4 (c, r >= 0) are covered.
    _, _, labels = _draw([[0, 0], [4, 0], [0, 4]], [2, 2, 2], [[0, 1, 2]])
    rows, cols = np.mgrid[0:8, 0:10]
    np.testing.assert_array_equal(labels == 1, (rows + cols <= 4))


def test_both_windings_fill_the_same_pixels():
    a = _draw([[1.2, 0.7], [8.6, 2.1], [3.3, 6.9]], [2, 2, 2], [[0, 1, 2]])[2]
    b = _draw([[1.2, 0.7], [8.6, 2.1], [3.3, 6.9]], [2, 2, 2], [[0, 2, 1]])[2]
    np.testing.assert_array_equal(a, b)
    assert 15 < np.count_nonzero(a) < 30  # area 22.3 px


def test_pixel_centre_convention_matches_opencv():
    # A tiny triangle around the image point (u, v) = (3, 2) covers pixel row 2, column 3 only.
    _, _, labels = _draw([[2.8, 1.8], [3.3, 1.9], [3.0, 2.3]], [1, 1, 1], [[0, 1, 2]])
    assert np.argwhere(labels == 1).tolist() == [[2, 3]]


def test_z_buffer_keeps_the_nearest_surface_whatever_the_drawing_order():
    square = [[-1, -1], [12, -1], [12, 10], [-1, 10]]
    uv = np.array(square * 2, float)
    depth = [3.0] * 4 + [2.0] * 4  # second square nearer
    faces_far, faces_near = [[0, 1, 2], [0, 2, 3]], [[4, 5, 6], [4, 6, 7]]
    colors = np.array([[1, 0, 0]] * 4 + [[0, 1, 0]] * 4, np.float32)
    for order in ((faces_far, faces_near), (faces_near, faces_far)):
        image, zbuf, labels = np.zeros((8, 10, 3), np.float32), np.full((8, 10), np.inf), np.zeros((8, 10), np.int32)
        for label, faces in enumerate(order, start=1):
            _draw(uv, depth, faces, colors, label, image=image, zbuf=zbuf, labels=labels)
        np.testing.assert_allclose(zbuf, 2.0)
        np.testing.assert_allclose(image[..., 1], 1.0)
        assert np.all(labels == (2 if order[0] is faces_far else 1))


def test_depth_is_interpolated_perspective_correctly():
    # A quad receding in depth: 1/z is linear in the image, so the middle column has the harmonic mean.
    uv = [[0, 0], [8, 0], [8, 7], [0, 7]]
    depth = [1.0, 3.0, 3.0, 1.0]
    _, zbuf, _ = _draw(uv, depth, [[0, 1, 2], [0, 2, 3]], shape=(8, 9))
    np.testing.assert_allclose(zbuf[3, 4], 1.0 / (0.5 / 1.0 + 0.5 / 3.0), rtol=1e-9)
    np.testing.assert_allclose(zbuf[3, 0], 1.0)


def test_triangles_behind_the_near_plane_or_degenerate_are_skipped():
    _, _, labels = _draw([[0, 0], [6, 0], [0, 6]], [2, 2, raster.NEAR / 2], [[0, 1, 2]])
    assert not labels.any()
    _, _, labels = _draw([[0, 0], [3, 3], [6, 6]], [2, 2, 2], [[0, 1, 2]])
    assert not labels.any()
    _, _, labels = _draw([[0, 0], [6, np.nan], [0, 6]], [2, 2, 2], [[0, 1, 2]])
    assert not labels.any()


def test_vertex_normals_point_outward():
    sphere = trimesh.creation.icosphere(subdivisions=2, radius=0.3)
    normals = raster.vertex_normals(np.asarray(sphere.vertices, float), np.asarray(sphere.faces, np.int32))
    radial = sphere.vertices / np.linalg.norm(sphere.vertices, axis=1, keepdims=True)
    assert np.min(np.sum(normals * radial, axis=1)) > 0.99
    np.testing.assert_allclose(np.linalg.norm(normals, axis=1), 1.0)


def test_undistorted_rays_invert_the_lens_model():
    camera = humaneva_like_rig()[0]  # strong barrel distortion (k1 ~ -0.23)
    rays = raster.undistorted_rays(camera)
    points = np.array([[0.3, 0.2, 0.0], [-1.0, 1.2, 1.7], [1.4, -1.0, 0.4]])
    uv = camera.project(points)
    for point, (u, v) in zip(points, uv):
        r, c = int(np.floor(v + 0.5)), int(np.floor(u + 0.5))
        expected = (point - camera.center) / np.linalg.norm(point - camera.center)
        # The ray through the pixel centre, not the point: within a pixel's angle (~1/780 rad).
        assert np.arccos(np.clip(rays[r, c] @ expected, -1, 1)) < 1.5e-3


def test_room_seen_from_above_is_floor_at_the_right_depth():
    centre = np.array([0.2, -0.1, 2.5])
    R = np.array([[1.0, 0, 0], [0, -1.0, 0], [0, 0, -1.0]])  # looking straight down
    K = np.array([[60.0, 0, 15.5], [0, 60.0, 11.5], [0, 0, 1]])
    camera = Camera("top", K, np.zeros(5), R, -R @ centre, 32, 24)
    shape = (24, 32)
    color, depth, kind = np.empty(shape + (3,), np.float32), np.empty(shape), np.empty(shape, np.uint8)
    palette = np.full((11, 3), 100.0)
    raster.raycast_room(camera.center, raster.undistorted_rays(camera), camera.R[2], np.array([3.0, 3.0, 3.0]),
                        np.zeros((0, 7)), palette, np.array([0, 0, 1.0]), 0.5, 0, color, depth, kind)
    assert np.all(kind == raster.FLOOR)
    np.testing.assert_allclose(depth, 2.5, rtol=1e-9)  # camera depth of a plane facing the camera
    assert np.all(color > 0) and np.all(np.isfinite(color))


def test_furniture_box_occludes_the_wall_behind_it():
    centre = np.array([0.0, 0.0, 1.0])
    R = look_at_rotation(centre, np.array([5.0, 0.0, 1.0]))
    K = np.array([[40.0, 0, 15.5], [0, 40.0, 11.5], [0, 0, 1]])
    camera = Camera("side", K, np.zeros(5), R, -R @ centre, 32, 24)
    shape = (24, 32)
    color, depth, kind = np.empty(shape + (3,), np.float32), np.empty(shape), np.empty(shape, np.uint8)
    boxes = np.array([[3.0, -0.5, 0.0, 3.5, 0.5, 2.0, 7]])
    raster.raycast_room(camera.center, raster.undistorted_rays(camera), camera.R[2], np.array([5.0, 5.0, 3.0]),
                        boxes, np.full((11, 3), 100.0), np.array([0, 0, 1.0]), 0.5, 0, color, depth, kind)
    assert kind[11, 15] == raster.BOX
    assert depth[11, 15] == pytest.approx(3.0, rel=1e-6)
    assert raster.WALL in kind and raster.FLOOR in kind


def test_rasterised_sphere_fills_the_hull_of_its_projected_vertices():
    camera = humaneva_like_rig()[1]
    sphere = trimesh.creation.icosphere(subdivisions=3, radius=0.4)
    vertices = np.asarray(sphere.vertices) + [0.3, 0.5, 1.0]
    uv = camera.project(vertices)
    _, _, labels = _draw(uv, camera.to_camera(vertices)[:, 2], sphere.faces, shape=(camera.height, camera.width))
    hull = np.zeros((camera.height, camera.width), np.uint8)
    cv2.fillConvexPoly(hull, cv2.convexHull(np.round(uv).astype(np.int32)), 1)
    covered, expected = labels == 1, hull == 1
    assert np.count_nonzero(covered & expected) / np.count_nonzero(covered | expected) > 0.97


def test_fused_kernels_give_numpys_bits():
    """The synthetic images' per-pixel steps, fused into numba kernels, match NumPy bit for bit."""
    rng = np.random.default_rng(3)
    image = (rng.random((7, 9, 3)) * 300).astype(np.float32)
    noise = rng.standard_normal((7, 9), dtype=np.float32)

    def quantised(raw):
        sigma = np.sqrt(2.0 + 0.025 * np.clip(raw, 0.0, None))
        return np.clip(np.rint(raw + sigma * noise), 0, 255).astype(np.uint8)

    np.testing.assert_array_equal(raster.quantise_with_noise(image[..., 1].copy(), noise), quantised(image[..., 1]))
    mosaic = np.empty((7, 9), np.float32)
    mosaic[0::2, 0::2], mosaic[0::2, 1::2] = image[0::2, 0::2, 2], image[0::2, 1::2, 1]
    mosaic[1::2, 0::2], mosaic[1::2, 1::2] = image[1::2, 0::2, 1], image[1::2, 1::2, 0]
    np.testing.assert_array_equal(raster.mosaic_with_noise(image, noise), quantised(mosaic))
    gain = np.array([1.01, 0.97, 1.03], np.float32)
    scaled = np.empty_like(image)
    assert raster.scale_channels(image, gain, scaled) is scaled
    np.testing.assert_array_equal(scaled, image * gain)
    # The shadow on the lit room: darkened first, then lit, as two NumPy passes round it.
    floor = rng.random((7, 9)) < 0.5
    soft = rng.random((4, 5)).astype(np.float32)
    window = np.zeros((7, 9), np.float32)
    window[2:6, 3:8] = soft
    raster.darken_floor(scaled, image, floor, soft, 2, 3, np.float32(0.4), gain)
    reference = image.copy()
    reference[floor] *= (1.0 - 0.4 * window[floor])[:, None]
    np.testing.assert_array_equal(scaled, reference * gain)


def test_the_body_is_lit_packed_and_its_buffers_restored():
    rng = np.random.default_rng(5)
    image = (rng.random((5, 11, 3)) * 300).astype(np.float32)
    labels = (rng.random((5, 11)) < 0.4).astype(np.int32)
    depth = rng.random((5, 11)) + 1.0
    zbuf = np.where(labels == 1, 0.5, depth)  # the body drew nearer than the room where it is labelled
    gain = np.array([1.01, 0.97, 1.03], np.float32)
    packed = np.empty((5, 2), np.uint8)
    expected = np.where((labels == 1)[..., None], image * gain, image)
    silhouette = labels == 1
    raster.finish_body(image, labels, zbuf, depth, gain, packed)
    np.testing.assert_array_equal(image, expected)
    np.testing.assert_array_equal(packed, np.packbits(silhouette, axis=1))
    assert not labels.any()
    np.testing.assert_array_equal(zbuf, depth)


def test_point_box_spans_the_points_in_front_of_the_camera():
    uv = np.array([[5.0, 1.0], [-3.0, 8.0], [100.0, -50.0], [np.nan, 2.0], [2.0, np.inf]])
    depth = np.array([1.0, 2.0, raster.NEAR / 2, 1.0, 1.0])  # the third lies too near
    assert raster.point_box(uv, depth) == (-3.0, 1.0, 5.0, 8.0)
    assert raster.point_box(uv[2:], depth[2:]) is None


def test_vertex_normals_are_the_area_weighted_cross_products():
    rng = np.random.default_rng(4)
    vertices = rng.normal(size=(30, 3))
    faces = rng.integers(0, 30, size=(60, 3)).astype(np.int32)
    expected = np.zeros((30, 3))
    for a, b, c in faces:
        n = np.cross(vertices[b] - vertices[a], vertices[c] - vertices[a])
        for i in (a, b, c):
            expected[i] += n
    length = np.sqrt((expected**2).sum(axis=1))
    expected[length > 0] /= length[length > 0, None]
    np.testing.assert_array_equal(raster.vertex_normals(vertices, faces), expected)
