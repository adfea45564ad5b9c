"""HumanEva-I-like synthetic sequences with exact ground truth (layout and formats: docs/data.md).

A subject (one of :data:`SUBJECTS`: S1, S2, S3, with different measurements and clothes) walks a
circle or gestures in a furnished, procedurally textured room seen by the seven cameras of
:func:`mmocap.camera.humaneva_like_rig`. Each image is made by real triangle rasterisation of the
full-resolution skinned mesh (:mod:`mmocap.datasets.raster`): vertices projected *with* lens
distortion, z-buffered, Lambert-shaded clothing colours, a soft floor shadow, a slow lighting
drift, a little optical blur, a Bayer mosaic on the colour cameras, signal-dependent sensor noise,
grey cameras as single-channel images. Videos are lossless AVIs, bit-exact through OpenCV's FFmpeg
backend and intra-only (:data:`FOURCC`: HuffYUV for colour, FFV1 for grey cameras; against the
PNG-in-AVI of before, encoding takes a tenth of the time, decoding and seeking no longer, files
3 % more), so the same seed gives the same images; the cameras of a frame render on threads.

Sequences of one subject folder share its calibration and background videos, so they share the
seed and image scale too: ``synthetic.yaml`` in the subject folder records them, generating with
other settings into that folder is refused unless ``force`` wipes the folder first, and a second
sequence of the folder reuses its background videos instead of rendering them again.
"""

from __future__ import annotations

import dataclasses
import io
import json
import os
import re
import shutil
import sys
import time
from collections import deque
from collections.abc import Callable, Sequence
from concurrent.futures import ThreadPoolExecutor
from itertools import repeat
from pathlib import Path

import cv2
import numpy as np
import scipy.io
import yaml

from mmocap import atomic
from mmocap.body import MARKER_NAMES, SKIN_MARKERS, SkinnedMesh, Subject, load_skinned_mesh, skin_marker_vertices
from mmocap.calib import write_humaneva_cal
from mmocap.camera import HUMANEVA_CAMERAS, Camera, humaneva_like_rig
from mmocap.datasets import ACTIONS, BUILTIN_SEQUENCES, motion, raster
from mmocap.datasets.realism import NO_REALISM, Realism, body_regions, mismatched_subject, perturbed_cameras
from mmocap.errors import MmocapError

VIDEO_RATE = 60.0
#: The mocap sample (1-based) taken at video frame 1, and mocap samples per video frame (.ofs).
MOCAP_START, MOCAP_SCALE = 11, 2.0
BACKGROUND_FRAMES = 40
FULL_FRAMES, SHORT_FRAMES = 300, 30
#: Lossless codecs, colour and grey cameras (docs/data.md compares them): HuffYUV encodes a colour
#: frame 16x faster than PNG and decodes it faster too; FFV1 makes grey frames smaller than PNG.
FOURCC = {True: "HFYU", False: "FFV1"}
FORMAT_VERSION = 1
RIG_CAMERAS = HUMANEVA_CAMERAS

#: Measurements (metres, see :class:`mmocap.body.Subject`) and clothes (BGR albedos 0..255) per subject.
SUBJECTS = {
    "S1": {"measurements": {"height": 1.78, "thigh": 0.44, "shank": 0.43, "upper_arm": 0.30, "forearm": 0.26},
           "shirt": (95, 150, 120), "trousers": (85, 58, 42), "shoes": (45, 45, 50), "skin": (120, 150, 200),
           "hair": (30, 40, 55), "sleeves": False, "pattern": "plain"},
    "S2": {"measurements": {"height": 1.68, "thigh": 0.41, "shank": 0.40, "shoulder_width": 0.33},
           "shirt": (55, 60, 175), "trousers": (38, 36, 36), "shoes": (215, 215, 215), "skin": (95, 125, 175),
           "hair": (20, 25, 30), "sleeves": True, "pattern": "stripes"},
    "S3": {"measurements": {"height": 1.84, "thigh": 0.46, "shank": 0.45, "hip_width": 0.21, "upper_arm": 0.31},
           "shirt": (70, 105, 60), "trousers": (105, 135, 150), "shoes": (40, 50, 70), "skin": (105, 145, 195),
           "hair": (40, 60, 90), "sleeves": False, "pattern": "checks"},
}

# What a subject folder made by generate_sequence holds (and all that force may delete).
_GENERATED = re.compile(r"^(Image_Data|Background|Calibration_Data|Sync_Data|Silhouettes|Mocap_Data|subject\.yaml|"
                        r"synthetic\.yaml|.+\.complete\.json|\..+\.tmp.*)$")
