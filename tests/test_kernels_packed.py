"""``set_packed_masks``: the mask cache's bit-packed rows give every CPU strategy the counts of ``set_masks``."""

from __future__ import annotations

import numpy as np
import pytest
from scenes import tiny_scene

from mmocap.errors import MmocapError
from mmocap.kernels import CPU_STRATEGIES, SUBTREE_STRATEGIES, make_evaluator
from mmocap.kernels.base import moving_closure, pack_bits, static_parameters


def _rows(masks: np.ndarray) -> np.ndarray:
    """``(C, H, W)`` 0/1 masks as the mask cache stores them: pack_bits' words as bytes."""
    return pack_bits(masks).view(np.uint8)


def _pair(name, body, cameras, masks):
    """Two evaluators of ``name``, one given ``masks`` unpacked and one given them packed."""
    unpacked, packed = make_evaluator(name, body, cameras), make_evaluator(name, body, cameras)
    unpacked.set_masks(masks)
    packed.set_packed_masks(_rows(masks), masks.shape[2])
    return unpacked, packed


def _held(poses, moving):
    """``poses`` with every parameter that places a static joint copied from pose 0."""
    held = poses.copy()
    parameters = static_parameters(moving_closure(moving))
    held[:, parameters] = poses[0, parameters]
    return held


@pytest.mark.parametrize("name", CPU_STRATEGIES)
@pytest.mark.parametrize("width", [64, 80, 150])  # one whole word a row, a partial second word, three words
def test_packed_masks_give_the_counts_and_fitness_of_unpacked_ones(name, width):
    body, cameras, masks, poses = tiny_scene(width=width, height=40, n_poses=5, seed=width)
    unpacked, packed = _pair(name, body, cameras, masks)
    assert packed.foreground.dtype == np.int64
    assert packed.foreground.tolist() == masks.reshape(len(cameras), -1).sum(axis=1).tolist()
    model, overlap = packed.counts(poses)
    assert model.min() > 0 and overlap.max() > 0  # the body is in view and meets the silhouette
    np.testing.assert_array_equal(model, unpacked.counts(poses)[0])
    np.testing.assert_array_equal(overlap, unpacked.counts(poses)[1])
    np.testing.assert_array_equal(packed.evaluate(poses), unpacked.evaluate(poses))
    # The next frame's rows replace this one's.
    flipped = 1 - masks
    packed.set_packed_masks(_rows(flipped), width)
    unpacked.set_masks(flipped)
    np.testing.assert_array_equal(packed.evaluate(poses), unpacked.evaluate(poses))


@pytest.mark.parametrize("name", SUBTREE_STRATEGIES)
def test_packed_masks_with_a_static_part_count_like_unpacked_ones_and_clear_it(name):
    body, cameras, masks, poses = tiny_scene(width=80, height=40, n_poses=5, seed=7)
    unpacked, packed = _pair(name, body, cameras, masks)
    held = _held(poses, ["LShoulder"])
    for evaluator in (unpacked, packed):
        evaluator.set_static(held[0], ["LShoulder"])
    np.testing.assert_array_equal(packed.counts(held), unpacked.counts(held))
    # New packed masks clear the static part, as set_masks does: any pose is accepted again,
    # with the counts of a full render against the new masks.
    packed.set_packed_masks(_rows(1 - masks), 80)
    assert packed.static is None
    reference = make_evaluator("numpy", body, cameras)
    reference.set_masks(1 - masks)
    np.testing.assert_array_equal(packed.counts(poses), reference.counts(poses))


@pytest.mark.parametrize("name", ["numpy", "simd"])  # the default unpacking and a strategy reading the words
def test_rows_that_do_not_fit_the_cameras_are_refused_naming_masks(name):
    body, cameras, masks, poses = tiny_scene(width=80, height=40, n_poses=2, seed=3)
    evaluator = make_evaluator(name, body, cameras)
    rows = _rows(masks)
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
    assert evaluator.evaluate(poses).shape == (2,)
