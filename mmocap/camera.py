"""Calibrated cameras: pinhole + OpenCV distortion, projection, mask undistortion, file formats.

Conventions (docs/architecture.md): world metres, Z up; ``Xc = R @ X + t``;
``K = [[fx, skew, cx], [0, fy, cy], [0, 0, 1]]``; distortion ``(k1, k2, p1, p2, k3)`` in OpenCV's
order; pixel ``(u, v)`` = (column, row) with the centre of pixel ``[r, c]`` at ``(c, r)``.

HumanEva ``.cal`` files come from the HumanEva toolkit (Sigal, Brown University), whose
``ReadSpicaCalib.m``/``WriteSpicaCalib.m`` read/write, one number per line (``%f``):
``fc`` (fx, fy), ``cc`` (cx, cy), ``alpha_c``, ``kc`` (5), ``Rc_ext`` row-major (9), ``Tc_ext`` (3),
with ``Xc = Rc_ext * X + Tc_ext``; ``project2d.m`` projects with Bouguet's Caltech toolbox
``project_points2``. In that toolbox ``kc = [k1, k2, p1, p2, k3]`` (``kc(5)`` multiplies r^6), i.e.
OpenCV's order, and ``alpha_c`` is the skew *coefficient*: ``u = fc(1) * (xd + alpha_c * yd) + cc(1)``,
so ``K[0, 1] = alpha_c * fx``. Its pixel origin is the centre of the top-left pixel, as OpenCV's.
HumanEva's mocap, hence ``Tc_ext``, is in millimetres.
"""

from __future__ import annotations

import dataclasses
import functools
import math
import re
from collections.abc import Sequence
from pathlib import Path

import cv2
import numpy as np

from mmocap import atomic
from mmocap.errors import MmocapError

#: Largest ``|R @ R.T - I|`` entry and ``|det R - 1|`` a camera accepts.
ROTATION_TOLERANCE = 1e-6
#: ``.cal`` files print R with 6 decimals (``%f``), orthonormal to ~1e-6 only: the reader snaps R
#: to the nearest rotation when it is this close to one, and rejects it otherwise.
CAL_ROTATION_TOLERANCE = 1e-3
CAL_FIELDS = ("fx", "fy", "cx", "cy", "skew") + ("k1", "k2", "p1", "p2", "k3") + tuple(
    f"R{i}{j}" for i in range(3) for j in range(3)
) + ("Tx_mm", "Ty_mm", "Tz_mm")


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


def _is_color_name(name: str) -> bool:
    """HumanEva naming: BW* cameras are grey, the others colour."""
    return not name.upper().startswith("BW")


def _nearest_rotation(R: np.ndarray, source: str | Path) -> np.ndarray:
    """Snap an almost-rotation to the closest rotation (SVD); reject a singular or far one."""
    if not np.all(np.isfinite(R)):
        raise MmocapError("R has non-finite entries", source=source)
    u, _, vt = np.linalg.svd(R)
    snapped = u @ vt
    if np.linalg.det(snapped) < 0 or np.abs(snapped - R).max() > CAL_ROTATION_TOLERANCE:
        raise MmocapError(f"singular/non-rotation R (det = {np.linalg.det(R):.6g})", source=source)
    return snapped


def read_humaneva_cal(path: str | Path, name: str | None = None, width: int = 640, height: int = 480) -> Camera:
    """Read a HumanEva-I ``.cal`` calibration (format: module docstring).

    Parameters
    ----------
    path : str or Path
        The ``.cal`` file: 22 whitespace-separated numbers.
    name : str, optional
        Camera name; default the file stem (``C1.cal`` -> ``C1``). Names starting with ``BW`` give
        a grey camera.
    width, height : int
        Image size (not stored in the file; HumanEva-I is 640 x 480).

    Returns
    -------
    Camera
        With ``t`` converted from millimetres to metres.
    """
    path = Path(path)
    try:
        tokens = path.read_text(encoding="utf-8").split()
    except (OSError, UnicodeDecodeError) as exc:
        raise MmocapError(f"cannot read calibration: {exc.__class__.__name__}: {exc}", source=path) from None
    if len(tokens) != len(CAL_FIELDS):
        raise MmocapError(
            f"expected {len(CAL_FIELDS)} numbers (fx fy cx cy skew, k1 k2 p1 p2 k3, R row-major, T mm), "
            f"found {len(tokens)}",
            source=path,
        )
    values = np.empty(len(CAL_FIELDS))
    for i, (field, token) in enumerate(zip(CAL_FIELDS, tokens)):
        try:
            values[i] = float(token)
        except ValueError:
            raise MmocapError(f"{field} (number {i + 1}) is not a number: {token!r}", source=path) from None
    if not np.all(np.isfinite(values)):
        raise MmocapError("calibration has non-finite numbers", source=path)
    fx, fy, cx, cy, alpha = values[:5]
    K = np.array([[fx, alpha * fx, cx], [0.0, fy, cy], [0.0, 0.0, 1.0]])
    R = _nearest_rotation(values[10:19].reshape(3, 3), path)
    name = path.stem if name is None else name
    try:
        return Camera(name, K, values[5:10], R, values[19:22] / 1000.0, width, height, _is_color_name(name))
    except MmocapError as exc:
        raise MmocapError(str(exc), source=path) from None


