"""The steps every strategy shares (``kernels.base``), on values worked out by hand.

``fitness_from_counts`` gets integer counts whose fitness is computed here term by term; the
bit packing of masks is read back bit by bit; the projection parameters of some joints are
those of all joints. The strategies themselves (a one-vertex scene counted by hand, the
reference's counts) are held to the contract in ``tests/test_kernels_contract.py``.
"""

from __future__ import annotations

import numpy as np
import pytest
from scenes import tiny_scene

from mmocap.kernels.base import Scene, fitness_from_counts, pack_bits, packed_row_bytes, projection_parameters, row_words
from mmocap.skeleton import N_JOINTS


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


def test_projection_parameters_of_some_joints_are_those_of_all_joints_and_zero_elsewhere():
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


def test_pack_bits_round_trip_in_64_bit_words():
    rng = np.random.default_rng(0)
    masks = (rng.random((2, 5, 130)) < 0.5).astype(np.uint8)
    packed = pack_bits(masks)
    assert packed.shape == (2, 5, 3) and packed.dtype == np.uint64
    bits = np.unpackbits(packed.view(np.uint8), axis=2, bitorder="little")
    np.testing.assert_array_equal(bits[:, :, :130], masks)
    assert not bits[:, :, 130:].any()


def test_mask_bits_pack_columns_into_little_endian_32_bit_words():
    rng = np.random.default_rng(0)
    masks = (rng.random((2, 5, 70)) < 0.4).astype(np.uint8)
    bits = pack_bits(masks, 32)
    assert bits.shape == (2, 5, 3) and bits.dtype == np.uint32
    columns = np.arange(96)
    unpacked = (bits[:, :, columns // 32] >> (columns % 32).astype(np.uint32)) & 1
    np.testing.assert_array_equal(unpacked[:, :, :70], masks)
    assert not unpacked[:, :, 70:].any()
    # The same bits as the 64-bit words' bytes, which hold one uint32 more here (ceil(70 / 32) is odd).
    np.testing.assert_array_equal(pack_bits(masks).view(np.uint32)[:, :, :3], bits)


def test_row_words_is_the_ceiling_of_the_width_over_the_word_size():
    # Whole words per row: 1 pixel needs a word, 64 pixels one 64-bit word, 65 two.
    assert [row_words(w) for w in (1, 63, 64, 65, 128, 150, 640)] == [1, 1, 1, 2, 2, 3, 10]
    assert [row_words(w, 32) for w in (1, 32, 33, 40, 80, 150, 640)] == [1, 1, 2, 2, 3, 5, 20]
    assert [packed_row_bytes(w) for w in (1, 64, 80, 640)] == [8, 8, 16, 80]
    masks = np.zeros((1, 2, 150), dtype=np.uint8)
    assert pack_bits(masks).shape[2] == row_words(150) and pack_bits(masks, 32).shape[2] == row_words(150, 32)
