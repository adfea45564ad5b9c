"""Where a recording folder keeps its videos and calibration, as each capture tool lays a trial out.

``pose2sim``
    ``videos/<camera>.<ext>`` and ``calibration/`` with one ``.toml`` or ``.qca.txt``.
``anipose``
    A session folder: ``videos-raw/<take>-cam<X>.<ext>`` and ``calibration/calibration.toml``, whose
    cameras anipose names after ``<X>``. The camera is what anipose's ``cam_regex`` captures in a
    video's name (``[triangulation] cam_regex`` of a ``config.toml`` in the session folder or up to
    :data:`ANIPOSE_NESTING` folders above it, as anipose nests them; default :data:`ANIPOSE_CAM_REGEX`)
    and the take is the rest of the name. A session holds several takes: ``sequence.take`` picks one.
``freemocap``
    ``synchronized_videos/<camera>.<ext>`` and ``<recording>_camera_calibration.toml`` in the
    folder. FreeMoCap names the calibrated cameras after the videos of the recording they were
    calibrated in, which need not be the tracked recording's: when no name matches, the
    calibration's cameras are paired with the videos in order (``cam_0`` with the first video by
    name), which is how FreeMoCap pairs them itself.

Every other part of a recording (``pose/``, ``background/``, ``sync.toml``, ``Config.toml``,
``ground_truth/``, ``static/``) is the same in every layout: :mod:`mmocap.datasets.recording`.
Keypoints come from OpenPose-format ``pose/<camera>_json/`` folders in any layout, or, without
them, from the 2-D detections anipose and FreeMoCap write (DeepLabCut ``.h5``, MediaPipe ``.npy``):
:mod:`mmocap.datasets.detections`.
"""

from __future__ import annotations

import dataclasses
import re
import tomllib
from dataclasses import dataclass
from pathlib import Path

from mmocap.errors import MmocapError

#: The videos folder of each layout.
VIDEO_FOLDERS = {"pose2sim": "videos", "anipose": "videos-raw", "freemocap": "synchronized_videos"}
#: anipose's default ``cam_regex``: the camera is the letter after ``-cam`` at the end of the name.
ANIPOSE_CAM_REGEX = "-cam([A-Z])$"
#: How many folders above a session anipose's ``config.toml`` may sit (experiment/group/session).
ANIPOSE_NESTING = 3


def camera_key(name: str) -> str:
    """The name cameras are matched by: lower case, letters and digits only."""
    return re.sub(r"[^0-9a-z]", "", name.lower())


def by_camera(paths: list[Path], strip: str = "") -> dict[str, Path]:
    """``{camera_key(name): path}`` of files or folders named after their camera (less ``strip``);
    MmocapError when two name the same camera."""
    found: dict[str, Path] = {}
    for path in paths:
        key = camera_key(path.name[: -len(strip)] if strip and path.name.endswith(strip) else path.stem)
        if key in found:
            raise MmocapError(f"two files for camera {key}: {found[key].name} and {path.name}", source=path.parent)
        found[key] = path
    return found


@dataclass(frozen=True)
class Layout:
    """A recording folder's videos and calibration.

    Attributes
    ----------
    kind : {"pose2sim", "anipose", "freemocap"}
    videos_dir : Path
    videos : dict of str to Path
        ``{camera_key: video}`` of the tracked take.
    calibration : Path
    take : str or None
        The anipose take tracked.
    """

    kind: str
    videos_dir: Path
    videos: dict
    calibration: Path
    take: str | None = None

    def calibrated_cameras(self) -> dict:
        """``{camera_key: Camera}`` of the calibration, matched to the videos' names (FreeMoCap's
        cameras in order when none matches: the module docstring)."""
        from mmocap.calib import read_cameras

        cameras = read_cameras(self.calibration)
        calibrated = {camera_key(cam.name): cam for cam in cameras}
        if self.kind != "freemocap" or set(calibrated) & set(self.videos):
            return calibrated
        if len(cameras) != len(self.videos):
            raise MmocapError(f"no camera's name is a video's, and it has {len(cameras)} cameras for {len(self.videos)} "
                              f"videos in {self.videos_dir.name}/: cannot pair them in order", source=self.calibration)
        return {key: dataclasses.replace(cam, name=video.stem)
                for (key, video), cam in zip(sorted(self.videos.items(), key=lambda item: item[1].name), cameras)}


def _visible_files(folder: Path) -> list[Path]:
    return sorted(p for p in folder.glob("*") if p.is_file() and not p.name.startswith("."))


