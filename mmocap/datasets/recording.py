"""Recordings: any calibrated multi-camera video, laid out as markerless-capture tools lay out a trial.

A recording folder (Pose2Sim's trial layout; docs/recordings.md)::

    <folder>/videos/<camera>.<ext>          one video per camera, any container OpenCV reads
    <folder>/calibration/<file>             one .toml (anipose/Pose2Sim) or .qca.txt (Qualisys)
    <folder>/pose/<camera>_json/*.json      optional: OpenPose-format 2-D keypoints, a file per frame
    <folder>/Config.toml                    optional: [project] participant_height (m), [pose] pose_model
    <folder>/background/<camera>.<ext>      optional: an empty-scene video (or image) per camera
    <folder>/sync.toml                      optional: [offsets] <camera> = video frames to skip at its start
    <folder>/ground_truth/joints.trc        optional: the 15 HumanEva joints (TRC, frame numbers of the videos)
    <folder>/static/pose/<camera>_json/     optional: keypoints of a static (T-pose) trial: the segment
                                            lengths of a recording without keypoints of its own

The videos and the calibration may instead be where anipose (``videos-raw/<take>-cam<X>.<ext>``,
``calibration/calibration.toml``) or FreeMoCap (``synchronized_videos/``,
``<recording>_camera_calibration.toml``) put them: :mod:`mmocap.datasets.layouts`; such a folder
without ``pose/`` has its keypoints read from its tool's own 2-D detections (anipose's DeepLabCut
``pose-2d/*.h5``, FreeMoCap's MediaPipe ``.npy``): :mod:`mmocap.datasets.detections`.

Cameras are matched between videos, calibration and keypoint folders by name, ignoring case and
anything but letters and digits (``cam_01`` is ``cam01``). Frames count from 1, none dropped.
A video whose size is not its calibration's but has the same aspect ratio (within
:data:`ASPECT_TOLERANCE`: a 1080-wide video of a 1088-wide sensor image) is its calibrated image
resized, and is rescaled to it; the working resolution (``image_scale``) applies on top. A
camera is grey when its video is (:func:`mmocap.datasets.video.is_colour_video`), whatever its name.
"""

from __future__ import annotations

import dataclasses
import tomllib
from dataclasses import dataclass, field
from pathlib import Path

import cv2
import numpy as np

from mmocap.body import MARKER_NAMES
from mmocap.camera import CameraRig
from mmocap.datasets.layouts import by_camera, camera_key, find_layout
from mmocap.datasets.video import VideoSequence, is_colour_video, video_info
from mmocap.errors import MmocapError

#: ``image_scale`` None: the factor that brings the largest calibrated image's longest side to this.
WORKING_SIDE = 480
#: Largest relative difference of a video's aspect ratio from its calibration's image for the
#: video to be taken as that image resized.
ASPECT_TOLERANCE = 0.02
IMAGE_SUFFIXES = (".png", ".jpg", ".jpeg", ".bmp", ".tif", ".tiff")
GROUND_TRUTH = Path("ground_truth") / "joints.trc"
#: The subject's region in a camera (:meth:`Recording.subject_region`): its skeleton dilated by
#: this share of its height.
REGION_MARGIN = 0.2


def read_trc(path: Path) -> tuple[np.ndarray, list[str], np.ndarray]:
    """Frame numbers ``(F,) int64``, marker names and ``(F, M, 3)`` positions in metres of a TRC file.

    Raises MmocapError naming the file when its header or a row cannot be read.
    """
    try:
        lines = path.read_text(encoding="utf-8").splitlines()
    except (OSError, UnicodeDecodeError) as error:
        raise MmocapError(f"cannot read: {error}", source=path) from None
    if len(lines) < 5 or not lines[0].startswith("PathFileType"):
        raise MmocapError("not a TRC file (no PathFileType header)", source=path)
    keys, values = lines[1].split("\t"), lines[2].split("\t")
    header = dict(zip(keys, values))
    scale = {"mm": 0.001, "cm": 0.01, "m": 1.0}.get(header.get("Units", "").strip())
    if scale is None:
        raise MmocapError(f"unknown Units {header.get('Units')!r}; expected mm, cm or m", source=path)
    names = [name for name in lines[3].split("\t")[2:] if name.strip()]
    frames, rows = [], []
    for number, line in enumerate(lines[5:], start=6):
        if not line.strip():
            continue
        fields = line.split("\t")
        try:
            frames.append(int(float(fields[0])))
            row = [float(v) if v.strip() else np.nan for v in fields[2 : 2 + 3 * len(names)]]
        except (ValueError, IndexError):
            raise MmocapError(f"line {number} is not a frame number, a time and numbers", source=path) from None
        if len(row) != 3 * len(names):
            raise MmocapError(f"line {number} has {len(row)} coordinates for {len(names)} markers", source=path)
        rows.append(row)
    if not rows:
        raise MmocapError("no frames", source=path)
    return np.array(frames, dtype=np.int64), names, np.array(rows).reshape(len(rows), len(names), 3) * scale


