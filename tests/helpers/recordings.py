"""A tiny synthetic recording for the recording tests: made once per session, copied where a test edits it."""

from __future__ import annotations

import shutil
from pathlib import Path

#: Four cameras (three colour, one grey) at 160 x 120, 12 frames of S1 walking.
CAMERAS = ("C1", "C2", "C3", "BW1")
FRAMES = 12


def make_tiny_recording(root: Path, keypoints: bool = True) -> Path:
    """Render the tiny sequence under ``root`` (HumanEva layout) and write it as a recording folder."""
    from mmocap.datasets import humaneva, synthetic
    from mmocap.datasets.synthetic_recording import write_recording

    synthetic.generate_sequence(root, "S1", "Walking", 1, n_frames=FRAMES, seed=3, cameras=list(CAMERAS), image_scale=0.25)
    sequence = humaneva.open_sequence(root, "S1", "Walking", 1)
    return write_recording(sequence, root / "recording", keypoints=keypoints, seed=3)


def editable_copy(recording: Path, target: Path) -> Path:
    """A copy of a recording folder that a test may change (videos copied, not linked)."""
    shutil.copytree(recording, target, copy_function=shutil.copy2)
    return target
