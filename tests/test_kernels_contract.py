"""The contract every strategy of ``kernels.REGISTRY`` must pass (``kernels.base.FitnessEvaluator``).

Parametrised over the registry, so that a new strategy is held to it as soon as it is registered:
counts worked out by hand on a one-vertex scene; the ``numpy`` reference's exact counts on tiny
seeded scenes (patch sides 1 to 4, image borders and corners, a camera inside the body, empty and
full masks); packed masks equal to unpacked ones; sub-tree rendering equal to full renders; the
fitness's range; results independent of call order, scratch reuse and thread count; bad input
refused naming what is wrong. The benchmark-only ``opencv-triangles`` rasterises triangles, not
the reference's patches, so it is held to every part but the exact counts.

The GPU strategies run under numba's CUDA simulator in a subprocess
(:func:`test_gpu_strategies_pass_the_contract_in_the_simulator`), on shrunk scenes and without
the cases too slow there, or in full on a real GPU with ``MMOCAP_REAL_GPU=1``.
"""

from __future__ import annotations

import numba
import numpy as np
import pytest
from helpers.kernels import (
    ALL,
    CPU,
    EXACT,
    FAST,
    HEIGHT,
    ON_DEVICE,
    WIDTH,
    assert_counts_equal_reference,
    camera_at_origin,
    clipping_scene,
    held,
    make,
    one_vertex_body,
    packed_rows,
    pose_at_pixel,
    run_in_simulator,
    scene_for,
    shift,
    silhouettes,
    skip_in_simulator,
    strategies,
    zoom,
)
from scenes import population

from mmocap.errors import MmocapError
from mmocap.kernels import REGISTRY, SUBTREE_STRATEGIES, evaluator_class
from mmocap.kernels.base import FitnessEvaluator, Scene, pack_bits, projection_parameters
from mmocap.kernels.reference import render_silhouette


@pytest.mark.cuda
@pytest.mark.slow
@pytest.mark.skipif(ON_DEVICE, reason="this is the run the subprocess makes, or a real GPU runs the cases in-process")
def test_gpu_strategies_pass_the_contract_in_the_simulator():
    run_in_simulator("test_kernels_contract.py")


# -- counts by hand: a one-vertex scene ---------------------------------------------------------


def _rows_by_hand(row, col, side):
    """The pixels of the patch of ``side`` centred at (row, col), clipped to the image, as (rows, cols)."""
    first = (side - 1) // 2
    rows = set(range(row - first, row - first + side)) & set(range(HEIGHT))
    cols = set(range(col - first, col - first + side)) & set(range(WIDTH))
    return rows, cols


@pytest.mark.parametrize("name", strategies(EXACT))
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
    evaluator = make(name, one_vertex_body(side - 0.5), [camera_at_origin()])
    rows, cols = _rows_by_hand(row, col, side)
    covered = {(r, c) for r in rows for c in cols}
    assert len(covered) == expected_model
    # Two masks: a vertical bar through the patch (clipped) with the first column, away from most
    # patches; and the two columns col - 1 and col, through the patch's left part.
    bar = np.zeros((1, HEIGHT, WIDTH), dtype=np.uint8)
    bar[0, max(row - 1, 0) : row + 3, min(col, WIDTH - 1)] = 1
    bar[0, :, 0] |= 1
    left = np.zeros((1, HEIGHT, WIDTH), dtype=np.uint8)
    left[0, :, sorted({column for column in (col - 1, col) if 0 <= column < WIDTH})] = 1
    for mask in (left, bar):
        evaluator.set_masks(mask)
        model, overlap = evaluator.counts(pose_at_pixel(row, col))
        foreground = {(r, c) for r, c in zip(*np.nonzero(mask[0]))}
        assert model.tolist() == [[len(covered)]]
        assert overlap.tolist() == [[len(covered & foreground)]]
    terms = 0.5 if not covered else (len(covered) - len(covered & foreground)) / (2 * len(covered))
    terms += (len(foreground) - len(covered & foreground)) / (2 * len(foreground))
    assert evaluator.evaluate(pose_at_pixel(row, col))[0] == pytest.approx(terms, abs=1e-15)


