"""Eqs. 6-7 and the rasterisation rule on values worked out by hand.

``fitness_from_counts`` gets integer counts whose fitness is computed here term by term, and a
one-vertex scene (a single patch of known side at a known pixel) checks ``|M|`` and ``|M ∩ F|``
of every CPU strategy against pixels counted by hand, at the image borders too.
"""

from __future__ import annotations

import types

import numpy as np
import pytest

from mmocap.camera import Camera
from mmocap.kernels import make_evaluator
from mmocap.kernels.base import fitness_from_counts
from mmocap.skeleton import N_JOINTS

STRATEGIES = ("numpy", "naive", "simd", "threads", "threads-simd")


def test_eq_6_on_hand_counts():
    # |M| = 10, |M∩F| = 5, |F| = 40: (10 - 5) / 20 + (40 - 5) / 80 = 0.25 + 0.4375.
    fitness = fitness_from_counts(np.array([[10]]), np.array([[5]]), np.array([40]))
    assert fitness.dtype == np.float64 and fitness.tolist() == [0.6875]
    # A perfect overlap is 0, a model that misses the silhouette entirely is 1.
    assert fitness_from_counts(np.array([[20]]), np.array([[20]]), np.array([20])).tolist() == [0.0]
    assert fitness_from_counts(np.array([[20]]), np.array([[0]]), np.array([30])).tolist() == [1.0]


def test_eq_7_averages_the_cameras_and_empty_sets_cost_one_half():
    # Camera 0: the case above (0.6875). Camera 1: the body is out of view (|M| = 0), the model
    # term is 0.5 and the silhouette term (30 - 0) / 60 = 0.5. Camera 2: no foreground at all
    # (|F| = 0) but 8 model pixels: (8 - 0) / 16 + 0.5.
    model = np.array([[10, 0, 8], [10, 0, 0]])
    overlap = np.array([[5, 0, 0], [5, 0, 0]])
    foreground = np.array([40, 30, 0])
    fitness = fitness_from_counts(model, overlap, foreground)
    np.testing.assert_allclose(fitness, [(0.6875 + 1.0 + 1.0) / 3, (0.6875 + 1.0 + 1.0) / 3], rtol=0, atol=1e-15)
    # One camera that sees the body half-right, one where it is out of view: (0.6875 + 1) / 2.
    assert fitness_from_counts(np.array([[10, 0]]), np.array([[5, 0]]), np.array([40, 30])).tolist() == [0.84375]
    # The model term divides by |M|, the silhouette term by |F|: swapping the roles changes the value.
    # |M| = 4, |M∩F| = 2, |F| = 100: (4 - 2) / 8 + (100 - 2) / 200 = 0.25 + 0.49.
    assert fitness_from_counts(np.array([[4]]), np.array([[2]]), np.array([100]))[0] == pytest.approx(0.74, abs=1e-15)


# -- a one-vertex scene ---------------------------------------------------------------------------

WIDTH, HEIGHT = 20, 16
FOCAL = 100.0
DEPTH = 2.0


def one_vertex_body(patch_pixels: float):
    """A body with one vertex, at the Root pivot, facing -Z; its patch side is ``ceil(patch_pixels)``.

    The side is ``ceil(f sqrt(2) l_r / d)`` (docs/architecture.md), so ``l_r`` is chosen to give
    ``patch_pixels`` at the camera distance ``DEPTH``.
    """
    zero = np.zeros(1, dtype=np.float32)
    patch_side = np.full(N_JOINTS, patch_pixels * DEPTH / (FOCAL * np.sqrt(2.0)))
    return types.SimpleNamespace(
        vx=zero, vy=zero, vz=zero, nx=zero, ny=zero, nz=np.full(1, -1.0, dtype=np.float32), ndotv=zero,
        joint_start=np.array([0] + [1] * N_JOINTS, dtype=np.int64),
        offsets=np.zeros((N_JOINTS, 3)), frames=np.broadcast_to(np.eye(3), (N_JOINTS, 3, 3)).copy(),
        patch_side=patch_side,
    )  # fmt: skip


def camera_at_origin(name="cam", yaw=0.0):
    """A pinhole at the world origin looking along +Z (turned by ``yaw`` about Y), principal point (0, 0)."""
    c, s = np.cos(yaw), np.sin(yaw)
    rotation = np.array([[c, 0.0, -s], [0.0, 1.0, 0.0], [s, 0.0, c]])
    K = np.array([[FOCAL, 0.0, 0.0], [0.0, FOCAL, 0.0], [0.0, 0.0, 1.0]])
    return Camera(name, K, np.zeros(5), rotation, np.zeros(3), WIDTH, HEIGHT)


