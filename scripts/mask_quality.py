"""Mask quality of the Horprasert background subtraction on the synthetic sequences.

Usage::

    python scripts/mask_quality.py [--root data/sequences] [--short] [--step 1] [NAME ...]

Generates (or reuses) the built-in sequences, fits the tracker's extractors
(:func:`mmocap.silhouette.sequence_extractors` with the default config's ``background`` settings, no
undistortion: the masks are compared in the raw image, where the true silhouettes are), and prints a
Markdown table of the mean IoU over the usable frames (every ``--step``-th) of mask vs true silhouette, per camera and sequence.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

from mmocap.config import load_track_config
from mmocap.datasets import synthetic
from mmocap.inputs import open_inputs
from mmocap.silhouette import sequence_extractors


def sequence_iou(root: Path, name: str, short: bool, step: int) -> dict[str, float]:
    """Mean IoU per camera of one built-in sequence (trial 1) under ``root``."""
    config = load_track_config(None, [f"sequence.name={name}", f"sequence.short={str(short).lower()}"],
                               {"sequence.root": (root, "--root")})
    sequence = open_inputs(config, progress=True, masks=False).sequence
    extractors = sequence_extractors(sequence, config.background, undistort=False)
    truth = [sequence.true_masks(cam.name) for cam in sequence.cameras]
    scores: list[list[float]] = [[] for _ in sequence.cameras]
    index = {int(f): i for i, f in enumerate(sequence.frames)}
    for number, images in sequence.iter_images():
        i = index[number]
        if i % step:
            continue
        for c, image in enumerate(images):
            mask, true = extractors[c](image), truth[c][i]
            union = np.count_nonzero(mask | true)
            scores[c].append(np.count_nonzero(mask & true) / union if union else 1.0)
    return {cam.name: float(np.mean(s)) for cam, s in zip(sequence.cameras, scores)}


def markdown(results: dict[str, dict[str, float]]) -> str:
    """The IoU table: one row per sequence, one column per camera, plus colour/grey means."""
    cameras = list(next(iter(results.values())))
    colour = [c for c in cameras if not c.startswith("BW")]
    grey = [c for c in cameras if c.startswith("BW")]
    lines = ["| sequence | " + " | ".join(cameras) + " | colour mean | grey mean |",
             "| --- |" + " ---: |" * (len(cameras) + 2)]
    for name, row in results.items():
        cells = [f"{row[c]:.3f}" for c in cameras]
        cells += [f"{np.mean([row[c] for c in colour]):.3f}", f"{np.mean([row[c] for c in grey]):.3f}" if grey else "-"]
        lines.append(f"| {name} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("names", nargs="*", default=list(synthetic.BUILTIN_SEQUENCES), help="built-in sequences")
    parser.add_argument("--root", type=Path, default=Path(__file__).resolve().parents[1] / "data" / "sequences")
    parser.add_argument("--short", action="store_true", help="use the 30-frame test sequences")
    parser.add_argument("--step", type=int, default=1, help="score every STEP-th usable frame")
    args = parser.parse_args()
    results = {}
    for name in args.names:
        started = time.perf_counter()
        synthetic.ensure_sequence(name, args.root, short=args.short, progress=True)
        generated = time.perf_counter() - started
        results[name] = sequence_iou(args.root, name, args.short, max(1, args.step))
        print(f"{name}: ready in {generated:.0f} s, scored in {time.perf_counter() - started - generated:.0f} s", file=sys.stderr)
    print(markdown(results))


if __name__ == "__main__":
    main()