_LIGHT = np.array([0.3, 0.2, 1.0]) / np.linalg.norm([0.3, 0.2, 1.0])  # towards the light
_AMBIENT = 0.45
_SHADOW_STRENGTH = 0.4


def sequence_files(subject_dir: Path, action: str, trial: int, camera: str) -> dict[str, Path]:
    """Paths of one camera's files in the HumanEva-I layout under ``subject_dir``."""
    stem = f"{action}_{trial}_({camera})"
    return {
        "video": subject_dir / "Image_Data" / f"{stem}.avi",
        "background": subject_dir / "Background" / f"Background_1_({camera}).avi",
        "calibration": subject_dir / "Calibration_Data" / f"{camera}.cal",
        "sync": subject_dir / "Sync_Data" / f"{stem}.ofs",
        "silhouettes": subject_dir / "Silhouettes" / f"{stem}.npz",
    }


def complete_marker(subject_dir: Path, action: str, trial: int) -> Path:
    """The file written last by :func:`generate_sequence`: its presence means the sequence is whole."""
    return subject_dir / f"{action}_{trial}.complete.json"


def write_true_masks(path: Path, frames: np.ndarray, packed: np.ndarray, width: int) -> None:
    """Store true silhouettes of video ``frames`` (F,), given as ``np.packbits(masks (F, H, W), axis=2)``."""
    with atomic.atomic_path(path) as tmp:
        np.savez_compressed(tmp, frames=np.asarray(frames, np.int64), width=np.int64(width), masks=packed)


def read_true_masks(path: str | Path) -> tuple[np.ndarray, np.ndarray]:
    """Read a ``Silhouettes/*.npz`` file: video frame numbers ``(F,) int64`` and masks ``(F, H, W) bool``."""
    try:
        with np.load(path) as data:
            frames, width, packed = data["frames"], int(data["width"]), data["masks"]
    except (OSError, KeyError, ValueError) as error:
        raise MmocapError(f"cannot read true silhouettes: {error}", source=path) from None
    return frames, np.unpackbits(packed, axis=2, count=width).astype(bool)


def _rig(subject: str, seed: int, cameras: Sequence[str] | None, image_scale: float) -> list[Camera]:
    """The subject's seven cameras (a per-subject jitter of the HumanEva-like rig), optionally a subset, rescaled."""
    rig = humaneva_like_rig(seed=1000 * seed + int(subject[1:]))
    if cameras is not None:
        names = [cam.name for cam in rig]
        unknown = [name for name in cameras if name not in names]
        if unknown or not cameras:
            raise MmocapError(f"unknown camera(s) {unknown or '(none given)'}; cameras are {', '.join(names)}", source="cameras")
        rig = [cam for cam in rig if cam.name in cameras]
    if image_scale != 1.0:
        if not 0.1 <= image_scale <= 1.0:
            raise MmocapError(f"must be within 0.1..1, got {image_scale}", source="image_scale")
        scaled = []
        for cam in rig:
            width, height = round(cam.width * image_scale), round(cam.height * image_scale)
            scale = np.diag([width / cam.width, height / cam.height, 1.0])
            scaled.append(dataclasses.replace(cam, K=scale @ cam.K, width=width, height=height))
        rig = scaled
    return rig


def _studio(seed: int) -> dict:
    """Room size, furniture boxes, palette and texture seed of a subject's capture room."""
    rng = np.random.default_rng(seed + 77)
    half = 6.6
    palette = np.array([
        [96, 100, 104], [78, 86, 100], [112, 108, 100],       # floor carpet tiles
        [178, 184, 188], [70, 48, 40], [48, 48, 52],         # wall paint, curtain, skirting
        [210, 212, 214],                                     # ceiling
        [60, 95, 135], [125, 128, 132], [45, 45, 48], [80, 120, 150],  # furniture
    ], dtype=np.float64) * rng.uniform(0.95, 1.05, size=(11, 1))
    boxes = []
    for angle in rng.uniform(0.0, 2.0 * np.pi, size=6):
        # Furniture stands outside the ring of cameras (>= 5.9 m out): never between a camera and the subject.
        centre = np.array([np.cos(angle), np.sin(angle)]) * rng.uniform(5.9, 6.2)
        size = rng.uniform([0.4, 0.4, 0.5], [0.8, 0.8, 2.0])
        lo = np.clip(centre - size[:2] / 2, -half, half)
        hi = np.clip(centre + size[:2] / 2, -half, half)
        boxes.append([lo[0], lo[1], 0.0, hi[0], hi[1], size[2], rng.integers(7, 11)])
    return {"room": np.array([half, half, 3.0]), "boxes": np.array(boxes), "palette": palette, "seed": int(rng.integers(1 << 20))}


