"""Lay a Pose2Sim recording folder out as an anipose session or a FreeMoCap recording, with its
OpenPose keypoints written as those tools write their own 2-D detections.

Usage::

    python scripts/relayout_recording.py RECORDING --layout anipose|freemocap --out FOLDER

What the real demo gives read through each tool's files (docs/recordings.md) comes from this:

- ``anipose``: ``videos-raw/<take>-cam<X>.<ext>`` (the cameras renamed A, B, C, ... in the
  calibration's order, as anipose's default ``cam_regex`` wants them), ``calibration/calibration.toml``
  and DeepLabCut ``pose-2d/<take>-cam<X>.h5``: every person OpenPose found is an individual of a
  multi-animal table (``person0``, ``person1``, ... in OpenPose's order), the likelihood OpenPose's
  confidence. The take is the recording folder's name.
- ``freemocap``: ``synchronized_videos/<camera>.<ext>``, ``<name>_camera_calibration.toml`` in
  millimetres and MediaPipe's ``output_data/raw_data/mediapipe_2dData_...pixelXY.npy``. MediaPipe
  follows one person and gives its 2-D points no confidence: each frame keeps OpenPose's most
  prominent person (the most keypoints over :data:`mmocap.keypoints.MIN_CONFIDENCE`, then the
  largest box), its found points as they are and the others NaN.

The videos are hard links where the file system allows (else copies); ``Config.toml``,
``ground_truth/`` and ``sync.toml`` are copied. The keypoints of the other layouts are BODY_25B's
(:mod:`mmocap.datasets.detections`): keypoints of the source's model that BODY_25B lacks are left out.
"""

from __future__ import annotations

import argparse
import dataclasses
import shutil
import warnings
from pathlib import Path

import numpy as np

from mmocap.calib import read_cameras, write_anipose_toml
from mmocap.datasets.detections import FREEMOCAP_FILES, MODEL, write_deeplabcut, write_mediapipe
from mmocap.datasets.layouts import camera_key
from mmocap.datasets.recording import open_recording
from mmocap.datasets.synthetic_recording import link_or_copy
from mmocap.keypoints import MIN_CONFIDENCE, MODELS, read_openpose_folder


def _in_body_25b(people: np.ndarray, names: tuple[str, ...]) -> np.ndarray:
    """``(P, 25, 3)`` BODY_25B keypoints of ``people (P, K, 3)`` in the layout ``names``."""
    out = np.zeros(people.shape[:1] + (len(MODELS[MODEL]), 3))
    for k, name in enumerate(MODELS[MODEL]):
        if name in names:
            out[:, k] = people[:, names.index(name)]
    return out


def camera_detections(folder: Path, n_frames: int, names: tuple[str, ...]) -> np.ndarray:
    """``(F, P, 25, 3)`` one camera's OpenPose people in BODY_25B order, padded with zeros to the
    most people of any frame."""
    frames = [_in_body_25b(people, names) for people in read_openpose_folder(folder, n_frames)]
    most = max(1, max(len(frame) for frame in frames))
    out = np.zeros((len(frames), most, len(MODELS[MODEL]), 3))
    for f, frame in enumerate(frames):
        out[f, : len(frame)] = frame
    return out


def most_prominent(people: np.ndarray) -> np.ndarray:
    """``(F, 25, 3)``: per frame, the person with the most found keypoints, then the largest box."""
    found = people[..., 2] >= MIN_CONFIDENCE
    span = np.where(found[..., None], people[..., :2], np.nan)
    with warnings.catch_warnings():  # a person without found keypoints has no box
        warnings.simplefilter("ignore", RuntimeWarning)
        area = np.nan_to_num(np.prod(np.nanmax(span, axis=2) - np.nanmin(span, axis=2), axis=-1))
    best = np.lexsort((area, found.sum(axis=2)), axis=1)[:, -1] if people.shape[1] > 1 else np.zeros(len(people), int)
    return people[np.arange(len(people)), best]


def relayout(source: Path, layout: str, out: Path) -> Path:
    recording = open_recording(source)
    if recording.keypoint_sources is None or not all(isinstance(s, Path) for s in recording.keypoint_sources):
        raise SystemExit(f"{source}: needs OpenPose keypoints in pose/<camera>_json/")
    model = (recording.settings.get("pose") or {}).get("pose_model") or recording.keypoints.model
    names = MODELS[model]
    calibrated = {camera_key(cam.name): cam for cam in read_cameras(recording.calibration_file)}
    cameras = [calibrated[camera_key(name)] for name in recording.rig.names]
    n_frames = max(recording.video_lengths)
    people = [camera_detections(folder, n_frames, names) for folder in recording.keypoint_sources]
    take = source.resolve().name
    out.mkdir(parents=True, exist_ok=True)
    if layout == "anipose":
        cameras = [dataclasses.replace(cam, name=chr(ord("A") + c)) for c, cam in enumerate(cameras)]
        for cam, video, detections in zip(cameras, recording.videos, people):
            link_or_copy(video, out / "videos-raw" / f"{take}-cam{cam.name}{video.suffix}")
            write_deeplabcut(out / "pose-2d" / f"{take}-cam{cam.name}.h5", detections, MODELS[MODEL])
        (out / "calibration").mkdir(exist_ok=True)
        write_anipose_toml(cameras, out / "calibration" / "calibration.toml")
    else:
        for cam, video in zip(cameras, recording.videos):
            link_or_copy(video, out / "synchronized_videos" / f"{cam.name}{video.suffix}")
        write_anipose_toml(cameras, out / f"{out.name}_camera_calibration.toml", units="mm")
        order = sorted(range(len(cameras)), key=lambda c: f"{cameras[c].name}{recording.videos[c].suffix}".lower())
        single = np.stack([most_prominent(people[c]) for c in order])
        write_mediapipe(out / FREEMOCAP_FILES[0], single, MODELS[MODEL])
    for part in ("Config.toml", "sync.toml"):
        if (source / part).is_file():
            shutil.copyfile(source / part, out / part)
    if (source / "ground_truth").is_dir():
        shutil.copytree(source / "ground_truth", out / "ground_truth", dirs_exist_ok=True)
    return out


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("recording", type=Path, help="a Pose2Sim recording folder with pose/<camera>_json/")
    parser.add_argument("--layout", choices=("anipose", "freemocap"), required=True)
    parser.add_argument("--out", type=Path, required=True, help="the new folder (a session or recording)")
    args = parser.parse_args(argv)
    print(relayout(args.recording, args.layout, args.out))


if __name__ == "__main__":
    main()
