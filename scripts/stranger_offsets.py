"""How far each camera's detection of the subject lies from the other cameras' triangulation.

Usage::

    python scripts/stranger_offsets.py RECORDING [RECORDING ...]

For every frame and camera of each recording with keypoints: the median distance of the camera's
anchor keypoints (shoulders, hips, knees, elbows) from where the other cameras triangulate them,
in outlier thresholds (:func:`mmocap.keypoints.max_error_px`), as the subject's detections stand
after :func:`mmocap.keypoints.triangulate_subject` (a camera whose detection lies further than
:data:`mmocap.keypoints.STRANGER_OFFSET` has been left out of its frame already, and is not
counted, unless ``--keep-strangers``). Prints the largest four and the count.
"""

from __future__ import annotations

import argparse

import numpy as np

from mmocap import keypoints
from mmocap.datasets.recording import open_recording
from mmocap.keypoints import ANCHORS, detection_offset, max_error_px


def offsets(folder: str) -> tuple[float, list[tuple[float, int, str]]]:
    """The outlier threshold (pixels) and ``(offset in thresholds, frame, camera)`` of every detection."""
    recording = open_recording(folder)
    observed = recording.triangulated()[1]
    cameras, names = list(recording.rig), recording.keypoints.names
    anchors = np.array([names.index(n) for n in ANCHORS if n in names])
    limit = max_error_px(recording.rig)
    found = []
    for f, frame in enumerate(observed):
        for c, cam in enumerate(cameras):
            offset = detection_offset(frame, c, cameras, anchors, limit)
            if np.isfinite(offset):
                found.append((offset / limit, int(recording.frames[f]), cam.name))
    return limit, sorted(found, reverse=True)


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("recordings", nargs="+")
    parser.add_argument("--keep-strangers", action="store_true",
                        help="leave no detection out (STRANGER_OFFSET infinite), to see the ones it leaves out")
    args = parser.parse_args(argv)
    if args.keep_strangers:
        keypoints.STRANGER_OFFSET = float("inf")
    for folder in args.recordings:
        limit, found = offsets(folder)
        top = ", ".join(f"{offset:.2f} ({camera}, frame {frame})" for offset, frame, camera in found[:4])
        print(f"{folder}: threshold {limit:.1f} px, {len(found)} detections, largest {top}")


if __name__ == "__main__":
    main()