def _clothing(mesh: SkinnedMesh, style: dict, seed: int) -> np.ndarray:
    """Per-vertex albedo ``(V, 3) float32`` (BGR 0..255): shirt, trousers, shoes, skin, hair by body region."""
    rest = mesh.rest_vertices
    colors = np.empty((rest.shape[0], 3))
    regions = body_regions(mesh, style["sleeves"])
    for name, region in regions.items():
        colors[region] = style[name]
    shirt = regions["shirt"]
    if style["pattern"] == "stripes":
        colors[shirt & (np.floor(rest[:, 2] / 0.05) % 2 == 0)] *= 0.55
    elif style["pattern"] == "checks":
        colors[shirt & ((np.floor(rest[:, 0] / 0.06) + np.floor(rest[:, 2] / 0.06)) % 2 == 0)] *= 0.7
    rng = np.random.default_rng(seed + 5)
    colors *= rng.uniform(0.94, 1.06, size=(rest.shape[0], 1))  # fabric and skin texture
    return np.clip(colors, 0, 255).astype(np.float32)


def _lighting(t: np.ndarray, seed: int) -> np.ndarray:
    """Per-channel gains ``(N, 3)`` of a slow lighting drift (+-5 % over ~9 s, slight tint) at times ``t`` (s)."""
    rng = np.random.default_rng(seed + 9)
    phase = rng.uniform(0.0, 2.0 * np.pi, size=2)
    gain = 1.0 + 0.05 * np.sin(2.0 * np.pi * t / 9.0 + phase[0])
    tint = 0.015 * np.sin(2.0 * np.pi * t / 13.0 + phase[1])
    return np.stack([gain * (1.0 - tint), gain, gain * (1.0 + tint)], axis=1)


def _blur_radius(sigma: float) -> int:
    """Half the side of the kernel ``cv2.GaussianBlur`` picks for a float image and ``sigma``."""
    return (int(round(sigma * 8 + 1)) | 1) // 2