@pytest.mark.parametrize("name", strategies(EXACT))
def test_a_body_out_of_view_in_one_camera_scores_one_there(name):
    # Camera "a" sees the vertex at pixel (8, 9) with a 3x3 patch on a 3x3 silhouette that it
    # half covers; camera "b" is turned 90 degrees away: |M| = 0 there.
    evaluator = make(name, one_vertex_body(2.5), [camera_at_origin("a"), camera_at_origin("b", yaw=np.pi / 2)])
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


@pytest.mark.parametrize("name", strategies(EXACT))
def test_a_vertex_is_drawn_only_when_its_turned_normal_faces_the_camera(name):
    # The vertex sits at the Root pivot, so turning the Root moves its normal, not its pixel:
    # visible exactly when the world normal R n points towards the camera, n . R^T (c - p) > 0.
    body = one_vertex_body(2.5)
    normal = np.array([0.3, -0.5, -0.8]) / np.linalg.norm([0.3, -0.5, -0.8])
    body.nx, body.ny, body.nz = (np.array([v], dtype=np.float32) for v in normal)
    evaluator = make(name, body, [camera_at_origin()], np.zeros((1, HEIGHT, WIDTH), dtype=np.uint8))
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


@pytest.mark.parametrize("name", strategies(EXACT))
def test_a_point_falls_in_the_pixel_whose_centre_is_nearest(name):
    # docs/architecture.md: pixel (floor(v + 0.5), floor(u + 0.5)); pixel centres are integers.
    mask = np.zeros((1, HEIGHT, WIDTH), dtype=np.uint8)
    mask[0, 8, 9] = 1
    evaluator = make(name, one_vertex_body(0.5), [camera_at_origin()], mask)  # 1-pixel patches
    inside = [(dv, du) for dv in (-0.45, -0.2, 0.3, 0.45) for du in (-0.4, 0.1, 0.45)]
    outside = [(-0.55, 0.0), (0.0, -0.6), (0.55, 0.0), (0.0, 0.7)]
    poses = np.array([pose_at_pixel(8 + dv, 9 + du) for dv, du in inside + outside])
    model, overlap = evaluator.counts(poses)
    assert model[:, 0].tolist() == [1] * len(poses)
    assert overlap[:, 0].tolist() == [1] * len(inside) + [0] * len(outside)


# -- the reference's exact counts on tiny seeded scenes ----------------------------------------


@pytest.mark.parametrize("seed", [0, 1, 2])
@pytest.mark.parametrize("name", strategies(FAST))
def test_counts_equal_the_reference(name, seed):
    body, cameras, masks, poses = scene_for(name, seed=seed, n_poses=6)
    assert assert_counts_equal_reference(name, body, cameras, masks, poses)[0].min() > 0


@pytest.mark.parametrize("name", strategies(FAST))
def test_counts_equal_the_reference_for_patch_sizes_1_to_4_and_poses_leaving_the_image(name):
    # Zooming in grows the patches and pushes the body across the image borders; 150 px is not a
    # multiple of 64 (nor of 32), so runs meet the last, partial word of a row.
    body, cameras, masks, poses = scene_for(name, seed=3, width=150, height=60, n_poses=4, simulator={"width": 150, "height": 60})
    sides = set()
    for factor in (0.5, 1.0, 1.5, 2.0, 5.0):
        zoomed = zoom(cameras, factor)
        sides |= set(np.unique(projection_parameters(poses, Scene.from_body(body, zoomed)).patch).tolist())
        assert_counts_equal_reference(name, body, zoomed, masks, poses)
    assert {1, 2, 3, 4} <= sides


@pytest.mark.parametrize("name", strategies(FAST))
def test_counts_equal_the_reference_with_the_body_behind_or_around_a_camera(name):
    body, cameras, masks, poses = scene_for(name, seed=4, n_poses=3, simulator={"n_poses": 1})
    cam = cameras[0]
    behind = poses.copy()
    behind[:, :3] = cam.center + 1.5 * (cam.center - poses[0, :3]) / np.linalg.norm(cam.center - poses[0, :3])
    around = poses.copy()
    around[:, :3] = cam.center  # the camera inside the body: vertices on both sides of its plane
    assert_counts_equal_reference(name, body, cameras, masks, np.vstack([behind, around]))


