"""Silhouettes: one camera's raw frames -> the clean, undistorted foreground masks the tracker sees.

:class:`MaskExtractor` classifies a frame with a fitted :class:`mmocap.background.HorprasertModel`,
removes grey cameras' textured cast shadows, cleans up (open/close, small components, an optional
erosion), keeps only the foreground near the subject when told where the subject is, and
undistorts into the camera's pinhole image. :func:`camera_extractor` is the one recipe that turns a
sequence and its ``background`` settings into the tracker's extractors: the camera's empty-scene
plate when the sequence has one, else a background estimated from the recording itself
(:mod:`mmocap.plate`).
"""

from __future__ import annotations

import math

import cv2
import numpy as np

from mmocap.background import COLOR_THRESHOLDS, GREY_THRESHOLDS, HorprasertModel
from mmocap.camera import Camera, remap_mask
from mmocap.errors import MmocapError


def clean_mask(mask: np.ndarray, kernel_size: int = 3, min_area: int = 0, fill_holes: bool = False,
               erode: int = 0) -> np.ndarray:
    """Morphological clean-up of a foreground mask.

    Parameters
    ----------
    mask : (H, W) bool or uint8
        Raw foreground.
    kernel_size : int
        Side of the elliptical kernel of an opening (removes specks) then a closing (bridges
        cracks); 1 or less skips both.
    min_area : int
        Connected components (8-connected) with fewer pixels are removed.
    fill_holes : bool
        Fill background regions that do not touch the image border.
    erode : int
        Pixels peeled off the silhouette's border last (3x3 cross per pixel): optical blur and
        demosaicing leave a halo about one pixel wide around the person that the per-pixel test
        counts as foreground.

    Returns
    -------
    (H, W) bool
    """
    mask = np.asarray(mask)
    if mask.ndim != 2:
        raise MmocapError(f"must be a (H, W) mask, got shape {mask.shape}", source="mask")
    out = (mask != 0).view(np.uint8)
    if kernel_size > 1:
        kernel = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (kernel_size, kernel_size))
        out = cv2.morphologyEx(out, cv2.MORPH_OPEN, kernel)
        out = cv2.morphologyEx(out, cv2.MORPH_CLOSE, kernel)
    if min_area > 0:
        _, labels, stats, _ = cv2.connectedComponentsWithStats(out, connectivity=8)
        keep = stats[:, cv2.CC_STAT_AREA] >= min_area
        keep[0] = False
        if not keep[1:].all():
            out = np.take(keep, labels).view(np.uint8)
    if fill_holes:
        _, labels = cv2.connectedComponents(1 - out, connectivity=4)
        outside = np.unique(np.concatenate([labels[0], labels[-1], labels[:, 0], labels[:, -1]]))
        out = (out | ((labels > 0) & ~np.isin(labels, outside))).astype(np.uint8)
    if erode > 0:
        out = cv2.erode(out, cv2.getStructuringElement(cv2.MORPH_CROSS, (3, 3)), iterations=int(erode))
    return out.astype(bool)


def textured_shadows(frame: np.ndarray, background: np.ndarray, candidates: np.ndarray, window: int = 7,
                     min_ratio: float = 0.35, max_ratio: float = 0.92, min_correlation: float = 0.6,
                     min_texture: float = 3.0) -> np.ndarray:
    """Cast shadows among the foreground pixels of a grey camera, by their texture.

    A grey pixel has no chromaticity to tell a shadow from a dark garment, but a cast shadow only
    scales the light falling on the floor: it is darker by a ratio below 1, and it keeps the
    background's local pattern. The normalised cross-correlation of a window of the frame with
    the same window of the background mean measures that (Jacques, Jung & Musse 2005), where the
    background has enough texture for the correlation to mean anything.

    Parameters
    ----------
    frame : (H, W) uint8
    background : (H, W) float32
        The model's per-pixel mean.
    candidates : (H, W) bool
        Pixels classified as foreground.
    window : int
        Side of the correlation window.
    min_ratio, max_ratio : float
        Darkening ``frame / background`` a shadow may have.
    min_correlation : float
        Least correlation of the window with the background.
    min_texture : float
        Least standard deviation (grey levels) of the background window.

    Returns
    -------
    (H, W) bool
        The candidates that are shadows.
    """
    image = frame.astype(np.float32)
    size = (window, window)
    mean_i = cv2.boxFilter(image, -1, size)
    mean_b = cv2.boxFilter(background, -1, size)
    var_i = cv2.boxFilter(image * image, -1, size) - mean_i * mean_i
    var_b = cv2.boxFilter(background * background, -1, size) - mean_b * mean_b
    cov = cv2.boxFilter(image * background, -1, size) - mean_i * mean_b
    correlation = cov / np.sqrt(np.maximum(var_i * var_b, 1e-6))
    ratio = image / np.maximum(background, 1.0)
    return (candidates & (ratio >= min_ratio) & (ratio <= max_ratio) & (correlation >= min_correlation)
            & (var_b >= min_texture * min_texture))