class _CameraRenderer:
    """One camera's static room image and the per-frame compositing, optics and sensor model.

    A frame's work runs in numba kernels and OpenCV calls that release the GIL, so the cameras of
    a frame render on threads at once; buffers are made once per camera, not per frame.
    """

    def __init__(self, camera: Camera, studio: dict):
        self.camera = camera
        shape = (camera.height, camera.width)
        self.room = np.empty(shape + (3,), np.float32)
        self.depth = np.empty(shape)
        kind = np.empty(shape, np.uint8)
        raster.raycast_room(camera.center, raster.undistorted_rays(camera), camera.R[2], studio["room"],
                            studio["boxes"], studio["palette"], _LIGHT, _AMBIENT, studio["seed"],
                            self.room, self.depth, kind)
        self.floor = kind == raster.FLOOR
        self.scale = camera.width / 640.0
        self.shadow_sigma = 4.0 * self.scale
        self._cover = np.zeros(shape, np.int32)
        self._far = np.full(shape, np.inf)
        self._unused = np.zeros(shape + (1,), np.float32)  # the shadow pass's colour output, never read
        # Reused every frame (fresh arrays of this size cost page faults): the lit image and its
        # blur, and the body's z-buffer and labels, which finish_body leaves as they start.
        self._image, self._blurred = np.empty_like(self.room), np.empty_like(self.room)
        self._zbuf, self._labels = self.depth.copy(), np.zeros(shape, np.int32)

    def _shadow(self, image: np.ndarray, shadow_points: np.ndarray, faces: np.ndarray, gain: np.ndarray) -> None:
        """Darken the floor under the soft shadow of ``shadow_points``: ``image`` (the room lit by
        ``gain``) gets ``room * (1 - strength * shadow) * gain`` there, in place.

        Only a window around the shadow is touched: the triangles lie inside the box of their
        projected vertices, and the blur runs on that box widened by twice the kernel radius of
        zeros, so every pixel of it comes out as a blur of the whole image gives it, while outside
        it the blurred shadow is 0.
        """
        cam, cover, far = self.camera, self._cover, self._far
        uv, depth = cam.project(shadow_points), cam.to_camera(shadow_points)[:, 2]
        box = raster.point_box(uv, depth)
        height, width = cover.shape
        if box is None:
            return
        margin = 2 * _blur_radius(self.shadow_sigma) + 1
        u_lo, v_lo, u_hi, v_hi = box
        r0, r1 = max(int(np.floor(v_lo)) - margin, 0), min(int(np.ceil(v_hi)) + 1 + margin, height)
        c0, c1 = max(int(np.floor(u_lo)) - margin, 0), min(int(np.ceil(u_hi)) + 1 + margin, width)
        if r0 >= r1 or c0 >= c1:
            return
        raster.rasterize(uv, depth, faces, np.zeros((shadow_points.shape[0], 1), np.float32), 1, self._unused, far, cover)
        window = cover[r0:r1, c0:c1]
        soft = cv2.GaussianBlur(window.astype(np.float32), (0, 0), self.shadow_sigma)
        raster.darken_floor(image, self.room, self.floor, soft, r0, c0, np.float32(_SHADOW_STRENGTH), gain)
        window[:] = 0  # the buffers are clean again for the next frame
        far[r0:r1, c0:c1] = np.inf

    def frame(self, vertices, shadow_points, faces, colors, gain, noise) -> tuple[np.ndarray, np.ndarray | None]:
        """Render one image (uint8, (H, W, 3) BGR or (H, W) grey) and the true silhouette as
        ``np.packbits`` rows ``(H, ceil(W / 8)) uint8`` (None without a body).

        ``noise (H, W) float32``: the frame's standard normal sensor noise (drawn by the caller,
        camera after camera, so that the stream does not depend on the threads).
        """
        cam = self.camera
        gain = gain.astype(np.float32)
        # The lighting gain goes on as each pixel is made (room, shadow, body), one pass fewer
        # over the image, in the order that a gain pass after the others rounds: the same bits.
        image = raster.scale_channels(self.room, gain, self._image)
        if shadow_points is not None:
            self._shadow(image, shadow_points, faces, gain)
        packed = None
        if vertices is not None:
            raster.rasterize(cam.project(vertices), cam.to_camera(vertices)[:, 2], faces, colors, 1, image,
                             self._zbuf, self._labels)
            packed = np.empty((cam.height, (cam.width + 7) // 8), np.uint8)
            raster.finish_body(image, self._labels, self._zbuf, self.depth, gain, packed)
        blurred = cv2.GaussianBlur(image, (0, 0), 0.6 * max(self.scale, 0.5), dst=self._blurred)
        return self._sensor(blurred, noise), packed

    def background(self, gain, noise) -> np.ndarray:
        """One frame of the empty room (uint8)."""
        return self.frame(None, None, None, None, gain, noise)[0]

    def _sensor(self, image: np.ndarray, noise: np.ndarray) -> np.ndarray:
        """Bayer mosaic (colour) or grey conversion, signal-dependent noise, quantisation."""
        if self.camera.is_color:
            return cv2.cvtColor(raster.mosaic_with_noise(image, noise), cv2.COLOR_BayerBG2BGR)
        return raster.quantise_with_noise(cv2.cvtColor(image, cv2.COLOR_BGR2GRAY), noise)


class _VideoWriter:
    """A lossless AVI written by a worker thread of its own, so that encoding (OpenCV releases the
    GIL while encoding) overlaps the rendering."""

    def __init__(self, path: Path, camera: Camera, shown: Path):
        atomic.make_folder(path.parent, source=shown)
        self.path, self.shown, self.frames = path, shown, 0
        fourcc = FOURCC[camera.is_color]
        self.writer = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*fourcc), VIDEO_RATE,
                                      (camera.width, camera.height), camera.is_color)
        if not self.writer.isOpened():
            raise MmocapError(f"OpenCV cannot write {fourcc} video here", source=shown)
        self.pool = ThreadPoolExecutor(max_workers=1)
        self.pending: deque = deque()

    def write(self, image: np.ndarray) -> None:
        while len(self.pending) >= 4:  # bound the images held in memory
            self.pending.popleft().result()
        self.pending.append(self.pool.submit(self.writer.write, image))
        self.frames += 1

    def close(self) -> None:
        """Finish the file; MmocapError naming the video's final path if it does not read back whole (full disk)."""
        try:
            while self.pending:
                self.pending.popleft().result()
        finally:
            self.pool.shutdown()
            self.writer.release()
        atomic.check_video(self.path, self.shown, self.frames)


def _write_mocap(path: Path, joints_mm: np.ndarray, skin_mm: np.ndarray, poses: np.ndarray) -> None:
    """The ground truth as a HumanEva/readc3d-style ``.mat`` (structure: docs/data.md)."""
    labels = list(MARKER_NAMES) + list(SKIN_MARKERS)
    parameter = np.zeros((1, 2), dtype=[("name", object), ("data", object)])
    parameter[0, 0] = (np.array(["LABELS"], dtype=object), np.array([labels], dtype=object))
    parameter[0, 1] = (np.array(["RATE"], dtype=object), np.array([[motion.MOCAP_RATE]]))
    group = np.zeros((1, 1), dtype=[("name", object), ("Parameter", object)])
    group[0, 0] = (np.array(["POINT"], dtype=object), parameter)
    buffer = io.BytesIO()
    scipy.io.savemat(buffer, {
        "Markers": np.concatenate([joints_mm, skin_mm], axis=1), "ParameterGroup": group,
        "VideoFrameRate": motion.MOCAP_RATE, "Poses": poses,
    }, do_compression=True)
    data = bytearray(buffer.getvalue())
    # The 116-byte text header carries a creation time: a fixed text keeps the bytes reproducible.
    data[:116] = b"MATLAB 5.0 MAT-file, written by mmocap (synthetic HumanEva-I ground truth)".ljust(116)
    atomic.write_bytes(path, bytes(data))


