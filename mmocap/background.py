"""Foreground masks by the background subtraction of Horprasert, Harwood & Davis (1999).

"A statistical approach for real-time robust background subtraction and shadow detection"
(ICCV'99 FRAME-RATE workshop), the method the paper's Sec. 3.1 uses. Per pixel and channel, the
background frames give a mean ``E`` and a standard deviation ``s``. A new colour ``I`` is compared
with the pixel's chromaticity line ``alpha * E`` in the space where each channel is divided by
``s``:

- brightness distortion ``alpha = argmin ||(I - alpha E) / s||^2 = sum(I E / s^2) / sum(E^2 / s^2)``;
- chromaticity distortion ``CD = ||(I - alpha E) / s||``.

Both are normalised per pixel by their RMS over the background frames (``a`` for ``alpha - 1``,
``b`` for ``CD``), giving ``alpha_hat = (alpha - 1) / a`` and ``CD_hat = CD / b``. A pixel is

- foreground if ``CD_hat > cd``, or ``alpha < min_brightness`` (too dark to be a shadow), or
  ``alpha > max_brightness`` (too bright to be a lighting highlight);
- background if ``alpha_lo < alpha_hat < alpha_hi``; shadow if ``alpha_hat < 0``; highlight otherwise.

Shadows and highlights count as background in the silhouettes. Thresholds ``cd``, ``alpha_lo``
and ``alpha_hi`` come from a detection rate ``r`` on the background frames themselves, as in the
paper: ``cd`` is the r-quantile of ``CD_hat`` over all their pixels, ``alpha_lo`` / ``alpha_hi``
the (1 - r)- and r-quantiles of ``alpha_hat``. The paper's lower bound on the brightness is
expressed here as a plain ratio ``min_brightness`` of ``alpha``: how dark a cast shadow may get is
a property of the lighting that background frames cannot measure, and a ratio means the same in
every pixel. ``max_brightness`` is our addition (the paper has no upper bound): without it a
light grey garment in front of a darker wall of similar hue is a "highlight" and vanishes from
the silhouette; ``inf`` restores the paper's rule.

Where ``alpha`` is meaningless the statistic is the normalised colour difference
``D = ||(I - g E) / s||`` instead (normalised by its RMS ``c``, threshold ``diff`` = its
r-quantile), with ``g`` the frame's global gain (median ``alpha`` over a grid of bright pixels, so
that a global change of exposure or lighting is not foreground; it assumes the foreground covers
less than half of the image):

- very dark background pixels (mean of ``E`` below ``dark_level``): every chromaticity line passes
  near black there, so ``alpha`` is ill-conditioned and anything bright would read as a highlight;
- grey cameras (one channel): chromaticity is undefined; ``|I - g E| / s`` is used everywhere
  (so a cast shadow, being darker, is foreground in grey cameras).

The fitted arrays are float32 and the per-frame work is one numba pass over the pixels plus the
gain's median (a few ms per 640 x 480 frame on one core); the kernels release the GIL, so threads
extract masks of several frames or cameras at once. :func:`fit_masked` fits the same model where
the background frames show a person who never leaves (recordings without an empty-scene plate).
The silhouettes the tracker sees (clean-up, shadows, undistortion, the recipe per camera) are
:mod:`mmocap.silhouette`'s.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from pathlib import Path

import cv2
import numba
import numpy as np

from mmocap import atomic
from mmocap.errors import MmocapError

BACKGROUND, SHADOW, HIGHLIGHT, FOREGROUND = 0, 1, 2, 3
COLOR_THRESHOLDS = ("cd", "diff", "alpha_lo", "alpha_hi", "min_brightness", "max_brightness")
GREY_THRESHOLDS = ("diff",)
DEFAULT_MIN_BRIGHTNESS, DEFAULT_MAX_BRIGHTNESS = 0.4, 1.5
#: The per-pixel RMS normalisers are floored at this fraction of their image median, so that a
#: pixel that happened not to move in the background frames does not flag every later flicker.
NORMALISER_FLOOR = 0.5
#: Absolute floors of the normalisers: ``b`` and ``c`` are in units of ``s`` (>= min_std grey
#: levels), ``a`` is a brightness ratio.
MIN_CD_NORMALISER, MIN_ALPHA_NORMALISER = 0.1, 1e-3
#: Quantiles come from histograms with this many bins per unit of the normalised statistics
#: (which are bounded by sqrt(N) on the N background frames).
BINS_PER_UNIT = 4096
#: The global gain is the median alpha over every GAIN_STEP-th row and column.
GAIN_STEP = 4
_FORMAT_VERSION = 1


@numba.njit(cache=True, nogil=True, error_model="numpy")
def _moments(frames):
    """Per-pixel mean and sample variance, ``(H, W, C) float64`` each, of ``(N, H, W, C) uint8``."""
    n, h, w, c = frames.shape
    total = np.zeros((h, w, c))
    squares = np.zeros((h, w, c))
    for k in range(n):
        for i in range(h):
            for j in range(w):
                for ch in range(c):
                    x = float(frames[k, i, j, ch])
                    total[i, j, ch] += x
                    squares[i, j, ch] += x * x
    mean = total / n
    # Sums of uint8 values and squares are exact in float64, so this difference does not cancel.
    var = np.maximum(squares - total * mean, 0.0) / (n - 1)
    return mean, var


@numba.njit(cache=True, nogil=True, error_model="numpy")
def _brightness(frame, w_alpha, i, j):
    """The brightness distortion ``alpha = sum(I E / s^2) / sum(E^2 / s^2)`` of pixel (i, j), float32.

    ``w_alpha (H, W, C) float32`` holds ``(E / s^2) / sum(E^2 / s^2)`` per channel, so alpha is one
    dot product with the pixel's colour, summed in channel order.
    """
    a = np.float32(0.0)
    for ch in range(frame.shape[2]):
        a += np.float32(frame[i, j, ch]) * w_alpha[i, j, ch]
    return a


@numba.njit(cache=True, nogil=True, error_model="numpy")
def _gain(frame, w_alpha, bright, step):
    """Median brightness distortion over a grid of bright pixels (1.0 when there are none)."""
    h, w = frame.shape[:2]
    values = np.empty(((h + step - 1) // step) * ((w + step - 1) // step), dtype=np.float32)
    n = 0
    for i in range(0, h, step):
        for j in range(0, w, step):
            if bright[i, j]:
                values[n] = _brightness(frame, w_alpha, i, j)
                n += 1
    if n == 0:
        return np.float32(1.0)
    return np.float32(np.median(values[:n]))


@numba.njit(cache=True, nogil=True, error_model="numpy")
def _distortions(frame, e, inv_s, w_alpha, use_alpha, gain, alpha, cd2, d2):
    """Fill ``alpha``, ``CD^2`` (``(I - alpha E)/s``) and ``D^2`` (``(I - gain E)/s``), ``(H, W) float32``.

    Where ``use_alpha`` is False, ``alpha`` is the gain and ``CD^2 = D^2``.
    """
    h, w, c = frame.shape
    for i in range(h):
        for j in range(w):
            a = _brightness(frame, w_alpha, i, j) if use_alpha[i, j] else gain
            sc = np.float32(0.0)
            sd = np.float32(0.0)
            for ch in range(c):
                x = np.float32(frame[i, j, ch]) * inv_s[i, j, ch]
                r = x - a * e[i, j, ch]
                q = x - gain * e[i, j, ch]
                sc += r * r
                sd += q * q
            alpha[i, j] = a
            cd2[i, j] = sc
            d2[i, j] = sd


@numba.njit(cache=True, nogil=True, error_model="numpy")
def _classify(frame, e, inv_s, w_alpha, use_alpha, gain, thr2, min_brightness, max_brightness, out):
    """Foreground test of every pixel into ``out (H, W) bool`` (same arithmetic as ``_distortions``)."""
    h, w, c = frame.shape
    for i in range(h):
        for j in range(w):
            a = gain
            if use_alpha[i, j]:
                a = _brightness(frame, w_alpha, i, j)
                if a < min_brightness or a > max_brightness:
                    out[i, j] = True
                    continue
            s = np.float32(0.0)
            for ch in range(c):
                r = np.float32(frame[i, j, ch]) * inv_s[i, j, ch] - a * e[i, j, ch]
                s += r * r
            out[i, j] = s > thr2[i, j]


@numba.njit(cache=True, nogil=True, error_model="numpy")
def _histograms(alpha, cd2, d2, use_alpha, a, b, c, scale, hist_cd, hist_d, hist_alpha):
    """Add one frame's ``CD_hat``, ``D_hat`` and ``alpha_hat`` to fixed-width histograms."""
    h, w = alpha.shape
    top = hist_cd.size - 1
    half = hist_alpha.size // 2
    for i in range(h):
        for j in range(w):
            hist_d[min(int(math.sqrt(d2[i, j]) / c[i, j] * scale), top)] += 1
            if use_alpha[i, j]:
                hist_cd[min(int(math.sqrt(cd2[i, j]) / b[i, j] * scale), top)] += 1
                k = int(math.floor((alpha[i, j] - 1.0) / a[i, j] * scale)) + half
                hist_alpha[min(max(k, 0), hist_alpha.size - 1)] += 1


