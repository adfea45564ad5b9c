"""Reader of the HumanEva-I folder layout, real or synthetic (layout and formats: docs/data.md).

``<root>/<subject>/Image_Data/<Action>_<trial>_(<camera>).avi`` with its ``Calibration_Data/<camera>.cal``,
``Sync_Data/<Action>_<trial>_(<camera>).ofs``, ``Background/Background_1_(<camera>).avi`` and
``Mocap_Data/<Action>_<trial>.mat`` (or ``.c3d``). The cameras are synchronised, and the ground truth
computed, as the HumanEva toolkit does (:mod:`mmocap.datasets.mocap`); frame numbers are the
synchronised ``k = 1, 2, ...``, and frames 1-5 are dropped (HumanEva's first frames are unusable).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence as SequenceOf
from dataclasses import dataclass, field
from pathlib import Path

import cv2
import numpy as np

from mmocap.body import MARKER_NAMES
from mmocap.calib import read_humaneva_cal
from mmocap.camera import HUMANEVA_CAMERAS, Camera, CameraRig
from mmocap.datasets.mocap import interpolate_points, read_mocap, read_mp, read_ofs, synchronise, virtual_marker_joints
from mmocap.datasets.video import MIN_BACKGROUND_FRAMES, VideoSequence, video_info
from mmocap.errors import MmocapError

CAMERAS = HUMANEVA_CAMERAS
FIRST_USABLE_FRAME = 6

#: Largest distance of a calibration's principal point from its video's centre, per image side.
#: Real lenses stay within a few per cent; a calibration of another image size lands far out
#: (one of a 2x larger image puts it at the corner of the smaller one, one of a 2x smaller image
#: at a quarter of it).
PRINCIPAL_POINT_SPREAD = 0.2


def check_image_size(camera: Camera, cal: Path, video: Path) -> Camera:
    """``camera`` if its principal point lies near its video's centre; MmocapError naming the ``.cal`` if not.

    ``.cal`` files store no image size, so this is the check that the calibration was made for
    the video's size.
    """
    cx, cy = camera.K[0, 2], camera.K[1, 2]
    w, h = camera.width, camera.height
    if abs(cx - (w - 1) / 2) > PRINCIPAL_POINT_SPREAD * w or abs(cy - (h - 1) / 2) > PRINCIPAL_POINT_SPREAD * h:
        raise MmocapError(f"principal point ({cx:.1f}, {cy:.1f}) px is far from the centre of the {w}x{h} video "
                          f"{video.name}: the calibration was made for another image size", source=cal)
    return camera


@dataclass
class Sequence(VideoSequence):
    """One HumanEva-I trial of one subject (the attributes of :class:`~mmocap.datasets.video.VideoSequence`
    and these; docs/architecture.md).

    Attributes
    ----------
    poses : (F, 51) float64 or None
        True pose vectors (synthetic sequences only).
    skin_markers : dict of str to (F, 3) float64
        Other markers of the mocap file (synthetic skin markers), metres, NaN where missing.
    subject_dir : Path
        ``<root>/<subject>``.
    backgrounds : list of Path
        Each camera's background plate video.
    silhouettes : list of Path
        Each camera's true silhouettes (synthetic sequences), which may not exist.
    """

    poses: np.ndarray | None = None
    skin_markers: dict[str, np.ndarray] = field(default_factory=dict)
    subject_dir: Path = Path()
    backgrounds: list[Path] = field(default_factory=list)
    silhouettes: list[Path] = field(default_factory=list)

    @property
    def data_folder(self) -> Path:
        return self.subject_dir

    @property
    def file_stem(self) -> str:
        return self.name.split("_", 1)[1]  # <Action>_<trial>, as the layout names its videos

    def cache_record(self, camera: int) -> dict:
        cam = self.rig[camera]
        calibration = self.subject_dir / "Calibration_Data" / f"{cam.name}.cal"
        return {
            "source": "humaneva",
            "video": self.signature(self.videos[camera]),
            "background": self.signature(self.backgrounds[camera]),
            "calibration": self.signature(calibration) if calibration.is_file() else None,
            "first_video_frame": int(self.video_start[camera]),
        }

    def background_images(self, camera_name: str) -> np.ndarray:
        """All frames of a camera's background video: ``(N, H, W, 3)`` or ``(N, H, W)`` uint8."""
        c = self.rig.index(camera_name, source=self.name)
        return self.read_plate_video(self.backgrounds[c], c)

    def true_masks(self, camera_name: str) -> np.ndarray | None:
        """True silhouettes ``(F, H, W) bool`` of the usable frames (synthetic sequences), at the
        camera's working size, else None."""
        from mmocap.datasets.synthetic import read_true_masks

        c = self.rig.index(camera_name, source=self.name)
        if c >= len(self.silhouettes) or not self.silhouettes[c].is_file():
            return None
        numbers, masks = read_true_masks(self.silhouettes[c])
        lookup = {int(n): i for i, n in enumerate(numbers)}
        wanted = [self.video_index(c, int(k)) + 1 for k in self.frames]
        missing = [w for w in wanted if w not in lookup]
        if missing:
            raise MmocapError(f"has no mask for video frame {missing[0]}", source=self.silhouettes[c])
        masks = masks[[lookup[w] for w in wanted]]
        cam = self.rig[c]
        if masks.shape[1:] != (cam.height, cam.width):
            size = (cam.width, cam.height)
            masks = np.stack([cv2.resize(m.view(np.uint8), size, interpolation=cv2.INTER_NEAREST) for m in masks]).view(bool)
        return masks