def pose_at_pixel(row: float, col: float) -> np.ndarray:
    """The rest pose with the Root pivot (the vertex) projecting to pixel centre (row, col)."""
    pose = np.zeros(51)
    pose[:3] = [col * DEPTH / FOCAL, row * DEPTH / FOCAL, DEPTH]
    return pose


@pytest.mark.parametrize("name", STRATEGIES)
@pytest.mark.parametrize(
    ("side", "row", "col", "expected_model"),
    [
        (3, 8, 9, 9),  # a 3x3 patch well inside
        (3, 0, 9, 6),  # top row: one row of the patch is above the image
        (3, HEIGHT - 1, 9, 6),  # last row
        (3, 8, WIDTH - 1, 6),  # last column
        (3, HEIGHT - 1, WIDTH - 1, 4),  # bottom-right corner
        (1, HEIGHT - 1, WIDTH - 1, 1),  # a 1-pixel patch on the very last pixel
        (1, HEIGHT - 1, 0, 1),
        (1, 0, WIDTH - 1, 1),
        (4, 8, 9, 16),  # even side: rows r - 1 .. r + 2
        (4, HEIGHT - 1, WIDTH - 1, 4),  # rows r - 1 .. r and columns c - 1 .. c are inside
        (4, HEIGHT, WIDTH, 1),  # centre past the corner: only the patch's top-left pixel is inside
        (1, HEIGHT, 9, 0),  # just below the image
        (2, -1, 9, 2),  # centre above the image, the patch's lower row inside
    ],
)
def test_one_patch_counts_by_hand(name, side, row, col, expected_model):
    body = one_vertex_body(side - 0.5)
    evaluator = make_evaluator(name, body, [camera_at_origin()])
    mask = np.zeros((1, HEIGHT, WIDTH), dtype=np.uint8)
    mask[0, max(row - 1, 0) : row + 3, min(col, WIDTH - 1)] = 1  # a vertical bar through the patch (clipped)
    mask[0, :, 0] |= 1  # and the first column, away from most patches
    evaluator.set_masks(mask)
    model, overlap = evaluator.counts(pose_at_pixel(row, col))
    first = (side - 1) // 2
    rows = set(range(row - first, row - first + side)) & set(range(HEIGHT))
    cols = set(range(col - first, col - first + side)) & set(range(WIDTH))
    covered = {(r, c) for r in rows for c in cols}
    foreground = {(r, c) for r, c in zip(*np.nonzero(mask[0]))}
    assert model.tolist() == [[expected_model]] == [[len(covered)]]
    assert overlap.tolist() == [[len(covered & foreground)]]
    terms = 0.5 if not covered else (len(covered) - len(covered & foreground)) / (2 * len(covered))
    terms += (len(foreground) - len(covered & foreground)) / (2 * len(foreground))
    assert evaluator.evaluate(pose_at_pixel(row, col))[0] == pytest.approx(terms, abs=1e-15)


@pytest.mark.parametrize("name", STRATEGIES)
def test_a_body_out_of_view_in_one_camera_scores_one_there(name):
    # Camera "a" sees the vertex at pixel (8, 9) with a 3x3 patch on a 3x3 silhouette that it
    # half covers; camera "b" is turned 90 degrees away: |M| = 0 there.
    body = one_vertex_body(2.5)
    evaluator = make_evaluator(name, body, [camera_at_origin("a"), camera_at_origin("b", yaw=np.pi / 2)])
    masks = np.zeros((2, HEIGHT, WIDTH), dtype=np.uint8)
    masks[0, 8:11, 9:12] = 1  # overlaps the patch (rows 7-9, cols 8-10) in rows 8-9, cols 9-10: 4 pixels
    masks[1, 2:5, 2:12] = 1  # 30 foreground pixels the model does not reach
    evaluator.set_masks(masks)
    model, overlap = evaluator.counts(pose_at_pixel(8, 9))
    assert model.tolist() == [[9, 0]] and overlap.tolist() == [[4, 0]]
    assert evaluator.foreground.tolist() == [9, 30]
    # camera a: (9 - 4) / 18 + (9 - 4) / 18; camera b: 0.5 + 30 / 60.
    expected = ((5 / 18 + 5 / 18) + 1.0) / 2
    assert evaluator.evaluate(pose_at_pixel(8, 9))[0] == pytest.approx(expected, abs=1e-15)


