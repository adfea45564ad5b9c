"""Time the synthetic renderer: one full-resolution S1_Walking of N frames (7 cameras, 40 background frames).

Usage::

    python scripts/render_speed.py [--frames 60] [--out FOLDER] [--compare OTHER_FOLDER]

Renders a small warm-up sequence first (numba compiles once per source file), then the timed one
into ``FOLDER/S1`` (a temporary folder by default) and prints wall time, CPU time (all threads)
and size. ``--compare`` decodes every video of ``FOLDER`` and of an earlier render in
``OTHER_FOLDER`` and says whether their frames are identical. With ``PYTHONPATH`` pointing at an
older checkout, the same script times that code (the ``generate_sequence`` call has not changed).
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

import cv2
import numpy as np

from mmocap.datasets import synthetic


def same_frames(a: Path, b: Path) -> bool:
    """Whether every video under ``a`` decodes to the same frames as its namesake under ``b``."""
    for video in sorted(a.rglob("*.avi")):
        first, second = cv2.VideoCapture(str(video)), cv2.VideoCapture(str(b / video.relative_to(a)))
        while True:
            ok_a, frame_a = first.read()
            ok_b, frame_b = second.read()
            if ok_a != ok_b or (ok_a and not np.array_equal(frame_a, frame_b)):
                return False
            if not ok_a:
                break
    return True


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--frames", type=int, default=60)
    parser.add_argument("--out", type=Path, help="keep the sequence here (default: a temporary folder)")
    parser.add_argument("--compare", type=Path, help="an earlier --out folder to compare decoded frames with")
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        synthetic.generate_sequence(tmp, "S1", "Walking", 1, n_frames=10, image_scale=0.25)  # warm-up
        out = args.out or Path(tmp) / "timed"
        wall, cpu = time.perf_counter(), time.process_time()
        synthetic.generate_sequence(out, "S1", "Walking", 1, n_frames=args.frames)
        wall, cpu = time.perf_counter() - wall, time.process_time() - cpu
        size = sum(p.stat().st_size for p in (out / "S1").rglob("*") if p.is_file())
        print(f"{synthetic.__file__}: {args.frames} frames + {synthetic.BACKGROUND_FRAMES} background frames, 7 cameras: "
              f"{wall:.1f} s wall, {cpu:.1f} s CPU, {size / 1e6:.0f} MB")
        if args.compare is not None:
            print("decoded frames identical:", same_frames(out / "S1", args.compare / "S1"))


if __name__ == "__main__":
    main()
