"""The numba CPU strategies against the NumPy reference: exact counts on tiny seeded scenes."""

from __future__ import annotations

import dataclasses

import numba
import numpy as np
import pytest
from scenes import population, small_rig, tiny_scene

from mmocap.body import load_body
from mmocap.errors import MmocapError
from mmocap.kernels import CPU_STRATEGIES, REGISTRY, SUBTREE_STRATEGIES, evaluator_class, make_evaluator
from mmocap.kernels.base import FitnessEvaluator, Scene, moving_closure, pack_bits, projection_parameters, static_parameters
from mmocap.kernels.clusters import LANES, cluster_layout
from mmocap.kernels.clusters import cull_clusters as _cull_clusters
from mmocap.kernels.reference import render_silhouette

CPU = tuple(name for name in CPU_STRATEGIES if name != "numpy")


def _zoom(cameras, factor: float):
    """The cameras with focal lengths scaled by ``factor`` about the principal point."""
    return [dataclasses.replace(cam, K=np.diag([factor, factor, 1.0]) @ cam.K
                                + np.array([[0, 0, (1 - factor) * cam.K[0, 2]], [0, 0, (1 - factor) * cam.K[1, 2]], [0, 0, 0]]))
            for cam in cameras]  # fmt: skip


def _counts(name, body, cameras, masks, poses):
    evaluator = make_evaluator(name, body, cameras)
    evaluator.set_masks(masks)
    return evaluator.counts(poses)


def _assert_matches_reference(body, cameras, masks, poses):
    model, overlap = _counts("numpy", body, cameras, masks, poses)
    for name in CPU:
        got_model, got_overlap = _counts(name, body, cameras, masks, poses)
        assert got_model.dtype == np.int64 and got_overlap.dtype == np.int64
        np.testing.assert_array_equal(got_model, model, err_msg=f"{name}: |M|")
        np.testing.assert_array_equal(got_overlap, overlap, err_msg=f"{name}: |M and F|")
    return model


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_counts_equal_reference(seed):
    body, cameras, masks, poses = tiny_scene(seed=seed, n_poses=6)
    model = _assert_matches_reference(body, cameras, masks, poses)
    assert model.min() > 0


def test_counts_equal_reference_for_patch_sizes_1_to_4_and_poses_leaving_the_image():
    # Zooming in grows the patches and pushes the body across the image borders; 150 px is not a
    # multiple of 64, so runs meet the last, partial word of a row.
    body, cameras, masks, poses = tiny_scene(width=150, height=60, n_poses=4, seed=3)
    sides = set()
    for factor in (0.5, 1.0, 1.5, 2.0, 5.0):
        zoomed = _zoom(cameras, factor)
        sides |= set(np.unique(projection_parameters(poses, Scene.from_body(body, zoomed)).patch).tolist())
        _assert_matches_reference(body, zoomed, masks, poses)
    assert {1, 2, 3, 4} <= sides


def test_counts_equal_reference_with_the_body_behind_or_around_a_camera():
    body, cameras, masks, poses = tiny_scene(n_poses=3, seed=4)
    cam = cameras[0]
    behind = poses.copy()
    behind[:, :3] = cam.center + 1.5 * (cam.center - poses[0, :3]) / np.linalg.norm(cam.center - poses[0, :3])
    around = poses.copy()
    around[:, :3] = cam.center  # the camera inside the body: vertices on both sides of its plane
    _assert_matches_reference(body, cameras, masks, np.vstack([behind, around]))


@pytest.mark.parametrize("fill", [0, 1])
def test_counts_equal_reference_for_empty_and_full_masks(fill):
    body, cameras, masks, poses = tiny_scene(n_poses=3, seed=5)
    _assert_matches_reference(body, cameras, np.full_like(masks, fill), poses)


@pytest.mark.parametrize("name", CPU)
def test_fitness_in_unit_interval_and_zero_on_own_silhouette(name):
    body, cameras, masks, poses = tiny_scene(n_poses=5, seed=6)
    evaluator = make_evaluator(name, body, cameras)
    evaluator.set_masks(masks)
    fitness = evaluator.evaluate(poses)
    assert fitness.shape == (5,) and np.all((fitness >= 0) & (fitness <= 1))
    scene = Scene.from_body(body, cameras)
    params = projection_parameters(poses[:1], scene)
    evaluator.set_masks(np.stack([render_silhouette(params, scene, 0, c) for c in range(len(cameras))]))
    assert evaluator.evaluate(poses[:1])[0] == 0.0
    # An empty mask makes its term 0.5, the worst value.
    evaluator.set_masks(np.zeros_like(masks))
    assert np.all(evaluator.evaluate(poses) >= 0.5)


