"""scripts/fill_error.py: how wrong a plate-free background's filled-in pixels are likely to be."""

from __future__ import annotations

import numpy as np
from script_modules import load_script

fill_error = load_script("fill_error")


def _frames(wall: np.ndarray, n: int = 12, seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """Noisy frames of ``wall (H, W) float`` with a person standing on its middle, and their prior."""
    rng = np.random.default_rng(seed)
    frames = np.clip(np.round(wall + rng.normal(scale=2.0, size=(n,) + wall.shape)), 0, 255).astype(np.uint8)
    exclude = np.zeros(frames.shape, bool)
    exclude[:, 20:40, 30:50] = True
    frames[exclude] = 30  # the person, never uncovered
    return frames, exclude


def test_a_plain_wall_fills_well_and_a_cluttered_one_does_not():
    plain, cluttered = np.full((60, 80), 140.0), np.full((60, 80), 140.0)
    cluttered[:, 38:44] = 20.0  # a dark post behind the person, seen above and below it only in part
    cluttered[10:50:4] = 230.0  # and shelves
    plain_share, plain_noise, plain_error = fill_error.camera_fill_error(*_frames(plain), ring=4)
    _, _, cluttered_error = fill_error.camera_fill_error(*_frames(cluttered), ring=4)
    assert 0.08 < plain_share < 0.09 and 1.5 < plain_noise < 2.5  # 20 x 20 of 60 x 80 hidden; the noise's 2 levels
    assert plain_error < 1.0 < 10 * plain_error < cluttered_error
