"""Video files: whether a camera's video has colour."""

from __future__ import annotations

import cv2
import numpy as np

from mmocap.datasets.video import is_colour_video


def _video(path, frames):
    writer = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"MJPG"), 25, (64, 48), True)
    for frame in frames:
        writer.write(frame)
    writer.release()
    return path


def test_a_grey_video_in_a_colour_container_is_grey_and_a_coloured_one_is_not(tmp_path):
    rng = np.random.default_rng(0)
    grey = [np.repeat(rng.integers(0, 255, (48, 64, 1), dtype=np.uint8), 3, axis=2) for _ in range(6)]
    assert not is_colour_video(_video(tmp_path / "grey.avi", grey), 6)
    coloured = [frame.copy() for frame in grey]
    coloured[3][10:30, 10:40] = (200, 40, 40)  # a blue shirt in the middle frame only
    assert is_colour_video(_video(tmp_path / "colour.avi", coloured), 6)