@pytest.mark.parametrize("name", CPU)
def test_results_do_not_depend_on_call_order_or_scratch_reuse(name):
    body, cameras, masks, first = tiny_scene(n_poses=5, seed=7)
    second = population(body, 7, seed=8, spread=0.4)
    evaluator = make_evaluator(name, body, cameras)
    evaluator.set_masks(masks)
    a1, b1, a2 = evaluator.evaluate(first), evaluator.evaluate(second), evaluator.evaluate(first)
    fresh = make_evaluator(name, body, cameras)
    fresh.set_masks(masks)
    np.testing.assert_array_equal(a1, a2)
    np.testing.assert_array_equal(b1, fresh.evaluate(second))
    # New masks replace the old ones completely.
    evaluator.set_masks(1 - masks)
    fresh.set_masks(1 - masks)
    np.testing.assert_array_equal(evaluator.evaluate(first), fresh.evaluate(first))


@pytest.mark.parametrize("name", ["threads", "threads-simd"])
def test_threaded_results_do_not_depend_on_the_thread_count(name):
    body, cameras, masks, poses = tiny_scene(n_poses=7, seed=9)
    evaluator = make_evaluator(name, body, cameras)
    evaluator.set_masks(masks)
    before = numba.get_num_threads()
    try:
        results = []
        for threads in sorted({1, before}):
            numba.set_num_threads(threads)
            results.append(evaluator.evaluate(poses))
    finally:
        numba.set_num_threads(before)
    for result in results[1:]:
        np.testing.assert_array_equal(result, results[0])


@pytest.mark.parametrize("name", CPU)
def test_bad_masks_and_missing_masks_raise(name):
    body, cameras, masks, poses = tiny_scene(n_poses=2)
    evaluator = make_evaluator(name, body, cameras)
    with pytest.raises(MmocapError, match="set_masks"):
        evaluator.evaluate(poses)
    with pytest.raises(MmocapError, match="shape"):
        evaluator.set_masks(masks[:, :-1])
    with pytest.raises(MmocapError, match="shape"):
        evaluator.set_masks(masks[:-1])
    with pytest.raises(MmocapError, match="dtype"):
        evaluator.set_masks(masks.astype(np.float32))
    evaluator.set_masks(masks.astype(bool))
    with pytest.raises(MmocapError):
        evaluator.evaluate(poses[:, :50])


def test_pack_masks_round_trip():
    rng = np.random.default_rng(0)
    masks = (rng.random((2, 5, 130)) < 0.5).astype(np.uint8)
    packed = pack_bits(masks)
    assert packed.shape == (2, 5, 3) and packed.dtype == np.uint64
    bits = np.unpackbits(packed.view(np.uint8), axis=2, bitorder="little")
    np.testing.assert_array_equal(bits[:, :, :130], masks)
    assert not bits[:, :, 130:].any()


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
        _cull_clusters(cones, 0, cones.shape[1], cam, away)
        for j in range(16):
            for k in range(joint_cluster[j], joint_cluster[j + 1]):
                if away[k]:
                    culled += 1
                    block = soa[:, cluster_start[k]:cluster_start[k + 1]]
                    facing = ((block[3] * cam[0] + block[4] * cam[1]) + block[5] * cam[2]) > block[6]
                    assert not facing.any()
    assert culled > 0


def _shift(cameras, shifts):
    """The cameras with their principal points moved by ``shifts`` (C, 2) pixels (du, dv)."""
    return [dataclasses.replace(cam, K=cam.K + np.array([[0, 0, du], [0, 0, dv], [0, 0, 0]]))
            for cam, (du, dv) in zip(cameras, shifts)]  # fmt: skip


def _silhouettes(body, cameras, poses):
    """Reference silhouettes, ``(P, C, H, W) bool``."""
    scene = Scene.from_body(body, cameras)
    params = projection_parameters(poses, scene)
    return np.array([[render_silhouette(params, scene, p, c) for c in range(len(cameras))] for p in range(len(poses))])


# Where the silhouette's centre is moved to, as (column, row) with W = width - 1, H = height - 1.
BORDERS = {
    "left": (0, None), "right": ("W", None), "top": (None, 0), "bottom": (None, "H"),
    "top-left": (0, 0), "bottom-right": ("W", "H"), "top-right": ("W", 0), "bottom-left": (0, "H"),
}  # fmt: skip


