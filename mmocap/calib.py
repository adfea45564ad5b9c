"""Calibration converters: anipose/Pose2Sim TOML, EasyMocap YAML, HumanEva ``.cal``, OpenCV YAML and
Qualisys ``.qca.txt`` (read only).

Every reader returns a list of :class:`mmocap.camera.Camera` (``Xc = R @ X + t``, ``t`` in metres,
OpenCV's ``k1 k2 p1 p2 k3``) and every writer takes one; :func:`convert` chains the two.

Formats
-------
``anipose``
    A ``calibration.toml`` as written by anipose/aniposelib (sections ``cam_0``, ``cam_1``, ... and a
    ``metadata`` section) or Pose2Sim (sections named after the cameras, 4 distortion
    coefficients, sizes written as floats). Per camera: ``name``, ``size = [width, height]``,
    ``matrix`` (3x3), ``distortions`` (4 or 5: ``k1 k2 p1 p2 [k3]``), ``rotation`` (Rodrigues
    vector, world -> camera), ``translation`` (3), optionally ``fisheye`` (must be false: the
    fisheye model is not supported).
    **Units of ``translation``:** Pose2Sim writes metres; anipose writes the units of its
    calibration board's ``board_square_side_length``, which its docs give in millimetres. Hence
    ``units="auto"``: metres, unless a camera sits more than :data:`AUTO_MM_DISTANCE` units from the
    world origin (no capture volume is 100 m across, no real rig is 0.1 m across), then millimetres.
``easymocap``
    A folder with ``intri.yml`` (``names``, ``K_<name>``, ``dist_<name>`` (or ``D_<name>``), optional
    ``H_<name>``, ``W_<name>``) and ``extri.yml`` (``names``, ``Rot_<name>`` 3x3 and/or ``R_<name>``
    Rodrigues 3x1, ``T_<name>`` 3x1), OpenCV FileStorage YAML. EasyMocap requires ``T`` in metres;
    ``units="auto"`` applies the same check as above. ``Rot_`` wins over ``R_`` when both are given
    (it is exact; ``R_`` went through a Rodrigues conversion). Without ``H_``/``W_`` the image size
    must be passed (``size``).
``humaneva``
    A folder of ``<camera>.cal`` files (or one file), read in the HumanEva camera order (C1 C2 C3
    BW1-BW4, then any others by name). The files come from the HumanEva toolkit (Sigal, Brown
    University), whose ``ReadSpicaCalib.m``/``WriteSpicaCalib.m`` read/write, one number per line
    (``%f``): ``fc`` (fx, fy), ``cc`` (cx, cy), ``alpha_c``, ``kc`` (5), ``Rc_ext`` row-major (9),
    ``Tc_ext`` (3), with ``Xc = Rc_ext * X + Tc_ext``; ``project2d.m`` projects with Bouguet's Caltech
    toolbox ``project_points2``. In that toolbox ``kc = [k1, k2, p1, p2, k3]`` (``kc(5)`` multiplies
    r^6), i.e. OpenCV's order, and ``alpha_c`` is the skew *coefficient*: ``u = fc(1) * (xd + alpha_c
    * yd) + cc(1)``, so ``K[0, 1] = alpha_c * fx``. Its pixel origin is the centre of the top-left
    pixel, as OpenCV's. ``T`` is in mm (HumanEva's mocap units); the files hold no image size
    (default 640 x 480, or ``size``).
``opencv``
    The project's own OpenCV YAML (:func:`read_opencv_yaml`), ``t`` in metres.
``qualisys``
    A Qualisys Track Manager export ``*.qca.txt`` (XML), read as Pose2Sim reads it
    (:mod:`mmocap.qualisys`: sub-pixel units, the camera-axis convention); not written.

OpenCV YAML files are composed in memory and written by :mod:`mmocap.atomic`, because
``cv2.FileStorage`` does not report a failed write (a full disk would leave an empty file).

Checks
------
Every reader's cameras go through one check (:func:`_camera`), so that an absurd calibration is
refused with one line naming the file, the camera and the field, rather than a camera that
silently sees nothing or a numerical error later: the bounds of :mod:`mmocap.calib_checks`
(image size, focal lengths, skew, principal point, distortion, rotation, the camera's distance),
names that can name files (:func:`mmocap.config_input.check_path_name`: the HumanEva writer
makes ``<name>.cal``, a render ``<name>.mp4``), and each camera's name its own.
"""

