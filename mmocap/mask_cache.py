"""The masks of a sequence, computed once: a bit-packed cache on disk, and the frames the tracker reads.

A camera's masks depend only on its video, its background video, its calibration (the
undistortion), the background settings and the code that makes them, so they are computed once
and kept under ``<folder>/<sequence name>/<camera>-<key>/``, where ``key`` is a digest of all of
those (:func:`camera_key`). ``track``, every ``sweep`` run and ``mmocap masks`` read the same
cache; the first user fills it, on threads across frames and cameras (the Horprasert kernels,
OpenCV's decoding and clean-up release the GIL), later ones only read.

Each folder holds chunk files ``<first video index>.masks`` of :data:`CHUNK` video frames, each
written whole (a temporary file, then a rename): a killed fill leaves whole chunks and missing
ones, and the next user computes only the missing ones. A chunk file is ``MAGIC``, a uint32
(little-endian) header length, a JSON header (format, camera key, first index, count, height,
width, row bytes and the SHA-256 of the payload) and the payload: the zlib-compressed
``(count, H, row_bytes) uint8`` mask rows in the layout of :func:`mmocap.kernels.base.pack_bits`
(column ``x`` is bit ``x % 8`` of byte ``x // 8``, little-endian bit order, rows padded to whole
64-bit words with zeros). A file whose header or digest does not match is recomputed, never used.

The tracker hands a cached frame's rows to the fitness evaluators as they are
(:meth:`SequenceMasks.iter_packed`, ``FitnessEvaluator.set_packed_masks``): the strategies that
count in packed words read them without unpacking and repacking; :meth:`SequenceMasks.iter_masks`
unpacks them for users of ``(C, H, W)`` masks.
"""

from __future__ import annotations

import contextlib
import errno
import hashlib
import json
import os
import sys
import threading
import zlib
from collections.abc import Callable, Iterator
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import cv2
import numpy as np

from mmocap import atomic
from mmocap.background import HIDDEN_NOISE
from mmocap.errors import MmocapError

#: Video frames per chunk file: small enough that a short run fills little more than it needs,
#: large enough that a 300-frame sequence is a few dozen files.
CHUNK = 32
MAGIC = b"MMOCAP-MASKS\n"
CACHE_FORMAT = 1
def _code_digest() -> str:
    """Digest of the code that makes the masks (a changed algorithm never reads old masks)."""
    from mmocap import background, body_image, camera, keypoints, plate, silhouette
    from mmocap.datasets import recording  # its subject region gates the masks

    digest = hashlib.sha256(cv2.__version__.encode())
    for module in (background, body_image, camera, keypoints, plate, silhouette, recording):
        digest.update(Path(module.__file__).read_bytes())
    return digest.hexdigest()


def camera_key(sequence, camera: int, settings, undistort: bool = True) -> str:
    """The cache key of one camera's masks: a digest of everything they depend on.

    Parameters
    ----------
    sequence : mmocap.datasets.video.VideoSequence
        Its :meth:`~mmocap.datasets.video.VideoSequence.cache_record` names the camera's inputs
        (videos, plates, calibration, keypoints: by content).
    camera : int
        Index into ``sequence.cameras``.
    settings : mmocap.config.BackgroundConfig
    undistort : bool
        Masks undistorted into the pinhole image (the tracker's) or raw.

    Returns
    -------
    str
        24 hex digits.
    """
    cam = sequence.cameras[camera]
    record = {
        "format": CACHE_FORMAT,
        "camera": cam.name,
        "inputs": sequence.cache_record(camera),
        "image": [cam.width, cam.height, cam.is_color],
        "canvas": list(sequence.rig.canvas),
        "settings": {"detection_rate": settings.detection_rate, "background_frames": settings.background_frames,
                     "erode": settings.erode, "grey_shadows": settings.grey_shadows,
                     "thresholds": settings.per_camera.get(cam.name, {}), "undistort": bool(undistort)},
        "code": _code_digest(),
    }
    if getattr(settings, "hull_prior", False):  # only when on: the caches made before the key stay valid
        record["settings"]["hull_prior"] = True
    if getattr(settings, "floor_transfer", False) and not sequence.has_plate(camera):  # likewise, where it is used
        record["settings"]["floor_transfer"] = True
    if getattr(settings, "core_prior", False) and not sequence.has_plate(camera) and getattr(sequence, "keypoints", None) is None:
        record["settings"]["core_prior"] = True  # likewise, where it is used: the keypoint-free prior
    hidden_noise = getattr(settings, "hidden_noise", HIDDEN_NOISE)
    if hidden_noise != HIDDEN_NOISE and not sequence.has_plate(camera):  # likewise: only where it is used, away
        record["settings"]["hidden_noise"] = hidden_noise  # from the tolerance of the caches made before the key
    tracked = getattr(sequence, "tracked_body", None)
    if tracked is not None:  # the plate-free background's prior: a first pass's bodies
        record["tracked_body"] = tracked.digest
    return hashlib.sha256(json.dumps(record, sort_keys=True).encode()).hexdigest()[:24]