@pytest.mark.parametrize("zoom", [0.5, 1.0, 2.5])
@pytest.mark.parametrize("border", list(BORDERS))
def test_counts_equal_reference_with_the_body_across_each_image_border(zoom, border):
    # Each camera's principal point is moved so that the body's silhouette is centred on a border
    # or a corner: patches are clipped on that side, and the runs of the simd strategies meet the
    # first or last row and word. 150 px: the last word of a row is partial.
    width, height = 150, 60
    body, cameras, _, poses = tiny_scene(width=width, height=height, n_poses=4, seed=10)
    cameras = _zoom(cameras, zoom)
    centred = _silhouettes(body, cameras, poses[:1])[0]
    shifts = []
    for silhouette in centred:
        rows, cols = np.nonzero(silhouette)
        target_col, target_row = BORDERS[border]
        target_col = width - 1 if target_col == "W" else target_col
        target_row = height - 1 if target_row == "H" else target_row
        shifts.append((0.0 if target_col is None else target_col - (cols.min() + cols.max()) / 2,
                       0.0 if target_row is None else target_row - (rows.min() + rows.max()) / 2))  # fmt: skip
    shifted = _shift(cameras, shifts)
    silhouettes = _silhouettes(body, shifted, poses)
    # Masks: the first pose's silhouette with 5 % of the pixels flipped.
    rng = np.random.default_rng(11)
    masks = (silhouettes[0] ^ (rng.random(silhouettes[0].shape) < 0.05)).astype(np.uint8)
    model = _assert_matches_reference(body, shifted, masks, poses)
    assert model[0].min() > 0  # the centred pose is half in view in every camera (others may leave it)
    # The first pose's silhouettes (the ones centred on the border) really reach it in every camera.
    touches = {"left": silhouettes[..., :, 0], "right": silhouettes[..., :, -1],
               "top": silhouettes[..., 0, :], "bottom": silhouettes[..., -1, :]}  # fmt: skip
    for side in border.split("-"):
        assert touches[side][0].any(axis=-1).all(), side


def test_one_pixel_patches_on_the_last_row_and_column_match_the_reference():
    # Zoomed out until every patch is one pixel, the bodies straddle the bottom-right corner, so
    # single pixels land on the very last row and the very last column (the simd strategies'
    # count box must include them).
    width, height = 150, 60
    body, cameras, _, poses = tiny_scene(width=width, height=height, n_poses=6, seed=12)
    cameras = _zoom(cameras, 0.4)
    assert projection_parameters(poses, Scene.from_body(body, cameras)).patch.max() == 1
    centred = _silhouettes(body, cameras, poses[:1])[0]
    shifts = []
    for silhouette in centred:
        rows, cols = np.nonzero(silhouette)
        shifts.append((width - 1 - (cols.min() + cols.max()) / 2, height - 1 - (rows.min() + rows.max()) / 2))
    for dv in (0.0, 0.5, -0.5, 3.0):  # the body's extremes at various sub-pixel phases
        shifted = _shift(cameras, [(du + dv, r + dv) for du, r in shifts])
        silhouettes = _silhouettes(body, shifted, poses)
        assert silhouettes[..., -1, :].any() and silhouettes[..., :, -1].any()
        for fill in (0, 1):
            _assert_matches_reference(body, shifted, np.full((len(cameras), height, width), fill, np.uint8), poses)


# -- sub-tree rendering: set_static(pose, moving joints), then only the moving joints are drawn.


def _held(poses, moving):
    """``poses`` with every parameter that places a static joint copied from pose 0."""
    held = poses.copy()
    parameters = static_parameters(moving_closure(moving))
    held[:, parameters] = poses[0, parameters]
    return held


def _assert_subtree_matches_full_render(body, cameras, masks, poses, moving):
    """Every sub-tree strategy, after set_static(poses[0], moving), counts like a full numpy render."""
    model, overlap = _counts("numpy", body, cameras, masks, poses)
    for name in SUBTREE_STRATEGIES:
        evaluator = make_evaluator(name, body, cameras)
        evaluator.set_masks(masks)
        evaluator.set_static(poses[0], moving)
        got_model, got_overlap = evaluator.counts(poses)
        np.testing.assert_array_equal(got_model, model, err_msg=f"{name}, moving {moving}: |M|")
        np.testing.assert_array_equal(got_overlap, overlap, err_msg=f"{name}, moving {moving}: |M and F|")
    return model


@pytest.mark.parametrize(
    "moving",
    [["LWrist"], ["RElbow"], ["LShoulder"], ["Neck", "LKnee"], ["LHip", "RHip"], ["UpperSpine"], ["BottomSpine"], ["Root"]],
)
def test_subtree_counts_equal_full_renders_from_one_joint_to_the_whole_body(moving):
    body, cameras, masks, poses = tiny_scene(n_poses=5, seed=10)
    poses = _held(population(body, 5, seed=11, spread=0.5), moving)
    assert _assert_subtree_matches_full_render(body, cameras, masks, poses, moving).min() > 0