def _find_mocap(subject_dir: Path, action: str, trial: int) -> Path:
    for suffix in (".mat", ".c3d"):  # the toolkit prefers the .mat it converted
        path = subject_dir / "Mocap_Data" / f"{action}_{trial}{suffix}"
        if path.is_file():
            return path
    raise MmocapError(f"no ground truth {action}_{trial}.mat or .c3d", source=subject_dir / "Mocap_Data")


def _ground_truth(
    subject_dir: Path, mocap_path: Path, positions: np.ndarray
) -> tuple[np.ndarray, np.ndarray, dict, np.ndarray | None]:
    """Joints (F, 15, 3) mm, valid (F,), other markers and poses at fractional mocap ``positions`` (1-based)."""
    mocap = read_mocap(mocap_path)
    if all(name in mocap.labels for name in MARKER_NAMES):  # synthetic: the joints themselves
        joints, valid = interpolate_points(mocap.markers, [mocap.labels.index(n) for n in MARKER_NAMES], positions)
    else:
        static = None
        for suffix in (".mat", ".c3d"):
            candidate = subject_dir / "Mocap_Data" / f"Static{suffix}"
            if candidate.is_file():
                static = read_mocap(candidate)
                break
        mp_path = subject_dir / "Mocap_Data" / f"{subject_dir.name}.mp"
        mp = read_mp(mp_path) if mp_path.is_file() else {}
        joints, valid = virtual_marker_joints(mocap, positions, mp, static, source=mocap_path, mp_source=mp_path)
    others = {}
    for i, label in enumerate(mocap.labels):
        if label not in MARKER_NAMES:
            points, ok = interpolate_points(mocap.markers, [i], positions)
            others[label] = np.where(ok[:, None], points[:, 0] / 1000.0, np.nan)
    poses = None
    if mocap.poses is not None:
        lo = np.clip(np.floor(positions).astype(int) - 1, 0, len(mocap.poses) - 1)
        hi = np.clip(lo + 1, 0, len(mocap.poses) - 1)
        alpha = (positions - np.floor(positions))[:, None]
        poses = (1.0 - alpha) * mocap.poses[lo] + alpha * mocap.poses[hi]
    return joints, valid, others, poses


