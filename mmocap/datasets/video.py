"""Videos of calibrated cameras: decoding, sizes, and the sequence every source gives the tracker.

:class:`VideoSequence` is the protocol between a sequence source (the HumanEva-I layout, real or
synthetic, and general recordings) and everything downstream of it (masks, the tracker, overlays):
calibrated cameras at the working resolution (:class:`mmocap.camera.CameraRig`), usable frame
numbers, ground truth where there is some, and the camera images of a frame, decoded, converted to
the camera's colour or grey and resized to its working size. A source subclasses it and fills in
what identifies its inputs (:meth:`VideoSequence.cache_record`) and, if it has them, its
background plates and 2-D keypoints.
"""

from __future__ import annotations

import contextlib
import hashlib
import os
import threading
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np

from mmocap.camera import Camera, CameraRig
from mmocap.errors import MmocapError

#: Fewest frames a background plate video must have for a Horprasert fit.
MIN_BACKGROUND_FRAMES = 10


def video_frames(path: str | Path) -> tuple[int, int, int, int]:
    """Frame count its header claims, frames that decode, width and height of a video; zeros if it cannot be opened.

    A file cut short (a killed writer, a partial copy) keeps its header's count; the frames that
    decode are found by seeking, in ~log2(count) reads, since a cut file decodes up to the cut.
    """
    capture = cv2.VideoCapture(str(path))
    try:
        if not capture.isOpened():
            return 0, 0, 0, 0
        claimed = max(int(capture.get(cv2.CAP_PROP_FRAME_COUNT)), 0)
        width, height = int(capture.get(cv2.CAP_PROP_FRAME_WIDTH)), int(capture.get(cv2.CAP_PROP_FRAME_HEIGHT))

        def decodes(index: int) -> bool:
            capture.set(cv2.CAP_PROP_POS_FRAMES, index)
            return bool(capture.read()[0])

        with native_stderr_silenced():  # FFmpeg prints a line per undecodable frame
            if claimed == 0 or decodes(claimed - 1):
                return claimed, claimed, width, height
            good, bad = 0, claimed - 1  # frames before `good` decode, frame `bad` does not
            while good < bad:
                middle = (good + bad) // 2
                good, bad = (middle + 1, bad) if decodes(middle) else (good, middle)
        return claimed, good, width, height
    finally:
        capture.release()


# File descriptor 2 is the process's: one thread at a time may point it elsewhere and back.
_STDERR_LOCK = threading.Lock()


@contextlib.contextmanager
def native_stderr_silenced() -> Iterator[None]:
    """Send file descriptor 2 (where C libraries print) to /dev/null for the block."""
    with _STDERR_LOCK:
        try:
            saved = os.dup(2)
        except OSError:  # no stderr at all
            yield
            return
        try:
            with open(os.devnull, "wb") as null:
                os.dup2(null.fileno(), 2)
            yield
        finally:
            os.dup2(saved, 2)
            os.close(saved)


def video_info(path: Path) -> tuple[int, int, int]:
    """Frame count, width, height of a video; MmocapError if it is missing, unreadable or truncated."""
    if not path.is_file():
        raise MmocapError("video not found", source=path)
    claimed, decodable, width, height = video_frames(path)
    if claimed == 0 and width == 0:
        raise MmocapError("cannot open the video (unreadable or not a video)", source=path)
    if claimed <= 0 or width <= 0 or height <= 0:
        raise MmocapError("the video has no frames", source=path)
    if decodable < claimed:
        raise MmocapError(f"the video is truncated: {decodable} of its {claimed} frames decode", source=path)
    return claimed, width, height


#: A video is grey when its decoded channels differ by more than this many levels in at most
#: :data:`GREY_SHARE` of its pixels: a grey video in a colour container decodes to three equal
#: channels, give or take the codec's rounding.
GREY_CHANNEL_TOLERANCE, GREY_SHARE = 3, 0.001


