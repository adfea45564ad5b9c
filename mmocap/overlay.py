"""Tracked-body overlays on the input videos (the paper's Fig. 5): videos per camera, a mosaic, PNGs.

Each camera image gets

- the outline of the body's silhouette as the tracker rasterises it (every front-facing vertex
  stamps a square patch whose side the kernels derive from Eq. 4), but projected **with** the lens
  distortion, so that it lies on the raw image rather than on the undistorted masks the tracker
  compares against;
- the skeleton: lines between the joint pivots (the subject's left in blue, right in red, the
  spine in yellow) and the 15 markers as white rings;
- the ground-truth joints as magenta dots where the frame has them;
- the camera name, and a caption ``frame N  error X mm`` (Eq. 8, from ``errors.csv``).

The run's ``run.json`` reopens its sequence and rebuilds the same body (vertex count, subject
measurements, sampling seed), so the overlay shows exactly the model that was fitted.

A render never replaces what it reads (the run's ``poses.csv``, ``errors.csv``, ``run.json`` and
its sequence's files), and camera names, which name its files, must be plain names
(:func:`mmocap.config_input.check_path_name`).
"""

from __future__ import annotations

import contextlib
import math
from pathlib import Path

import cv2
import numpy as np

from mmocap import atomic
from mmocap.body_image import silhouettes
from mmocap.errors import MmocapError

CONTAINERS = {"mp4": "mp4v", "avi": "MJPG"}
DEFAULT_FPS = 60.0
FPS_RANGE = (0.1, 1000.0)
"""Video frame rates (Hz) a render takes; MJPG AVIs above 600 Hz and MP4s above 65,535 Hz do not read back."""
# Colours are BGR. The skeleton's segments by side, from the joint names' first letter.
_OUTLINE = (60, 255, 60)
_LEFT, _RIGHT, _CENTRE = (255, 150, 30), (40, 40, 255), (0, 230, 255)
_MARKER, _TRUTH = (255, 255, 255), (255, 0, 255)


def _bgr(image: np.ndarray) -> np.ndarray:
    image = np.asarray(image)
    if image.ndim == 2:
        return cv2.cvtColor(image, cv2.COLOR_GRAY2BGR)
    return image.copy()


def _pixel(point) -> tuple[int, int] | None:
    if not np.all(np.isfinite(point)) or np.any(np.abs(point) > 1e5):
        return None
    return round(point[0]), round(point[1])


def draw_body(image: np.ndarray, body, camera, pose: np.ndarray, mask: np.ndarray, truth: np.ndarray | None = None) -> np.ndarray:
    """Draw one camera's overlay: silhouette outline, skeleton, markers, ground truth.

    Parameters
    ----------
    image : (H, W, 3) or (H, W) uint8
        The camera's raw frame (BGR or grey); not modified.
    body : BodyModel
    camera : Camera
    pose : (51,) float64
    mask : (H, W) bool
        The pose's silhouette in this camera (:func:`silhouettes`).
    truth : (15, 3) float64, optional
        Ground-truth joints (metres, NaN where unknown).

    Returns
    -------
    (H, W, 3) uint8
        A BGR copy with the overlay.
    """
    from mmocap.skeleton import JOINTS, PARENTS, forward_kinematics

    out = _bgr(image)
    if out.shape[:2] != (camera.height, camera.width):
        raise MmocapError(
            f"image is {out.shape[1]}x{out.shape[0]}, camera {camera.width}x{camera.height}", source=f"camera {camera.name}"
        )
    thick = max(1, round(camera.width / 400))
    transforms = forward_kinematics(pose[None], body.offsets, body.frames)[0]
    contours, _ = cv2.findContours(mask.astype(np.uint8), cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_NONE)
    cv2.drawContours(out, contours, -1, _OUTLINE, thick, cv2.LINE_AA)

    pivots = camera.project(transforms[:, :3, 3])
    for j, parent in enumerate(PARENTS):
        a, b = _pixel(pivots[j]), _pixel(pivots[parent]) if parent >= 0 else None
        if a is None or b is None:
            continue
        colour = _LEFT if JOINTS[j].startswith("L") else _RIGHT if JOINTS[j].startswith("R") else _CENTRE
        cv2.line(out, a, b, colour, thick + 1, cv2.LINE_AA)
    for point in camera.project(body.markers(pose)):
        if (p := _pixel(point)) is not None:
            cv2.circle(out, p, thick + 2, _MARKER, 1, cv2.LINE_AA)
    if truth is not None:
        known = np.all(np.isfinite(truth), axis=1)
        if known.any():
            for point in camera.project(truth[known]):
                if (p := _pixel(point)) is not None:
                    cv2.circle(out, p, thick + 2, (0, 0, 0), -1, cv2.LINE_AA)
                    cv2.circle(out, p, thick + 1, _TRUTH, -1, cv2.LINE_AA)
    return out