from __future__ import annotations

import math
import re
import tomllib
from collections.abc import Callable, Sequence
from pathlib import Path

import cv2
import numpy as np

from mmocap import atomic
from mmocap.calib_checks import SNAP_TOLERANCE, bounds_problem, check_distinct_names, rotation_of_vector
from mmocap.camera import HUMANEVA_CAMERAS, Camera
from mmocap.config_input import check_path_name
from mmocap.errors import MmocapError

FORMATS: tuple[str, ...] = ("anipose", "easymocap", "humaneva", "opencv", "qualisys")
#: The formats :func:`write_cameras` writes.
WRITE_FORMATS: tuple[str, ...] = ("anipose", "easymocap", "humaneva", "opencv")
UNITS = {"m": 1.0, "cm": 0.01, "mm": 0.001}
#: ``units="auto"`` reads translations as millimetres when a camera centre is further than this
#: from the world origin (in the file's units).
AUTO_MM_DISTANCE = 100.0
_ANIPOSE_FIELDS = ("name", "size", "matrix", "distortions", "rotation", "translation")
#: The numbers of a HumanEva ``.cal`` file, in order (T in millimetres).
CAL_FIELDS = ("fx", "fy", "cx", "cy", "skew") + ("k1", "k2", "p1", "p2", "k3") + tuple(
    f"R{i}{j}" for i in range(3) for j in range(3)
) + ("Tx_mm", "Ty_mm", "Tz_mm")
_YAML_WRITE = cv2.FILE_STORAGE_WRITE | cv2.FILE_STORAGE_MEMORY | cv2.FILE_STORAGE_FORMAT_YAML


def infer_format(path: str | Path) -> str:
    """The calibration format a path names, from its file name (or, for a folder, its contents).

    ``*.toml`` -> anipose; ``intri.yml``/``extri.yml``, or a folder holding them -> easymocap;
    ``*.cal``, or a folder holding ``.cal`` files -> humaneva; other ``*.yml``/``*.yaml`` -> opencv;
    ``*.qca.txt`` -> qualisys.

    Raises
    ------
    MmocapError
        When nothing tells the format apart (e.g. a new, empty output folder).
    """
    path = Path(path)
    suffix = path.suffix.lower()
    if path.name.lower().endswith(".qca.txt"):
        return "qualisys"
    if suffix == ".toml":
        return "anipose"
    if path.name.lower() in ("intri.yml", "extri.yml", "intri.yaml", "extri.yaml"):
        return "easymocap"
    if suffix == ".cal":
        return "humaneva"
    if suffix in (".yml", ".yaml"):
        return "opencv"
    if path.is_dir():
        if (path / "intri.yml").exists() or (path / "extri.yml").exists():
            return "easymocap"
        if _cal_files(path):
            return "humaneva"
    raise MmocapError(f"cannot tell the calibration format from the name; give it ({', '.join(FORMATS)})", source=path)


def check_format(fmt: str) -> str:
    """``fmt`` if it is one of :data:`FORMATS`, else MmocapError listing them."""
    if fmt not in FORMATS:
        raise MmocapError(f"unknown calibration format {fmt!r}; choose one of {', '.join(FORMATS)}", source="format")
    return fmt