def _subject_setup(subject_dir: Path, settings: dict, force: bool) -> bool:
    """Refuse to mix settings in one subject folder (its calibration and backgrounds are shared) unless
    ``force`` wipes it. True when the folder already holds this seed's scene.

    Only a folder this generator made is ever written into or wiped: one carrying its marker
    (``synthetic.yaml``) and nothing but the files it writes (:data:`_GENERATED`).
    """
    info = subject_dir / "synthetic.yaml"
    if not info.is_file():
        if subject_dir.is_dir() and any(subject_dir.iterdir()):
            raise MmocapError("holds files that mmocap synth did not make (no synthetic.yaml); use another root, "
                              "nothing there is changed or deleted", source=subject_dir)
        return False
    try:
        recorded = yaml.safe_load(info.read_text(encoding="utf-8")) or {}
    except (OSError, yaml.YAMLError):
        recorded = {}
    if recorded == settings:
        return True
    if not force:
        shown = ", ".join(f"{key} {recorded.get(key)!r}" for key in settings)
        raise MmocapError(f"was generated with {shown}; use another root or force to regenerate the whole subject",
                          source=subject_dir)
    foreign = sorted(p.name for p in subject_dir.iterdir() if not _GENERATED.match(p.name))
    if foreign:
        raise MmocapError(f"holds {', '.join(foreign)}, which mmocap synth did not make; force deletes only what it "
                          "made: move them away or use another root", source=subject_dir)
    with atomic.os_errors(subject_dir, "delete the old synthetic subject"):
        shutil.rmtree(subject_dir)
    return False


def _threads() -> int:
    """Cameras rendered at once: the cores this process may use."""
    return len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else (os.cpu_count() or 1)


def _render_background(renderer: _CameraRenderer, path: Path, shown: Path, seed: int, subject: str) -> None:
    """One camera's background video: :data:`BACKGROUND_FRAMES` frames of the empty room, written
    to ``path`` (errors name ``shown``, its final place)."""
    cam = renderer.camera
    # One noise stream per camera, so that a background does not depend on the other cameras.
    rng = np.random.default_rng([seed, int(subject[1:]), 4242, RIG_CAMERAS.index(cam.name)])
    writer = _VideoWriter(path, cam, shown)
    try:
        for gain in _lighting(-30.0 + np.arange(BACKGROUND_FRAMES) / VIDEO_RATE, seed):
            writer.write(renderer.background(gain, rng.standard_normal((cam.height, cam.width), dtype=np.float32)))
    finally:
        writer.close()


