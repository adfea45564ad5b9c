"""How wrong a plate-free background's filled-in pixels are likely to be, per camera.

Usage::

    python scripts/fill_error.py RECORDING_FOLDER [RECORDING_FOLDER ...] [--ring 8] [--hidden-noise 4.0]

A person who never leaves hides some pixels in every sampled frame; the plate-free background
fills them from their surroundings (:func:`mmocap.background.fit_masked`) and gives them the noise
of the others times ``background.hidden_noise``. This measures how good such a fill is where it
can be checked: the known pixels within ``--ring`` pixels of the hidden region are hidden too,
filled the same way (OpenCV's Telea inpainting of the per-pixel means), and compared with their
own means (:func:`mmocap.background.fill_error`, which ``background.hidden_noise: measured``
uses). Prints, per camera of each recording (opened without keypoints, the default
``background`` settings, ``--hidden-noise`` for the keypoint-free prior's rounds), the hidden
share of the image, the known pixels' median noise (grey levels), the fill's median error on the
ring and the factor ``sqrt(1 + error² / noise²)``: the multiple of the noise that the fill's own
error amounts to.
"""

from __future__ import annotations

import argparse

import numpy as np

from mmocap import plate
from mmocap.background import MIN_UNCOVERED, fill_error, masked_moments
from mmocap.config import TrackConfig
from mmocap.datasets.recording import open_recording


def camera_fill_error(frames: np.ndarray, exclude: np.ndarray, ring: int) -> tuple[float, float, float]:
    """``(hidden share, noise, fill error)`` of one camera's sampled ``frames (N, H, W[, 3]) uint8``
    and their person prior ``exclude (N, H, W) bool`` (grey levels: :func:`mmocap.background.fill_error`)."""
    mean, var = masked_moments(frames if frames.ndim == 4 else frames[..., None], ~exclude)
    known = (~exclude).sum(axis=0) >= MIN_UNCOVERED
    noise, error = fill_error(mean, var, known, ring)
    return float((~known).mean()), noise, error


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("recordings", nargs="+")
    parser.add_argument("--ring", type=int, default=8, help="ring width in pixels of the working image")
    parser.add_argument("--hidden-noise", default=None,
                        help="background.hidden_noise of the keypoint-free prior's rounds (default: the config's)")
    args = parser.parse_args(argv)
    settings = TrackConfig().background
    if args.hidden_noise is not None:
        value = args.hidden_noise if args.hidden_noise in ("measured", "auto") else float(args.hidden_noise)
        settings = TrackConfig.model_validate({"background": {"hidden_noise": value}}).background
    print("| recording | camera | hidden share | noise | fill error | factor |")
    print("| --- | --- | ---: | ---: | ---: | ---: |")
    for folder in args.recordings:
        recording = open_recording(folder, keypoints=False)
        for c, cam in enumerate(recording.rig):
            frames, exclude, _ = plate.background_frames(recording, c, settings)
            share, noise, error = camera_fill_error(frames, exclude, args.ring)
            factor = np.sqrt(1.0 + (error / max(noise, 1e-9)) ** 2)
            print(f"| {recording.name} | {cam.name} | {share:.3f} | {noise:.2f} | {error:.2f} | {factor:.2f} |")


if __name__ == "__main__":
    main()