def read_cameras(path: str | Path, fmt: str | None = None, *, units: str = "auto",
                 size: tuple[int, int] | None = None) -> list[Camera]:
    """Read a calibration in any supported format.

    Parameters
    ----------
    path : str or Path
    fmt : str, optional
        One of :data:`FORMATS`; inferred from ``path`` when omitted (:func:`infer_format`).
    units : {"auto", "m", "cm", "mm"}
        Units of the translations in anipose and EasyMocap files (see the module docstring);
        HumanEva files are always mm and OpenCV YAML always metres.
    size : (width, height), optional
        Image size for files that do not store one (HumanEva; EasyMocap without ``H_``/``W_``).

    Returns
    -------
    list of Camera
        In file order, translations in metres.
    """
    fmt = infer_format(path) if fmt is None else check_format(fmt)
    if fmt == "anipose":
        cameras = read_anipose_toml(path, units=units)
    elif fmt == "easymocap":
        cameras = read_easymocap(path, units=units, size=size)
    elif fmt == "humaneva":
        cameras = read_humaneva_folder(path, size=size)
    elif fmt == "qualisys":
        from mmocap.qualisys import read_qualisys

        cameras = read_qualisys(path)
    else:
        cameras = read_opencv_yaml(path)
    return check_distinct_names(cameras, path)


def write_cameras(cameras: Sequence[Camera], path: str | Path, fmt: str | None = None, *, units: str = "m") -> list[Path]:
    """Write ``cameras`` in any supported format; every file atomically.

    Parameters
    ----------
    cameras : sequence of Camera
    path : str or Path
        A file for anipose and opencv; a folder (or its ``intri.yml``/``extri.yml``) for easymocap;
        a folder for humaneva.
    fmt : str, optional
        Inferred from ``path`` when omitted.
    units : {"m", "cm", "mm"}
        Units of the translations written to anipose and EasyMocap files.

    Returns
    -------
    list of Path
        The files written.
    """
    if len(cameras) == 0:
        raise MmocapError("no cameras to write", source=path)
    fmt = infer_format(path) if fmt is None else check_format(fmt)
    if fmt not in WRITE_FORMATS:
        raise MmocapError(f"{fmt} calibrations are read, not written; write one of {', '.join(WRITE_FORMATS)}", source=path)
    path = Path(path)
    check_distinct_names(cameras, path)
    if fmt == "anipose":
        write_anipose_toml(cameras, path, units=units)
        return [path]
    if fmt == "easymocap":
        return write_easymocap(cameras, path, units=units)
    if fmt == "humaneva":
        return write_humaneva_folder(cameras, path)
    write_opencv_yaml(cameras, path)
    return [path]


def convert(source: str | Path, target: str | Path, from_fmt: str | None = None, to_fmt: str | None = None, *,
            units: str = "auto", out_units: str = "m",
            size: tuple[int, int] | None = None) -> tuple[list[Camera], list[Path]]:
    """Read ``source`` and write its cameras to ``target``; returns (cameras, files written).

    Raises
    ------
    MmocapError
        As the reader and writer do, and when a file to write is one that was read (``target``
        is ``source``, or a folder of the same files), before anything is written.
    """
    from_fmt = infer_format(source) if from_fmt is None else check_format(from_fmt)
    cameras = read_cameras(source, from_fmt, units=units, size=size)
    to_fmt = infer_format(target) if to_fmt is None else check_format(to_fmt)
    read = input_paths(source, from_fmt)
    for path in output_paths(cameras, target, to_fmt):
        atomic.check_not_input(path, read, source=target)
    return cameras, write_cameras(cameras, target, to_fmt, units=out_units)


def input_paths(path: str | Path, fmt: str) -> list[Path]:
    """The files a reader of ``fmt`` reads at ``path``."""
    path = Path(path)
    if fmt == "easymocap":
        return list(_easymocap_paths(path))
    if fmt == "humaneva" and path.is_dir():
        return _cal_files(path)
    return [path]


def output_paths(cameras: Sequence[Camera], path: str | Path, fmt: str) -> list[Path]:
    """The files :func:`write_cameras` writes for ``cameras`` at ``path`` in ``fmt``."""
    path = Path(path)
    if fmt == "easymocap":
        return list(_easymocap_paths(path))
    if fmt == "humaneva" and path.suffix.lower() != ".cal":
        return [path / f"{cam.name}.cal" for cam in cameras]
    return [path]


# -- anipose / Pose2Sim TOML ----------------------------------------------------------------------