def is_colour_video(path: Path, frames: int) -> bool:
    """Whether a video of ``frames`` frames has colour, from its first, middle and last frames
    (:data:`GREY_CHANNEL_TOLERANCE`); a camera's colour is its video's, whatever its name."""
    capture = cv2.VideoCapture(str(path))
    try:
        for index in sorted({0, frames // 2, max(frames - 1, 0)}):
            capture.set(cv2.CAP_PROP_POS_FRAMES, index)
            ok, frame = capture.read()
            if ok and frame.ndim == 3 and frame.shape[2] == 3:
                spread = frame.max(axis=2).astype(np.int16) - frame.min(axis=2)
                if np.mean(spread > GREY_CHANNEL_TOLERANCE) > GREY_SHARE:
                    return True
        return False
    finally:
        capture.release()


def as_camera_image(frame: np.ndarray, camera: Camera) -> np.ndarray:
    """A decoded frame as ``camera`` sees it at its working size: ``(H, W, 3) uint8`` BGR for colour
    cameras, ``(H, W) uint8`` for grey ones, resized (area averaging) when the video's size differs."""
    if camera.is_color:
        image = frame if frame.ndim == 3 else cv2.cvtColor(frame, cv2.COLOR_GRAY2BGR)
    else:
        image = frame if frame.ndim == 2 else cv2.cvtColor(frame, cv2.COLOR_BGR2GRAY)
    if image.shape[:2] != (camera.height, camera.width):
        image = cv2.resize(image, (camera.width, camera.height), interpolation=cv2.INTER_AREA)
    return image


def file_signature(path: Path) -> dict:
    """What identifies a file's content: its name, size and SHA-256 (read in 1 MiB blocks)."""
    digest = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            digest.update(block)
    return {"name": path.name, "size": path.stat().st_size, "sha256": digest.hexdigest()}


@dataclass
class VideoSequence:
    """One trial seen by several calibrated cameras, with ground truth where there is some.

    Attributes
    ----------
    name : str
        The sequence's name in outputs and the mask cache.
    rig : CameraRig
        The cameras at the working resolution, with their distortion, in the order used everywhere.
    frames : (F,) int64
        Usable frame numbers, increasing by one.
    joints : (F, 15, 3) float64
        Ground-truth joints (``mmocap.body.MARKER_NAMES`` order), metres, NaN where there is none.
    valid : (F,) bool
        Ground truth present for the frame.
    subject : dict or None
        Body measurements (metres) the sequence gives, if any.
    videos : list of Path
        One video per camera.
    video_start : (C,) int64
        The video frame (1-based) of each camera at frame number 1.
    """

    name: str
    rig: CameraRig
    frames: np.ndarray
    joints: np.ndarray
    valid: np.ndarray
    subject: dict | None
    videos: list[Path]
    video_start: np.ndarray

    @property
    def cameras(self) -> list[Camera]:
        """The rig's cameras, in order."""
        return list(self.rig.cameras)

    @property
    def data_folder(self) -> Path | None:
        """The folder the sequence is read from (outputs are never written inside it), if any."""
        return None

    @property
    def file_stem(self) -> str:
        """The start of the names of files made per camera for the sequence (``mmocap masks``)."""
        return self.name

    @property
    def has_ground_truth(self) -> bool:
        return bool(np.any(self.valid))

    @property
    def keypoints(self):
        """2-D keypoints of the frames (:class:`mmocap.keypoints.Keypoints`), None without them."""
        return None

    def has_plate(self, camera: int) -> bool:
        """Whether camera ``camera`` has a background plate (:meth:`background_images`)."""
        return True

    def cache_record(self, camera: int) -> dict:
        """What camera ``camera``'s masks depend on besides the background settings (its video,
        plate, calibration, working size...), for the mask cache's key."""
        raise NotImplementedError

    def signature(self, path: Path) -> dict:
        """:func:`file_signature` of an input file, computed once per sequence."""
        known = self.__dict__.setdefault("_signature_cache", {})
        if str(path) not in known:
            known[str(path)] = file_signature(path)
        return known[str(path)]

    def video_index(self, camera: int, frame_number: int) -> int:
        """0-based index in camera ``camera``'s video of frame ``frame_number``."""
        return int(self.video_start[camera]) + int(frame_number) - 2

    def frame_number(self, camera: int, index: int) -> int:
        """The frame number of camera ``camera``'s video index ``index`` (0-based): :meth:`video_index`'s inverse."""
        return int(index) - int(self.video_start[camera]) + 2

    def subject_region(self, camera: int, frame_number: int) -> np.ndarray | None:
        """Where the subject may be in a camera's raw image at a frame, ``(H, W) bool``, when the
        sequence knows (from 2-D keypoints); masks keep only the foreground inside it."""
        return None

    def video_length(self, camera: int) -> int:
        """Video frames of camera ``camera`` up to the last usable frame."""
        return self.video_index(camera, int(self.frames[-1])) + 1

    def read_video(self, camera: int, first_index: int) -> Iterator[np.ndarray]:
        """Camera ``camera``'s images from video index ``first_index`` on, straight through (OpenCV
        seeks by decoding from a frame well before the target, which costs most in slow codecs).

        Raises MmocapError naming the video when a frame before :meth:`video_length` does not decode.
        """
        cam, path = self.rig[camera], self.videos[camera]
        capture = cv2.VideoCapture(str(path))
        try:
            capture.set(cv2.CAP_PROP_POS_FRAMES, first_index)
            for index in range(first_index, self.video_length(camera)):
                ok, image = capture.read()
                if not ok:
                    raise MmocapError(f"cannot decode video frame {index + 1}", source=path)
                yield as_camera_image(image, cam)
        finally:
            capture.release()

    def iter_images(self, start: int | None = None, stop: int | None = None) -> Iterator[tuple[int, list[np.ndarray]]]:
        """Yield ``(frame_number, [image per camera])`` for usable frames ``start..stop`` (both inclusive).

        Images: colour ``(H, W, 3) uint8`` BGR, grey ``(H, W) uint8``, at each camera's working size.
        Default: all usable frames.
        """
        first = int(self.frames[0]) if start is None else int(start)
        last = int(self.frames[-1]) if stop is None else int(stop)
        if first < self.frames[0] or last > self.frames[-1] or last < first:
            raise MmocapError(f"frames {first}..{last} are outside the usable frames {self.frames[0]}..{self.frames[-1]}",
                              source=self.name)
        readers = [self.read_video(c, self.video_index(c, first)) for c in range(len(self.rig))]
        try:
            for number in range(first, last + 1):
                yield number, [next(reader) for reader in readers]
        finally:
            for reader in readers:
                reader.close()

    def background_images(self, camera_name: str) -> np.ndarray:
        """The frames of a camera's background plate, ``(N, H, W, 3)`` or ``(N, H, W)`` uint8 at
        its working size; MmocapError if the sequence has no plate for it."""
        raise MmocapError(f"no background plate for camera {camera_name}", source=self.name)

    def read_plate_video(self, path: Path, camera: int) -> np.ndarray:
        """Every frame of a plate video as camera ``camera`` sees it (:func:`as_camera_image`)."""
        capture = cv2.VideoCapture(str(path))
        frames = []
        try:
            while True:
                ok, frame = capture.read()
                if not ok:
                    break
                frames.append(as_camera_image(frame, self.rig[camera]))
        finally:
            capture.release()
        if len(frames) < MIN_BACKGROUND_FRAMES:
            raise MmocapError(
                f"background video has {len(frames)} readable frames, needs at least {MIN_BACKGROUND_FRAMES}", source=path
            )
        return np.stack(frames)