def _quantile(hist: np.ndarray, q: float, scale: float, offset: int, upper: bool) -> float:
    """Value at quantile ``q`` of a histogram whose bin ``k`` covers ``[(k - offset), (k - offset + 1)) / scale``."""
    total = hist.sum()
    if total == 0:
        return math.nan
    k = int(np.searchsorted(np.cumsum(hist), q * total))
    return (k - offset + (1 if upper else 0)) / scale


def _floored(rms: np.ndarray, where: np.ndarray, absolute: float) -> np.ndarray:
    floor = NORMALISER_FLOOR * float(np.median(rms[where])) if where.any() else 0.0
    return np.maximum(rms, max(floor, absolute)).astype(np.float32)


def _as_frames(frames: np.ndarray, source: str) -> np.ndarray:
    """``(N, H, W, C) uint8`` contiguous view of colour ``(N, H, W, 3)`` or grey ``(N, H, W[, 1])`` frames."""
    frames = np.asarray(frames)
    if frames.dtype != np.uint8:
        raise MmocapError(f"frames must be uint8, got {frames.dtype}", source=source)
    if frames.ndim == 3:
        frames = frames[..., None]
    if frames.ndim != 4 or frames.shape[3] not in (1, 3) or 0 in frames.shape:
        raise MmocapError(f"must have shape (N, H, W, 3) or (N, H, W), got {frames.shape}", source=source)
    return np.ascontiguousarray(frames)