class MaskExtractor:
    """Raw frame -> final silhouette of one camera: classify, clean up, undistort.

    Parameters
    ----------
    model : HorprasertModel
        Fitted on this camera's raw background frames.
    kernel_size, min_area, fill_holes, erode
        Clean-up settings, see :func:`clean_mask`.
    grey_shadows : bool
        In grey cameras, drop foreground pixels that :func:`textured_shadows` calls cast shadows
        (colour cameras tell shadows by their chromaticity already).
    undistort : Camera or (map_x, map_y), optional
        Undistortion applied last (nearest neighbour): a camera (its
        :meth:`~mmocap.camera.Camera.undistort_maps`) or ``(H, W) float32`` maps for ``cv2.remap``.
        None keeps the raw geometry.
    certain : (H, W) bool, optional
        Raw-image pixels that are foreground whatever the model says: where a person who never
        left was in every frame the background was fitted on (:func:`mmocap.plate.certain_foreground`).
    """

    def __init__(self, model: HorprasertModel, *, kernel_size: int = 3, min_area: int = 50, fill_holes: bool = False,
                 erode: int = 0, grey_shadows: bool = True,
                 undistort: Camera | tuple[np.ndarray, np.ndarray] | None = None, certain: np.ndarray | None = None):
        self.model = model
        self.kernel_size, self.min_area, self.fill_holes = int(kernel_size), int(min_area), bool(fill_holes)
        self.erode = int(erode)
        self.grey_shadows = bool(grey_shadows) and not model.is_color
        self._background = np.ascontiguousarray(model.mean[..., 0]) if self.grey_shadows else None
        h, w = model.shape
        if certain is not None and np.shape(certain) != (h, w):
            raise MmocapError(f"must have shape {(h, w)}, got {np.shape(certain)}", source="certain")
        self.certain = None if certain is None or not np.any(certain) else np.asarray(certain, dtype=bool)
        if isinstance(undistort, Camera):
            if (undistort.height, undistort.width) != (h, w):
                raise MmocapError(f"camera {undistort.name} is {undistort.width}x{undistort.height}, the model {w}x{h}",
                                  source="undistort")
            undistort = undistort.undistort_maps()
        if undistort is not None:
            if len(undistort) != 2:
                raise MmocapError("must be a Camera or a (map_x, map_y) pair", source="undistort")
            undistort = tuple(np.asarray(m) for m in undistort)
            if any(m.shape != (h, w) or m.dtype != np.float32 for m in undistort):
                got = [(m.shape, str(m.dtype)) for m in undistort]
                raise MmocapError(f"maps must be ({h}, {w}) float32, got {got}",
                                  source="undistort")
        self.maps = undistort

    @classmethod
    def fit(cls, frames: np.ndarray, camera: Camera | None = None, detection_rate: float = 0.999, *,
            kernel_size: int = 3, min_area: int = 50, fill_holes: bool = False, erode: int = 0, grey_shadows: bool = True,
            **thresholds: float) -> MaskExtractor:
        """Fit a :class:`HorprasertModel` on ``frames`` and wrap it.

        Parameters
        ----------
        frames : (N, H, W, 3) or (N, H, W) uint8
            The camera's raw background frames.
        camera : Camera, optional
            Undistort the masks into this camera's pinhole image.
        detection_rate : float
            See :meth:`HorprasertModel.fit`.
        kernel_size, min_area, fill_holes, erode, grey_shadows
            Clean-up settings, see :class:`MaskExtractor`.
        **thresholds : float
            Threshold overrides (``cd=4.0``...), see :meth:`HorprasertModel.fit`.
        """
        model = HorprasertModel.fit(frames, detection_rate, thresholds=thresholds)
        return cls(model, kernel_size=kernel_size, min_area=min_area, fill_holes=fill_holes, erode=erode,
                   grey_shadows=grey_shadows, undistort=camera)

    def __call__(self, frame: np.ndarray, near: np.ndarray | None = None) -> np.ndarray:
        """Same as :meth:`extract`."""
        return self.extract(frame, near)

    def extract(self, frame: np.ndarray, near: np.ndarray | None = None) -> np.ndarray:
        """The cleaned (and undistorted, if maps were given) ``(H, W) bool`` silhouette of ``frame``.

        ``near`` is an ``(H, W) bool`` region of the raw image around the subject: foreground outside
        it (bystanders, a flickering light, the far end of a cast shadow) is not the subject's.
        """
        mask = self.model.classify(frame)
        if self.grey_shadows:
            mask &= ~textured_shadows(np.asarray(frame).reshape(self._background.shape), self._background, mask)
        if self.certain is not None:
            mask |= self.certain
        mask = clean_mask(mask, self.kernel_size, self.min_area, self.fill_holes, self.erode)
        if near is not None:
            mask &= near
        if self.maps is None:
            return mask
        return remap_mask(mask, *self.maps)


