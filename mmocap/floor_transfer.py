"""The floor behind a person who stays, as the other cameras see it (``background.floor_transfer``).

A plate-free background fills the pixels no sampled frame uncovers from their surroundings
(:func:`mmocap.background.fit_masked`): a guess, and a poor one on a textured floor, where the
legs of a subject who stays in place hide the same tiles in every frame. Other cameras see those
tiles, since they look past the legs from elsewhere. So where a hidden pixel's ray meets the floor
(``z = 0``, the plane the product stands the body on) inside the capture area, the floor point is
projected into every other camera; each camera that has that pixel's background (uncovered there)
gives a sample, brought to this camera's exposure by a gain per camera pair and channel, measured
on the known pixels around the hidden region that see the floor too. The samples' median is the
pixel's background where at least :data:`MIN_VIEWS` of them agree (within :data:`AGREE_SIGMAS`
noise deviations, at least :data:`AGREE_FLOOR` grey levels): a floor point that the others see
alike is floor. Elsewhere (a wall, an object, a point only one camera sees) the fill stays.

Every other camera's sample counts in grey levels (a colour one's converted); a colour camera
takes its colours from the colour samples, of which it needs one at least, agreeing with the rest
(HumanEva's colour cameras have two colour peers, whose views of a floor point behind the subject
seldom both reach it). The transfer's own error, measured on the known pixels around the hidden
region as for the fill (:func:`mmocap.background.fill_error`), sets the noise of the transferred
pixels in the fit.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from mmocap.hull import capture_area

#: Samples (other cameras) a transferred pixel needs, agreeing.
MIN_VIEWS = 2
#: Samples agree when their spread (largest minus smallest, worst channel) is within this many of
#: the camera's noise deviations, and at least AGREE_FLOOR grey levels (resampling blurs a floor
#: texture differently in each camera).
AGREE_SIGMAS, AGREE_FLOOR = 4.0, 8.0
#: The known pixels within this share of the image height of the hidden region give the gains and
#: the transfer's error.
RING_SHARE = 0.05
#: Pixels darker than this (grey levels) give no gain (a ratio of small numbers).
GAIN_LEVEL = 16.0
#: Pairs of cameras with fewer floor pixels in common on the ring give no samples.
MIN_GAIN_PIXELS = 50


@dataclass(frozen=True)
class Transfer:
    """One camera's transferred background.

    Attributes
    ----------
    values : (H, W, C) float64
        The background of the transferred pixels (0 elsewhere).
    valid : (H, W) bool
        The pixels transferred: hidden, floor, seen alike by :data:`MIN_VIEWS` other cameras.
    error : float
        The transfer's median error (grey levels, RMS over channels) on the known pixels around
        the hidden region that it reaches; NaN where it reaches none.
    """

    values: np.ndarray
    valid: np.ndarray
    error: float


def floor_points(camera, rows: np.ndarray, cols: np.ndarray) -> np.ndarray:
    """``(P, 3) float64``: where the rays of a camera's raw-image pixels ``(rows, cols)`` meet the
    floor ``z = 0``, NaN for rays that do not go down to it."""
    if len(rows) == 0:
        return np.zeros((0, 3))
    uv = np.stack([cols, rows], axis=1).astype(np.float64).reshape(-1, 1, 2)
    xy = cv2.undistortPoints(uv, camera.K, camera.dist).reshape(-1, 2)
    directions = np.column_stack([xy, np.ones(len(xy))]) @ camera.R  # world directions, unit camera depth
    centre = camera.center
    with np.errstate(divide="ignore", invalid="ignore"):
        along = np.where(directions[:, 2] < -1e-9, -centre[2] / directions[:, 2], np.nan)
    return centre + along[:, None] * directions


def grey(image: np.ndarray) -> np.ndarray:
    """``(..., 1)``: a colour ``(..., 3)`` BGR image's grey levels (OpenCV's weights); grey ones as they are."""
    if image.shape[-1] == 1:
        return image
    return (image @ np.array([0.114, 0.587, 0.299]))[..., None]


def _samples(camera, points: np.ndarray, known: np.ndarray, image: np.ndarray) -> np.ndarray:
    """``(P, C)``: ``image`` (H, W, C) at the projections of ``points (P, 3)``, bilinear; NaN where a
    point is not finite, falls outside the image or on a pixel that is not ``known``."""
    values = np.full((len(points), image.shape[2]), np.nan)
    finite = np.isfinite(points[:, 0])
    if not finite.any():
        return values
    uv = np.full((len(points), 2), np.nan)
    uv[finite] = camera.project(points[finite])
    with np.errstate(invalid="ignore"):
        inside = (np.isfinite(uv[:, 0]) & (uv[:, 0] >= 0) & (uv[:, 0] <= camera.width - 1)
                  & (uv[:, 1] >= 0) & (uv[:, 1] <= camera.height - 1))
    inside[inside] &= known[np.round(uv[inside, 1]).astype(np.int64), np.round(uv[inside, 0]).astype(np.int64)]
    if inside.any():
        map_x = uv[inside, 0].astype(np.float32).reshape(-1, 1)
        map_y = uv[inside, 1].astype(np.float32).reshape(-1, 1)
        sampled = cv2.remap(image.astype(np.float32), map_x, map_y, cv2.INTER_LINEAR)
        values[inside] = sampled.reshape(int(inside.sum()), image.shape[2])
    return values


def _gain(own: np.ndarray, other: np.ndarray, tolerance: float) -> np.ndarray | None:
    """Per channel, ``own / other`` of the pixels both see (``(P, C)``, NaN where one does not):
    the median ratio, again over the pixels it explains within ``tolerance``; None with too few."""
    usable = np.all(np.isfinite(other), axis=1) & np.all(other >= GAIN_LEVEL, axis=1) & np.all(own >= GAIN_LEVEL, axis=1)
    if usable.sum() < MIN_GAIN_PIXELS:
        return None
    gain = np.median(own[usable] / other[usable], axis=0)
    explained = usable.copy()
    explained[usable] = np.abs(own[usable] - gain * other[usable]).max(axis=1) <= tolerance
    if explained.sum() >= MIN_GAIN_PIXELS:
        gain = np.median(own[explained] / other[explained], axis=0)
    return gain


def _agreed(levels: np.ndarray, colours: np.ndarray | None, tolerance: float) -> tuple[np.ndarray, np.ndarray]:
    """Where at least :data:`MIN_VIEWS` of the samples ``levels (B, P)`` (grey levels; NaN: no
    sample) lie within ``tolerance`` of each other, and the median background there: of the
    ``levels``, or for a colour camera of ``colours (B', P, 3)``, the colour samples, of which one at
    least must be there and all agree as closely. Returns ``(P, C)`` values and ``(P,)`` bool."""
    valid = np.isfinite(levels).sum(axis=0) >= MIN_VIEWS
    if colours is not None:
        valid &= np.isfinite(colours[..., 0]).any(axis=0)
    values = np.zeros((levels.shape[1], 1 if colours is None else 3))
    if not valid.any():
        return values, valid
    chosen = levels[:, valid]
    agree = np.nanmax(chosen, axis=0) - np.nanmin(chosen, axis=0) <= tolerance
    if colours is None:
        values[valid, 0] = np.nanmedian(chosen, axis=0)
    else:
        picked = colours[:, valid]
        agree &= (np.nanmax(picked, axis=0) - np.nanmin(picked, axis=0)).max(axis=1) <= tolerance
        values[valid] = np.nanmedian(picked, axis=0)
    valid[valid] = agree
    return values, valid


def _colour_stack(samples: list[np.ndarray], count: int) -> np.ndarray:
    """``(B, count, 3)``: the colour cameras' samples, none when there are none."""
    return np.array(samples) if samples else np.full((0, count, 3), np.nan)


def transfer_backgrounds(cameras, means: list[np.ndarray], knowns: list[np.ndarray],
                         noises: list[float]) -> list[Transfer]:
    """Every camera's floor seen by the others, where its background is hidden (the module docstring).

    Parameters
    ----------
    cameras : list of Camera
        At the working resolution, raw images (with their distortion).
    means : list of (H, W, C) float64
        Each camera's per-pixel background mean (meaningless where not known).
    knowns : list of (H, W) bool
        Where each camera's background was uncovered often enough to be known.
    noises : list of float
        Each camera's noise deviation (grey levels).

    Returns
    -------
    list of Transfer
    """
    lo, hi = capture_area(cameras)
    out = []
    for a, cam in enumerate(cameras):
        known, mean = knowns[a], means[a]
        height, width, channels = mean.shape
        tolerance = max(AGREE_FLOOR, AGREE_SIGMAS * noises[a])
        rows, cols = np.nonzero(~known)
        ring_px = max(2, int(round(RING_SHARE * height)))
        disc = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (2 * ring_px + 1, 2 * ring_px + 1))
        ring = cv2.dilate((~known).astype(np.uint8), disc).astype(bool) & known
        ring_rows, ring_cols = np.nonzero(ring)
        points = floor_points(cam, rows, cols)
        ring_points = floor_points(cam, ring_rows, ring_cols)
        for p in (points, ring_points):  # only floor a person could stand on: not the far floor of a ray near the horizon
            p[~np.all((p[:, :2] >= lo) & (p[:, :2] <= hi), axis=1)] = np.nan
        own = mean[ring_rows, ring_cols]
        own_levels = grey(own)
        # Per other camera, its samples on the ring and on the hidden pixels, brought to this camera's
        # exposure: grey levels from every camera, and colours from the colour ones for a colour camera.
        levels = {"ring": [], "hidden": []}
        colours = {"ring": [], "hidden": []}
        for b, other in enumerate(cameras):
            if b == a:
                continue
            coloured = channels == 3 and means[b].shape[2] == 3
            image = means[b] if coloured else grey(means[b])
            on_ring = _samples(other, ring_points, knowns[b], image)
            gain = _gain(own if coloured else own_levels, on_ring, tolerance)
            if gain is None:
                continue
            on_hidden = gain * _samples(other, points, knowns[b], image)
            for where, sampled in (("ring", gain * on_ring), ("hidden", on_hidden)):
                levels[where].append(grey(sampled)[:, 0])
                if coloured:
                    colours[where].append(sampled)
        values = np.zeros_like(mean)
        valid = np.zeros((height, width), dtype=bool)
        error = float("nan")
        if len(levels["hidden"]) >= MIN_VIEWS:
            agreed = {where: _agreed(np.array(levels[where]), _colour_stack(colours[where], len(levels[where][0]))
                                     if channels == 3 else None, tolerance) for where in ("hidden", "ring")}
            median, moved = agreed["hidden"]
            values[rows[moved], cols[moved]] = median[moved]
            valid[rows[moved], cols[moved]] = True
            ring_median, ring_moved = agreed["ring"]
            if ring_moved.any():
                error = float(np.median(np.sqrt(((ring_median[ring_moved] - own[ring_moved]) ** 2).mean(axis=1))))
        out.append(Transfer(values, valid, error))
    return out