def _read_toml(path: Path) -> dict:
    try:
        return tomllib.loads(path.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, tomllib.TOMLDecodeError) as error:
        raise MmocapError(f"cannot read: {error}", source=path) from None


def _fit_video_to_calibration(camera, video: Path, size: tuple[int, int], calibration: Path):
    """``camera`` if ``video`` of ``size`` is its calibrated image, possibly resized; else MmocapError."""
    width, height = size
    if (width, height) == (camera.width, camera.height):
        return camera
    aspect, calibrated = width / height, camera.width / camera.height
    if abs(aspect - calibrated) / calibrated > ASPECT_TOLERANCE:
        raise MmocapError(f"is {width}x{height}, but its calibration ({calibration.name}, camera {camera.name}) is for "
                          f"{camera.width}x{camera.height} images, another shape", source=video)
    return camera  # the video is read resized to the calibrated image (mmocap.datasets.video.as_camera_image)


@dataclass
class Recording(VideoSequence):
    """A recording folder (the attributes of :class:`~mmocap.datasets.video.VideoSequence` and these).

    Attributes
    ----------
    folder : Path
    calibration_file : Path
    backgrounds : list of (Path or None)
        Each camera's empty-scene video or image, if the folder has one.
    video_sizes : list of (width, height)
        The videos' own sizes.
    calibrated_sizes : list of (width, height)
        The image sizes of the calibration.
    video_lengths : list of int
        The videos' frame counts.
    keypoint_sources : list, or None
        Each camera's OpenPose folder, or its reader of the layout's own detections
        (:mod:`mmocap.datasets.detections`), when the recording has (and the config uses) keypoints.
    settings : dict
        ``Config.toml``, or empty.
    tracked_body : mmocap.plate.TrackedBody or None
        A first pass's tracked body (``background.refine_passes``): the prior of the plate-free
        background and, without keypoints, the subject's region.
    """

    folder: Path = Path()
    calibration_file: Path = Path()
    backgrounds: list = field(default_factory=list)
    video_sizes: list = field(default_factory=list)
    calibrated_sizes: list = field(default_factory=list)
    video_lengths: list = field(default_factory=list)
    keypoint_sources: list | None = None
    settings: dict = field(default_factory=dict)
    tracked_body: object | None = None

    @property
    def data_folder(self) -> Path:
        return self.folder

    def has_plate(self, camera: int) -> bool:
        path = self.backgrounds[camera]
        return path is not None and path.suffix.lower() not in IMAGE_SUFFIXES

    def plate_image(self, camera: int) -> np.ndarray | None:
        """The camera's empty-scene image (a single picture), at its working size, if it has one."""
        from mmocap.datasets.video import as_camera_image

        path = self.backgrounds[camera]
        if path is None or path.suffix.lower() not in IMAGE_SUFFIXES:
            return None
        image = cv2.imread(str(path), cv2.IMREAD_COLOR)
        if image is None:
            raise MmocapError("cannot read the background image", source=path)
        return as_camera_image(image, self.rig[camera])

    def background_images(self, camera_name: str) -> np.ndarray:
        c = self.rig.index(camera_name, source=self.name)
        if not self.has_plate(c):
            raise MmocapError(f"no background video for camera {camera_name}", source=self.folder / "background")
        return self.read_plate_video(self.backgrounds[c], c)

    @property
    def keypoints(self):
        """The 2-D detections (:class:`mmocap.keypoints.Keypoints`), read once; None without them."""
        if self.keypoint_sources is None:
            return None
        if "_keypoints" not in self.__dict__:
            from mmocap.keypoints import load_keypoints

            model = (self.settings.get("pose") or {}).get("pose_model")
            if any(hasattr(source, "read") for source in self.keypoint_sources):
                model = None  # another tool's detections, in the model their reader converts them to
            firsts = [self.video_index(c, int(self.frames[0])) for c in range(len(self.rig))]
            self.__dict__["_keypoints"] = load_keypoints(self.keypoint_sources, self.video_sizes, self.rig, len(self.frames),
                                                         model=model if isinstance(model, str) else None,
                                                         first_files=firsts, video_lengths=self.video_lengths)
        return self.__dict__["_keypoints"]

    def triangulated(self):
        """``(points (F, K, 3), observed (F, C, K, 3), used (F, C, K))`` of the subject's keypoints
        (:func:`mmocap.keypoints.triangulate_subject`), computed once; None without keypoints."""
        if self.keypoints is None:
            return None
        if "_triangulated" not in self.__dict__:
            from mmocap.keypoints import triangulate_subject

            self.__dict__["_triangulated"] = triangulate_subject(self.keypoints, self.rig)
        return self.__dict__["_triangulated"]

    def subject_region(self, camera: int, frame_number: int) -> np.ndarray | None:
        """The subject's skeleton in the camera (:func:`mmocap.plate.person_prior` of the subject's
        detection), dilated by :data:`REGION_MARGIN` of its height: hands, feet and hair reach past
        the keypoints, bystanders and shadows' far ends lie outside; None without a detection there.
        Without keypoints, a first pass's tracked body dilated as much, where it has one, else a
        standing cylinder at the subject's place on the floor (:func:`mmocap.plate.subject_floor_region`)."""
        from mmocap.plate import person_prior, subject_floor_region

        triangulated = self.triangulated()
        if triangulated is None:
            if self.tracked_body is not None:
                return self.tracked_body.region(camera, frame_number, REGION_MARGIN)
            return subject_floor_region(self, camera, frame_number)
        if not self.frames[0] <= frame_number <= self.frames[-1]:
            return None
        observed = triangulated[1][int(frame_number) - int(self.frames[0]), camera]
        if np.isfinite(observed[:, 0]).sum() < 3:
            return None
        cam = self.rig[camera]
        return person_prior(observed[None], self.keypoints.names, (cam.height, cam.width), margin=REGION_MARGIN)

    def cache_record(self, camera: int) -> dict:
        record = {
            "source": "recording",
            "video": self.signature(self.videos[camera]),
            "first_video_frame": int(self.video_start[camera]),
            "calibration": self.signature(self.calibration_file),
            "background": None if self.backgrounds[camera] is None else self.signature(self.backgrounds[camera]),
        }
        if self.keypoint_sources is not None:
            # The person prior of a plate-free background and the subject's box: from every camera's keypoints.
            record["keypoints"] = [self.signature(p) for source in self.keypoint_sources
                                   for p in (source.files if hasattr(source, "files") else sorted(source.glob("*.json")))]
        return record