def camera_extractor(sequence, camera: int, settings, *, undistort: bool = True) -> MaskExtractor:
    """The tracker's mask extractor of one camera of a sequence: the one recipe track, ``mmocap masks``,
    the mask cache and ``scripts/mask_quality.py`` share.

    Parameters
    ----------
    sequence : mmocap.datasets.video.VideoSequence
    camera : int
        Index into ``sequence.cameras``.
    settings : mmocap.config.BackgroundConfig
        Its first ``background_frames`` background frames fit the model with ``detection_rate``
        and the camera's ``per_camera`` threshold overrides; ``erode`` and ``grey_shadows`` set the
        clean-up. Without a plate, ``background_frames`` frames of the recording and where the
        person is in each (:func:`mmocap.plate.background_frames`) fit it instead, the hidden floor
        taken from the other cameras with ``floor_transfer`` (:func:`mmocap.plate.fit_inputs`), and
        the pixels that were the person in all of them are foreground.
    undistort : bool
        Undistort into the camera's pinhole image (what the tracker sees); False keeps the raw
        geometry (where the synthetic true silhouettes are).

    Returns
    -------
    MaskExtractor
    """
    cam = sequence.cameras[camera]
    overrides = settings.per_camera.get(cam.name, {})
    try:
        if sequence.has_plate(camera):
            frames = sequence.background_images(cam.name)[: settings.background_frames]
            return MaskExtractor.fit(frames, camera=cam if undistort else None, detection_rate=settings.detection_rate,
                                     erode=settings.erode, grey_shadows=settings.grey_shadows, **overrides)
        from mmocap.plate import fit_inputs

        frames, exclude, certain, transferred = fit_inputs(sequence, camera, settings)
        model = HorprasertModel.fit(frames, settings.detection_rate, thresholds=overrides, exclude=exclude,
                                    hidden_noise=settings.hidden_noise, transferred=transferred)
        return MaskExtractor(model, erode=settings.erode, grey_shadows=settings.grey_shadows,
                             undistort=cam if undistort else None, certain=certain)
    except MmocapError as error:
        if error.source != "thresholds":
            raise
        raise MmocapError(str(error).removeprefix("thresholds: "), source=f"background.per_camera.{cam.name}") from None


def check_overrides(rig, settings) -> None:
    """MmocapError naming ``background.per_camera.<camera>[.<key>]`` unless every override names a
    camera of ``rig`` (a :class:`~mmocap.camera.CameraRig`) and is a number for a threshold that
    kind of camera has (a colour camera takes the colour thresholds, a grey one ``diff``); checked
    before any model is fitted."""
    for name, overrides in settings.per_camera.items():
        cam = rig[rig.index(name, source=f"background.per_camera.{name}")]
        names = COLOR_THRESHOLDS if cam.is_color else GREY_THRESHOLDS
        for key, value in overrides.items():
            if key not in names:
                kind = "colour" if cam.is_color else "grey"
                raise MmocapError(f"unknown threshold {key!r} for the {kind} camera {name}; choose from {', '.join(names)}",
                                  source=f"background.per_camera.{name}.{key}")
            if not isinstance(value, (int, float)) or math.isnan(value):
                raise MmocapError(f"must be a number, got {value!r}", source=f"background.per_camera.{name}.{key}")


def sequence_extractors(sequence, settings, *, undistort: bool = True) -> list[MaskExtractor]:
    """:func:`camera_extractor` of every camera of ``sequence``, in its camera order."""
    return [camera_extractor(sequence, c, settings, undistort=undistort) for c in range(len(sequence.cameras))]