@pytest.mark.parametrize("name", strategies(FAST))
def test_counts_equal_the_reference_with_big_patches_a_pose_half_out_and_a_camera_inside_the_body(name):
    body, cameras, masks, poses = clipping_scene()
    model, _ = assert_counts_equal_reference(name, body, cameras, masks, poses)
    assert model[0].min() > 0  # the first pose is in view in both cameras


@pytest.mark.parametrize("fill", [0, 1])
@pytest.mark.parametrize("name", strategies(FAST))
def test_counts_equal_the_reference_for_empty_and_full_masks(name, fill):
    body, cameras, masks, poses = scene_for(name, seed=5, n_poses=3)
    assert_counts_equal_reference(name, body, cameras, np.full_like(masks, fill), poses)


# Where the silhouette's centre is moved to, as (column, row) with W = width - 1, H = height - 1.
BORDERS = {
    "left": (0, None), "right": ("W", None), "top": (None, 0), "bottom": (None, "H"),
    "top-left": (0, 0), "bottom-right": ("W", "H"), "top-right": ("W", 0), "bottom-left": (0, "H"),
}


@pytest.mark.parametrize("zoom_factor", [0.5, 1.0, 2.5])
@pytest.mark.parametrize("border", list(BORDERS))
@pytest.mark.parametrize("name", strategies(FAST))
def test_counts_equal_the_reference_with_the_body_across_each_image_border(name, border, zoom_factor):
    # Each camera's principal point is moved so that the body's silhouette is centred on a border
    # or a corner: patches are clipped on that side, and the runs of the simd strategies meet the
    # first or last row and word. 150 px: the last word of a row is partial.
    skip_in_simulator(name)
    width, height = 150, 60
    body, cameras, _, poses = scene_for(name, seed=10, width=width, height=height, n_poses=4)
    cameras = zoom(cameras, zoom_factor)
    centred = silhouettes(body, cameras, poses[:1])[0]
    shifts = []
    for silhouette in centred:
        rows, cols = np.nonzero(silhouette)
        target_col, target_row = BORDERS[border]
        target_col = width - 1 if target_col == "W" else target_col
        target_row = height - 1 if target_row == "H" else target_row
        shifts.append((0.0 if target_col is None else target_col - (cols.min() + cols.max()) / 2,
                       0.0 if target_row is None else target_row - (rows.min() + rows.max()) / 2))
    shifted = shift(cameras, shifts)
    drawn = silhouettes(body, shifted, poses)
    # Masks: the first pose's silhouette with 5 % of the pixels flipped.
    rng = np.random.default_rng(11)
    masks = (drawn[0] ^ (rng.random(drawn[0].shape) < 0.05)).astype(np.uint8)
    model, _ = assert_counts_equal_reference(name, body, shifted, masks, poses)
    assert model[0].min() > 0  # the centred pose is half in view in every camera (others may leave it)
    # The first pose's silhouettes (the ones centred on the border) really reach it in every camera.
    touches = {"left": drawn[..., :, 0], "right": drawn[..., :, -1], "top": drawn[..., 0, :], "bottom": drawn[..., -1, :]}
    for side in border.split("-"):
        assert touches[side][0].any(axis=-1).all(), side


@pytest.mark.parametrize("name", strategies(FAST))
def test_one_pixel_patches_on_the_last_row_and_column_match_the_reference(name):
    # Zoomed out until every patch is one pixel, the bodies straddle the bottom-right corner, so
    # single pixels land on the very last row and the very last column (the simd strategies'
    # count box must include them).
    skip_in_simulator(name)
    width, height = 150, 60
    body, cameras, _, poses = scene_for(name, seed=12, width=width, height=height, n_poses=6)
    cameras = zoom(cameras, 0.4)
    assert projection_parameters(poses, Scene.from_body(body, cameras)).patch.max() == 1
    centred = silhouettes(body, cameras, poses[:1])[0]
    shifts = []
    for silhouette in centred:
        rows, cols = np.nonzero(silhouette)
        shifts.append((width - 1 - (cols.min() + cols.max()) / 2, height - 1 - (rows.min() + rows.max()) / 2))
    for dv in (0.0, 0.5, -0.5, 3.0):  # the body's extremes at various sub-pixel phases
        shifted = shift(cameras, [(du + dv, r + dv) for du, r in shifts])
        drawn = silhouettes(body, shifted, poses)
        assert drawn[..., -1, :].any() and drawn[..., :, -1].any()
        for fill in (0, 1):
            assert_counts_equal_reference(name, body, shifted, np.full((len(cameras), height, width), fill, np.uint8), poses)