def read_anipose_toml(path: str | Path, units: str = "auto") -> list[Camera]:
    """Read an anipose or Pose2Sim ``calibration.toml`` (format: module docstring)."""
    path = Path(path)
    try:
        data = tomllib.loads(path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise MmocapError("no such calibration file", source=path) from None
    except (OSError, UnicodeDecodeError) as error:
        raise MmocapError(f"cannot read calibration: {error}", source=path) from None
    except tomllib.TOMLDecodeError as error:
        raise MmocapError(f"not valid TOML: {error}", source=path) from None
    sections = [(key, value) for key, value in data.items() if key != "metadata" and isinstance(value, dict)]
    if not sections:
        raise MmocapError("no camera sections (tables such as [cam_0] with name, size, matrix, ...)", source=path)
    raw = []
    for key, section in sections:
        for field in _ANIPOSE_FIELDS:
            if field not in section:
                raise MmocapError(f"missing field '{key}.{field}'", source=path)
        if section.get("fisheye", False):
            raise MmocapError(f"'{key}.fisheye' is true; only the pinhole + OpenCV distortion model is supported", source=path)
        name = section["name"]
        if not isinstance(name, str) or not name:
            raise MmocapError(f"field '{key}.name' must be a non-empty string", source=path)
        width, height = _numbers(section["size"], f"{key}.size", path, (2,))
        matrix = _numbers(section["matrix"], f"{key}.matrix", path, (9,)).reshape(3, 3)
        dist = _numbers(section["distortions"], f"{key}.distortions", path, (4, 5))
        rvec = _numbers(section["rotation"], f"{key}.rotation", path, (3,))
        tvec = _numbers(section["translation"], f"{key}.translation", path, (3,))
        raw.append((key, name, matrix, dist, rotation_of_vector(rvec, f"{key}.rotation", path), tvec,
                    _pixels(width, f"{key}.size", path), _pixels(height, f"{key}.size", path)))
    scale = _translation_scale(units, [(rot, t) for _, _, _, _, rot, t, _, _ in raw])
    return [
        _camera(name, matrix, dist, rot, scale * t, width, height, f"{key} ({name})", path)
        for key, name, matrix, dist, rot, t, width, height in raw
    ]


def write_anipose_toml(cameras: Sequence[Camera], path: str | Path, units: str = "m") -> None:
    """Write ``cameras`` as an anipose ``calibration.toml`` (``[cam_0]``... plus ``[metadata]``), atomically.

    Floats are written in full precision (``repr``), so a round trip is exact up to the Rodrigues
    conversion of the rotation. Pose2Sim reads the same layout.
    """
    import tomli_w

    scale = _unit_scale(units, for_writing=True)
    data = {}
    for i, cam in enumerate(cameras):
        data[f"cam_{i}"] = {
            "name": cam.name,
            "size": [cam.width, cam.height],
            "matrix": cam.K.tolist(),
            "distortions": cam.dist.tolist(),
            "rotation": cam.rvec.tolist(),
            "translation": (cam.t / scale).tolist(),
            "fisheye": False,
        }
    data["metadata"] = {"adjusted": False, "error": 0.0, "units": units, "written_by": "mmocap calib convert"}
    atomic.write_text(path, tomli_w.dumps(data))


# -- EasyMocap intri.yml / extri.yml --------------------------------------------------------------


def _easymocap_paths(path: Path) -> tuple[Path, Path]:
    folder = path.parent if path.name.lower() in ("intri.yml", "extri.yml", "intri.yaml", "extri.yaml") else path
    return folder / "intri.yml", folder / "extri.yml"


def read_easymocap(path: str | Path, units: str = "auto", size: tuple[int, int] | None = None) -> list[Camera]:
    """Read EasyMocap ``intri.yml`` + ``extri.yml`` from a folder (or the path of either file).

    Cameras come in the order of ``intri.yml``'s ``names``; each must also be in ``extri.yml``.
    """
    intri_path, extri_path = _easymocap_paths(Path(path))
    intri, extri = _open_storage(intri_path), None
    try:
        extri = _open_storage(extri_path)
        names = _names(intri, intri_path)
        extri_names = set(_names(extri, extri_path))
        raw = []
        for name in names:
            if name not in extri_names:
                raise MmocapError(f"missing camera '{name}' (listed in {intri_path.name} 'names')", source=extri_path)
            K = _matrix(intri, f"K_{name}", intri_path, (9,)).reshape(3, 3)
            dist_key = f"dist_{name}" if not intri.getNode(f"dist_{name}").empty() else f"D_{name}"
            dist = _matrix(intri, dist_key, intri_path, (4, 5), shown=f"dist_{name}")
            if not extri.getNode(f"Rot_{name}").empty():
                R = _matrix(extri, f"Rot_{name}", extri_path, (9,)).reshape(3, 3)
            elif not extri.getNode(f"R_{name}").empty():
                R = rotation_of_vector(_matrix(extri, f"R_{name}", extri_path, (3,)), f"R_{name}", extri_path)
            else:
                raise MmocapError(f"missing field 'Rot_{name}' (or 'R_{name}')", source=extri_path)
            t = _matrix(extri, f"T_{name}", extri_path, (3,))
            width, height = _easymocap_size(intri, name, intri_path, size)
            raw.append((name, K, dist, R, t, width, height))
    finally:
        intri.release()
        if extri is not None:
            extri.release()
    scale = _translation_scale(units, [(R, t) for _, _, _, R, t, _, _ in raw])
    return [_camera(name, K, dist, R, scale * t, w, h, name, extri_path) for name, K, dist, R, t, w, h in raw]


def write_easymocap(cameras: Sequence[Camera], path: str | Path, units: str = "m") -> list[Path]:
    """Write ``intri.yml`` and ``extri.yml`` (EasyMocap layout, full precision) into a folder.

    Both files are written to temporary names and renamed only when both are complete.
    """
    scale = _unit_scale(units, for_writing=True)
    intri_path, extri_path = _easymocap_paths(Path(path))
    names = [cam.name for cam in cameras]
    for name in names:  # they become keys (K_<name>), which OpenCV spells with these characters only
        if not re.fullmatch(r"[A-Za-z0-9_ -]+", name):
            raise MmocapError(f"camera {name!r}: EasyMocap's keys (K_<name>) take letters, digits, '_', '-' and spaces only",
                              source=intri_path)

    def name_list(storage) -> None:
        storage.startWriteStruct("names", cv2.FileNode_SEQ)
        for name in names:
            storage.write("", name)
        storage.endWriteStruct()

    def intrinsics(storage) -> None:
        name_list(storage)
        for cam in cameras:
            storage.write(f"K_{cam.name}", np.array(cam.K))
            storage.write(f"dist_{cam.name}", np.array(cam.dist).reshape(1, 5))
            storage.write(f"H_{cam.name}", cam.height)
            storage.write(f"W_{cam.name}", cam.width)

    def extrinsics(storage) -> None:
        name_list(storage)
        for cam in cameras:
            storage.write(f"R_{cam.name}", cam.rvec.reshape(3, 1))
            storage.write(f"Rot_{cam.name}", np.array(cam.R))
            storage.write(f"T_{cam.name}", (cam.t / scale).reshape(3, 1))

    atomic.write_files({intri_path: _yaml_text(intrinsics), extri_path: _yaml_text(extrinsics)})
    return [intri_path, extri_path]


def _yaml_text(fill: Callable) -> str:
    """The text of an OpenCV YAML file that ``fill(storage)`` writes (composed in memory)."""
    storage = cv2.FileStorage("calibration.yml", _YAML_WRITE)
    fill(storage)
    return storage.releaseAndGetString()


def _open_storage(path: Path):
    if not path.is_file():
        raise MmocapError("no such calibration file", source=path)
    try:
        storage = cv2.FileStorage(str(path), cv2.FILE_STORAGE_READ)
    except (cv2.error, SystemError) as error:
        # The bindings wrap parse errors in a SystemError whose cause holds OpenCV's message.
        detail = str(error.__cause__ if isinstance(error, SystemError) and error.__cause__ else error).strip()
        where = re.search(r"\((\d+)\): (.*?)'?$", detail)
        detail = f"line {where[1]}: {where[2]}" if where else (detail.splitlines()[-1] if detail else "parse error")
        raise MmocapError(f"not a readable OpenCV YAML file ({detail})", source=path) from None
    if not storage.isOpened():
        raise MmocapError("not a readable OpenCV YAML file", source=path)
    return storage


def _names(storage, path: Path) -> list[str]:
    node = storage.getNode("names")
    if node.empty() or node.isNone() or not node.isSeq() or node.size() == 0:
        raise MmocapError("missing field 'names' (a non-empty list of camera names)", source=path)
    names = []
    for i in range(node.size()):
        item = node.at(i)
        # EasyMocap writes names quoted; an unquoted 1 or 01 reads as a number.
        names.append(item.string() if item.isString() else str(int(item.real())))
    return names


def _node_numbers(node, field: str, path: Path, sizes: tuple[int, ...]) -> np.ndarray:
    """A numeric FileStorage node (a matrix or a list) flattened to float64, its size checked."""
    if node.empty() or node.isNone():
        raise MmocapError(f"missing field '{field}'", source=path)
    if node.isSeq():
        values = np.array([node.at(i).real() for i in range(node.size())], dtype=np.float64)
    else:
        mat = node.mat()
        if mat is None:
            raise MmocapError(f"field '{field}' is not a matrix or a list of numbers", source=path)
        values = np.asarray(mat, dtype=np.float64).ravel()
    if values.size not in sizes:
        raise MmocapError(f"field '{field}' must have {' or '.join(map(str, sizes))} numbers, got {values.size}", source=path)
    return values


def _matrix(storage, key: str, path: Path, sizes: tuple[int, ...], shown: str | None = None) -> np.ndarray:
    node = storage.getNode(key)
    if node.empty() or node.isNone():
        raise MmocapError(f"missing field '{key if shown is None else shown}'", source=path)
    return _node_numbers(node, key, path, sizes)


def _node_int(node, field: str, path: Path) -> int:
    if node.empty() or node.isNone():
        raise MmocapError(f"missing field '{field}'", source=path)
    if not (node.isInt() or node.isReal()) or node.real() != math.floor(node.real()):
        raise MmocapError(f"field '{field}' must be an integer", source=path)
    return int(node.real())


def _easymocap_size(storage, name: str, path: Path, size) -> tuple[int, int]:
    h_node, w_node = storage.getNode(f"H_{name}"), storage.getNode(f"W_{name}")
    if not h_node.empty() and not w_node.empty():
        return _pixels(w_node.real(), f"W_{name}", path), _pixels(h_node.real(), f"H_{name}", path)
    if size is None:
        raise MmocapError(f"missing field 'H_{name}'/'W_{name}' (image size); give the size (--size WIDTHxHEIGHT)", source=path)
    return size


# -- the project's OpenCV YAML --------------------------------------------------------------------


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
    fs = _open_storage(path)
    try:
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
            K = _node_numbers(node.getNode("K"), f"{where}.K", path, (9,)).reshape(3, 3)
            dist = _node_numbers(node.getNode("dist"), f"{where}.dist", path, (4, 5))
            dist = np.concatenate([dist, np.zeros(5 - dist.size)])
            if not node.getNode("R").empty():
                R = _node_numbers(node.getNode("R"), f"{where}.R", path, (9,)).reshape(3, 3)
            elif not node.getNode("rvec").empty():
                R = rotation_of_vector(_node_numbers(node.getNode("rvec"), f"{where}.rvec", path, (3,)), f"{where}.rvec", path)
            else:
                raise MmocapError(f"missing field '{where}.R' (or '{where}.rvec')", source=path)
            t = _node_numbers(node.getNode("t"), f"{where}.t", path, (3,))
            width = _node_int(node.getNode("width"), f"{where}.width", path)
            height = _node_int(node.getNode("height"), f"{where}.height", path)
            color_node = node.getNode("is_color")
            is_color = _is_color_name(name) if color_node.empty() else bool(color_node.real())
            cameras.append(_camera(name, K, dist, R, t, width, height, where, path, is_color=is_color))
        return cameras
    finally:
        fs.release()


def write_opencv_yaml(cameras: Sequence[Camera], path: str | Path) -> None:
    """Write ``cameras`` to an OpenCV YAML file in the layout :func:`read_opencv_yaml` reads (atomic)."""
    if len(cameras) == 0:
        raise MmocapError("at least one camera is needed", source="cameras")

    def fill(fs) -> None:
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

    atomic.write_text(path, _yaml_text(fill))


# -- HumanEva .cal files --------------------------------------------------------------------------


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
    name = path.stem if name is None else name
    return _camera(name, K, values[5:10], values[10:19].reshape(3, 3), values[19:22] / 1000.0, width, height, name, path)


def write_humaneva_cal(camera: Camera, path: str | Path) -> None:
    """Write ``camera`` as a HumanEva ``.cal`` file (atomically, full float64 precision, T in mm)."""
    atomic.write_text(path, _cal_text(camera))


def _cal_text(camera: Camera) -> str:
    K = camera.K
    values = [K[0, 0], K[1, 1], K[0, 2], K[1, 2], K[0, 1] / K[0, 0], *camera.dist, *camera.R.ravel()]
    values += list(camera.t * 1000.0)
    return "".join(f"{float(v)!r}\n" for v in values)


def camera_order(name: str) -> tuple:
    """Sort key: the HumanEva cameras in their order (C1 C2 C3 BW1-BW4), then the others by name, numbers as numbers."""
    if name in HUMANEVA_CAMERAS:
        return (0, HUMANEVA_CAMERAS.index(name))
    return (1, [int(part) if part.isdigit() else part for part in re.split(r"(\d+)", name)])


def read_humaneva_folder(path: str | Path, size: tuple[int, int] | None = None) -> list[Camera]:
    """Read every ``*.cal`` in a folder (in :func:`camera_order`), or one ``.cal`` file."""
    path = Path(path)
    width, height = (640, 480) if size is None else size
    if path.is_file():
        return [read_humaneva_cal(path, width=width, height=height)]
    if not path.is_dir():
        raise MmocapError("no such calibration file or folder", source=path)
    files = sorted(_cal_files(path), key=lambda file: camera_order(file.stem))
    if not files:
        raise MmocapError("no .cal files in the folder", source=path)
    return [read_humaneva_cal(file, width=width, height=height) for file in files]


def _cal_files(folder: Path) -> list[Path]:
    """The ``.cal`` files of a folder, without hidden ones (a killed writer's temporaries)."""
    return [file for file in folder.glob("*.cal") if not file.name.startswith(".")]


def write_humaneva_folder(cameras: Sequence[Camera], folder: str | Path) -> list[Path]:
    """Write one ``<name>.cal`` per camera into ``folder`` (T in mm; the image size is not stored), all or none."""
    folder = Path(folder)
    if folder.suffix.lower() == ".cal":
        if len(cameras) != 1:
            raise MmocapError(f"a .cal file holds one camera, got {len(cameras)}; give a folder", source=folder)
        write_humaneva_cal(cameras[0], folder)
        return [folder]
    check_distinct_names(cameras, folder)
    for cam in cameras:
        try:
            check_path_name(cam.name, "camera")
        except ValueError as error:
            raise MmocapError(f"{error}; its file <name>.cal would not lie in the folder", source=folder) from None
    paths = output_paths(cameras, folder, "humaneva")
    atomic.write_files({file: _cal_text(cam) for cam, file in zip(cameras, paths)})  # all or none
    return paths


# -- shared checks --------------------------------------------------------------------------------


def parse_size(text: str | None) -> tuple[int, int] | None:
    """``"640x480"`` -> ``(640, 480)``; None stays None."""
    if text is None:
        return None
    parts = text.lower().split("x")
    if len(parts) != 2 or not all(part.strip().isdigit() and int(part) > 0 for part in parts):
        raise MmocapError(f"expected WIDTHxHEIGHT in pixels, e.g. 640x480, got {text!r}", source="--size")
    return int(parts[0]), int(parts[1])


def _unit_scale(units: str, for_writing: bool = False) -> float:
    allowed = tuple(UNITS) if for_writing else ("auto", *UNITS)
    if units not in allowed:
        raise MmocapError(f"unknown units {units!r}; choose one of {', '.join(allowed)}", source="units")
    return UNITS.get(units, 1.0)


def _translation_scale(units: str, extrinsics: list[tuple[np.ndarray, np.ndarray]]) -> float:
    """Metres per file unit; ``auto`` picks mm when a camera centre is implausibly far for metres."""
    scale = _unit_scale(units)
    if units != "auto":
        return scale
    farthest = max(float(np.linalg.norm(R.T @ t)) for R, t in extrinsics)
    return UNITS["mm"] if farthest > AUTO_MM_DISTANCE else UNITS["m"]


def _numbers(value, field: str, path: Path, sizes: tuple[int, ...]) -> np.ndarray:
    try:
        array = np.array(value, dtype=np.float64).ravel()
    except (TypeError, ValueError):
        raise MmocapError(f"field '{field}' must be numbers", source=path) from None
    if array.size not in sizes:
        raise MmocapError(f"field '{field}' must have {' or '.join(map(str, sizes))} numbers, got {array.size}", source=path)
    if not np.all(np.isfinite(array)):
        raise MmocapError(f"field '{field}' has non-finite numbers", source=path)
    return array


def _pixels(value, field: str, path: Path) -> int:
    if not math.isfinite(value) or value <= 0 or value != math.floor(value):
        raise MmocapError(f"field '{field}' must hold positive whole pixel counts, got {value!r}", source=path)
    return int(value)


def _is_color_name(name: str) -> bool:
    """HumanEva naming: BW* cameras are grey, the others colour."""
    return not name.upper().startswith("BW")


def _snap_rotation(R: np.ndarray) -> np.ndarray | None:
    """The rotation nearest to ``R`` (SVD) when within :data:`SNAP_TOLERANCE` of it, else None.

    Files print rotations with few decimals (``.cal`` and EasyMocap files 6), orthonormal only to
    about 1e-6, which a :class:`Camera` would refuse.
    """
    u, _, vt = np.linalg.svd(R)
    snapped = u @ vt
    return snapped if np.linalg.det(snapped) > 0 and np.abs(snapped - R).max() <= SNAP_TOLERANCE else None


def _camera(name, K, dist, R, t, width, height, where: str, path: Path, is_color: bool | None = None) -> Camera:
    """A Camera from file values, with its errors naming the file and camera (R snapped, :func:`_snap_rotation`);
    ``is_color`` None: by the name (HumanEva's BW cameras are grey). Every reader's cameras come through here."""
    dist = np.concatenate([dist, np.zeros(5 - dist.size)])
    where = where if where.isprintable() else repr(where)[1:-1]  # the one line stays one line
    try:
        check_path_name(name, "name")
    except ValueError as error:
        raise MmocapError(f"camera {where}: {error}", source=path) from None
    K, R, t = (np.asarray(value, dtype=np.float64) for value in (K, R, t))
    snapped = None
    if all(np.all(np.isfinite(value)) for value in (K, dist, R, t)):  # else the Camera names the field
        problem = bounds_problem(K, dist, R, t, width, height)
        if problem is not None:
            raise MmocapError(f"camera {where}: {problem}", source=path)
        snapped = _snap_rotation(R)
        if snapped is None:
            raise MmocapError(f"camera {where}: singular/non-rotation R (det = {np.linalg.det(R):.6g})", source=path)
    try:
        return Camera(name, K, dist, R if snapped is None else snapped, t, width, height,
                      _is_color_name(name) if is_color is None else is_color)
    except MmocapError as error:
        raise MmocapError(f"camera {where}: {error}", source=path) from None
