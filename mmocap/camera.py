"""Calibrated cameras: pinhole + OpenCV distortion, projection, mask undistortion, the HumanEva-like rig.

Conventions (docs/architecture.md): world metres, Z up; ``Xc = R @ X + t``;
``K = [[fx, skew, cx], [0, fy, cy], [0, 0, 1]]``; distortion ``(k1, k2, p1, p2, k3)`` in OpenCV's
order; pixel ``(u, v)`` = (column, row) with the centre of pixel ``[r, c]`` at ``(c, r)``.

Calibration files (HumanEva ``.cal``, OpenCV YAML, anipose, EasyMocap, Qualisys) are read and
written by :mod:`mmocap.calib`. :class:`CameraRig` is the cameras of one run: one image size per
camera, selection by name, the working resolution and the pinhole rig the kernels see.
"""


from __future__ import annotations

import dataclasses
import functools
import math
from collections.abc import Sequence

import cv2
import numpy as np

from mmocap.errors import MmocapError

#: Largest ``|R @ R.T - I|`` entry and ``|det R - 1|`` a camera accepts.
ROTATION_TOLERANCE = 1e-6
#: HumanEva-I's cameras in their order: three colour, four grey.
HUMANEVA_CAMERAS = ("C1", "C2", "C3", "BW1", "BW2", "BW3", "BW4")
def distort_normalized(x: np.ndarray, y: np.ndarray, dist: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Apply OpenCV's 5-coefficient lens model to normalised image coordinates.

    Parameters
    ----------
    x, y : ndarray of float64, any shape
        Ideal coordinates ``X/Z, Y/Z`` in the camera frame.
    dist : (5,) float64
        ``k1, k2, p1, p2, k3``.

    Returns
    -------
    xd, yd : ndarray of float64, same shape
        Distorted normalised coordinates.
    """
    k1, k2, p1, p2, k3 = dist
    r2 = x * x + y * y
    radial = 1.0 + r2 * (k1 + r2 * (k2 + r2 * k3))
    xd = x * radial + 2.0 * p1 * x * y + p2 * (r2 + 2.0 * x * x)
    yd = y * radial + p1 * (r2 + 2.0 * y * y) + 2.0 * p2 * x * y
    return xd, yd


def look_at_rotation(center: np.ndarray, target: np.ndarray) -> np.ndarray:
    """World-to-camera rotation of a camera at ``center`` looking at ``target``, image up = world +Z.

    Parameters
    ----------
    center, target : (3,) float64
        World positions (metres); the viewing direction must not be vertical.

    Returns
    -------
    (3, 3) float64
        Rows are the camera's x (image right), y (image down) and z (forward) axes in world
        coordinates.
    """
    forward = np.asarray(target, dtype=np.float64) - np.asarray(center, dtype=np.float64)
    forward /= np.linalg.norm(forward)
    right = np.cross(forward, [0.0, 0.0, 1.0])
    norm = np.linalg.norm(right)
    if norm < 1e-9:
        raise MmocapError("camera looks straight up or down; image orientation undefined", source="target")
    right /= norm
    down = np.cross(forward, right)
    return np.stack([right, down, forward])


def remap_mask(mask: np.ndarray, map_x: np.ndarray, map_y: np.ndarray) -> np.ndarray:
    """Resample a ``(H, W)`` bool/uint8 mask through ``cv2.remap`` maps (nearest, 0 outside); same dtype back."""
    out = cv2.remap(mask.view(np.uint8), map_x, map_y, cv2.INTER_NEAREST, borderMode=cv2.BORDER_CONSTANT, borderValue=0)
    return out.view(bool) if mask.dtype == np.bool_ else out


def _pinhole_to_distorted_grid(
    K: np.ndarray, dist: np.ndarray, width: int, height: int
) -> tuple[np.ndarray, np.ndarray]:
    """For every pixel of the ideal pinhole image, where it lies in the distorted image (with skew).

    Returns ``(map_x, map_y)``, ``(H, W) float32``.
    """
    u, v = np.meshgrid(np.arange(width, dtype=np.float64), np.arange(height, dtype=np.float64))
    fx, skew, cx = K[0]
    fy, cy = K[1, 1], K[1, 2]
    y = (v - cy) / fy
    x = (u - cx - skew * y) / fx
    xd, yd = distort_normalized(x, y, dist)
    return (fx * xd + skew * yd + cx).astype(np.float32), (fy * yd + cy).astype(np.float32)


@dataclasses.dataclass(frozen=True, eq=False)
class Camera:
    """One calibrated camera. Arrays are stored as read-only float64 copies.

    Attributes
    ----------
    name : str
        Camera name (``C1``, ``BW3``...).
    K : (3, 3) float64
        ``[[fx, skew, cx], [0, fy, cy], [0, 0, 1]]`` in pixels.
    dist : (5,) float64
        OpenCV distortion ``k1, k2, p1, p2, k3``.
    R : (3, 3) float64
        World-to-camera rotation (``Xc = R @ X + t``).
    t : (3,) float64
        World-to-camera translation, metres.
    width, height : int
        Image size in pixels.
    is_color : bool
        False for grey-level cameras (HumanEva's BW1-BW4).
    """

    name: str
    K: np.ndarray
    dist: np.ndarray
    R: np.ndarray
    t: np.ndarray
    width: int
    height: int
    is_color: bool = True

    def __post_init__(self):
        source = f"camera {self.name}"
        if not isinstance(self.name, str) or not self.name:
            raise MmocapError(f"name must be a non-empty string, got {self.name!r}", source="name")
        for field, shape in (("K", (3, 3)), ("dist", (5,)), ("R", (3, 3)), ("t", (3,))):
            try:
                value = np.array(getattr(self, field), dtype=np.float64)
            except (TypeError, ValueError):
                raise MmocapError(f"{field} is not numeric", source=source) from None
            if value.shape != shape:
                raise MmocapError(f"{field} must have shape {shape}, got {value.shape}", source=source)
            if not np.all(np.isfinite(value)):
                raise MmocapError(f"{field} has non-finite entries", source=source)
            value.setflags(write=False)
            object.__setattr__(self, field, value)
        K = self.K
        if K[1, 0] != 0 or K[2, 0] != 0 or K[2, 1] != 0 or K[2, 2] != 1:
            raise MmocapError("K must be [[fx, skew, cx], [0, fy, cy], [0, 0, 1]]", source=source)
        if K[0, 0] <= 0 or K[1, 1] <= 0:
            raise MmocapError(f"focal lengths must be positive, got fx={K[0, 0]}, fy={K[1, 1]}", source=source)
        orth = np.abs(self.R @ self.R.T - np.eye(3)).max()
        det = np.linalg.det(self.R)
        if orth > ROTATION_TOLERANCE or abs(det - 1.0) > ROTATION_TOLERANCE:
            raise MmocapError(
                f"singular/non-rotation R (|R R^T - I| = {orth:.2g}, det = {det:.6g})", source=source
            )
        for field in ("width", "height"):
            value = getattr(self, field)
            if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value <= 0:
                raise MmocapError(f"{field} must be a positive integer, got {value!r}", source=source)
            object.__setattr__(self, field, int(value))
        object.__setattr__(self, "is_color", bool(self.is_color))

    @property
    def center(self) -> np.ndarray:
        """(3,) float64: the camera centre in world coordinates, ``-R.T @ t``."""
        return -self.R.T @ self.t

    @property
    def focal(self) -> float:
        """``(fx + fy) / 2`` in pixels."""
        return float(self.K[0, 0] + self.K[1, 1]) / 2.0

    @property
    def projection_matrix(self) -> np.ndarray:
        """(3, 4) float64: ``K @ [R | t]`` (pinhole, no distortion)."""
        return self.K @ np.hstack([self.R, self.t[:, None]])

    @property
    def rvec(self) -> np.ndarray:
        """(3,) float64: ``R`` as a Rodrigues vector (OpenCV's ``rvec``)."""
        return cv2.Rodrigues(self.R)[0].ravel()

    def to_camera(self, points: np.ndarray) -> np.ndarray:
        """World points ``(N, 3)`` float64 (metres) to camera coordinates ``(N, 3)`` float64."""
        points = np.asarray(points, dtype=np.float64)
        if points.ndim != 2 or points.shape[1] != 3:
            raise MmocapError(f"must have shape (N, 3), got {points.shape}", source="points")
        return points @ self.R.T + self.t

    def project(self, points: np.ndarray, distort: bool = True) -> np.ndarray:
        """Project world points to pixels.

        Parameters
        ----------
        points : (N, 3) float64
            World positions, metres.
        distort : bool
            Apply the lens distortion (the raw image); False gives the ideal pinhole image that
            undistorted masks live in.

        Returns
        -------
        (N, 2) float64
            ``(u, v)`` = (column, row), OpenCV convention. Points at or behind the camera plane
            (``Zc <= 0``) give NaN.
        """
        xc = self.to_camera(points)
        z = xc[:, 2]
        with np.errstate(divide="ignore", invalid="ignore"):
            z = np.where(z > 0, z, np.nan)
            x, y = xc[:, 0] / z, xc[:, 1] / z
        if distort:
            x, y = distort_normalized(x, y, self.dist)
        K = self.K
        return np.stack([K[0, 0] * x + K[0, 1] * y + K[0, 2], K[1, 1] * y + K[1, 2]], axis=1)

    def undistort_maps(self) -> tuple[np.ndarray, np.ndarray]:
        """Maps turning a raw (distorted) image into the ideal pinhole image with the same ``K``.

        Returns
        -------
        map_x, map_y : (H, W) float32, read-only
            For ``cv2.remap(image, map_x, map_y, cv2.INTER_NEAREST)``: destination pixel ``[r, c]``
            samples the raw image at ``(map_x[r, c], map_y[r, c])``. Computed once per camera.
        """
        return self._maps

    @functools.cached_property
    def _maps(self) -> tuple[np.ndarray, np.ndarray]:
        if self.K[0, 1] == 0:
            map_x, map_y = cv2.initUndistortRectifyMap(
                self.K, self.dist, None, self.K, (self.width, self.height), cv2.CV_32FC1
            )
        else:
            # OpenCV drops the source camera's skew when building the maps: distort the grid ourselves.
            map_x, map_y = _pinhole_to_distorted_grid(self.K, self.dist, self.width, self.height)
        map_x.setflags(write=False)
        map_y.setflags(write=False)
        return map_x, map_y

    def __getstate__(self) -> dict:
        # Pickles (e.g. to worker processes) leave the cached maps behind: 2.4 MB per camera.
        state = self.__dict__.copy()
        state.pop("_maps", None)
        return state

    def undistort_mask(self, mask: np.ndarray) -> np.ndarray:
        """Undistort a ``(H, W)`` bool or uint8 mask (nearest neighbour); same dtype back, 0 outside."""
        mask = np.asarray(mask)
        if mask.shape != (self.height, self.width) or mask.dtype not in (np.bool_, np.uint8):
            raise MmocapError(
                f"expected a ({self.height}, {self.width}) bool/uint8 mask, got {mask.shape} {mask.dtype}",
                source="mask",
            )
        return remap_mask(mask, *self._maps)


def humaneva_like_rig(
    center: Sequence[float] = (0.0, 0.0, 0.0),
    radius: float = 5.0,
    camera_height: float = 1.5,
    width: int = 640,
    height: int = 480,
    seed: int = 0,
    aim_height: float = 0.6,
) -> list[Camera]:
    """Seven cameras around a capture volume, laid out like HumanEva-I.

    C1, C2, C3 (colour) at azimuths near 0, 100 and 200 degrees; BW1-BW4 (grey) in the corners
    (45, 135, 225, 315 degrees, 10 % further out). Each is jittered (azimuth +-3 deg, distance
    +-2 %, height +-5 cm), looks at the volume centre ``aim_height`` above the floor, has
    fx, fy in 765-795 px (at 640 x 480), principal point within 4 px of the image centre and
    barrel distortion (k1 -0.2..-0.3 for colour, -0.05..-0.1 for grey, small k2, p1, p2).

    The defaults keep a 1.7 m person (0.25 m half-width) standing anywhere within 1.5 m of the
    centre inside every image, distorted or not, with >= 7 px to spare. The field of view is
    ~43 x 34 deg: at 4.5 m such a person 1.5 m off-centre would leave it sideways, hence 5 m; and
    the cameras aim below the body's middle (0.6 m) because they must tilt ~11 deg down to keep
    the feet of a person 1.5 m nearer in view.

    Parameters
    ----------
    center : (3,) float
        Centre of the capture volume on the floor (world metres, Z up).
    radius : float
        Horizontal distance of the colour cameras from the centre, metres.
    camera_height : float
        Height of the cameras above the floor, metres.
    width, height : int
        Image size in pixels.
    seed : int
        Seed of the jitter; the rig is deterministic for a seed.
    aim_height : float
        Height of the point every camera looks at, above the volume centre, metres.

    Returns
    -------
    list of Camera
        ``[C1, C2, C3, BW1, BW2, BW3, BW4]``.
    """
    rng = np.random.default_rng(seed)
    center = np.asarray(center, dtype=np.float64)
    target = center + [0.0, 0.0, aim_height]
    azimuths = (0.0, 100.0, 200.0, 45.0, 135.0, 225.0, 315.0)  # the grey cameras in the corners, 10 % further out
    layout = [(name, azimuth, 1.0 if name.startswith("C") else 1.1, name.startswith("C"))
              for name, azimuth in zip(HUMANEVA_CAMERAS, azimuths)]
    scale = min(width / 640.0, height / 480.0)
    cameras = []
    for name, azimuth, distance, is_color in layout:
        angle = math.radians(azimuth + rng.uniform(-3.0, 3.0))
        r = radius * distance * rng.uniform(0.98, 1.02)
        position = center + [r * math.cos(angle), r * math.sin(angle), camera_height + rng.uniform(-0.05, 0.05)]
        R = look_at_rotation(position, target)
        fx = scale * rng.uniform(765.0, 795.0)
        fy = fx * rng.uniform(0.995, 1.005)
        cx = (width - 1) / 2.0 + scale * rng.uniform(-4.0, 4.0)
        cy = (height - 1) / 2.0 + scale * rng.uniform(-4.0, 4.0)
        K = np.array([[fx, 0.0, cx], [0.0, fy, cy], [0.0, 0.0, 1.0]])
        k1 = rng.uniform(-0.3, -0.2) if is_color else rng.uniform(-0.1, -0.05)
        dist = np.array([k1, rng.uniform(0.0, 0.15) * abs(k1), *rng.uniform(-1e-3, 1e-3, size=2), 0.0])
        cameras.append(Camera(name, K, dist, R, -R @ position, width, height, is_color))
    return cameras


def resized_camera(camera: Camera, width: int, height: int) -> Camera:
    """``camera`` seen in its image resized to ``width x height`` pixels.

    Pixel centres keep their meaning (the centre of pixel ``[r, c]`` is ``(c, r)``), so a point at
    ``u`` lands at ``u' = sx (u + 0.5) - 0.5`` with ``sx = width / camera.width`` (rows alike):
    ``fx``, ``skew`` and ``cx`` scale with ``sx``, ``fy`` and ``cy`` with ``sy``; the distortion,
    in normalised coordinates, and the pose stay. The same image resized by ``cv2.resize`` to that
    size shows the scene where the returned camera projects it.
    """
    width, height = int(width), int(height)
    if width == camera.width and height == camera.height:
        return camera
    sx, sy = width / camera.width, height / camera.height
    K = np.array(camera.K, dtype=np.float64)
    K[0, :] = [K[0, 0] * sx, K[0, 1] * sx, sx * (K[0, 2] + 0.5) - 0.5]
    K[1, 1:] = [K[1, 1] * sy, sy * (K[1, 2] + 0.5) - 0.5]
    return dataclasses.replace(camera, K=K, width=width, height=height)


def scaled_size(width: int, height: int, scale: float) -> tuple[int, int]:
    """An image size times ``scale``, rounded, at least 1 pixel a side."""
    return max(1, round(width * scale)), max(1, round(height * scale))


@dataclasses.dataclass(frozen=True, eq=False)
class CameraRig:
    """The cameras of one run, in the order used everywhere (masks, kernels, outputs).

    Each camera keeps its own image size. The fitness kernels draw every camera on one canvas (the
    largest width and height of the rig, :attr:`canvas`): a smaller camera's image sits in the
    canvas's top-left corner and its masks are padded with background there (:meth:`on_canvas`).

    Parameters
    ----------
    cameras : sequence of Camera
        At least one, with distinct names.
    """

    cameras: tuple[Camera, ...]

    def __post_init__(self):
        cameras = tuple(self.cameras)
        if not cameras:
            raise MmocapError("at least one camera is needed", source="cameras")
        names = [cam.name for cam in cameras]
        twice = sorted({name for name in names if names.count(name) > 1})
        if twice:
            raise MmocapError(f"camera names must be distinct; {', '.join(twice)} appear more than once", source="cameras")
        object.__setattr__(self, "cameras", cameras)

    def __len__(self) -> int:
        return len(self.cameras)

    def __iter__(self):
        return iter(self.cameras)

    def __getitem__(self, index: int) -> Camera:
        return self.cameras[index]

    @property
    def names(self) -> tuple[str, ...]:
        return tuple(cam.name for cam in self.cameras)

    def index(self, name: str, source: str = "cameras") -> int:
        """Position of the camera ``name``; MmocapError naming ``source`` and the rig's cameras if it has none."""
        if name not in self.names:
            raise MmocapError(f"no camera {name!r}; the cameras are {', '.join(self.names)}", source=source)
        return self.names.index(name)

    def select(self, names: Sequence[str] | None, source: str = "cameras") -> CameraRig:
        """The cameras ``names``, in that order (all of them when None)."""
        if names is None:
            return self
        if len(names) == 0 or len(set(names)) != len(names):
            raise MmocapError(f"needs distinct camera names, got {list(names)}", source=source)
        return CameraRig(tuple(self.cameras[self.index(name, source)] for name in names))

    def scaled(self, scale: float) -> CameraRig:
        """Every camera in its image resized by ``scale`` (:func:`scaled_size`, :func:`resized_camera`)."""
        if scale == 1.0:
            return self
        return CameraRig(tuple(resized_camera(cam, *scaled_size(cam.width, cam.height, scale)) for cam in self.cameras))

    def pinhole(self) -> CameraRig:
        """The cameras without distortion: the undistorted masks' geometry, which the kernels see."""
        return CameraRig(tuple(dataclasses.replace(cam, dist=np.zeros(5)) for cam in self.cameras))

    @property
    def canvas(self) -> tuple[int, int]:
        """``(height, width)`` of the image every camera is drawn in by the kernels: the largest of each."""
        return max(cam.height for cam in self.cameras), max(cam.width for cam in self.cameras)

    def on_canvas(self) -> CameraRig:
        """The cameras with the canvas's image size (the same ``K``: their images padded right and below)."""
        height, width = self.canvas
        return CameraRig(tuple(dataclasses.replace(cam, width=width, height=height) for cam in self.cameras))
