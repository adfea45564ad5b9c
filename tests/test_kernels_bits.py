"""The numba CPU kernels' low-level helpers: row views, the task counter, popcount."""

from __future__ import annotations

import numba
import numpy as np

from mmocap.kernels.bits import claim, popcount, row_view


@numba.njit
def _popcounts(words):
    out = np.empty(words.shape[0], dtype=np.int64)
    for i in range(words.shape[0]):
        out[i] = popcount(words[i])
    return out


@numba.njit
def _fill_row(array, row, start, stop, value):
    view = row_view(array, row, start, stop)
    view[:] = value
    return view.shape[0]


@numba.njit
def _claims(queue, n):
    out = np.empty(n, dtype=np.int64)
    for i in range(n):
        out[i] = claim(queue)
    return out


def test_popcount_counts_the_set_bits_of_a_64_bit_word():
    words = np.array([0, 1, 0b1011, 2**63, 2**64 - 1, 0x0F0F_0000_0000_F0F0], dtype=np.uint64)
    assert _popcounts(words).tolist() == [0, 1, 3, 1, 64, 16]


def test_row_view_is_the_slice_of_one_row_and_writes_through():
    array = np.zeros((3, 10), dtype=np.int64)
    assert _fill_row(array, 1, 2, 7, 5) == 5
    expected = np.zeros((3, 10), dtype=np.int64)
    expected[1, 2:7] = 5
    np.testing.assert_array_equal(array, expected)


def test_claim_hands_out_consecutive_task_numbers():
    queue = np.array([3], dtype=np.int64)
    assert _claims(queue, 4).tolist() == [3, 4, 5, 6]
    assert queue.tolist() == [7]