# -- the fitness -------------------------------------------------------------------------------


@pytest.mark.parametrize("name", strategies(ALL))
def test_fitness_lies_in_the_unit_interval_and_an_empty_mask_costs_at_least_one_half(name):
    body, cameras, masks, poses = scene_for(name, seed=6, n_poses=5)
    evaluator = make(name, body, cameras, masks)
    fitness = evaluator.evaluate(poses)
    assert fitness.shape == (len(poses),) and fitness.dtype == np.float64
    assert np.all((fitness >= 0) & (fitness <= 1))
    # An empty mask makes its term 0.5, the worst value.
    evaluator.set_masks(np.zeros_like(masks))
    assert np.all(evaluator.evaluate(poses) >= 0.5)


@pytest.mark.parametrize("name", strategies(EXACT))
def test_fitness_is_zero_on_the_pose_s_own_silhouette(name):
    body, cameras, _, poses = scene_for(name, seed=6, n_poses=5)
    scene = Scene.from_body(body, cameras)
    params = projection_parameters(poses[:1], scene)
    own = np.stack([render_silhouette(params, scene, 0, c) for c in range(len(cameras))])
    assert own.any()
    assert make(name, body, cameras, own).evaluate(poses[:1])[0] == 0.0


# -- state: call order, scratch, masks, threads --------------------------------------------------


@pytest.mark.parametrize("name", strategies(ALL))
def test_results_do_not_depend_on_call_order_scratch_reuse_or_earlier_masks(name):
    body, cameras, masks, first = scene_for(name, seed=7, n_poses=5)
    second = population(body, len(first) + 2, seed=8, spread=0.4)
    evaluator = make(name, body, cameras, masks)
    a1, b1, a2 = evaluator.evaluate(first), evaluator.evaluate(second), evaluator.evaluate(first)
    np.testing.assert_array_equal(a1, a2)
    np.testing.assert_array_equal(b1, make(name, body, cameras, masks).evaluate(second))
    # New masks replace the old ones completely (the counts too, not only |F|).
    evaluator.set_masks(1 - masks)
    fresh = make(name, body, cameras, 1 - masks)
    np.testing.assert_array_equal(evaluator.counts(first), fresh.counts(first))
    np.testing.assert_array_equal(evaluator.evaluate(first), fresh.evaluate(first))


@pytest.mark.parametrize("name", strategies(CPU))
def test_results_do_not_depend_on_the_thread_count(name):
    body, cameras, masks, poses = scene_for(name, seed=9, n_poses=7)
    evaluator = make(name, body, cameras, masks)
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


# -- bad input ---------------------------------------------------------------------------------


@pytest.mark.parametrize("name", strategies(ALL))
def test_bad_masks_and_missing_masks_raise(name):
    body, cameras, masks, poses = scene_for(name, seed=0, n_poses=2)
    evaluator = make(name, body, cameras)
    with pytest.raises(MmocapError, match="set_masks"):
        evaluator.evaluate(poses)
    with pytest.raises(MmocapError, match="set_masks"):
        evaluator.counts(poses)
    for bad, what in ((masks[:, :-1], "shape"), (masks[:-1], "shape"), (masks.astype(np.float32), "dtype")):
        with pytest.raises(MmocapError, match=what) as error:
            evaluator.set_masks(bad)
        assert error.value.source == "masks"
    evaluator.set_masks(masks.astype(bool))
    with pytest.raises(MmocapError):
        evaluator.evaluate(poses[:, :50])


