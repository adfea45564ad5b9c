"""A synthetic sequence written as a recording: the tracker's inputs without a plate or a start.

:func:`write_recording` lays a generated HumanEva-layout sequence out as a recording folder
(:mod:`mmocap.datasets.recording`): its videos (hard links where the file system allows), a
Pose2Sim/anipose ``calibration.toml`` of its cameras, ``Config.toml`` with the subject's height,
the ground truth kept aside in ``ground_truth/joints.trc`` for scoring only, the true silhouettes
in ``ground_truth/silhouettes/`` for mask quality, and no empty-scene plate. With ``keypoints``,
simulated ``BODY_25B`` detections in the layout's own format (OpenPose's ``pose/<camera>_json/``,
anipose's DeepLabCut ``pose-2d/<take>-cam<X>.h5``, FreeMoCap's MediaPipe ``.npy``: the body
landmarks it shares with ``BODY_25B``, the head as its nose): the ground-truth joints
(the 12 limb joints, the thorax as ``Neck``, the head as ``Head``) projected through each
camera's lens, with Gaussian noise of ``noise_px`` pixels per coordinate, each keypoint missed
with probability ``miss_rate`` (confidence 0) and each camera's detection swapped left for right
with probability ``swap_rate`` per frame. Everything is seeded: the same arguments, the same
files. ``layout`` lays the videos and the calibration out as Pose2Sim (the default), anipose (one
take, named after the sequence, its cameras renamed A, B, C, ... as anipose's default ``cam_regex``
wants them) or FreeMoCap do (:mod:`mmocap.datasets.layouts`). ``recording.json``, written last,
records the generator's settings; its presence means the folder is whole.
"""

from __future__ import annotations

import dataclasses
import json
import os
import shutil
from pathlib import Path

import numpy as np

from mmocap import atomic
from mmocap.body import MARKER_NAMES
from mmocap.errors import MmocapError

MARKER = "recording.json"
#: ``write_recording(layout=)``: the layouts it writes.
LAYOUTS = ("pose2sim", "anipose", "freemocap")

#: Simulated detections: confidence of a detected keypoint, drawn uniformly from this range.
CONFIDENCE = (0.6, 0.95)
_JOINT_KEYPOINT = {"thorax": "Neck", "head": "Head", "lshoulder": "LShoulder", "lelbow": "LElbow", "lwrist": "LWrist",
                   "rshoulder": "RShoulder", "relbow": "RElbow", "rwrist": "RWrist", "lhip": "LHip", "lknee": "LKnee",
                   "lankle": "LAnkle", "rhip": "RHip", "rknee": "RKnee", "rankle": "RAnkle"}


def link_or_copy(source: Path, target: Path) -> None:
    """``target`` as a hard link to ``source`` where the file system allows, else a copy (atomic)."""
    target.parent.mkdir(parents=True, exist_ok=True)
    target.unlink(missing_ok=True)
    try:
        os.link(source, target)
    except OSError:
        with atomic.atomic_path(target) as tmp:
            shutil.copyfile(source, tmp)


def video_joints(sequence) -> np.ndarray:
    """``(N, 15, 3)`` ground-truth joints (metres, NaN where none) at every video frame 1..N of a
    synthetic HumanEva-layout sequence (its frames 1-5 included, which the layout drops)."""
    from mmocap.datasets.mocap import interpolate_points, read_mocap, read_ofs

    subject_dir = sequence.subject_dir
    stem = sequence.file_stem
    im_st, mc_st, mc_sc = read_ofs(subject_dir / "Sync_Data" / f"{stem}_({sequence.cameras[0].name}).ofs")
    mocap = read_mocap(subject_dir / "Mocap_Data" / f"{stem}.mat")
    if not all(name in mocap.labels for name in MARKER_NAMES):
        raise MmocapError("not a synthetic sequence's mocap (it lacks the 15 joints)", source=subject_dir / "Mocap_Data")
    n_frames = sequence.video_length(0)
    positions = mc_st + (np.arange(1, n_frames + 1) - im_st) * mc_sc
    joints, valid = interpolate_points(mocap.markers, [mocap.labels.index(n) for n in MARKER_NAMES], positions)
    return np.where(valid[:, None, None], joints / 1000.0, np.nan)


def simulated_keypoints(joints: np.ndarray, cameras, *, noise_px: float, miss_rate: float, swap_rate: float,
                        seed: int) -> np.ndarray:
    """``(N, C, 25, 3)`` BODY_25B detections (u, v, confidence; zeros where missed) of ``joints (N, 15, 3)``."""
    from mmocap.keypoints import MODELS, swap_table

    names = MODELS["BODY_25B"]
    rng = np.random.default_rng(seed)
    out = np.zeros((len(joints), len(cameras), len(names), 3))
    slots = [(MARKER_NAMES.index(joint), names.index(key)) for joint, key in _JOINT_KEYPOINT.items()]
    swap = swap_table(names)
    for c, cam in enumerate(cameras):
        for j, k in slots:
            uv = cam.project(joints[:, j])
            found = np.isfinite(uv[:, 0]) & (rng.random(len(joints)) >= miss_rate)
            noisy = uv + rng.normal(scale=noise_px, size=uv.shape)
            inside = found & (noisy[:, 0] >= 0) & (noisy[:, 0] < cam.width) & (noisy[:, 1] >= 0) & (noisy[:, 1] < cam.height)
            out[inside, c, k, :2] = noisy[inside]
            out[inside, c, k, 2] = rng.uniform(*CONFIDENCE, size=int(inside.sum()))
        swapped = rng.random(len(joints)) < swap_rate
        out[swapped, c] = out[swapped, c][:, swap]
    return out


