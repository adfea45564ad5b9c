"""The first pass's masks with and without the floor transfer, against the true silhouettes.

Usage::

    python scripts/transfer_masks.py data/sequences/recordings/S3_Gestures ... [--step 15] [--out FILE]

Each argument is a synthetic recording (``mmocap synth --recording``), whose
``ground_truth/silhouettes`` are the truth. Its keypoint-free first pass's background (the standing
cylinder's prior, today's defaults otherwise) is fitted twice, with ``background.floor_transfer``
off and on, and the masks of every ``--step``-th frame (raw geometry, as the truth is) are
compared with the true silhouettes: IoU, precision and recall, means over the cameras and frames,
and the share of each camera's hidden pixels that the transfer reached. One Markdown row per
recording.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))

from plate_priors import mask_scores, true_silhouettes  # noqa: E402

from mmocap.atomic import write_text  # noqa: E402
from mmocap.background import MIN_UNCOVERED  # noqa: E402
from mmocap.config import load_track_config  # noqa: E402
from mmocap.inputs import open_sequence  # noqa: E402
from mmocap.plate import fit_inputs  # noqa: E402
from mmocap.silhouette import camera_extractor  # noqa: E402


def scores(folder: Path, step: int) -> dict:
    """``{"fill": (IoU, precision, recall), "transfer": (...), "reached": share}`` of one recording."""
    config = load_track_config(None, ["sequence.source=recording", f"sequence.root={folder}", "sequence.keypoints=false"])
    sequence = open_sequence(config, progress=False)
    truths = [true_silhouettes(folder, cam) for cam in sequence.cameras]
    wanted = {int(f) for f in sequence.frames[::step]}
    result, reached = {}, []
    for name, on in (("fill", False), ("transfer", True)):
        settings = config.background.model_copy(update={"floor_transfer": on})
        extractors = [camera_extractor(sequence, c, settings, undistort=False) for c in range(len(sequence.cameras))]
        if on:
            for c in range(len(sequence.cameras)):
                _, exclude, _, transfer = fit_inputs(sequence, c, settings)
                hidden = (~exclude).sum(axis=0) < MIN_UNCOVERED
                reached.append(transfer.valid[hidden].mean() if hidden.any() else 0.0)
        sums, count = np.zeros(3), 0
        for number, images in sequence.iter_images():
            if number not in wanted:
                continue
            for c, image in enumerate(images):
                sums += mask_scores(extractors[c](image), truths[c][number])
                count += 1
        result[name] = tuple(sums / count)
    result["reached"] = float(np.mean(reached))
    return result


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("recordings", nargs="+", type=Path, help="synthetic recordings (mmocap synth --recording)")
    parser.add_argument("--step", type=int, default=15, help="score every STEP-th frame (default 15)")
    parser.add_argument("--out", type=Path, help="write the table here instead of printing it")
    args = parser.parse_args(argv)
    lines = ["| recording | filled: IoU / precision / recall | transferred: IoU / precision / recall | hidden pixels reached |",
             "| --- | ---: | ---: | ---: |"]
    rows = []
    for folder in args.recordings:
        if not (folder / "ground_truth" / "silhouettes").is_dir():
            raise SystemExit(f"error: {folder}: no ground_truth/silhouettes; is it a synthetic recording?")
        row = scores(folder, args.step)
        rows.append(row)
        name = f"{folder.parent.parent.name}/{folder.name}"
        lines.append(f"| {name} | " + " | ".join("{:.3f} / {:.3f} / {:.3f}".format(*row[k]) for k in ("fill", "transfer"))
                     + f" | {row['reached']:.2f} |")
        print(f"{name}: IoU {row['fill'][0]:.3f} -> {row['transfer'][0]:.3f}", file=sys.stderr, flush=True)
    means = {k: np.mean([row[k] for row in rows], axis=0) for k in ("fill", "transfer", "reached")}
    lines.append("| **mean** | " + " | ".join("**{:.3f}** / {:.3f} / {:.3f}".format(*means[k]) for k in ("fill", "transfer"))
                 + f" | {means['reached']:.2f} |")
    text = (f"The keypoint-free first pass's masks against the true silhouettes, every {args.step}th frame, "
            "means over the cameras and frames\n\n" + "\n".join(lines) + "\n")
    if args.out is None:
        print(text)
    else:
        write_text(args.out, text)


if __name__ == "__main__":
    main()