@pytest.mark.parametrize("name", strategies(ALL))
def test_rows_that_do_not_fit_the_cameras_are_refused_naming_masks(name):
    body, cameras, masks, poses = scene_for(name, seed=3, width=80, height=40, n_poses=2, simulator={"width": 80})
    evaluator = make(name, body, cameras)
    rows = packed_rows(masks)
    padded = rows.copy()
    padded[0, 5, 10] |= 1  # byte 10 holds columns 80-87, past the last one
    bad = [
        (rows[:-1], 80, "shape"),  # a camera missing
        (rows[:, :-1], 80, "shape"),  # a row missing
        (np.packbits(masks, axis=2, bitorder="little"), 80, "shape"),  # 10 bytes a row, not whole words
        (rows.astype(np.int64), 80, "uint8"),  # the right shape, not bytes
        (pack_bits(masks, 32), 80, "shape"),  # the GPU's words themselves, not their bytes
        (rows, 70, "70"),  # the rows of another image width
        (padded, 80, "padding"),
    ]
    for given, width, what in bad:
        with pytest.raises(MmocapError, match=what) as error:
            evaluator.set_packed_masks(given, width)
        assert error.value.source == "masks"
    with pytest.raises(MmocapError, match="set_masks"):  # nothing half-set by the refused rows
        evaluator.evaluate(poses)
    evaluator.set_packed_masks(rows, 80)
    assert evaluator.evaluate(poses).shape == (len(poses),)


# -- packed masks (the mask cache's rows) --------------------------------------------------------


@pytest.mark.parametrize("width", [64, 80, 150])  # one whole word a row, a partial second word, three words
@pytest.mark.parametrize("name", strategies(ALL))
def test_packed_masks_give_the_counts_and_fitness_of_unpacked_ones(name, width):
    # As uint32 words (the GPU's), 64 px are 2 words a row, 80 px 3 (the rows then hold one more).
    if width == 150:
        skip_in_simulator(name)
    body, cameras, masks, poses = scene_for(name, seed=width, width=width, height=40, n_poses=5, simulator={"width": width})
    unpacked, packed = make(name, body, cameras, masks), make(name, body, cameras)
    packed.set_packed_masks(packed_rows(masks), width)
    assert packed.foreground.dtype == np.int64
    assert packed.foreground.tolist() == masks.reshape(len(cameras), -1).sum(axis=1).tolist()
    model, overlap = packed.counts(poses)
    assert model.min() > 0 and overlap.max() > 0  # the body is in view and meets the silhouette
    expected_model, expected_overlap = unpacked.counts(poses)
    np.testing.assert_array_equal(model, expected_model)
    np.testing.assert_array_equal(overlap, expected_overlap)
    np.testing.assert_array_equal(packed.evaluate(poses), unpacked.evaluate(poses))
    # The next frame's rows replace this one's.
    flipped = 1 - masks
    packed.set_packed_masks(packed_rows(flipped), width)
    unpacked.set_masks(flipped)
    np.testing.assert_array_equal(packed.evaluate(poses), unpacked.evaluate(poses))


@pytest.mark.parametrize("name", strategies(EXACT))
def test_packed_masks_with_a_static_part_count_like_unpacked_ones_and_clear_it(name):
    body, cameras, masks, poses = scene_for(name, seed=7, width=80, height=40, n_poses=5, simulator={"width": 80})
    unpacked, packed = make(name, body, cameras, masks), make(name, body, cameras)
    packed.set_packed_masks(packed_rows(masks), 80)
    still = held(poses, ["LShoulder"])
    for evaluator in (unpacked, packed):
        evaluator.set_static(still[0], ["LShoulder"])
    np.testing.assert_array_equal(packed.counts(still), unpacked.counts(still))
    # New packed masks clear the static part, as set_masks does: any pose is accepted again,
    # with the counts of a full render against the new masks.
    packed.set_packed_masks(packed_rows(1 - masks), 80)
    assert packed.static is None
    assert_counts_equal_reference(name, body, cameras, 1 - masks, poses, evaluator=packed)


# -- sub-tree rendering: set_static(pose, moving joints), then the counts of full renders ----------


@pytest.mark.parametrize(
    "moving",
    [["LWrist"], ["RElbow"], ["LShoulder"], ["Neck", "LKnee"], ["LHip", "RHip"], ["UpperSpine"], ["BottomSpine"], ["Root"]],
)
@pytest.mark.parametrize("name", strategies(EXACT))
def test_subtree_counts_equal_full_renders_from_one_joint_to_the_whole_body(name, moving):
    if moving != ["LShoulder"]:  # the simulator checks the fallback's counts on one sub-tree
        skip_in_simulator(name)
    body, cameras, masks, poses = scene_for(name, seed=10, n_poses=5)
    poses = held(population(body, len(poses), seed=11, spread=0.5), moving)
    assert assert_counts_equal_reference(name, body, cameras, masks, poses, moving)[0].min() > 0