def put_label(image: np.ndarray, text: str, corner: str = "left") -> None:
    """Write ``text`` in white on a translucent dark box in the top-left or top-right corner, in place."""
    scale = max(0.45, image.shape[1] / 1100.0)
    thickness = max(1, round(scale * 1.6))
    (width, height), baseline = cv2.getTextSize(text, cv2.FONT_HERSHEY_SIMPLEX, scale, thickness)
    pad = max(3, round(5 * scale))
    x0 = 0 if corner == "left" else image.shape[1] - width - 2 * pad
    box = image[: height + baseline + 2 * pad, x0 : x0 + width + 2 * pad]
    box[:] = (0.45 * box).astype(np.uint8)  # darken rather than hide what is under the label
    origin = (x0 + pad, pad + height)
    cv2.putText(image, text, origin, cv2.FONT_HERSHEY_SIMPLEX, scale, (255, 255, 255), thickness, cv2.LINE_AA)


def caption(frame: int, error_mm: float | None) -> str:
    """``"frame 12  error 43.1 mm"``, or ``"frame 12  error n/a"`` without ground truth."""
    error = "n/a" if error_mm is None or not np.isfinite(error_mm) else f"{error_mm:.1f} mm"
    return f"frame {frame}  error {error}"


def tile(images: list[np.ndarray], columns: int | None = None) -> np.ndarray:
    """A grid of BGR images (``ceil(sqrt(n))`` columns by default), each in the top-left corner of a
    cell as large as the largest image, black where empty."""
    columns = math.ceil(math.sqrt(len(images))) if columns is None else columns
    rows = math.ceil(len(images) / columns)
    height, width = max(image.shape[0] for image in images), max(image.shape[1] for image in images)
    grid = np.zeros((rows * height, columns * width, 3), dtype=np.uint8)
    for i, image in enumerate(images):
        r, c = divmod(i, columns)
        grid[r * height : r * height + image.shape[0], c * width : c * width + image.shape[1]] = image
    return grid


def compose(images, cameras, body, pose, truth, text: str, scale: float, mosaic: bool, scene=None) -> list[np.ndarray]:
    """The output images of one frame: one per camera, or a single mosaic, each captioned.

    ``scene`` is ``kernels.base.Scene.from_body(body, cameras)``, built once per run by the caller.
    """
    tiles = []
    masks = silhouettes(body, cameras, pose, scene)
    for image, camera, mask in zip(images, cameras, masks):
        drawn = draw_body(image, body, camera, pose, mask[: camera.height, : camera.width], truth)
        if scale != 1.0:
            drawn = cv2.resize(drawn, (round(camera.width * scale), round(camera.height * scale)), interpolation=cv2.INTER_AREA)
        put_label(drawn, camera.name, "right")
        tiles.append(drawn)
    outputs = [tile(tiles)] if mosaic else tiles
    for output in outputs:
        put_label(output, text, "left")
    return outputs


def _check_outputs(out: Path, labels: list[str], container: str | None, png_frames: list[int], inputs: list) -> None:
    """MmocapError naming ``--out`` (or the camera) before any work, unless every file of the
    render can be written there without replacing one of ``inputs`` (None: a sequence in memory)."""
    from mmocap.config_input import check_path_name

    for label in labels:
        try:
            check_path_name(label, "camera")
        except ValueError as error:
            raise MmocapError(f"{error}; its files cannot be named after it", source=out) from None
    names = [f"{label}.{container}" for label in labels] if container else []
    names += [f"frame_{frame:06d}_{label}.png" for frame in png_frames for label in labels]
    for name in names:
        atomic.check_not_input(atomic.check_target(out / name, source="--out"), [item for item in inputs if item is not None],
                               source="--out")


def _video_writer(path: Path, container: str, fps: float, size: tuple[int, int]):
    writer = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*CONTAINERS[container]), fps, size)
    if not writer.isOpened():
        other = "avi" if container == "mp4" else "mp4"
        raise MmocapError(
            f"OpenCV cannot write {container} ({CONTAINERS[container]}) video here; try --format {other}", source=path
        )
    return writer