def open_sequence(root: str | Path, subject: str = "S1", action: str = "Walking", trial: int = 1,
                  cameras: SequenceOf[str] | None = None, image_scale: float = 1.0) -> Sequence:
    """Open ``root/<subject>`` trial ``<action>_<trial>`` (HumanEva-I layout).

    Parameters
    ----------
    root : path
        Folder holding the subject folders.
    subject, action, trial
        E.g. ``"S1", "Walking", 1``.
    cameras : sequence of str, optional
        Camera names to use, in that order; default every HumanEva-I camera whose video exists.
    image_scale : float
        Working resolution: cameras, images and masks at this factor of the videos' size.

    Raises
    ------
    MmocapError
        One line naming the file at fault: a missing video, calibration, sync or ground-truth file,
        videos of different lengths or sizes, a ``.cal``/``.ofs`` with the wrong count of numbers,
        an unreadable or truncated AVI, a background video shorter than 10 frames, NaN in the mocap.
    """
    subject_dir = Path(root) / subject
    if not subject_dir.is_dir():
        raise MmocapError("subject folder not found", source=subject_dir)
    stem = f"{action}_{trial}"
    if (subject_dir / "synthetic.yaml").is_file():
        from mmocap.datasets.synthetic import complete_marker

        if not complete_marker(subject_dir, action, trial).is_file() and (subject_dir / "Image_Data").is_dir():
            raise MmocapError(f"{stem} was being generated by mmocap synth and is not whole (no {stem}.complete.json); "
                              "generate it again with mmocap synth", source=subject_dir)
    if cameras is None:
        cameras = [c for c in CAMERAS if (subject_dir / "Image_Data" / f"{stem}_({c}).avi").is_file()]
        if not cameras:
            raise MmocapError(f"no {stem}_(<camera>).avi video", source=subject_dir / "Image_Data")
    elif len(cameras) == 0 or len(set(cameras)) != len(cameras):
        raise MmocapError(f"needs distinct camera names, got {list(cameras)}", source="cameras")
    videos = [subject_dir / "Image_Data" / f"{stem}_({c}).avi" for c in cameras]
    backgrounds = [subject_dir / "Background" / f"Background_1_({c}).avi" for c in cameras]
    infos = [video_info(path) for path in videos]
    for path in backgrounds:
        if video_info(path)[0] < MIN_BACKGROUND_FRAMES:
            raise MmocapError(f"background video has fewer than {MIN_BACKGROUND_FRAMES} frames", source=path)
    cams = []
    for name, path, (_, width, height) in zip(cameras, videos, infos):
        cal = subject_dir / "Calibration_Data" / f"{name}.cal"
        if not cal.is_file():
            raise MmocapError("calibration not found", source=cal)
        cams.append(check_image_size(read_humaneva_cal(cal, name=name, width=width, height=height), cal, path))
    # A .cal stores no image size: a video of another size than the others is most likely another
    # camera's or a resized one, which no principal-point check can tell apart.
    sizes = [(w, h) for _, w, h in infos]
    odd = next((i for i, size in enumerate(sizes) if size != sizes[0]), None)
    if odd is not None:
        (width, height), (first_width, first_height) = sizes[odd], sizes[0]
        raise MmocapError(
            f"video is {width}x{height}, {cameras[0]}'s is {first_width}x{first_height}: videos have different sizes",
            source=videos[odd],
        )
    offsets = []
    for name in cameras:
        ofs = subject_dir / "Sync_Data" / f"{stem}_({name}).ofs"
        if not ofs.is_file():
            raise MmocapError("sync file not found", source=ofs)
        offsets.append(read_ofs(ofs))
    start, mocap_start, mocap_scale = synchronise(offsets)
    lengths = np.array([count for count, _, _ in infos]) - start + 1
    if len(set(lengths.tolist())) > 1:
        longest = int(np.argmax(lengths))
        listed = ", ".join(f"{c}: {n}" for c, n in zip(cameras, lengths))
        raise MmocapError(f"videos have different lengths after synchronisation ({listed})", source=videos[longest])
    if lengths[0] < FIRST_USABLE_FRAME:
        raise MmocapError(f"has {lengths[0]} frames; frames 1-5 are unusable, so nothing is left", source=videos[0])
    frames = np.arange(FIRST_USABLE_FRAME, int(lengths[0]) + 1, dtype=np.int64)
    positions = mocap_start + (frames - 1) * mocap_scale
    joints_mm, valid, others, poses = _ground_truth(subject_dir, _find_mocap(subject_dir, action, trial), positions)
    joints = np.where(valid[:, None, None], joints_mm / 1000.0, np.nan)
    measurements = None
    subject_yaml = subject_dir / "subject.yaml"
    if subject_yaml.is_file():
        from mmocap.body import load_subject_yaml

        parsed = load_subject_yaml(subject_yaml)
        measurements = {k: v for k, v in dataclasses.asdict(parsed).items() if v is not None}
    silhouettes = [subject_dir / "Silhouettes" / f"{stem}_({c}).npz" for c in cameras]
    return Sequence(f"{subject}_{action}_{trial}", CameraRig(tuple(cams)).scaled(image_scale), frames, joints, valid,
                    measurements, videos, start, poses=poses, skin_markers=others, subject_dir=subject_dir,
                    backgrounds=backgrounds, silhouettes=silhouettes)