def write_humaneva_cal(camera: Camera, path: str | Path) -> None:
    """Write ``camera`` as a HumanEva ``.cal`` file (atomically, full float64 precision, T in mm)."""
    K = camera.K
    values = [K[0, 0], K[1, 1], K[0, 2], K[1, 2], K[0, 1] / K[0, 0], *camera.dist, *camera.R.ravel()]
    values += list(camera.t * 1000.0)
    atomic.write_text(path, "".join(f"{float(v)!r}\n" for v in values))


def _node_array(fs_node, field: str, path: Path, sizes: Sequence[int]) -> np.ndarray:
    """A numeric node (matrix or sequence) flattened to float64, with its size checked."""
    if fs_node.empty() or fs_node.isNone():
        raise MmocapError(f"missing field '{field}'", source=path)
    if fs_node.isSeq():
        values = [fs_node.at(i).real() for i in range(fs_node.size())]
        arr = np.array(values, dtype=np.float64)
    else:
        mat = fs_node.mat()
        if mat is None:
            raise MmocapError(f"field '{field}' is not a matrix or a list of numbers", source=path)
        arr = np.asarray(mat, dtype=np.float64).ravel()
    if arr.size not in sizes:
        counts = " or ".join(map(str, sizes))
        raise MmocapError(f"field '{field}' must have {counts} numbers, got {arr.size}", source=path)
    return arr


def _node_int(fs_node, field: str, path: Path) -> int:
    if fs_node.empty() or fs_node.isNone():
        raise MmocapError(f"missing field '{field}'", source=path)
    if not (fs_node.isInt() or fs_node.isReal()) or fs_node.real() != math.floor(fs_node.real()):
        raise MmocapError(f"field '{field}' must be an integer", source=path)
    return int(fs_node.real())


def read_opencv_yaml(path: str | Path) -> list[Camera]:
    """Read cameras from an OpenCV ``FileStorage`` YAML file.

    The file holds a sequence ``cameras``; each item is a map with ``name`` (string), ``width``,
    ``height`` (integers), ``K`` (3x3), ``dist`` (4 or 5 numbers: k1 k2 p1 p2 [k3]), ``R`` (3x3) or
    ``rvec`` (3, Rodrigues), ``t`` (3, **metres**) and optionally ``is_color`` (0/1; default: not
    named ``BW*``). Matrices may be ``!!opencv-matrix`` nodes or plain lists.

    Returns
    -------
    list of Camera
        In file order.
    """
    path = Path(path)
    if not path.is_file():
        raise MmocapError("no such calibration file", source=path)
    try:
        fs = cv2.FileStorage(str(path), cv2.FILE_STORAGE_READ | cv2.FILE_STORAGE_FORMAT_YAML)
    except (cv2.error, SystemError) as exc:
        # The bindings wrap parse errors in a SystemError whose cause holds OpenCV's message.
        detail = str(exc.__cause__ if isinstance(exc, SystemError) and exc.__cause__ else exc).strip()
        where = re.search(r"\((\d+)\): (.*?)'?$", detail)
        detail = f"line {where[1]}: {where[2]}" if where else detail.splitlines()[-1]
        raise MmocapError(f"not a readable OpenCV YAML file ({detail})", source=path) from None
    try:
        if not fs.isOpened():
            raise MmocapError("not a readable OpenCV YAML file", source=path)
        seq = fs.getNode("cameras")
        if seq.empty() or seq.isNone() or not seq.isSeq() or seq.size() == 0:
            raise MmocapError("missing field 'cameras' (a non-empty sequence of camera maps)", source=path)
        cameras = []
        for i in range(seq.size()):
            node = seq.at(i)
            where = f"cameras[{i}]"
            if not node.isMap():
                raise MmocapError(f"{where} is not a map", source=path)
            name_node = node.getNode("name")
            if name_node.empty() or name_node.isNone() or not name_node.isString():
                raise MmocapError(f"missing field '{where}.name'", source=path)
            name = name_node.string()
            where = f"cameras[{i}] ({name})"
            K = _node_array(node.getNode("K"), f"{where}.K", path, (9,)).reshape(3, 3)
            dist = _node_array(node.getNode("dist"), f"{where}.dist", path, (4, 5))
            dist = np.concatenate([dist, np.zeros(5 - dist.size)])
            if not node.getNode("R").empty():
                R = _node_array(node.getNode("R"), f"{where}.R", path, (9,)).reshape(3, 3)
            elif not node.getNode("rvec").empty():
                R = cv2.Rodrigues(_node_array(node.getNode("rvec"), f"{where}.rvec", path, (3,)))[0]
            else:
                raise MmocapError(f"missing field '{where}.R' (or '{where}.rvec')", source=path)
            t = _node_array(node.getNode("t"), f"{where}.t", path, (3,))
            width = _node_int(node.getNode("width"), f"{where}.width", path)
            height = _node_int(node.getNode("height"), f"{where}.height", path)
            color_node = node.getNode("is_color")
            is_color = _is_color_name(name) if color_node.empty() else bool(color_node.real())
            try:
                cameras.append(Camera(name, K, dist, R, t, width, height, is_color))
            except MmocapError as exc:
                raise MmocapError(str(exc), source=path) from None
        return cameras
    finally:
        fs.release()