@pytest.mark.parametrize("name", strategies(EXACT))
def test_subtree_counts_when_the_moving_part_covers_the_static_part_or_leaves_the_image(name):
    # Zoomed in, the body crosses the image borders (150 px: a partial last word per row) and
    # big shoulder rotations swing the arm across the torso in some views and out of the image
    # in others.
    skip_in_simulator(name)
    body, cameras, masks, poses = scene_for(name, seed=12, width=150, height=60, n_poses=8)
    poses = held(population(body, 8, seed=13, spread=1.2), ["RShoulder"])
    for factor in (1.0, 2.5, 5.0):
        assert_counts_equal_reference(name, body, zoom(cameras, factor), masks, poses, ["RShoulder"])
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


@pytest.mark.parametrize("name", strategies(EXACT))
def test_subtree_counts_with_one_pixel_patches_at_the_image_borders(name):
    # Zoomed out, every patch is 1 px; shifted principal points put the body on each border.
    skip_in_simulator(name)
    body, cameras, masks, poses = scene_for(name, seed=14, width=70, height=50, n_poses=4)
    poses = held(population(body, 4, seed=15, spread=0.6), ["LElbow", "RKnee"])
    zoomed = zoom(cameras, 0.5)
    assert set(np.unique(projection_parameters(poses, Scene.from_body(body, zoomed)).patch).tolist()) == {1}
    for du, dv in ((-30, 0), (30, 0), (0, -22), (0, 22)):
        shifted = shift(zoomed, [(du, dv)] * len(zoomed))
        assert_counts_equal_reference(name, body, shifted, masks, poses, ["LElbow", "RKnee"])


@pytest.mark.parametrize("name", strategies(EXACT))
def test_subtree_rejects_poses_that_move_a_static_joint_and_is_cleared_by_new_masks(name):
    body, cameras, masks, poses = scene_for(name, seed=16, n_poses=3, simulator={"n_poses": 3})
    evaluator = make(name, body, cameras)
    with pytest.raises(MmocapError, match="set_masks"):
        evaluator.set_static(poses[0], ["LWrist"])
    evaluator.set_masks(masks)
    with pytest.raises(MmocapError, match="unknown joint"):
        evaluator.set_static(poses[0], ["LeftWrist"])
    evaluator.set_static(poses[0], ["LElbow"])
    moved = held(poses, ["LElbow"])
    moved[1, 3 + 3 * 6] += 0.1  # LWrist_Rx: a descendant of the elbow, so it moves too: allowed
    evaluator.evaluate(moved)
    moved[2, 3 + 3 * 5 - 1] += 0.1  # LShoulder_Rz: places the static shoulder
    with pytest.raises(MmocapError, match="LShoulder_Rz"):
        evaluator.evaluate(moved)
    with pytest.raises(MmocapError, match="LShoulder_Rz"):
        evaluator.counts(moved)
    # New masks clear the static part: the same poses now evaluate as full renders.
    evaluator.set_masks(1 - masks)
    reference = make("numpy", body, cameras, 1 - masks)
    np.testing.assert_array_equal(evaluator.evaluate(moved), reference.evaluate(moved))
    evaluator.set_static(poses[0], ["Root"])  # the whole body moves: no constraint
    assert evaluator.static is None
    evaluator.set_static(poses[0], ["LElbow"])
    evaluator.clear_static()
    np.testing.assert_array_equal(evaluator.evaluate(moved), reference.evaluate(moved))


def test_registry_subtree_flags_match_the_evaluators():
    # A strategy the registry lists as sub-tree capable overrides the base class's full-render fallback.
    for name, info in REGISTRY.items():
        overrides = evaluator_class(name)._counts_moving is not FitnessEvaluator._counts_moving
        assert overrides == info.subtree, name
    assert set(SUBTREE_STRATEGIES) == {"numpy", "naive", "simd", "threads", "threads-simd"}