def pack_rows(masks: np.ndarray) -> np.ndarray:
    """``(N, H, W)`` bool masks -> ``(N, H, row_bytes) uint8`` rows in the CPU kernels' bit layout."""
    from mmocap.kernels.base import pack_bits

    return pack_bits(np.ascontiguousarray(masks, dtype=np.uint8)).view(np.uint8)


def unpack_rows(rows: np.ndarray, width: int) -> np.ndarray:
    """Inverse of :func:`pack_rows`: ``(..., H, row_bytes) uint8`` -> ``(..., H, width)`` bool."""
    return np.unpackbits(rows, axis=-1, count=width, bitorder="little").view(bool)


class CacheWriteError(Exception):
    """The cache folder cannot take a file (read-only, full, I/O error); the message is one line."""


class SequenceMasks:
    """The masks of one sequence's cameras: cached chunks, filled on demand, or computed per frame.

    Parameters
    ----------
    sequence : mmocap.datasets.video.VideoSequence
    settings : mmocap.config.BackgroundConfig
    folder : path or None
        The cache folder (:func:`mmocap.inputs.mask_cache_folder`); None computes every frame's
        masks and keeps nothing.
    undistort : bool
        Undistorted masks (the tracker's) or raw ones.
    note : callable
        Takes the one-line notes (a cache that cannot be written); default: print to stderr.
    """

    def __init__(self, sequence, settings, folder: str | Path | None, *, undistort: bool = True,
                 note: Callable[[str], None] | None = None):
        from mmocap.silhouette import check_overrides

        check_overrides(sequence.rig, settings)
        self.sequence, self.settings, self.undistort = sequence, settings, bool(undistort)
        self.note = note or (lambda message: print(message, file=sys.stderr, flush=True))
        # Every camera's masks on the kernels' canvas (mmocap.camera.CameraRig.canvas).
        self.height, self.width = sequence.rig.canvas
        self.keys = None
        self.folders: list[Path] | None = None
        if folder is not None:
            self.keys = [camera_key(sequence, c, settings, undistort) for c in range(len(sequence.cameras))]
            base = Path(folder) / sequence.name
            self.folders = [base / f"{cam.name}-{key}" for cam, key in zip(sequence.cameras, self.keys)]
        self._extractors: dict[int, object] = {}
        self._locks = [threading.Lock() for _ in sequence.cameras]  # cameras fit at once on the fill's threads
        self._chunks: dict[int, tuple[int, np.ndarray]] = {}  # camera -> (first, rows) last read

    @property
    def cached(self) -> bool:
        """Whether masks come from (and go to) the cache folder."""
        return self.folders is not None

    # -- the chunk files ----------------------------------------------------------------------------

    def _chunk_count(self, camera: int, first: int) -> int:
        return int(min(CHUNK, self.sequence.video_length(camera) - first))

    def _chunk_path(self, camera: int, first: int) -> Path:
        return self.folders[camera] / f"{first:06d}.masks"

    def _read_chunk(self, camera: int, first: int) -> np.ndarray | None:
        """The chunk's ``(count, H, row_bytes) uint8`` rows, or None if missing, foreign or corrupt."""
        try:
            data = self._chunk_path(camera, first).read_bytes()
        except OSError:
            return None
        from mmocap.kernels.base import packed_row_bytes

        count = self._chunk_count(camera, first)
        row_bytes = packed_row_bytes(self.width)
        try:
            if not data.startswith(MAGIC):
                return None
            start = len(MAGIC) + 4
            length = int.from_bytes(data[len(MAGIC) : start], "little")
            header = json.loads(data[start : start + length])
            payload = data[start + length :]
            expected = {"format": CACHE_FORMAT, "key": self.keys[camera], "first": first, "count": count,
                        "height": self.height, "width": self.width, "row_bytes": row_bytes}
            if any(header.get(k) != v for k, v in expected.items()):
                return None
            if header.get("sha256") != hashlib.sha256(payload).hexdigest():
                return None
            rows = np.frombuffer(zlib.decompress(payload), dtype=np.uint8)
            return rows.reshape(count, self.height, row_bytes)
        except (ValueError, TypeError, AttributeError, zlib.error):
            return None

    def _write_chunk(self, camera: int, first: int, rows: np.ndarray) -> None:
        payload = zlib.compress(np.ascontiguousarray(rows).tobytes(), 1)
        header = json.dumps({
            "format": CACHE_FORMAT, "key": self.keys[camera], "camera": self.sequence.cameras[camera].name,
            "first": first, "count": int(rows.shape[0]), "height": self.height, "width": self.width,
            "row_bytes": int(rows.shape[2]), "sha256": hashlib.sha256(payload).hexdigest(),
        }).encode()
        path = self._chunk_path(camera, first)
        try:
            path.parent.mkdir(parents=True, exist_ok=True)
            with atomic.atomic_path(path) as tmp:
                tmp.write_bytes(MAGIC + len(header).to_bytes(4, "little") + header + payload)
        except (OSError, atomic.OSFailure) as error:
            described = error.reason if isinstance(error, atomic.OSFailure) else atomic.describe(error)
            reason = "the disk is full" if error.errno == errno.ENOSPC else described
            folder = self.folders[camera].parent
            raise CacheWriteError(f"mask cache: cannot write {folder} ({reason}); going on without a cache") from None

    def _chunks_of(self, frames: np.ndarray) -> list[tuple[int, int]]:
        """``(camera, first video index)`` of every chunk holding one of ``frames`` (frame numbers)."""
        chunks = []
        for c in range(len(self.sequence.cameras)):
            indices = np.array([self.sequence.video_index(c, int(frame)) for frame in frames], dtype=np.int64)
            chunks += [(c, int(k) * CHUNK) for k in np.unique(indices // CHUNK)]
        return chunks

    def missing(self, frames: np.ndarray) -> list[tuple[int, int]]:
        """The chunks of ``frames`` that are not (validly) in the cache."""
        if not self.cached:
            return []
        return [(c, first) for c, first in self._chunks_of(frames) if self._read_chunk(c, first) is None]

    # -- computing masks ----------------------------------------------------------------------------

    def extractor(self, camera: int):
        """The camera's :func:`mmocap.silhouette.camera_extractor`, fitted once (thread-safe)."""
        from mmocap.silhouette import camera_extractor

        with self._locks[camera]:
            if camera not in self._extractors:
                self._extractors[camera] = camera_extractor(self.sequence, camera, self.settings, undistort=self.undistort)
            return self._extractors[camera]

    def _compute_chunks(self, camera: int, firsts: list[int]) -> Iterator[tuple[int, np.ndarray]]:
        """Decode and mask consecutive chunks of one camera's video, yielding ``(first, (count, H,
        row_bytes) uint8 rows)`` one chunk at a time, the video read straight through."""
        extractor = self.extractor(camera)
        images = self.sequence.read_video(camera, firsts[0])
        try:
            for first in firsts:
                count = self._chunk_count(camera, first)
                masks = np.zeros((count, self.height, self.width), dtype=bool)
                for i in range(count):
                    frame = self.sequence.frame_number(camera, first + i)
                    mask = extractor(next(images), self.sequence.subject_region(camera, frame))
                    masks[i, : mask.shape[0], : mask.shape[1]] = mask
                yield first, pack_rows(masks)
        finally:
            images.close()

    def _runs(self, todo: list[tuple[int, int]], workers: int) -> list[tuple[int, list[int]]]:
        """Missing chunks as ``(camera, consecutive firsts)`` tasks: one straight read per run, split
        so that there are at least two tasks per worker where the chunks allow."""
        longest = max(1, -(-len(todo) // (2 * workers)))
        runs: list[tuple[int, list[int]]] = []
        for camera, first in sorted(todo):
            if runs and runs[-1][0] == camera and runs[-1][1][-1] + CHUNK == first and len(runs[-1][1]) < longest:
                runs[-1][1].append(first)
            else:
                runs.append((camera, [first]))
        return runs

    def fill(self, frames: np.ndarray, workers: int | None = None, progress: bool = False) -> bool:
        """Compute and store the missing chunks of ``frames`` (frame numbers) on ``workers`` threads.

        Returns True when the cache holds them all; False (after one note) when the cache folder
        cannot be written, and the cache is then off for this object.
        """
        todo = self.missing(frames)
        if not todo:
            return self.cached
        workers = max(1, min(workers or len(os.sched_getaffinity(0)), len(todo)))
        bar = None
        if progress:
            from tqdm import tqdm

            cameras = len({c for c, _ in todo})
            bar = tqdm(total=len(todo), unit="chunk", dynamic_ncols=True,
                       desc=f"masks {self.sequence.name} ({cameras} cameras) -> {self.folders[0].parent}")

        def run(task):
            camera, firsts = task
            for first, rows in self._compute_chunks(camera, firsts):
                self._write_chunk(camera, first, rows)  # each chunk whole as soon as it is made
                if bar is not None:
                    bar.update(1)

        try:
            with ThreadPoolExecutor(max_workers=workers) as pool:
                futures = [pool.submit(run, task) for task in self._runs(todo, workers)]
                try:
                    for future in futures:
                        future.result()
                except BaseException:
                    for future in futures:
                        future.cancel()
                    raise
        except CacheWriteError as error:
            self.note(str(error))
            self.folders = self.keys = None
            return False
        finally:
            if bar is not None:
                bar.close()
        return True

    # -- reading frames -----------------------------------------------------------------------------

    def _cached_rows(self, frame: int) -> np.ndarray:
        """The frame's ``(C, H, row_bytes) uint8`` rows, from the chunks read last or read now."""
        rows = []
        for c in range(len(self.sequence.cameras)):
            index = self.sequence.video_index(c, frame)
            first = index // CHUNK * CHUNK
            held = self._chunks.get(c)
            if held is None or held[0] != first:
                chunk = self._read_chunk(c, first)
                if chunk is None:
                    chunk = next(self._compute_chunks(c, [first]))[1]  # removed or spoilt since the fill
                held = self._chunks[c] = (first, chunk)
            rows.append(held[1][index - first])
        return np.stack(rows)

    def iter_masks(self, first: int, last: int) -> Iterator[tuple[int, np.ndarray]]:
        """Yield ``(frame number, (C, H, W) bool masks)`` for frames ``first..last`` (inclusive).

        Cached: read from the chunks (call :meth:`fill` first, or chunks are computed as they are
        met). Not cached: each frame's videos decoded and masked.
        """
        if self.cached:
            for frame in range(int(first), int(last) + 1):
                yield frame, unpack_rows(self._cached_rows(frame), self.width)
            return
        extractors = [self.extractor(c) for c in range(len(self.sequence.cameras))]
        for frame, images in self.sequence.iter_images(first, last):
            masks = np.zeros((len(extractors), self.height, self.width), dtype=bool)
            for c, (extractor, image) in enumerate(zip(extractors, images)):
                mask = extractor(image, self.sequence.subject_region(c, frame))
                masks[c, : mask.shape[0], : mask.shape[1]] = mask
            yield frame, masks

    def iter_packed(self, first: int, last: int) -> Iterator[tuple[int, np.ndarray]]:
        """Yield ``(frame number, (C, H, row_bytes) uint8 rows)`` for frames ``first..last`` (inclusive).

        The rows of :func:`pack_rows`, for ``FitnessEvaluator.set_packed_masks``: cached, the
        chunks' rows as they are read; not cached, each frame's masks packed once.
        """
        if self.cached:
            for frame in range(int(first), int(last) + 1):
                yield frame, self._cached_rows(frame)
            return
        for frame, masks in self.iter_masks(first, last):
            yield frame, pack_rows(masks)


def write_mask_files(masks: SequenceMasks, out: str | Path, frames: list[int], png: bool = True,
                     progress: bool = True) -> int:
    """Write a sequence's masks (white = foreground) for a look: what ``mmocap masks`` does.

    Parameters
    ----------
    masks : SequenceMasks
        From :func:`mmocap.inputs.open_masks`; its cache (if on) is filled for ``frames`` first.
    out : path
        Folder for ``<stem>_(<camera>)_<frame>.png`` files, or one ``<stem>_(<camera>)_mask.avi``
        video per camera (lossless ``MPNG``); ``<stem>`` is the sequence's ``file_stem``
        (``<Action>_<trial>`` in the HumanEva layout, a recording's name).
    frames : list of int
        Sorted usable frame numbers.
    png : bool
        PNGs, or videos.

    Returns
    -------
    int
        Files written.
    """
    out = Path(out)
    sequence = masks.sequence
    stem = sequence.file_stem
    masks.fill(np.asarray(frames), progress=progress)
    wanted = set(frames)
    written = 0
    with contextlib.ExitStack() as stack:  # videos: released, then renamed into place (or removed on error)
        writers, videos = [], []
        if not png:
            for cam in sequence.cameras:
                target = out / f"{stem}_({cam.name})_mask.avi"
                tmp = stack.enter_context(atomic.atomic_path(target))
                writer = cv2.VideoWriter(str(tmp), cv2.VideoWriter_fourcc(*"MPNG"), 60.0, (cam.width, cam.height), False)
                stack.callback(writer.release)
                if not writer.isOpened():
                    raise MmocapError("OpenCV cannot write the mask video", source=target)
                writers.append(writer)
                videos.append((tmp, target))
                written += 1
        bar = None
        if progress:
            from tqdm import tqdm

            bar = stack.enter_context(tqdm(total=len(frames), unit="frame", desc=f"masks {sequence.name}", dynamic_ncols=True))
        for number, frame_masks in masks.iter_masks(frames[0], frames[-1]):
            if number not in wanted:
                continue
            for c, cam in enumerate(sequence.cameras):
                image = frame_masks[c, : cam.height, : cam.width].view(np.uint8) * np.uint8(255)
                if png:
                    target = out / f"{stem}_({cam.name})_{number:05d}.png"
                    ok, encoded = cv2.imencode(".png", image)  # imwrite would not report a short write
                    if not ok:
                        raise MmocapError("PNG encoding failed", source=target)
                    atomic.write_bytes(target, encoded.tobytes())
                    written += 1
                else:
                    writers[c].write(image)
            if bar is not None:
                bar.update(1)
        for writer, (tmp, target) in zip(writers, videos):  # OpenCV reports no write error: read the count back
            writer.release()
            atomic.check_video(tmp, target, len(frames))
    return written