def _render_frames(pool, renderers, paths, shown, mesh, poses, faces, albedo, gains, rng, progress) -> list[np.ndarray]:
    """Render and write every camera's video to ``paths`` (errors name ``shown``, their final
    places); returns the packed true silhouettes per camera, ``(F, H, ceil(W / 8)) uint8`` each
    (``np.packbits`` rows)."""
    writers = [_VideoWriter(path, r.camera, final) for path, final, r in zip(paths, shown, renderers)]
    n_frames = len(gains)
    masks = [np.zeros((n_frames, r.camera.height, (r.camera.width + 7) // 8), np.uint8) for r in renderers]
    def draw_noise():  # camera after camera, as one stream
        return [rng.standard_normal((r.camera.height, r.camera.width), dtype=np.float32) for r in renderers]

    # The next frame's noise is drawn (NumPy releases the GIL) while the cameras render this one.
    noise_thread = ThreadPoolExecutor(max_workers=1)
    next_noise = noise_thread.submit(draw_noise)
    try:
        for k in range(n_frames):
            noise = next_noise.result()
            if k + 1 < n_frames:
                next_noise = noise_thread.submit(draw_noise)
            pose = poses[MOCAP_START - 1 + int(MOCAP_SCALE * k)]
            vertices = mesh.pose(pose)
            normals = raster.vertex_normals(vertices, faces)
            shade = _AMBIENT + (1.0 - _AMBIENT) * np.clip(normals @ _LIGHT, 0.0, None)
            colors = (albedo * shade[:, None]).astype(np.float32)
            shadow = vertices - (vertices[:, 2:3] / _LIGHT[2]) * _LIGHT
            rendered = pool.map(_CameraRenderer.frame, renderers, repeat(vertices), repeat(shadow), repeat(faces),
                                repeat(colors), repeat(gains[k]), noise)
            for c, (image, mask) in enumerate(rendered):
                masks[c][k] = mask
                writers[c].write(image)
            if progress is not None:
                progress(1)
    finally:
        noise_thread.shutdown()
        for writer in writers:
            writer.close()
    return masks


def generate_sequence(root: str | Path, subject: str = "S1", action: str = "Walking", trial: int = 1,
                      n_frames: int = FULL_FRAMES, seed: int = 0, motion_bvh: str | Path | None = None, *,
                      cameras: Sequence[str] | None = None, image_scale: float = 1.0, force: bool = False,
                      realism: Realism = NO_REALISM,
                      progress: Callable[[int], None] | None = None) -> Path:
    """Render one synthetic sequence into ``root/<subject>/`` (HumanEva-I layout, docs/data.md).

    Parameters
    ----------
    root : path
        Dataset root; the sequence goes to ``root/<subject>/``.
    subject : {"S1", "S2", "S3"}
        Body measurements and clothes (:data:`SUBJECTS`).
    action : {"Walking", "Gestures"}
        The built-in motion; with ``motion_bvh`` it only names the files.
    trial : int
        Trial number in the file names.
    n_frames : int
        Video frames to render (60 Hz), frames 1-5 included (readers drop those).
    seed : int
        Seeds everything: the studio, rig jitter, motion variations, noise. Same seed, same bytes.
    motion_bvh : path, optional
        A BVH file to play instead of the built-in motion (:func:`mmocap.datasets.motion.bvh_motion`).
    cameras : sequence of str, optional
        A subset of ``C1 C2 C3 BW1 BW2 BW3 BW4`` (default all seven).
    image_scale : float
        Image size relative to 640 x 480 (tests use small images); intrinsics scale with it.
    force : bool
        Wipe a subject folder generated with another seed or image scale (only one this function
        made: it carries ``synthetic.yaml`` and nothing else, see :func:`_subject_setup`).
    realism : mmocap.datasets.realism.Realism
        The realism knobs (default all off): a subject that is not the tracker's template, a
        calibration with error. Recorded in ``synthetic.yaml`` and shared by the subject folder.
    progress : callable, optional
        Called with 1 after each rendered video frame.

    Returns
    -------
    Path
        ``root``, to pass to :func:`mmocap.datasets.humaneva.open_sequence`.
    """
    root = Path(root)
    if subject not in SUBJECTS:
        raise MmocapError(f"unknown subject {subject!r}; subjects are {', '.join(SUBJECTS)}", source="subject")
    if motion_bvh is None and action not in ACTIONS:
        raise MmocapError(f"unknown action {action!r}; actions are {', '.join(ACTIONS)} (or give a BVH file)", source="action")
    if isinstance(n_frames, bool) or not isinstance(n_frames, int | np.integer) or n_frames < 10:
        raise MmocapError(f"must be an integer >= 10, got {n_frames!r}", source="n_frames")
    style = SUBJECTS[subject]
    subject_dir = root / subject
    settings = {"seed": seed, "image_scale": float(image_scale), "format_version": FORMAT_VERSION, **realism.settings()}
    atomic.make_folder(root)
    scene_exists = _subject_setup(subject_dir, settings, force)
    complete_marker(subject_dir, action, trial).unlink(missing_ok=True)

    # Each knob draws from its own stream: turning one on leaves the other's draws as they were.
    if realism.subject_mismatch:
        shape_rng = np.random.default_rng([seed, int(subject[1:]), 31337])
        mesh, skin, told = mismatched_subject(style["measurements"], style["sleeves"], realism.subject_mismatch,
                                              shape_rng)
    else:
        mesh = skin = load_skinned_mesh(Subject.from_mapping(style["measurements"]))
        told = dict(style["measurements"])
    n_mocap = MOCAP_START + int(MOCAP_SCALE * (n_frames - 1)) + 8
    duration = (n_mocap - 1) / motion.MOCAP_RATE
    motion_seed = seed * 7919 + int(subject[1:]) * 101 + ACTIONS.index(action) * 13 + trial if action in ACTIONS else seed
    if motion_bvh is not None:
        poses = motion.bvh_motion(motion_bvh, mesh, duration, motion.MOCAP_RATE)
    else:
        make = motion.walking if action == "Walking" else motion.gestures
        poses = motion.place_on_floor(mesh, make(mesh, duration, motion.MOCAP_RATE, seed=motion_seed))
        motion.check_limits(poses, source=f"{subject} {action} motion")
    poses = poses[:n_mocap]

    rig = _rig(subject, seed, cameras, image_scale)
    told_rig, calibration_rms = rig, None
    if realism.calibration_error_px:
        told_rig, calibration_rms = perturbed_cameras(
            rig, realism.calibration_error_px, np.random.default_rng([seed, int(subject[1:]), 4711]))
    studio = _studio(1000 * seed + int(subject[1:]))
    faces = np.ascontiguousarray(mesh.faces, dtype=np.int32)
    albedo = _clothing(mesh, style, seed)
    rng = np.random.default_rng([seed, int(subject[1:]), trial, ACTIONS.index(action) if action in ACTIONS else 9])
    started = time.perf_counter()
    # A killed render leaves its hidden folder behind: temporary_folder removes those of dead processes.
    with atomic.temporary_folder(root, f"{subject}_{action}_{trial}") as tmp:
        out_dir = tmp / subject
        files = {cam.name: sequence_files(out_dir, action, trial, cam.name) for cam in rig}

        def final(path: Path) -> Path:  # where a file of the hidden folder ends up
            return subject_dir / path.relative_to(out_dir)

        if progress is not None:
            progress(0)  # every check passed: the caller may announce the render now
        with ThreadPoolExecutor(max_workers=_threads()) as pool:
            renderers = list(pool.map(lambda cam: _CameraRenderer(cam, studio), rig))
            for cam, told_cam in zip(rig, told_rig):
                write_humaneva_cal(told_cam, files[cam.name]["calibration"])
                if told_cam is not cam:  # the videos' own cameras, for checks; the tracker reads the other
                    true = files[cam.name]["calibration"]
                    write_humaneva_cal(cam, true.parent / "true" / true.name)
                atomic.write_text(files[cam.name]["sync"], f"1\n{MOCAP_START}\n{MOCAP_SCALE:.1f}\n")
            missing = [r for r in renderers  # the same settings render the same bytes
                       if not (scene_exists and final(files[r.camera.name]["background"]).is_file())]
            list(pool.map(lambda r: _render_background(r, files[r.camera.name]["background"],
                                                       final(files[r.camera.name]["background"]), seed, subject), missing))
            videos = [files[cam.name]["video"] for cam in rig]
            masks = _render_frames(pool, renderers, videos, [final(v) for v in videos], mesh, poses, faces, albedo,
                                   _lighting(np.arange(n_frames) / VIDEO_RATE, seed), rng, progress)
        for cam, mask in zip(rig, masks):
            write_true_masks(files[cam.name]["silhouettes"], np.arange(1, n_frames + 1), mask, cam.width)
        joints_mm = 1000.0 * mesh.markers(poses)
        skin_mm = 1000.0 * motion.skin_points(skin, poses, skin_marker_vertices(skin))
        (out_dir / "Mocap_Data").mkdir(parents=True, exist_ok=True)
        _write_mocap(out_dir / "Mocap_Data" / f"{action}_{trial}.mat", joints_mm, skin_mm, poses)
        atomic.write_text(out_dir / "subject.yaml", yaml.safe_dump(told, sort_keys=True))
        atomic.write_text(out_dir / "synthetic.yaml", yaml.safe_dump(settings))
        # The marker first: a move cut short leaves a folder that is known to be the generator's.
        for path in sorted((p for p in out_dir.rglob("*") if p.is_file()), key=lambda p: p.name != "synthetic.yaml"):
            target = subject_dir / path.relative_to(out_dir)
            atomic.make_folder(target.parent, source=target)
            with atomic.os_errors(target, "move into place"):
                os.replace(path, target)
    seconds = time.perf_counter() - started
    summary = {"subject": subject, "action": action, "trial": trial, "frames": n_frames, "seed": seed,
               "cameras": [cam.name for cam in rig], "image_size": [rig[0].width, rig[0].height],
               "bvh": None if motion_bvh is None else str(motion_bvh), "seconds": round(seconds, 1),
               "format_version": FORMAT_VERSION}
    if realism.active:
        summary["realism"] = {**realism.settings(), "subject_told": told, "calibration_rms_px": calibration_rms}
    atomic.write_text(complete_marker(subject_dir, action, trial), json.dumps(summary, indent=1) + "\n")
    return root


#: CPU seconds to render and encode one megapixel of video (frames and backgrounds) and to set up
#: a camera (its pixel rays and ray-cast room), from the measurement in docs/data.md (0.071 s/MP,
#: 0.22 s); and the bytes per pixel of the videos of these scenes (colour, grey).
RENDER_SECONDS_PER_MEGAPIXEL, SETUP_SECONDS_PER_CAMERA = 0.07, 0.22
BYTES_PER_PIXEL = {True: 1.55, False: 0.49}


def announcement(name: str, folder: Path, n_frames: int, cameras: Sequence[Camera] | None = None) -> str:
    """The line printed before a sequence is rendered: what, where, about how long and how big."""
    cameras = humaneva_like_rig() if cameras is None else cameras
    frames = n_frames + BACKGROUND_FRAMES
    pixels = sum(cam.width * cam.height for cam in cameras)
    seconds = (frames * pixels / 1e6 * RENDER_SECONDS_PER_MEGAPIXEL + len(cameras) * SETUP_SECONDS_PER_CAMERA) / _threads()
    size = frames * sum(cam.width * cam.height * BYTES_PER_PIXEL[cam.is_color] for cam in cameras)
    took = f"{seconds:.0f} s" if seconds < 90 else f"{seconds / 60:.0f} min"
    return (f"rendering the synthetic sequence {name} ({n_frames} frames, {len(cameras)} cameras at "
            f"{cameras[0].width}x{cameras[0].height}) into {folder}, once: about {took} on {_threads()} cores "
            f"and {size / 1e6:.0f} MB")


def sequence_root(root: str | Path, short: bool = False, realism: Realism = NO_REALISM) -> Path:
    """Where :func:`ensure_sequence` puts a built-in sequence: ``root``, ``root/short`` for short
    ones, and below that a folder per set of realism knobs (:meth:`Realism.folder_name`)."""
    root = Path(root) / "short" if short else Path(root)
    return root / realism.folder_name() if realism.active else root


def ensure_sequence(name: str, root: str | Path, short: bool = False, *, frames: int | None = None, seed: int = 0,
                    bvh: str | Path | None = None, force: bool = False, progress: bool = False,
                    realism: Realism = NO_REALISM) -> Path:
    """Generate built-in sequence ``name`` (e.g. ``"S1_Walking"``) under ``root`` unless it is complete.

    Full sequences go to ``root`` (:data:`FULL_FRAMES` frames), short ones (:data:`SHORT_FRAMES`
    frames, for tests) to ``root/short``, either below a folder per set of realism knobs when one
    is on (:func:`sequence_root`); trial 1, all seven cameras, 640 x 480. A sequence is
    complete when its marker file (written last) exists and records the same frame count, seed
    and BVH file; anything else (missing, interrupted, other settings, ``force``) is regenerated.

    Parameters
    ----------
    name : str
        One of :data:`BUILTIN_SEQUENCES`.
    root : path
    short : bool
    frames : int, optional
        Frame count instead of the default for ``short``.
    seed : int
    bvh : path, optional
        Play this BVH file instead of the built-in motion.
    force : bool
        Regenerate even if complete (wiping a subject folder made with another seed).
    progress : bool
        Show a tqdm progress bar while rendering.
    realism : mmocap.datasets.realism.Realism
        The realism knobs (:mod:`mmocap.datasets.realism`), all off by default.

    Returns
    -------
    Path
        The dataset root to pass to ``open_sequence(root, subject, action, 1)``.
    """
    if name not in BUILTIN_SEQUENCES:
        raise MmocapError(f"unknown built-in sequence {name!r}; built-ins are {', '.join(BUILTIN_SEQUENCES)}", source="name")
    subject, action = name.split("_")
    root = sequence_root(root, short, realism)
    n_frames = (SHORT_FRAMES if short else FULL_FRAMES) if frames is None else frames
    wanted = {"frames": n_frames, "seed": seed, "bvh": None if bvh is None else str(bvh)}
    marker = complete_marker(root / subject, action, 1)
    if marker.exists() and not force:
        try:
            recorded = json.loads(marker.read_text(encoding="utf-8"))
            if all(recorded.get(key) == value for key, value in wanted.items()):
                return root
        except (OSError, ValueError):
            pass
    bars = []

    def advance(frames: int) -> None:
        if not bars:  # opened at the first frame, so that a refusal before it prints only its error
            from tqdm import tqdm

            print(announcement(name, root / subject, n_frames), file=sys.stderr, flush=True)
            bars.append(tqdm(total=n_frames, unit="frame", desc=f"synth {name}", dynamic_ncols=True))
        bars[0].update(frames)

    from mmocap.locks import folder_lock

    try:
        with folder_lock(root, "--root"):  # one generator per root: two would write the same files
            return generate_sequence(root, subject, action, 1, n_frames, seed=seed, motion_bvh=bvh, force=force,
                                     realism=realism, progress=advance if progress else None)
    finally:
        for bar in bars:
            bar.close()