def test_subtree_counts_when_the_moving_part_covers_the_static_part_or_leaves_the_image():
    # Zoomed in, the body crosses the image borders (150 px: a partial last word per row) and
    # big shoulder rotations swing the arm across the torso in some views and out of the image
    # in others.
    body, cameras, masks, poses = tiny_scene(width=150, height=60, n_poses=8, seed=12)
    poses = _held(population(body, 8, seed=13, spread=1.2), ["RShoulder"])
    for factor in (1.0, 2.5, 5.0):
        zoomed = _zoom(cameras, factor)
        _assert_subtree_matches_full_render(body, zoomed, masks, poses, ["RShoulder"])
    scene = Scene.from_body(body, cameras)
    params = projection_parameters(poses, scene)
    arm = [7, 8, 9]
    rest = [j for j in range(16) if j not in arm]
    overlapping = 0
    for p in range(len(poses)):
        for c in range(len(cameras)):
            a = render_silhouette(params, scene, p, c, arm)
            overlapping += int((a & render_silhouette(params, scene, p, c, rest)).any())
    assert overlapping > 0  # the arm does cover part of the static body somewhere


def test_subtree_counts_with_one_pixel_patches_at_the_image_borders():
    # Zoomed out, every patch is 1 px; shifted principal points put the body on each border.
    body, cameras, masks, poses = tiny_scene(width=70, height=50, n_poses=4, seed=14)
    poses = _held(population(body, 4, seed=15, spread=0.6), ["LElbow", "RKnee"])
    zoomed = _zoom(cameras, 0.5)
    assert set(np.unique(projection_parameters(poses, Scene.from_body(body, zoomed)).patch).tolist()) == {1}
    for du, dv in ((-30, 0), (30, 0), (0, -22), (0, 22)):
        shifted = [dataclasses.replace(cam, K=cam.K + np.array([[0, 0, du], [0, 0, dv], [0, 0, 0]])) for cam in zoomed]
        _assert_subtree_matches_full_render(body, shifted, masks, poses, ["LElbow", "RKnee"])


@pytest.mark.parametrize("name", SUBTREE_STRATEGIES)
def test_subtree_rejects_poses_that_move_a_static_joint_and_is_cleared_by_new_masks(name):
    body, cameras, masks, poses = tiny_scene(n_poses=3, seed=16)
    evaluator = make_evaluator(name, body, cameras)
    with pytest.raises(MmocapError, match="set_masks"):
        evaluator.set_static(poses[0], ["LWrist"])
    evaluator.set_masks(masks)
    with pytest.raises(MmocapError, match="unknown joint"):
        evaluator.set_static(poses[0], ["LeftWrist"])
    evaluator.set_static(poses[0], ["LElbow"])
    moved = _held(poses, ["LElbow"])
    moved[1, 3 + 3 * 6] += 0.1  # LWrist_Rx: a descendant of the elbow, so it moves too: allowed
    evaluator.evaluate(moved)
    moved[2, 3 + 3 * 5 - 1] += 0.1  # LShoulder_Rz: places the static shoulder
    with pytest.raises(MmocapError, match="LShoulder_Rz"):
        evaluator.evaluate(moved)
    with pytest.raises(MmocapError, match="LShoulder_Rz"):
        evaluator.counts(moved)
    # New masks clear the static part: the same poses now evaluate as full renders.
    evaluator.set_masks(1 - masks)
    reference = make_evaluator("numpy", body, cameras)
    reference.set_masks(1 - masks)
    np.testing.assert_array_equal(evaluator.evaluate(moved), reference.evaluate(moved))
    evaluator.set_static(poses[0], ["Root"])  # the whole body moves: no constraint
    assert evaluator.static is None
    evaluator.set_static(poses[0], ["LElbow"])
    evaluator.clear_static()
    np.testing.assert_array_equal(evaluator.evaluate(moved), reference.evaluate(moved))


def test_registry_subtree_flags_match_the_evaluators():
    # A strategy the registry lists as sub-tree capable overrides the base class's full-render fallback.
    for name, info in REGISTRY.items():
        if info.device == "cpu":
            overrides = evaluator_class(name)._counts_moving is not FitnessEvaluator._counts_moving
            assert overrides == info.subtree, name
    assert set(SUBTREE_STRATEGIES) == {"numpy", "naive", "simd", "threads", "threads-simd"}
