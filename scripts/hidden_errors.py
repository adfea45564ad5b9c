"""Where a keypoint-free first pass's masks are wrong: in the pixels no sampled frame uncovers, or elsewhere.

Usage::

    python scripts/hidden_errors.py data/sequences/recordings/S3_Gestures [--step 30] [--set core_prior=false]

The recording is a synthetic one (``mmocap synth --recording``), whose ``ground_truth/silhouettes``
are the truth. Its keypoint-free first pass's background is fitted (today's defaults, or what
``--set`` says of the ``background`` settings), and the masks of every ``--step``-th frame (raw
geometry) are set against the true silhouettes. One Markdown row per camera: the true foreground
pixels found, the false foreground and the missed foreground, each split into the hidden pixels
(fewer than ``mmocap.background.MIN_UNCOVERED`` sampled frames uncover them, so their background
is a guess) and the others, and how many pixels are hidden.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))

from plate_priors import true_silhouettes  # noqa: E402

from mmocap.background import MIN_UNCOVERED  # noqa: E402
from mmocap.config import load_track_config  # noqa: E402
from mmocap.inputs import open_sequence  # noqa: E402
from mmocap.plate import fit_inputs  # noqa: E402
from mmocap.silhouette import camera_extractor  # noqa: E402


def error_counts(folder: Path, step: int, overrides: list[str]) -> list[tuple[str, np.ndarray, float]]:
    """Per camera: its name, the counts ``(found, false hidden, false elsewhere, missed hidden,
    missed elsewhere)`` over the scored frames, and its hidden pixels."""
    config = load_track_config(None, ["sequence.source=recording", f"sequence.root={folder}", "sequence.keypoints=false",
                                      *(f"background.{item}" for item in overrides)])
    sequence = open_sequence(config, progress=False)
    cameras = range(len(sequence.cameras))
    extractors = [camera_extractor(sequence, c, config.background, undistort=False) for c in cameras]
    hidden = [(~fit_inputs(sequence, c, config.background)[1]).sum(axis=0) < MIN_UNCOVERED for c in cameras]
    truths = [true_silhouettes(folder, cam) for cam in sequence.cameras]
    wanted = {int(f) for f in sequence.frames[::step]}
    counts = np.zeros((len(hidden), 5), dtype=np.int64)
    for number, images in sequence.iter_images():
        if number not in wanted:
            continue
        for c, image in enumerate(images):
            mask, truth, guess = extractors[c](image), truths[c][number], hidden[c]
            counts[c] += [(mask & truth).sum(), (mask & ~truth & guess).sum(), (mask & ~truth & ~guess).sum(),
                          (~mask & truth & guess).sum(), (~mask & truth & ~guess).sum()]
    return [(cam.name, counts[c], float(hidden[c].sum())) for c, cam in enumerate(sequence.cameras)]


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("recording", type=Path, help="a synthetic recording (mmocap synth --recording)")
    parser.add_argument("--step", type=int, default=30, help="score every STEP-th frame (default 30)")
    parser.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE",
                        help="a background setting, e.g. core_prior=false (repeatable)")
    args = parser.parse_args(argv)
    if not (args.recording / "ground_truth" / "silhouettes").is_dir():
        raise SystemExit(f"error: {args.recording}: no ground_truth/silhouettes; is it a synthetic recording?")
    print("| camera | found | false, hidden | false, elsewhere | missed, hidden | missed, elsewhere | hidden pixels |")
    print("| --- | ---: | ---: | ---: | ---: | ---: | ---: |")
    for name, counts, hidden in error_counts(args.recording, args.step, args.overrides):
        print(f"| {name} | " + " | ".join(str(int(v)) for v in counts) + f" | {hidden:.0f} |")


if __name__ == "__main__":
    main()