def _measurements(settings: dict, source: Path) -> dict:
    """The subject's height from Pose2Sim's ``Config.toml`` (``[project]``, or ``[markerAugmentation]``
    in Pose2Sim before 0.9); none when it is ``auto`` or missing."""
    height = (settings.get("project") or {}).get("participant_height")
    if height is None or height == "auto":
        height = (settings.get("markerAugmentation") or {}).get("participant_height")
    if isinstance(height, list) and len(height) == 1:
        height = height[0]
    if height is None or height == "auto":
        return {}
    if isinstance(height, bool) or not isinstance(height, int | float) or not 0.5 <= height <= 2.5:
        raise MmocapError(f"[project] participant_height must be one height in metres (0.5..2.5), got {height!r}",
                          source=source)
    return {"height": float(height)}


def open_recording(folder: str | Path, *, cameras: list[str] | None = None, image_scale: float | None = None,
                   calibration: Path | None = None, keypoints: bool = True, take: str | None = None) -> Recording:
    """Open a recording folder (the module docstring; its videos and calibration may also be laid
    out as anipose or FreeMoCap lay them out: :mod:`mmocap.datasets.layouts`).

    Parameters
    ----------
    folder : path
    cameras : list of str, optional
        Camera names to use, in that order (matched as :func:`camera_key` does); default all.
    image_scale : float, optional
        Working resolution: cameras, images, masks and keypoints at this factor of the calibrated
        images; by default the factor that brings the largest one's longest side to :data:`WORKING_SIDE`.
    calibration : path, optional
        The calibration file, when ``calibration/`` holds several.
    keypoints : bool
        Use the ``pose/`` keypoints when the folder has them.
    take : str, optional
        The take of an anipose session that holds several; the sequence's name is then
        ``<folder>_<take>``.

    Raises
    ------
    MmocapError
        One line naming the file at fault: no videos, no or several calibrations, no or an unknown
        take of a session with several, a camera missing from the calibration or a
        calibrated camera without video, videos of different lengths, an unreadable video,
        calibration, keypoint file, ``Config.toml``, ``sync.toml`` or ground truth.
    """
    folder = Path(folder)
    if not folder.is_dir():
        raise MmocapError("recording folder not found", source=folder)
    layout = find_layout(folder, calibration=calibration, take=take)
    videos, videos_dir, calibration_file = layout.videos, layout.videos_dir, layout.calibration
    calibrated = layout.calibrated_cameras()
    if cameras is None:
        missing = sorted(set(calibrated) - set(videos))
        if missing:
            raise MmocapError(f"calibrated camera(s) {', '.join(missing)} have no video in {videos_dir.name}/; add them, "
                              "or choose the cameras with sequence.cameras", source=calibration_file)
        chosen = sorted(videos, key=lambda key: list(calibrated).index(key) if key in calibrated else len(calibrated))
    else:
        chosen = [camera_key(name) for name in cameras]
        absent = [name for name, key in zip(cameras, chosen) if key not in videos]
        if absent:
            raise MmocapError(f"no video for camera(s) {', '.join(absent)}; {videos_dir.name}/ has {', '.join(videos)}",
                              source=videos_dir)
    uncalibrated = [videos[key].name for key in chosen if key not in calibrated]
    if uncalibrated:
        raise MmocapError(f"no camera of the calibration for {', '.join(uncalibrated)}; it has "
                          f"{', '.join(cam.name for cam in calibrated.values())}", source=calibration_file)
    if not 2 <= len(chosen) <= 16:
        raise MmocapError(f"needs 2 to 16 cameras, got {len(chosen)}", source=videos_dir)
    infos = [video_info(videos[key]) for key in chosen]
    # A camera's colour is its video's: the calibration files say nothing of it, and the name rule
    # of HumanEva (BW* grey) does not hold for a recording's cameras (anipose's are A, B, C, ...).
    native = [dataclasses.replace(_fit_video_to_calibration(calibrated[key], videos[key], (w, h), calibration_file),
                                  is_color=is_colour_video(videos[key], count))
              for key, (count, w, h) in zip(chosen, infos)]
    settings = _read_toml(folder / "Config.toml") if (folder / "Config.toml").is_file() else {}
    offsets = np.zeros(len(chosen), dtype=np.int64)
    if (folder / "sync.toml").is_file():
        table = _read_toml(folder / "sync.toml").get("offsets", {})
        for name, value in table.items():
            key = camera_key(name)
            if isinstance(value, bool) or not isinstance(value, int) or value < 0:
                raise MmocapError(f"[offsets] {name} must be a whole number of frames >= 0, got {value!r}",
                                  source=folder / "sync.toml")
            if key in chosen:
                offsets[chosen.index(key)] = value
    lengths = np.array([count for count, _, _ in infos]) - offsets
    if len(set(lengths.tolist())) > 1:
        listed = ", ".join(f"{calibrated[k].name}: {n}" for k, n in zip(chosen, lengths))
        raise MmocapError(f"videos have different lengths ({listed}); trim them or give sync.toml offsets",
                          source=videos[chosen[int(np.argmax(lengths))]])
    if lengths[0] < 1:
        raise MmocapError("no frames left after the sync offsets", source=videos[chosen[0]])
    frames = np.arange(1, int(lengths[0]) + 1, dtype=np.int64)
    joints = np.full((len(frames), len(MARKER_NAMES), 3), np.nan)
    if (folder / GROUND_TRUTH).is_file():
        numbers, names, points = read_trc(folder / GROUND_TRUTH)
        lacking = [name for name in MARKER_NAMES if name not in names]
        if lacking:
            raise MmocapError(f"ground truth lacks joint(s) {', '.join(lacking)}", source=folder / GROUND_TRUTH)
        inside = (numbers >= 1) & (numbers <= frames[-1])
        joints[numbers[inside] - 1] = points[inside][:, [names.index(n) for n in MARKER_NAMES]]
    valid = np.all(np.isfinite(joints), axis=(1, 2))
    plates = folder / "background"
    found = by_camera(sorted(p for p in plates.glob("*") if p.is_file())) if plates.is_dir() else {}
    backgrounds = [found.get(key) for key in chosen]
    keypoint_sources = None
    pose = folder / "pose"
    if keypoints and pose.is_dir():
        folders = by_camera(sorted(p for p in pose.glob("*_json") if p.is_dir()), strip="_json")
        lacking = [calibrated[key].name for key in chosen if key not in folders]
        if lacking:
            raise MmocapError(f"no keypoints for camera(s) {', '.join(lacking)} (pose/<camera>_json/)", source=pose)
        keypoint_sources = [folders[key] for key in chosen]
    elif keypoints:
        from mmocap.datasets.detections import layout_sources

        keypoint_sources = layout_sources(folder, layout, chosen, [calibrated[key].name for key in chosen])
    if image_scale is None:
        image_scale = min(1.0, WORKING_SIDE / max(max(cam.width, cam.height) for cam in native))
    rig = CameraRig(tuple(native)).scaled(image_scale)
    name = folder.resolve().name + (f"_{take}" if take else "")
    recording = Recording(name, rig, frames, joints, valid, _measurements(settings, folder / "Config.toml"),
                          [videos[key] for key in chosen], offsets + 1, folder=folder, calibration_file=calibration_file,
                          backgrounds=backgrounds, video_sizes=[(w, h) for _, w, h in infos],
                          calibrated_sizes=[(cam.width, cam.height) for cam in native],
                          video_lengths=[count for count, _, _ in infos],
                          keypoint_sources=keypoint_sources, settings=settings)
    if recording.keypoints is not None:  # read now: a bad keypoint file is an error before anything runs
        from mmocap.keypoints import humaneva_joints, segment_lengths

        points = recording.triangulated()[0]
        recording.subject = {**segment_lengths(humaneva_joints(points, recording.keypoints.model)), **recording.subject}
    elif keypoints:
        # A static trial's keypoints measure the segments of a run that has none of its own (on the
        # demo, the trial's own keypoints measure them better: docs/recordings.md).
        static = _static_keypoints(folder, chosen, calibrated, recording)
        if static is not None:
            from mmocap.keypoints import humaneva_joints, segment_lengths, triangulate_subject

            points = triangulate_subject(static, rig)[0]
            recording.subject = {**segment_lengths(humaneva_joints(points, static.model)), **recording.subject}
    return recording


def _static_keypoints(folder: Path, chosen: list[str], calibrated: dict, recording: Recording):
    """The keypoints of the recording's static trial (``static/pose/``), in its cameras' working
    images; None without one."""
    from mmocap.keypoints import frame_files, load_keypoints

    pose = folder / "static" / "pose"
    if not pose.is_dir():
        return None
    folders = by_camera(sorted(p for p in pose.glob("*_json") if p.is_dir()), strip="_json")
    lacking = [calibrated[key].name for key in chosen if key not in folders]
    if lacking:
        raise MmocapError(f"no static-trial keypoints for camera(s) {', '.join(lacking)}", source=pose)
    videos = by_camera(sorted(p for p in (folder / "static" / "videos").glob("*") if p.is_file()))
    sizes = [video_info(videos[key])[1:] if key in videos else size for key, size in zip(chosen, recording.video_sizes)]
    n_frames = max(len(frame_files(folders[key])[0]) for key in chosen)
    model = (recording.settings.get("pose") or {}).get("pose_model")
    return load_keypoints([folders[key] for key in chosen], sizes, recording.rig, n_frames,
                          model=model if isinstance(model, str) else None)
