"""The keypoint-free subject's region: how much of each image it covers and what foreground it drops.

Usage::

    python scripts/subject_region.py RECORDING_FOLDER [--frames 5] [--image-scale S]

Opens the recording without its keypoints, fits every camera's plate-free background as the
tracker does (the default ``background`` settings), and for ``--frames`` frames spread over the
recording prints, per camera, the share of the image inside the subject's region
(:func:`mmocap.plate.subject_floor_region`), the foreground pixels of the raw mask and how many of
them lie outside the region (dropped as not the subject's).
"""

from __future__ import annotations

import argparse

import numpy as np

from mmocap.config import TrackConfig
from mmocap.datasets.recording import open_recording
from mmocap.plate import subject_floor_region
from mmocap.silhouette import camera_extractor


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("recording")
    parser.add_argument("--frames", type=int, default=5)
    parser.add_argument("--image-scale", type=float, default=None)
    args = parser.parse_args(argv)
    recording = open_recording(args.recording, keypoints=False, image_scale=args.image_scale)
    settings = TrackConfig().background
    picks = np.unique(np.round(np.linspace(0, len(recording.frames) - 1, args.frames)).astype(int))
    frames = [int(recording.frames[i]) for i in picks]
    print("| camera | frame | region share | foreground px | outside the region |")
    print("| --- | ---: | ---: | ---: | ---: |")
    for c, cam in enumerate(recording.rig):
        extractor = camera_extractor(recording, c, settings, undistort=False)
        images = recording.read_video(c, recording.video_index(c, frames[0]))
        try:
            for number, image in enumerate(images, start=frames[0]):
                if number in frames:
                    mask, region = extractor(image), subject_floor_region(recording, c, number)
                    print(f"| {cam.name} | {number} | {region.mean():.2f} | {int(mask.sum())} | {int((mask & ~region).sum())} |")
                if number >= frames[-1]:
                    break
        finally:
            images.close()


if __name__ == "__main__":
    main()