def write_recording(sequence, folder: str | Path, *, keypoints: bool = True, noise_px: float = 2.0,
                    miss_rate: float = 0.05, swap_rate: float = 0.01, seed: int = 0, layout: str = "pose2sim") -> Path:
    """Write a synthetic HumanEva-layout ``sequence`` as a recording folder (the module docstring).

    Parameters
    ----------
    sequence : mmocap.datasets.humaneva.Sequence
        A generated one (its mocap holds the 15 joints).
    folder : path
        The recording folder; its previous generated files are replaced.
    keypoints : bool
    noise_px, miss_rate, swap_rate : float
        The simulated detector: noise (pixels, per coordinate), misses and left/right swaps.
    seed : int
    layout : {"pose2sim", "anipose", "freemocap"}

    Returns
    -------
    Path
        ``folder``.
    """
    from mmocap.calib import write_anipose_toml
    from mmocap.export import write_trc

    if not (noise_px >= 0 and 0 <= miss_rate < 1 and 0 <= swap_rate < 1):
        raise MmocapError(f"needs noise >= 0 and rates in [0, 1), got {noise_px}, {miss_rate}, {swap_rate}", source="keypoints")
    if layout not in LAYOUTS:
        raise MmocapError(f"unknown layout {layout!r}; known: {', '.join(LAYOUTS)}", source="layout")
    folder = Path(folder)
    (folder / MARKER).unlink(missing_ok=True)  # not whole until it is written again
    for part in ("videos", "videos-raw", "synchronized_videos", "calibration", "pose", "pose-2d", "output_data",
                 "ground_truth"):
        shutil.rmtree(folder / part, ignore_errors=True)
    for stale in folder.glob("*_camera_calibration.toml"):
        stale.unlink()
    cameras = sequence.cameras
    if layout == "anipose":
        cameras = [dataclasses.replace(cam, name=chr(ord("A") + c)) for c, cam in enumerate(cameras)]
    for cam, video in zip(cameras, sequence.videos):
        if layout == "anipose":
            target = folder / "videos-raw" / f"{sequence.name}-cam{cam.name}{video.suffix}"
        else:
            target = folder / ("synchronized_videos" if layout == "freemocap" else "videos") / f"{cam.name}{video.suffix}"
        link_or_copy(video, target)
    for cam, silhouettes in zip(cameras, sequence.silhouettes):
        if silhouettes.is_file():
            link_or_copy(silhouettes, folder / "ground_truth" / "silhouettes" / f"{cam.name}.npz")
    if layout == "freemocap":
        write_anipose_toml(cameras, folder / f"{folder.name}_camera_calibration.toml", units="mm")  # FreeMoCap's units
    else:
        (folder / "calibration").mkdir(parents=True, exist_ok=True)
        write_anipose_toml(cameras, folder / "calibration" / "calibration.toml")
    joints = video_joints(sequence)
    frames = np.arange(1, len(joints) + 1)
    (folder / "ground_truth").mkdir(parents=True, exist_ok=True)
    write_trc(folder / "ground_truth" / "joints.trc", MARKER_NAMES, frames, joints)
    height = (sequence.subject or {}).get("height")
    lines = ["[project]", f"participant_height = {height!r}" if height else "participant_height = 'auto'",
             "frame_rate = 60", "", "[pose]", "pose_model = 'BODY_25B'", ""]
    atomic.write_text(folder / "Config.toml", "\n".join(lines))
    if keypoints:
        from mmocap.datasets.detections import FREEMOCAP_FILES, write_deeplabcut, write_mediapipe
        from mmocap.keypoints import MODELS

        detections = simulated_keypoints(joints, cameras, noise_px=noise_px, miss_rate=miss_rate, swap_rate=swap_rate,
                                         seed=seed)
        names = MODELS["BODY_25B"]
        if layout == "freemocap":  # the cameras of FreeMoCap's array: its videos by name, ignoring case
            order = sorted(range(len(cameras)), key=lambda c: f"{cameras[c].name}{sequence.videos[c].suffix}".lower())
            mediapipe = detections[:, order].transpose(1, 0, 2, 3).copy()
            mediapipe[..., names.index("Nose"), :] = mediapipe[..., names.index("Head"), :]  # MediaPipe has no head top
            write_mediapipe(folder / FREEMOCAP_FILES[0], mediapipe, names)
        for c, cam in enumerate(cameras):
            if layout == "anipose":
                write_deeplabcut(folder / "pose-2d" / f"{sequence.name}-cam{cam.name}.h5", detections[:, c], names)
            if layout != "pose2sim":
                continue
            target = folder / "pose" / f"{cam.name}_json"
            target.mkdir(parents=True, exist_ok=True)
            for f in range(len(frames)):
                people = [{"person_id": [-1], "pose_keypoints_2d": [round(float(v), 3) for v in detections[f, c].ravel()]}]
                atomic.write_text(target / f"{cam.name}.{f:04d}.json", json.dumps({"version": 1.3, "people": people}))
    settings = {"sequence": sequence.name, "frames": int(len(frames)), "keypoints": bool(keypoints),
                "noise_px": noise_px, "miss_rate": miss_rate, "swap_rate": swap_rate, "seed": seed, "layout": layout}
    atomic.write_text(folder / MARKER, json.dumps(settings, indent=1) + "\n")
    return folder