#: A pixel uncovered in fewer background frames than this is filled from its surroundings.
MIN_UNCOVERED = 3
#: The noise of a pixel never uncovered, in multiples of the median noise of the others: its
#: filled-in background is a guess, so only what differs from it clearly is foreground. The fixed
#: multiple of the runs before ``auto`` (docs/recordings.md; a record without the key was made with
#: it), and the most ``auto`` gives.
HIDDEN_NOISE = 4.0
#: ``hidden_noise="measured"``: the ring of known pixels around the hidden region on which the
#: fill is checked (pixels), and the multiple of the fill's error there (with the noise, in units
#: of the noise) that the hidden pixels get: the inside of the region is further from known
#: pixels than the ring, and its fill errs more.
FILL_CHECK_RING, MEASURED_FILL_SCALE = 8, 1.5


class HorprasertModel:
    """A fitted per-pixel background model of one camera; build it with :meth:`fit` or :meth:`load`.

    Parameters
    ----------
    mean, std : (H, W, C) float32
        Per-pixel, per-channel background mean ``E`` and standard deviation ``s`` (floored at
        ``min_std``); C is 3 (colour) or 1 (grey).
    a, b, c : (H, W) float32
        RMS over the background frames of ``alpha - 1``, ``CD`` and ``D`` (floored).
    bright : (H, W) bool
        Pixels whose mean background brightness is at least ``dark_level``.
    thresholds : mapping of str to float
        Keys :data:`COLOR_THRESHOLDS` (colour) or :data:`GREY_THRESHOLDS` (grey).
    detection_rate, dark_level, min_std : float
        The settings the model was fitted with (kept for the record and for saving).
    """

    def __init__(self, mean, std, a, b, c, bright, thresholds: Mapping[str, float], *, detection_rate: float,
                 dark_level: float, min_std: float):
        self.mean = np.ascontiguousarray(mean, dtype=np.float32)
        self.std = np.ascontiguousarray(std, dtype=np.float32)
        h, w, ch = self.mean.shape
        if ch not in (1, 3) or self.std.shape != self.mean.shape:
            raise MmocapError(
                f"mean/std must be (H, W, 1 or 3), got {self.mean.shape}, {self.std.shape}", source="mean"
            )
        self.a, self.b, self.c = (np.ascontiguousarray(x, dtype=np.float32) for x in (a, b, c))
        self.bright = np.ascontiguousarray(bright, dtype=bool)
        for name, arr in (("a", self.a), ("b", self.b), ("c", self.c), ("bright", self.bright)):
            if arr.shape != (h, w):
                raise MmocapError(f"must have shape {(h, w)}, got {arr.shape}", source=name)
        self.detection_rate, self.dark_level, self.min_std = float(detection_rate), float(dark_level), float(min_std)
        names = COLOR_THRESHOLDS if self.is_color else GREY_THRESHOLDS
        if set(thresholds) != set(names):
            raise MmocapError(
                f"thresholds must have the keys {', '.join(names)}, got {', '.join(thresholds)}", source="thresholds"
            )
        self._thresholds = {name: float(thresholds[name]) for name in names}
        # What the per-frame kernels read, all float32 (H, W[, C]).
        self._inv_s = (1.0 / self.std).astype(np.float32)
        self._e = (self.mean * self._inv_s).astype(np.float32)
        # alpha = sum(I * E / s^2) / sum(E^2 / s^2) = sum(I * w_alpha); only bright pixels use it.
        den = (self._e * self._e).sum(axis=2, keepdims=True)
        w_alpha = self._e * self._inv_s / np.maximum(den, 1e-12)
        self._w_alpha = np.where(self.bright[..., None], w_alpha, 0.0).astype(np.float32)
        self._use_alpha = self.bright & self.is_color
        t = self._thresholds
        cd = t.get("cd", math.inf)
        self._thr2 = np.where(self._use_alpha, (cd * self.b) ** 2, (t["diff"] * self.c) ** 2).astype(np.float32)
        self._min_brightness = np.float32(t.get("min_brightness", 0.0))
        self._max_brightness = np.float32(t.get("max_brightness", math.inf))

    @classmethod
    def fit(cls, frames: np.ndarray, detection_rate: float = 0.999, *, thresholds: Mapping[str, float] | None = None,
            dark_level: float = 20.0, min_std: float = 1.0, exclude: np.ndarray | None = None,
            hidden_noise: float | str = HIDDEN_NOISE, transferred=None) -> HorprasertModel:
        """Fit the model to background frames.

        Parameters
        ----------
        frames : (N, H, W, 3) or (N, H, W) uint8
            N >= 2 frames of the empty scene; colour or grey (``(N, H, W, 1)`` is grey too).
        detection_rate : float
            Fraction of background-frame pixels the automatic thresholds keep as background,
            in (0.5, 1).
        thresholds : mapping, optional
            Overrides of the automatic thresholds (keys of :data:`COLOR_THRESHOLDS` or
            :data:`GREY_THRESHOLDS`); ``min_brightness`` and ``max_brightness`` default to 0.4
            and 1.5.
        dark_level : float
            Background pixels with a mean brightness (over channels, grey levels) below this use
            the colour-difference test.
        min_std : float
            Floor of ``s`` in grey levels (a pixel that never changed still has sensor noise).
        exclude : (N, H, W) bool, optional
            Pixels of the frames that are not background (a person who never leaves the scene):
            left out of every statistic (:func:`fit_masked`).
        hidden_noise : float, "measured" or "auto"
            With ``exclude``: the noise of the pixels never uncovered, in multiples of the others',
            or that multiple measured from the fill's error, or that at most :data:`HIDDEN_NOISE`
            (:func:`fit_masked`).
        transferred : mmocap.floor_transfer.Transfer, optional
            With ``exclude``: the background of hidden floor pixels as other cameras see it
            (:func:`fit_masked`).

        Returns
        -------
        HorprasertModel
        """
        if exclude is not None:
            return fit_masked(cls, frames, exclude, detection_rate, thresholds=thresholds, dark_level=dark_level,
                              min_std=min_std, hidden_noise=hidden_noise, transferred=transferred)
        frames = _as_frames(frames, "frames")
        n = frames.shape[0]
        if n < 2:
            raise MmocapError(f"need at least 2 background frames, got {n}", source="frames")
        if not 0.5 < detection_rate < 1.0:
            raise MmocapError(f"must be in (0.5, 1), got {detection_rate}", source="detection_rate")
        if not min_std > 0:
            raise MmocapError(f"must be positive, got {min_std}", source="min_std")
        mean, var = _moments(frames)
        std = np.maximum(np.sqrt(var), min_std)
        h, w, channels = mean.shape
        bright = mean.mean(axis=2) >= dark_level
        ones = np.ones((h, w), np.float32)
        names = COLOR_THRESHOLDS if channels == 3 else GREY_THRESHOLDS
        # A provisional model gives the kernels their inputs; thresholds are not used yet.
        model = cls(mean, std, ones, ones, ones, bright, dict.fromkeys(names, 1.0), detection_rate=detection_rate,
                    dark_level=dark_level, min_std=min_std)
        alpha, cd2, d2 = (np.empty((h, w), np.float32) for _ in range(3))
        sums = np.zeros((3, h, w))
        for frame in frames:
            model._distortions(frame, alpha, cd2, d2)
            sums[0] += (alpha - 1.0) ** 2
            sums[1] += cd2
            sums[2] += d2
        rms = np.sqrt(sums / n)
        use_alpha = model._use_alpha
        a = _floored(rms[0], use_alpha, MIN_ALPHA_NORMALISER)
        b = _floored(rms[1], use_alpha, MIN_CD_NORMALISER)
        c = _floored(rms[2], np.ones((h, w), bool), MIN_CD_NORMALISER)
        bins = int(math.ceil(math.sqrt(n) * BINS_PER_UNIT)) + 2
        hist_cd, hist_d = np.zeros(bins, np.int64), np.zeros(bins, np.int64)
        hist_alpha = np.zeros(2 * bins, np.int64)
        for frame in frames:
            model._distortions(frame, alpha, cd2, d2)
            _histograms(alpha, cd2, d2, use_alpha, a, b, c, float(BINS_PER_UNIT), hist_cd, hist_d, hist_alpha)
        r, scale = detection_rate, float(BINS_PER_UNIT)
        auto = {"diff": _quantile(hist_d, r, scale, 0, upper=True)}
        if channels == 3:
            auto["cd"] = _quantile(hist_cd, r, scale, 0, upper=True)
            auto["alpha_lo"] = _quantile(hist_alpha, 1.0 - r, scale, bins, upper=False)
            auto["alpha_hi"] = _quantile(hist_alpha, r, scale, bins, upper=True)
            auto["min_brightness"] = DEFAULT_MIN_BRIGHTNESS
            auto["max_brightness"] = DEFAULT_MAX_BRIGHTNESS
        fitted = cls(mean, std, a, b, c, bright, auto, detection_rate=detection_rate, dark_level=dark_level,
                     min_std=min_std)
        return fitted.with_thresholds(**(thresholds or {}))

    @property
    def shape(self) -> tuple[int, int]:
        """``(H, W)`` of the frames the model takes."""
        return self.mean.shape[:2]

    @property
    def channels(self) -> int:
        """3 (colour) or 1 (grey)."""
        return self.mean.shape[2]

    @property
    def is_color(self) -> bool:
        return self.channels == 3

    @property
    def thresholds(self) -> dict[str, float]:
        """The thresholds in use (a copy): see the module docstring for their meaning."""
        return dict(self._thresholds)

    def with_thresholds(self, **overrides: float) -> HorprasertModel:
        """A model with the same statistics and some thresholds replaced (per-camera tuning)."""
        unknown = set(overrides) - set(self._thresholds)
        if unknown:
            raise MmocapError(
                f"unknown threshold(s) {', '.join(sorted(unknown))} for a {'colour' if self.is_color else 'grey'} "
                f"model; valid: {', '.join(self._thresholds)}",
                source="thresholds",
            )
        for key, value in overrides.items():
            if not isinstance(value, (int, float)) or math.isnan(value):
                raise MmocapError(f"threshold {key} must be a number, got {value!r}", source="thresholds")
        thresholds = {**self._thresholds, **overrides}
        return HorprasertModel(self.mean, self.std, self.a, self.b, self.c, self.bright, thresholds,
                               detection_rate=self.detection_rate, dark_level=self.dark_level, min_std=self.min_std)

    def _frame(self, frame: np.ndarray) -> np.ndarray:
        """``frame`` checked against the model and viewed as contiguous ``(H, W, C) uint8``."""
        frame = np.asarray(frame)
        expected = self.shape + ((3,) if self.is_color else ())
        if frame.dtype != np.uint8 or frame.shape not in (expected, self.shape + (self.channels,)):
            raise MmocapError(f"expected a {expected} uint8 frame, got {frame.shape} {frame.dtype}", source="frame")
        return np.ascontiguousarray(frame).reshape(self.mean.shape)

    def _gain(self, frame: np.ndarray) -> np.float32:
        return _gain(frame, self._w_alpha, self.bright, GAIN_STEP)

    def _distortions(self, frame, alpha, cd2, d2) -> None:
        _distortions(frame, self._e, self._inv_s, self._w_alpha, self._use_alpha, self._gain(frame), alpha, cd2, d2)

    def classify(self, frame: np.ndarray) -> np.ndarray:
        """Foreground mask of one raw frame.

        Parameters
        ----------
        frame : (H, W, 3) uint8 (colour) or (H, W) uint8 (grey)

        Returns
        -------
        (H, W) bool
            True on foreground; shadows and highlights are background.
        """
        frame = self._frame(frame)
        out = np.empty(self.shape, dtype=bool)
        _classify(frame, self._e, self._inv_s, self._w_alpha, self._use_alpha, self._gain(frame), self._thr2,
                  self._min_brightness, self._max_brightness, out)
        return out

    def label(self, frame: np.ndarray) -> np.ndarray:
        """The four classes of the paper, ``(H, W) uint8``: BACKGROUND, SHADOW, HIGHLIGHT, FOREGROUND.

        For diagnostics; ``label(f) == FOREGROUND`` equals ``classify(f)``. Pixels on the
        colour-difference test are only BACKGROUND or FOREGROUND.
        """
        frame = self._frame(frame)
        alpha, cd2, d2 = (np.empty(self.shape, np.float32) for _ in range(3))
        self._distortions(frame, alpha, cd2, d2)
        use = self._use_alpha
        labels = np.full(self.shape, BACKGROUND, np.uint8)
        if self.is_color:
            t = self._thresholds
            alpha_hat = (alpha - 1.0) / self.a
            labels[use & (alpha_hat >= 0) & (alpha_hat >= t["alpha_hi"])] = HIGHLIGHT
            labels[use & (alpha_hat < 0) & (alpha_hat <= t["alpha_lo"])] = SHADOW
            too_dark_or_bright = (alpha < self._min_brightness) | (alpha > self._max_brightness)
            foreground = use & (too_dark_or_bright | (cd2 > self._thr2))
        else:
            foreground = np.zeros(self.shape, bool)
        labels[foreground | (~use & (d2 > self._thr2))] = FOREGROUND
        return labels

    def save(self, path: str | Path) -> None:
        """Write the model to an ``.npz`` file (atomically)."""
        arrays = {
            "format_version": np.int64(_FORMAT_VERSION), "mean": self.mean, "std": self.std, "a": self.a,
            "b": self.b, "c": self.c, "bright": self.bright, "threshold_names": np.array(list(self._thresholds)),
            "threshold_values": np.array(list(self._thresholds.values())),
            "settings": np.array([self.detection_rate, self.dark_level, self.min_std]),
        }
        with atomic.atomic_path(path) as tmp, open(tmp, "wb") as f:
            np.savez_compressed(f, **arrays)

    @classmethod
    def load(cls, path: str | Path) -> HorprasertModel:
        """Read a model written by :meth:`save`."""
        path = Path(path)
        try:
            with np.load(path, allow_pickle=False) as data:
                arrays = {key: data[key] for key in data.files}
        except (OSError, ValueError) as exc:
            raise MmocapError(f"not a background model file: {exc}", source=path) from None
        keys = ("format_version", "mean", "std", "a", "b", "c", "bright", "threshold_names", "threshold_values",
                "settings")
        missing = [key for key in keys if key not in arrays]
        if missing:
            raise MmocapError(f"not a background model file: missing {', '.join(missing)}", source=path)
        if int(arrays["format_version"]) != _FORMAT_VERSION:
            raise MmocapError(f"unsupported background model version {int(arrays['format_version'])}", source=path)
        try:
            detection_rate, dark_level, min_std = arrays["settings"]
            thresholds = dict(zip(arrays["threshold_names"].tolist(), arrays["threshold_values"].tolist()))
            return cls(arrays["mean"], arrays["std"], arrays["a"], arrays["b"], arrays["c"], arrays["bright"],
                       thresholds, detection_rate=detection_rate, dark_level=dark_level, min_std=min_std)
        except (MmocapError, ValueError) as exc:
            raise MmocapError(f"corrupt background model: {exc}", source=path) from None