def render_run(folder: str | Path, out: str | Path | None = None, *, frames: list[int] | None = None,
               video: bool | None = None, mosaic: bool = False, cameras: list[str] | None = None,
               container: str = "mp4", scale: float | None = None, fps: float = DEFAULT_FPS,
               progress: bool = False, sequence=None, body=None) -> list[Path]:
    """Render a run's overlays to videos and/or PNGs.

    Parameters
    ----------
    folder : str or Path
        The run folder (``poses.csv``, ``errors.csv``, ``run.json``).
    out : path, optional
        Output folder; default ``<folder>/render``.
    frames : list of int, optional
        Video frame numbers to write as PNGs (``frame_<N>_<camera>.png``, or ``_mosaic``).
    video : bool, optional
        Write the video(s) (``<camera>.<container>`` or ``mosaic.<container>``) of every tracked
        frame; default: only when no ``frames`` are asked for.
    mosaic : bool
        One image of all cameras per frame instead of one per camera.
    cameras : list of str, optional
        Camera names to draw; all of the run's by default.
    container : {"mp4", "avi"}
        MP4 with ``mp4v`` or AVI with ``MJPG``.
    scale : float, optional
        Resize factor of each camera image; default 1, or 0.5 in a mosaic.
    fps : float
        Video frame rate.
    progress : bool
        Show a progress bar.
    sequence, body : optional
        The run's sequence and body; reopened from ``run.json`` when omitted.

    Returns
    -------
    list of Path
        Files written, each whole (temporary name, then renamed) or not at all.
    """
    from mmocap.export import check_rate
    from mmocap.inputs import open_run
    from mmocap.kernels.base import Scene
    from mmocap.run_folder import ERRORS_CSV, POSES_CSV, RUN_JSON, read_errors, read_poses

    if container not in CONTAINERS:
        raise MmocapError(f"unknown video format {container!r}; choose one of {', '.join(CONTAINERS)}", source="--format")
    scale = (0.5 if mosaic else 1.0) if scale is None else scale
    if not 0.05 <= scale <= 4.0:
        raise MmocapError(f"must be within 0.05..4, got {scale}", source="--scale")
    fps = check_rate(fps, "--fps", FPS_RANGE)
    folder = Path(folder)
    from mmocap.locks import check_not_written

    check_not_written(folder, "render")
    run = read_poses(folder)
    pose_of = {int(f): pose for f, pose in zip(run.frames, run.poses)}
    png_frames = sorted(set(frames or []))
    missing = [f for f in png_frames if f not in pose_of]
    if missing:
        raise MmocapError(
            f"frame(s) {', '.join(map(str, missing))} not tracked; the run has frames {run.frames[0]}..{run.frames[-1]}",
            source="--frames",
        )
    video = not png_frames if video is None else video
    if not video and not png_frames:
        raise MmocapError("nothing to render: give --frames, or allow the video", source="render")
    if sequence is None or body is None:
        inputs = open_run(folder, progress=progress)
        sequence, body = inputs.sequence, inputs.body
    errors = read_errors(folder)
    error_of = {} if errors is None else dict(zip(errors.frames.tolist(), errors.error_mm))
    index_of = {int(f): i for i, f in enumerate(sequence.frames)}
    views_rig = sequence.rig.select(cameras, source="--cameras")
    chosen = [sequence.rig.index(name) for name in views_rig.names]
    views = list(views_rig)
    scene = Scene.from_body(body, list(views_rig.on_canvas()))
    out = folder / "render" if out is None else Path(out)
    labels = ["mosaic"] if mosaic else [cam.name for cam in views]
    _check_outputs(out, labels, container if video else None, png_frames,
                   [folder / name for name in (POSES_CSV, ERRORS_CSV, RUN_JSON)] + [sequence.data_folder])
    first, last = (int(run.frames[0]), int(run.frames[-1])) if video else (png_frames[0], png_frames[-1])
    written: list[Path] = []

    with contextlib.ExitStack() as stack:
        writers, temps, paths = [], [], []
        if video:
            sizes = [(round(cam.width * scale), round(cam.height * scale)) for cam in views]
            if mosaic:
                columns = math.ceil(math.sqrt(len(views)))
                cell = max(width for width, _ in sizes), max(height for _, height in sizes)
                sizes = [(columns * cell[0], math.ceil(len(views) / columns) * cell[1])]
            paths = [out / f"{label}.{container}" for label in labels]
            temps = [stack.enter_context(atomic.atomic_path(path)) for path in paths]
            writers = [_video_writer(tmp, container, fps, size) for tmp, size in zip(temps, sizes)]
            # Registered after the renames, so it runs first: each file is closed before it is renamed.
            stack.callback(lambda: [writer.release() for writer in writers])
        bar = None
        if progress:
            from tqdm import tqdm

            bar = stack.enter_context(tqdm(total=len([f for f in pose_of if first <= f <= last]), unit="frame", desc="render"))
        done = set()
        for frame, images in sequence.iter_images(first, last):
            frame = int(frame)
            if frame not in pose_of:
                continue
            index = index_of.get(frame)
            truth = sequence.joints[index] if index is not None and sequence.valid[index] else None
            text = caption(frame, error_of.get(frame))
            outputs = compose([images[i] for i in chosen], views, body, pose_of[frame], truth, text, scale, mosaic, scene)
            for writer, image in zip(writers, outputs):
                writer.write(image)
            if frame in png_frames:
                for label, image in zip(labels, outputs):
                    path = out / f"frame_{frame:06d}_{label}.png"
                    ok, encoded = cv2.imencode(".png", image)
                    if not ok:
                        raise MmocapError("PNG encoding failed", source=path)
                    atomic.write_bytes(path, encoded.tobytes())
                    written.append(path)
            done.add(frame)
            if bar is not None:
                bar.update(1)
        not_seen = [f for f in png_frames if f not in done]
        if not_seen or not done:
            raise MmocapError(
                f"the sequence gave no images for frame(s) {', '.join(map(str, not_seen or [first]))}", source=folder
            )
        for writer, tmp, path in zip(writers, temps, paths):  # OpenCV reports no write error: read the count back
            writer.release()
            atomic.check_video(tmp, path, len(done))
    if video:
        written = [out / f"{label}.{container}" for label in labels] + written
    return written
