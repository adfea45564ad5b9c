"""The fill tolerance ``background.hidden_noise: auto`` gives, in every fit a recording's masks take.

Usage::

    python scripts/fill_tolerance.py RECORDING [RECORDING ...] [--keypoints] [--out FILE.md]

Each camera's plate-free background is fitted as the tracker fits it (the default ``background``
settings, with or without the recording's keypoints), and every fit it takes (the keypoint-free
prior's rounds and the last one) is watched: the range of the measured tolerance (``measured``:
:data:`mmocap.background.MEASURED_FILL_SCALE` times ``sqrt(1 + (error / noise)²)`` of the fill's
error) and whether ``auto`` took it (below :data:`mmocap.background.HIDDEN_NOISE`) or the fixed
multiple. Where every fit of a recording takes the measured one, its ``auto`` runs are its
``measured`` runs; where none does, they are its 4.0 runs.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from mmocap import background, plate
from mmocap.atomic import write_text
from mmocap.config import TrackConfig
from mmocap.datasets.recording import open_recording


def fit_tolerances(recording, settings) -> list[float]:
    """The measured tolerance of every fit the recording's plate-free backgrounds take, all cameras
    (the keypoint-free prior fits every camera's rounds at once, on the first camera's call)."""
    seen = []
    original = background.fill_error

    def watched(mean, var, known, ring=background.FILL_CHECK_RING):
        noise, error = original(mean, var, known, ring)
        seen.append(background.MEASURED_FILL_SCALE * float(np.sqrt(1.0 + (error / max(noise, 1e-9)) ** 2)))
        return noise, error

    background.fill_error = watched
    try:
        for camera in range(len(recording.rig)):
            frames, exclude, _ = plate.background_frames(recording, camera, settings)
            background.HorprasertModel.fit(frames, settings.detection_rate, exclude=exclude,
                                           hidden_noise=settings.hidden_noise)
    finally:
        background.fill_error = original
    return seen


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("recordings", nargs="+", type=Path)
    parser.add_argument("--keypoints", action="store_true", help="with the recordings' keypoints (their person prior)")
    parser.add_argument("--out", type=Path, help="also write the table to this markdown file")
    args = parser.parse_args(argv)
    settings = TrackConfig().background.model_copy(update={"hidden_noise": "auto"})
    lines = [f"| recording | prior | fits | measured tolerance (x noise) | auto takes it (else {background.HIDDEN_NOISE}) |",
             "| --- | --- | ---: | --- | ---: |"]
    for folder in args.recordings:
        recording = open_recording(folder, keypoints=args.keypoints)
        values = fit_tolerances(recording, settings)
        taken = sum(v < background.HIDDEN_NOISE for v in values)
        prior = "keypoints" if recording.keypoints is not None else "no keypoints"
        lines.append(f"| {folder} | {prior} | {len(values)} | {min(values):.1f}-{max(values):.1f} | {taken} |")
        print(lines[-1], flush=True)
    if args.out:
        write_text(args.out, "\n".join(lines) + "\n")


if __name__ == "__main__":
    main()