#: Every SAMPLE_STEP-th row and column gives the quantiles of a masked fit.
SAMPLE_STEP = 2


def masked_moments(frames: np.ndarray, keep: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Per-pixel mean and variance ``(H, W, C) float64`` of ``frames (N, H, W, C) uint8`` over the
    frames where ``keep (N, H, W) bool`` holds (where a pixel is never kept, 0 and a meaningless
    variance)."""
    count = keep.sum(axis=0)
    weights = keep[..., None].astype(np.float64)
    values = frames.astype(np.float64)
    mean = (weights * values).sum(axis=0) / np.maximum(count, 1)[..., None]
    var = (weights * (values - mean) ** 2).sum(axis=0) / np.maximum(count - 1, 1)[..., None]
    return mean, var


def known_noise(var: np.ndarray, known: np.ndarray) -> float:
    """The median noise deviation (grey levels, RMS over channels) of the ``known (H, W)`` pixels of
    per-pixel variances ``var (H, W, C)``."""
    return float(np.sqrt(np.median(var[known].mean(axis=1))))


def guess_multiple(error: float, noise: float) -> float:
    """The noise multiple of a guessed background whose error is ``error`` where it can be checked:
    :data:`MEASURED_FILL_SCALE` times ``sqrt(1 + (error / noise)²)``."""
    return MEASURED_FILL_SCALE * float(np.sqrt(1.0 + (error / max(noise, 1e-9)) ** 2))


def fill_error(mean: np.ndarray, var: np.ndarray, known: np.ndarray, ring: int = FILL_CHECK_RING) -> tuple[float, float]:
    """How wrong the fill of the pixels never uncovered is likely to be, measured where it can be:
    the known pixels within ``ring`` pixels of the others are filled as they are (Telea inpainting
    of the per-pixel means) and compared with their own means.

    Parameters
    ----------
    mean, var : (H, W, C) float64
        Per-pixel means and variances over the frames each pixel was uncovered in.
    known : (H, W) bool
        The pixels uncovered often enough to have them.
    ring : int

    Returns
    -------
    noise, error : float
        The known pixels' median noise and the fill's median error on the ring (grey levels; RMS
        over channels); the error is 0 when nothing is hidden.
    """
    h, w, channels = mean.shape
    noise = known_noise(var, known)
    disc = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (2 * ring + 1, 2 * ring + 1))
    grown = cv2.dilate((~known).astype(np.uint8), disc).astype(bool)
    checked = grown & known
    if not checked.any():
        return noise, 0.0
    rounded = np.clip(np.round(mean), 0, 255).astype(np.uint8).reshape(h, w, channels)
    filled = cv2.inpaint(rounded, grown.astype(np.uint8), 5, cv2.INPAINT_TELEA).reshape(h, w, channels).astype(np.float64)
    return noise, float(np.sqrt(np.median(((filled - mean)[checked] ** 2).mean(axis=1))))


def fit_masked(cls, frames: np.ndarray, exclude: np.ndarray, detection_rate: float, *,
               thresholds: Mapping[str, float] | None, dark_level: float, min_std: float,
               hidden_noise: float | str = HIDDEN_NOISE, transferred=None) -> HorprasertModel:
    """:meth:`HorprasertModel.fit` on frames of which ``exclude`` pixels are not background.

    Each statistic (mean, standard deviation, the normalisers ``a``, ``b``, ``c`` and the
    thresholds' quantiles) is taken over the frames where a pixel is not excluded. Pixels uncovered
    in fewer than :data:`MIN_UNCOVERED` frames (where the person always was) get their mean from
    their surroundings (OpenCV's Telea inpainting) and their noise (``s``, ``a``, ``b``, ``c``) from
    the median of the uncovered pixels' (the noise model is fitted away from the person), ``s`` and
    ``a`` times ``hidden_noise`` (:data:`HIDDEN_NOISE` by default): the filled-in mean is a guess.
    ``hidden_noise="measured"`` takes the multiple from the fill's own error (:func:`fill_error`:
    :data:`MEASURED_FILL_SCALE` times ``sqrt(1 + (error / noise)²)``); ``"auto"`` takes that where
    it is below :data:`HIDDEN_NOISE`, and :data:`HIDDEN_NOISE` elsewhere. Hidden pixels that
    ``transferred`` (a :class:`mmocap.floor_transfer.Transfer`) has take its values instead of the
    fill, and the multiple its own error gives (as the fill's measured one), never more than the fill's.

    Parameters
    ----------
    cls : type
        :class:`HorprasertModel`.
    frames : (N, H, W, 3) or (N, H, W) uint8
    exclude : (N, H, W) bool
    """
    frames = _as_frames(frames, "frames")
    n, h, w, channels = frames.shape
    exclude = np.asarray(exclude, dtype=bool)
    if exclude.shape != (n, h, w):
        raise MmocapError(f"must have shape {(n, h, w)}, got {exclude.shape}", source="exclude")
    keep = ~exclude
    count = keep.sum(axis=0)
    known = count >= MIN_UNCOVERED
    if known.mean() < 0.05:
        raise MmocapError("the background is hidden in almost every pixel of every frame", source="exclude")
    mean, var = masked_moments(frames, keep)
    hidden = (~known).astype(np.uint8)
    if hidden_noise in ("measured", "auto"):
        noise, error = fill_error(mean, var, known)
        measured = guess_multiple(error, noise)
        # auto: a fill better than the fixed multiple assumes is trusted more, a worse one no less
        # (looser, a cluttered lab's subject who stays vanished from its masks: docs/recordings.md).
        hidden_noise = measured if hidden_noise == "measured" else min(measured, HIDDEN_NOISE)
    multiple = np.full((h, w), float(hidden_noise))  # of the others' noise, per hidden pixel
    if hidden.any():
        filled = cv2.inpaint(np.clip(np.round(mean), 0, 255).astype(np.uint8).reshape(h, w, channels), hidden, 5,
                             cv2.INPAINT_TELEA)
        mean[~known] = filled.reshape(h, w, channels)[~known]
        if transferred is not None and np.isfinite(transferred.error):
            moved = transferred.valid & ~known
            mean[moved] = transferred.values[moved]
            multiple[moved] = min(guess_multiple(transferred.error, known_noise(var, known)), float(hidden_noise))
        var[~known] = multiple[~known, None] ** 2 * np.median(var[known], axis=0)
    std = np.maximum(np.sqrt(var), min_std)
    bright = mean.mean(axis=2) >= dark_level
    ones = np.ones((h, w), np.float32)
    names = COLOR_THRESHOLDS if channels == 3 else GREY_THRESHOLDS
    model = cls(mean, std, ones, ones, ones, bright, dict.fromkeys(names, 1.0), detection_rate=detection_rate,
                dark_level=dark_level, min_std=min_std)
    alpha, cd2, d2 = (np.empty((h, w), np.float32) for _ in range(3))
    sums = np.zeros((3, h, w))
    for k in range(n):
        model._distortions(frames[k], alpha, cd2, d2)
        sums += keep[k] * np.stack([(alpha - 1.0) ** 2, cd2, d2])
    rms = np.sqrt(sums / np.maximum(count, 1))
    # alpha's spread (brightness ratios) grows with the guess's noise; CD and D are in units of s already.
    rms[0][~known] = multiple[~known] * np.median(rms[0][known])
    for stat in rms[1:]:
        stat[~known] = np.median(stat[known])
    use_alpha = model._use_alpha
    a = _floored(rms[0], use_alpha, MIN_ALPHA_NORMALISER)
    b = _floored(rms[1], use_alpha, MIN_CD_NORMALISER)
    c = _floored(rms[2], np.ones((h, w), bool), MIN_CD_NORMALISER)
    grid = (slice(None, None, SAMPLE_STEP), slice(None, None, SAMPLE_STEP))
    samples: dict[str, list[np.ndarray]] = {"diff": [], "cd": [], "alpha": []}
    for k in range(n):
        model._distortions(frames[k], alpha, cd2, d2)
        chosen = (keep[k] & known)[grid]
        samples["diff"].append((np.sqrt(d2) / c)[grid][chosen])
        colour = chosen & use_alpha[grid]
        samples["cd"].append((np.sqrt(cd2) / b)[grid][colour])
        samples["alpha"].append(((alpha - 1.0) / a)[grid][colour])
    stats = {key: np.concatenate(parts) for key, parts in samples.items()}
    r = detection_rate
    auto = {"diff": float(np.quantile(stats["diff"], r))}
    if channels == 3:
        auto["cd"] = float(np.quantile(stats["cd"], r)) if len(stats["cd"]) else math.inf
        auto["alpha_lo"] = float(np.quantile(stats["alpha"], 1.0 - r)) if len(stats["alpha"]) else -math.inf
        auto["alpha_hi"] = float(np.quantile(stats["alpha"], r)) if len(stats["alpha"]) else math.inf
        auto["min_brightness"] = DEFAULT_MIN_BRIGHTNESS
        auto["max_brightness"] = DEFAULT_MAX_BRIGHTNESS
    fitted = cls(mean, std, a, b, c, bright, auto, detection_rate=detection_rate, dark_level=dark_level, min_std=min_std)
    return fitted.with_thresholds(**(thresholds or {}))