def find_layout(folder: Path, *, calibration: Path | None = None, take: str | None = None) -> Layout:
    """The layout of a recording ``folder`` (the module docstring), with its videos and calibration.

    Parameters
    ----------
    folder : Path
    calibration : Path, optional
        The calibration file, when the layout's place for it holds several (relative to ``folder``
        unless it exists as given).
    take : str, optional
        anipose: the take to track, when ``videos-raw/`` holds several.

    Raises
    ------
    MmocapError
        No videos folder of any layout, no videos in it, no (or several) calibrations, an anipose
        video not named by its ``cam_regex``, several takes and none chosen (or an unknown one), a
        take in a layout without takes.
    """
    kinds = [kind for kind, name in VIDEO_FOLDERS.items() if (folder / name).is_dir()]
    if not kinds:
        raise MmocapError("no videos: expected videos/<camera>.<ext> (Pose2Sim), videos-raw/<take>-cam<X>.<ext> "
                          "(anipose) or synchronized_videos/<camera>.<ext> (FreeMoCap)", source=folder)
    kind = kinds[0]
    videos_dir = folder / VIDEO_FOLDERS[kind]
    if take is not None and kind != "anipose":
        raise MmocapError(f"take {take!r} given, but a {kind} recording folder holds one take (sequence.take is for "
                          "anipose sessions)", source=folder)
    if kind == "anipose":
        videos, take = _anipose_take(folder, videos_dir, take)
    else:
        videos = by_camera(_visible_files(videos_dir))
    if not videos:
        raise MmocapError(f"no videos ({videos_dir.name}/<camera>.<ext>)", source=videos_dir)
    if calibration is not None:
        path = calibration if calibration.is_absolute() or calibration.exists() else folder / calibration
        if not path.is_file():
            raise MmocapError("calibration file not found", source=path)
    elif kind == "freemocap":
        path = _one_calibration(folder, sorted(folder.glob("*camera_calibration*.toml")),
                                "<recording>_camera_calibration.toml")
    else:
        files = [p for p in _visible_files(folder / "calibration") if p.suffix == ".toml" or p.name.endswith(".qca.txt")]
        tomls = [p for p in files if p.suffix == ".toml"]
        # Pose2Sim writes its .toml beside the .qca.txt it came from.
        path = _one_calibration(folder / "calibration", tomls if len(tomls) == 1 else files, "*.toml or *.qca.txt")
    return Layout(kind, videos_dir, videos, path, take)


def _one_calibration(where: Path, files: list[Path], expected: str) -> Path:
    if not files:
        raise MmocapError(f"no calibration ({expected})", source=where)
    if len(files) > 1:
        raise MmocapError(f"several calibrations ({', '.join(p.name for p in files)}); choose one with "
                          "sequence.calibration", source=where)
    return files[0]


def anipose_setting(folder: Path, section: str, key: str) -> tuple[object, Path | None]:
    """``[section] key`` of the first ``config.toml`` that sets it, in a session ``folder`` or up
    to :data:`ANIPOSE_NESTING` folders above it (as anipose nests them), and that file; ``(None,
    None)`` where none does."""
    for parent in [folder, *folder.resolve().parents][: ANIPOSE_NESTING + 1]:
        config = parent / "config.toml"
        if config.is_file():
            try:
                settings = tomllib.loads(config.read_text(encoding="utf-8"))
            except (OSError, UnicodeDecodeError, tomllib.TOMLDecodeError) as error:
                raise MmocapError(f"cannot read: {error}", source=config) from None
            value = (settings.get(section) or {}).get(key)
            if value is not None:
                return value, config
    return None, None


def anipose_cam_regex(folder: Path) -> tuple[str, Path | None]:
    """anipose's ``cam_regex`` for a session ``folder`` and the ``config.toml`` that set it (None: the default)."""
    pattern, config = anipose_setting(folder, "triangulation", "cam_regex")
    if config is None:
        return ANIPOSE_CAM_REGEX, None
    try:
        re.compile(pattern)
    except (re.error, TypeError):
        raise MmocapError(f"[triangulation] cam_regex is not a regular expression: {pattern!r}", source=config) from None
    return pattern, config


def _anipose_take(folder: Path, videos_dir: Path, take: str | None) -> tuple[dict, str | None]:
    pattern, config = anipose_cam_regex(folder)
    takes: dict[str, list[tuple[str, Path]]] = {}
    for video in _visible_files(videos_dir):
        match = re.search(pattern, video.stem)
        if match is None or not match.groups():
            told = f"{config.name}'s" if config else "anipose's default"
            raise MmocapError(f"is not named <take>-cam<X> ({told} cam_regex {pattern!r} finds no camera in it)",
                              source=video)
        name = (video.stem[: match.start()] + video.stem[match.end() :]).strip("-_ ")
        takes.setdefault(name, []).append((match.group(1), video))
    if not takes:
        return {}, take
    if take is None:
        if len(takes) > 1:
            raise MmocapError(f"holds {len(takes)} takes ({', '.join(sorted(takes))}); choose one with sequence.take",
                              source=videos_dir)
        (take,) = takes
    if take not in takes:
        raise MmocapError(f"no take {take!r}; it holds {', '.join(sorted(takes))}", source=videos_dir)
    videos: dict[str, Path] = {}
    for camera, video in takes[take]:
        key = camera_key(camera)
        if key in videos:
            raise MmocapError(f"two videos of take {take!r} for camera {camera}: {videos[key].name} and {video.name}",
                              source=videos_dir)
        videos[key] = video
    return videos, take