def _rotation_xyz(rx, ry, rz):
    """docs/architecture.md's joint rotation for an identity rest frame: Rz(rz) @ Ry(ry) @ Rx(rx)."""
    x = np.array([[1, 0, 0], [0, np.cos(rx), -np.sin(rx)], [0, np.sin(rx), np.cos(rx)]])
    y = np.array([[np.cos(ry), 0, np.sin(ry)], [0, 1, 0], [-np.sin(ry), 0, np.cos(ry)]])
    z = np.array([[np.cos(rz), -np.sin(rz), 0], [np.sin(rz), np.cos(rz), 0], [0, 0, 1]])
    return z @ y @ x


@pytest.mark.parametrize("name", STRATEGIES)
def test_a_vertex_is_drawn_only_when_its_turned_normal_faces_the_camera(name):
    # The vertex sits at the Root pivot, so turning the Root moves its normal, not its pixel:
    # visible exactly when the world normal R n points towards the camera, n . R^T (c - p) > 0.
    body = one_vertex_body(2.5)
    normal = np.array([0.3, -0.5, -0.8]) / np.linalg.norm([0.3, -0.5, -0.8])
    body.nx, body.ny, body.nz = (np.array([v], dtype=np.float32) for v in normal)
    evaluator = make_evaluator(name, body, [camera_at_origin()])
    evaluator.set_masks(np.zeros((1, HEIGHT, WIDTH), dtype=np.uint8))
    rng = np.random.default_rng(5)
    poses, expected = [], []
    while len(poses) < 40:
        pose = pose_at_pixel(8, 9)
        pose[3:6] = rng.uniform(-np.pi, np.pi, 3)
        facing = (_rotation_xyz(*pose[3:6]) @ normal) @ (np.zeros(3) - pose[:3])
        if abs(facing) > 1e-3:  # away from the float32 edge case
            poses.append(pose)
            expected.append(9 if facing > 0 else 0)
    model, _ = evaluator.counts(np.array(poses))
    assert model[:, 0].tolist() == expected
    assert 5 < sum(e > 0 for e in expected) < 35  # both cases occur


@pytest.mark.parametrize("name", STRATEGIES)
def test_a_point_falls_in_the_pixel_whose_centre_is_nearest(name):
    # docs/architecture.md: pixel (floor(v + 0.5), floor(u + 0.5)); pixel centres are integers.
    body = one_vertex_body(0.5)  # 1-pixel patches
    evaluator = make_evaluator(name, body, [camera_at_origin()])
    mask = np.zeros((1, HEIGHT, WIDTH), dtype=np.uint8)
    mask[0, 8, 9] = 1
    evaluator.set_masks(mask)
    inside = [(dv, du) for dv in (-0.45, -0.2, 0.3, 0.45) for du in (-0.4, 0.1, 0.45)]
    outside = [(-0.55, 0.0), (0.0, -0.6), (0.55, 0.0), (0.0, 0.7)]
    poses = np.array([pose_at_pixel(8 + dv, 9 + du) for dv, du in inside + outside])
    model, overlap = evaluator.counts(poses)
    assert model[:, 0].tolist() == [1] * len(poses)
    assert overlap[:, 0].tolist() == [1] * len(inside) + [0] * len(outside)


def test_projection_parameters_of_some_joints_are_those_of_all_joints_and_zero_elsewhere():
    from scenes import tiny_scene

    from mmocap.kernels.base import Scene, projection_parameters

    body, cameras, _, poses = tiny_scene(n_poses=3, seed=4)
    scene = Scene.from_body(body, cameras)
    full = projection_parameters(poses, scene)
    arm = np.array([5, 6, 7])
    some = projection_parameters(poses, scene, arm)
    others = np.setdiff1d(np.arange(N_JOINTS), arm)
    for name in ("chi", "cam_local", "patch"):
        whole, part = getattr(full, name), getattr(some, name)
        np.testing.assert_array_equal(part[:, :, arm], whole[:, :, arm])
        assert not part[:, :, others].any()
    assert full.chi.dtype == np.float32 and full.patch.dtype == np.int32 and full.patch.min() >= 1