def write_opencv_yaml(cameras: Sequence[Camera], path: str | Path) -> None:
    """Write ``cameras`` to an OpenCV YAML file in the layout :func:`read_opencv_yaml` reads (atomic)."""
    if len(cameras) == 0:
        raise MmocapError("at least one camera is needed", source="cameras")
    with atomic.atomic_path(path) as tmp:
        fs = cv2.FileStorage(str(tmp), cv2.FILE_STORAGE_WRITE | cv2.FILE_STORAGE_FORMAT_YAML)
        try:
            fs.startWriteStruct("cameras", cv2.FileNode_SEQ)
            for cam in cameras:
                fs.startWriteStruct("", cv2.FileNode_MAP)
                fs.write("name", cam.name)
                fs.write("width", cam.width)
                fs.write("height", cam.height)
                fs.write("is_color", int(cam.is_color))
                fs.write("K", np.array(cam.K))
                fs.write("dist", np.array(cam.dist).reshape(1, 5))
                fs.write("R", np.array(cam.R))
                fs.write("t", np.array(cam.t).reshape(3, 1))
                fs.endWriteStruct()
            fs.endWriteStruct()
        finally:
            fs.release()


def humaneva_like_rig(
    center: Sequence[float] = (0.0, 0.0, 0.0),
    radius: float = 5.0,
    height: float = 1.5,
    width: int = 640,
    height_px: int = 480,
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
    height : float
        Camera height above the floor, metres.
    width, height_px : int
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
    layout = [("C1", 0.0, 1.0, True), ("C2", 100.0, 1.0, True), ("C3", 200.0, 1.0, True)] + [
        (f"BW{i + 1}", 45.0 + 90.0 * i, 1.1, False) for i in range(4)
    ]
    scale = min(width / 640.0, height_px / 480.0)
    cameras = []
    for name, azimuth, distance, is_color in layout:
        angle = math.radians(azimuth + rng.uniform(-3.0, 3.0))
        r = radius * distance * rng.uniform(0.98, 1.02)
        position = center + [r * math.cos(angle), r * math.sin(angle), height + rng.uniform(-0.05, 0.05)]
        R = look_at_rotation(position, target)
        fx = scale * rng.uniform(765.0, 795.0)
        fy = fx * rng.uniform(0.995, 1.005)
        cx = (width - 1) / 2.0 + scale * rng.uniform(-4.0, 4.0)
        cy = (height_px - 1) / 2.0 + scale * rng.uniform(-4.0, 4.0)
        K = np.array([[fx, 0.0, cx], [0.0, fy, cy], [0.0, 0.0, 1.0]])
        k1 = rng.uniform(-0.3, -0.2) if is_color else rng.uniform(-0.1, -0.05)
        dist = np.array([k1, rng.uniform(0.0, 0.15) * abs(k1), *rng.uniform(-1e-3, 1e-3, size=2), 0.0])
        cameras.append(Camera(name, K, dist, R, -R @ position, width, height_px, is_color))
    return cameras
