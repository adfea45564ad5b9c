"""The first pass's masks with a background setting off and on, against the true silhouettes.

Usage::

    python scripts/switch_masks.py data/sequences/recordings/S3_Gestures ... [--key core_prior]
        [--set floor_transfer=false] [--step 15] [--out FILE]

Each argument is a synthetic recording (``mmocap synth --recording``), whose
``ground_truth/silhouettes`` are the truth. Its keypoint-free first pass's background (today's
defaults, or what ``--set`` says of the other ``background`` settings) is fitted twice, with the
boolean ``background.<key>`` off and on (``floor_transfer`` unless ``--key`` says otherwise), and
the masks of every ``--step``-th frame (raw geometry, as the truth is) are compared with the true
silhouettes: IoU, precision and recall, means over the cameras and frames. Where the fit that is
on transfers the hidden floor (``floor_transfer``), the share of each camera's hidden pixels that
the transfer reached is given too. One Markdown row per recording.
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
from mmocap.config import BackgroundConfig, load_track_config  # noqa: E402
from mmocap.inputs import open_sequence  # noqa: E402
from mmocap.plate import fit_inputs  # noqa: E402
from mmocap.silhouette import camera_extractor  # noqa: E402


def scores(folder: Path, step: int, key: str, overrides: list[str]) -> dict:
    """``{"off": (IoU, precision, recall), "on": (...), "reached": share or None}`` of one recording."""
    config = load_track_config(None, ["sequence.source=recording", f"sequence.root={folder}", "sequence.keypoints=false",
                                      *(f"background.{item}" for item in overrides)])
    sequence = open_sequence(config, progress=False)
    truths = [true_silhouettes(folder, cam) for cam in sequence.cameras]
    wanted = {int(f) for f in sequence.frames[::step]}
    result, reached = {"reached": None}, []
    for name, on in (("off", False), ("on", True)):
        settings = config.background.model_copy(update={key: on})
        extractors = [camera_extractor(sequence, c, settings, undistort=False) for c in range(len(sequence.cameras))]
        if on and settings.floor_transfer:
            for c in range(len(sequence.cameras)):
                _, exclude, _, transfer = fit_inputs(sequence, c, settings)
                hidden = (~exclude).sum(axis=0) < MIN_UNCOVERED
                reached.append(transfer.valid[hidden].mean() if hidden.any() else 0.0)
            result["reached"] = float(np.mean(reached))
        sums, count = np.zeros(3), 0
        for number, images in sequence.iter_images():
            if number not in wanted:
                continue
            for c, image in enumerate(images):
                sums += mask_scores(extractors[c](image), truths[c][number])
                count += 1
        result[name] = tuple(sums / count)
    return result


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("recordings", nargs="+", type=Path, help="synthetic recordings (mmocap synth --recording)")
    parser.add_argument("--key", default="floor_transfer",
                        help="the boolean background setting to switch (default floor_transfer)")
    parser.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE",
                        help="another background setting for both fits, e.g. core_prior=false (repeatable)")
    parser.add_argument("--step", type=int, default=15, help="score every STEP-th frame (default 15)")
    parser.add_argument("--out", type=Path, help="write the table here instead of printing it")
    args = parser.parse_args(argv)
    if BackgroundConfig.model_fields.get(args.key) is None or BackgroundConfig.model_fields[args.key].annotation is not bool:
        raise SystemExit(f"error: --key {args.key}: not a true/false background setting")
    rows = []
    for folder in args.recordings:
        if not (folder / "ground_truth" / "silhouettes").is_dir():
            raise SystemExit(f"error: {folder}: no ground_truth/silhouettes; is it a synthetic recording?")
        rows.append((f"{folder.parent.parent.name}/{folder.name}", scores(folder, args.step, args.key, args.overrides)))
        print(f"{rows[-1][0]}: IoU {rows[-1][1]['off'][0]:.3f} -> {rows[-1][1]['on'][0]:.3f}", file=sys.stderr, flush=True)
    with_reached = all(row["reached"] is not None for _, row in rows)
    header = f"| recording | {args.key} off: IoU / precision / recall | on: IoU / precision / recall |"
    lines = [header + (" hidden pixels reached |" if with_reached else ""),
             "| --- | ---: | ---: |" + (" ---: |" if with_reached else "")]
    for name, row in rows:
        lines.append(f"| {name} | " + " | ".join("{:.3f} / {:.3f} / {:.3f}".format(*row[k]) for k in ("off", "on")) + " |"
                     + (f" {row['reached']:.2f} |" if with_reached else ""))
    means = {k: np.mean([row[k] for _, row in rows], axis=0) for k in ("off", "on")}
    lines.append("| **mean** | " + " | ".join("**{:.3f}** / {:.3f} / {:.3f}".format(*means[k]) for k in ("off", "on")) + " |"
                 + (f" {np.mean([row['reached'] for _, row in rows]):.2f} |" if with_reached else ""))
    others = f", with {', '.join(args.overrides)}" if args.overrides else ""
    text = (f"The keypoint-free first pass's masks against the true silhouettes, background.{args.key} off and on{others}, "
            f"every {args.step}th frame, means over the cameras and frames\n\n" + "\n".join(lines) + "\n")
    if args.out is None:
        print(text)
    else:
        write_text(args.out, text)


if __name__ == "__main__":
    main()
