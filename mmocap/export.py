"""Export a run's tracked motion: TRC (OpenSim markers), BVH (skeleton animation), C3D and CSV.

Axes and units
--------------
Coordinates are the project's world frame (HumanEva's: metres, **Z up**, floor at z = 0; the
rest-pose subject faces -Y with its left side at +X), written in the chosen units. ``y_up=True``
rotates them into OpenSim's and BVH's usual Y-up frame with :data:`Y_UP`:
``(x, y, z) -> (-y, z, -x)``, a proper rotation that makes +Y up and turns the rest-pose subject to
face +X with its right side at +Z (OpenSim's model frame).

Marker formats (TRC, C3D, CSV) hold the 15 HumanEva joints of ``BodyModel.markers`` (pelvis,
thorax, head, shoulders, elbows, wrists, hips, knees, ankles). BVH holds the 16-joint skeleton with
the subject's rest offsets; each joint's rotation ``R_j = F_j Rz Ry Rx F_j^T`` (a rotation in the
world-aligned rest frame, see :mod:`mmocap.skeleton`) is written exactly as BVH ``Zrotation
Yrotation Xrotation`` channels: Euler angles (degrees) with ``R_j = Rz(z) Ry(y) Rx(x)``, so BVH's
own forward kinematics (``G_j = G_parent Trans(offset_j) R_j``) rebuilds our joint pivots.

Times are ``(frame - 1) / rate``: HumanEva video frame 1 is t = 0; the rate defaults to the
60 Hz of HumanEva-I's video and lies within :data:`RATE_RANGE`.

An export never replaces what it reads: the run's ``poses.csv``, ``errors.csv`` and ``run.json``,
and the files of the run's sequence (:func:`mmocap.atomic.check_not_input`).
"""

from __future__ import annotations

import math
import warnings
from pathlib import Path

import numpy as np

from mmocap import atomic
from mmocap.errors import MmocapError

# The run-folder readers live with the format they read; they are part of this module's API too.
from mmocap.run_folder import ERRORS_CSV, POSES_CSV, QUALITY_CSV, RUN_JSON, read_poses

FORMATS: tuple[str, ...] = ("trc", "bvh", "c3d", "csv")
#: File units per metre.
UNITS = {"m": 1.0, "cm": 100.0, "mm": 1000.0}
DEFAULT_UNITS = {"trc": "mm", "bvh": "cm", "c3d": "mm", "csv": "mm"}
DEFAULT_RATE = 60.0
RATE_RANGE = (0.1, 10_000.0)
"""Frame rates (Hz) an export takes: from a frame every 10 s to the fastest motion-capture systems."""
#: World (Z up) -> Y-up: ``(x, y, z) -> (-y, z, -x)``, rows are the new axes in world coordinates.
Y_UP = np.array([[0.0, -1.0, 0.0], [0.0, 0.0, 1.0], [-1.0, 0.0, 0.0]])
# The BVH leaves, whose End Site is the farthest vertex of their block (head top, fingertips, toes).
_BVH_LEAVES = ("Neck", "LWrist", "RWrist", "LAnkle", "RAnkle")


# -- conversions ----------------------------------------------------------------------------------


def unit_scale(units: str) -> float:
    """File units per metre for ``units`` in :data:`UNITS`; MmocapError listing them otherwise."""
    if units not in UNITS:
        raise MmocapError(f"unknown units {units!r}; choose one of {', '.join(UNITS)}", source="units")
    return UNITS[units]


def to_file_frame(points: np.ndarray, units: str, y_up: bool) -> np.ndarray:
    """World points ``(..., 3)`` metres -> file coordinates (units, optionally Y-up)."""
    points = np.asarray(points, dtype=np.float64)
    if y_up:
        points = points @ Y_UP.T
    return points * unit_scale(units)


def local_rotations(body, poses: np.ndarray) -> np.ndarray:
    """Each joint's rotation relative to its parent, ``(F, 51) -> (F, 16, 3, 3)``.

    Taken from our forward kinematics (``R_j = G_parent^T G_j``; the Root's is its world rotation),
    so it is ``F_j Rz Ry Rx F_j^T`` by construction.
    """
    from mmocap.skeleton import PARENTS, forward_kinematics

    rotations = forward_kinematics(poses, body.offsets, body.frames)[..., :3, :3]
    local = rotations.copy()
    for j, parent in enumerate(PARENTS):
        if parent >= 0:
            local[:, j] = np.swapaxes(rotations[:, parent], -1, -2) @ rotations[:, j]
    return local


def euler_zyx(rotations: np.ndarray) -> np.ndarray:
    """Angles ``(z, y, x)`` in radians with ``R = Rz(z) @ Ry(y) @ Rx(x)``, ``(..., 3, 3) -> (..., 3)``.

    y is in [-pi/2, pi/2]; at gimbal lock (``|y| = pi/2``) x is set to 0 and z carries the rest.
    """
    r = np.asarray(rotations, dtype=np.float64)
    cos_y = np.hypot(r[..., 0, 0], r[..., 1, 0])
    y = np.arctan2(-r[..., 2, 0], cos_y)
    regular = cos_y > 1e-9
    x = np.where(regular, np.arctan2(r[..., 2, 1], r[..., 2, 2]), 0.0)
    z = np.where(regular, np.arctan2(r[..., 1, 0], r[..., 0, 0]), np.arctan2(-r[..., 0, 1], r[..., 1, 1]))
    return np.stack([z, y, x], axis=-1)


def check_rate(rate: float, source: str = "rate", limits: tuple[float, float] = RATE_RANGE) -> float:
    """``rate`` if it is a frame rate in Hz within ``limits``; MmocapError naming ``source`` if not
    (an infinite rate made times of 0, a denormal one overflowed)."""
    low, high = limits
    if not (isinstance(rate, int | float) and math.isfinite(rate) and low <= rate <= high):
        raise MmocapError(f"must be a frame rate within {low:g}..{high:g} Hz, got {rate!r}", source=source)
    return float(rate)


def times(frames: np.ndarray, rate: float) -> np.ndarray:
    """Seconds of HumanEva video frames (frame 1 at t = 0), ``(F,) float64``."""
    return (np.asarray(frames, dtype=np.float64) - 1.0) / check_rate(rate)


# -- writers --------------------------------------------------------------------------------------


def write_trc(path: str | Path, names, frames: np.ndarray, points: np.ndarray, rate: float = DEFAULT_RATE,
              units: str = "mm", y_up: bool = False) -> None:
    """Write an OpenSim TRC marker file (tab-separated, ``PathFileType 4 (X/Y/Z)``), atomically.

    Parameters
    ----------
    path : str or Path
    names : sequence of str
        Marker names, M of them.
    frames : (F,) int
        Video frame numbers, written in ``Frame#``; ``Time`` is ``(frame - 1) / rate``.
    points : (F, M, 3) float64
        World positions, metres.
    rate : float
        ``DataRate`` = ``CameraRate`` = ``OrigDataRate``, Hz.
    units : {"mm", "cm", "m"}
    y_up : bool
        Rotate into the Y-up frame (:data:`Y_UP`).
    """
    path = Path(path)
    names = list(names)
    coords = to_file_frame(points, units, y_up)
    seconds = times(frames, rate)
    n_frames, n_markers = coords.shape[:2]
    lines = [
        f"PathFileType\t4\t(X/Y/Z)\t{path.name}",
        "DataRate\tCameraRate\tNumFrames\tNumMarkers\tUnits\tOrigDataRate\tOrigDataStartFrame\tOrigNumFrames",
        f"{rate:.2f}\t{rate:.2f}\t{n_frames}\t{n_markers}\t{units}\t{rate:.2f}\t{int(frames[0])}\t{n_frames}",
        "Frame#\tTime\t" + "\t".join(f"{name}\t\t" for name in names),
        "\t\t" + "\t".join(f"X{i + 1}\tY{i + 1}\tZ{i + 1}" for i in range(n_markers)),
        "",  # OpenSim's own writer leaves a blank line before the data
    ]
    for frame, t, row in zip(frames, seconds, coords.reshape(n_frames, -1)):
        lines.append(f"{int(frame)}\t{t:.6f}\t" + "\t".join(f"{v:.6f}" for v in row))
    atomic.write_text(path, "\n".join(lines) + "\n")


def write_csv(path: str | Path, names, frames: np.ndarray, points: np.ndarray, rate: float = DEFAULT_RATE,
              units: str = "mm", y_up: bool = False) -> None:
    """Write markers as a wide CSV: ``frame, time_s, <name>_x_<units>, <name>_y_<units>, <name>_z_<units>, ...``."""
    coords = to_file_frame(points, units, y_up)
    seconds = times(frames, rate)
    header = ["frame", "time_s"] + [f"{name}_{axis}_{units}" for name in names for axis in "xyz"]
    lines = [",".join(header)]
    for frame, t, row in zip(frames, seconds, coords.reshape(len(frames), -1)):
        lines.append(f"{int(frame)},{t:.6f}," + ",".join(f"{v:.6f}" for v in row))
    atomic.write_text(path, "\n".join(lines) + "\n")


def write_c3d(path: str | Path, names, frames: np.ndarray, points: np.ndarray, rate: float = DEFAULT_RATE,
              units: str = "mm", y_up: bool = False) -> None:
    """Write markers to a C3D file (float points, ``POINT:UNITS``, start frame = first video frame), atomically.

    Frames missing between the first and the last (none in a normal run) get invalid points
    (residual -1). ``POINT:X_SCREEN``/``Y_SCREEN`` say which axes point right and up on screen.
    """
    import c3d

    coords = to_file_frame(points, units, y_up)
    frames = np.asarray(frames, dtype=np.int64)
    writer = c3d.Writer(point_rate=float(rate), analog_rate=0.0, point_scale=-1.0, point_units=units.ljust(4))
    writer.set_point_labels(list(names))
    writer.set_start_frame(int(frames[0]))
    writer.set_screen_axis("+X", "+Y" if y_up else "+Z")
    by_frame = dict(zip(frames.tolist(), coords))
    n_markers = coords.shape[1]
    for frame in range(int(frames[0]), int(frames[-1]) + 1):
        block = np.zeros((n_markers, 5))
        if frame in by_frame:
            block[:, :3] = by_frame[frame]
        else:
            block[:, 3] = -1.0
        writer.add_frames([(block, np.zeros((0, 0)))])
    with atomic.atomic_path(path) as tmp, open(tmp, "wb") as handle, warnings.catch_warnings():
        warnings.filterwarnings("ignore", "No analog data found")  # markers only, by design
        writer.write(handle)


def bvh_end_sites(body) -> dict[str, np.ndarray]:
    """End Site offsets (metres, world-aligned rest frame) of the BVH leaves: their block's farthest vertex."""
    from mmocap.skeleton import JOINTS

    local = np.stack([body.vx, body.vy, body.vz], axis=1).astype(np.float64)
    sites = {}
    for name in _BVH_LEAVES:
        j = JOINTS.index(name)
        block = local[body.joint_start[j] : body.joint_start[j + 1]]
        sites[name] = block[np.argmax(np.linalg.norm(block, axis=1))] if len(block) else np.zeros(3)
    return sites


def write_bvh(path: str | Path, body, frames: np.ndarray, poses: np.ndarray, rate: float = DEFAULT_RATE,
              units: str = "cm", y_up: bool = False) -> None:
    """Write the tracked skeleton as a BVH animation, atomically.

    The hierarchy is the 16-joint skeleton (:data:`mmocap.skeleton.JOINTS`, children in that
    order) with the body's rest offsets in ``units``; the Root has ``Xposition Yposition
    Zposition Zrotation Yrotation Xrotation``, every other joint ``Zrotation Yrotation
    Xrotation`` (degrees, ``R = Rz Ry Rx``, the exact local rotation, see the module docstring);
    the leaves end in End Sites at the head top, fingertips and toes. All-zero rotations and a
    Root position at the rest pivot give the rest (A-)pose.

    BVH has no frame numbers: motion line ``k`` (0-based) is video frame ``frames[0] + k``, so
    ``frames`` must be consecutive (a run's are), and ``Frame Time`` is ``1 / rate`` at full precision.
    """
    from mmocap.skeleton import JOINTS, PARENTS

    gaps = np.flatnonzero(np.diff(np.asarray(frames)) != 1)
    if gaps.size:
        raise MmocapError(f"frames are not consecutive (after frame {int(frames[gaps[0]])} comes {int(frames[gaps[0] + 1])}); "
                          "BVH has no frame numbers, export trc, c3d or csv instead", source=path)

    scale = unit_scale(units)
    axes = Y_UP if y_up else np.eye(3)
    local = local_rotations(body, poses)
    angles = np.degrees(euler_zyx(axes @ local @ axes.T))  # (F, 16, 3) z, y, x
    angles = np.unwrap(angles, period=360.0, axis=0)  # continuous curves for animation tools
    root = (poses[:, :3] @ axes.T) * scale
    offsets = (body.offsets @ axes.T) * scale
    sites = {name: axes @ site * scale for name, site in bvh_end_sites(body).items()}

    # Lengths to 1e-9 m whatever the units (errors add up along a chain), angles to 1e-6 degrees.
    decimals = 9 - round(np.log10(scale))

    def vec(v, places=decimals) -> str:
        return " ".join(f"{float(c):.{places}f}" for c in v)

    lines = ["HIERARCHY"]

    def emit(j: int, depth: int) -> None:
        pad = "  " * depth
        if PARENTS[j] < 0:
            lines.extend([f"{pad}ROOT {JOINTS[j]}", f"{pad}{{", f"{pad}  OFFSET 0.000000 0.000000 0.000000",
                          f"{pad}  CHANNELS 6 Xposition Yposition Zposition Zrotation Yrotation Xrotation"])
        else:
            lines.extend([f"{pad}JOINT {JOINTS[j]}", f"{pad}{{", f"{pad}  OFFSET {vec(offsets[j])}",
                          f"{pad}  CHANNELS 3 Zrotation Yrotation Xrotation"])
        children = [c for c in range(len(JOINTS)) if PARENTS[c] == j]
        for child in children:
            emit(child, depth + 1)
        if not children:
            lines.extend([f"{pad}  End Site", f"{pad}  {{", f"{pad}    OFFSET {vec(sites[JOINTS[j]])}", f"{pad}  }}"])
        lines.append(f"{pad}}}")

    emit(0, 0)
    # Full precision: Blender's importer sets the scene rate from 1 / Frame Time, and 0.01666667
    # gives 59.99998 fps, a "custom" rate; repr(1 / 60) reads back as exactly 60.
    lines += ["MOTION", f"Frames: {len(frames)}", f"Frame Time: {1.0 / rate!r}"]
    # Depth-first order of the hierarchy above is JOINTS order (parents precede children there).
    for position, frame_angles in zip(root, angles):
        lines.append(vec(position) + " " + " ".join(vec(a, 6) for a in frame_angles))
    atomic.write_text(path, "\n".join(lines) + "\n")


def export_run(folder: str | Path, fmt: str, output: str | Path | None = None, *, units: str | None = None,
               y_up: bool = False, rate: float = DEFAULT_RATE, body=None) -> Path:
    """Export a run folder's poses in ``fmt`` (one of :data:`FORMATS`).

    Parameters
    ----------
    folder : str or Path
        The run folder (``poses.csv``, ``run.json``).
    fmt : {"trc", "bvh", "c3d", "csv"}
    output : path, optional
        Default ``<folder>/motion.<fmt>``.
    units : {"mm", "cm", "m"}, optional
        Default :data:`DEFAULT_UNITS` of the format.
    y_up : bool
        Rotate into the Y-up frame (:data:`Y_UP`).
    rate : float
        Frame rate, Hz.
    body : BodyModel, optional
        The run's body; rebuilt from ``run.json`` (reopening its sequence) when omitted.

    Returns
    -------
    Path
        The file written (whole, or not at all).
    """
    if fmt not in FORMATS:
        raise MmocapError(f"unknown export format {fmt!r}; choose one of {', '.join(FORMATS)}", source="--format")
    units = DEFAULT_UNITS[fmt] if units is None else units
    unit_scale(units)
    rate = check_rate(rate, "--rate")
    folder = Path(folder)
    output = folder / f"motion.{fmt}" if output is None else Path(output)
    inputs = [folder / name for name in (POSES_CSV, ERRORS_CSV, QUALITY_CSV, RUN_JSON)]
    atomic.check_not_input(atomic.check_target(output, source="--out"), inputs, source="--out")
    from mmocap.locks import check_not_written

    check_not_written(folder, "export")
    run = read_poses(folder)
    if body is None:
        from mmocap.inputs import open_run

        opened = open_run(folder)
        body = opened.body
        if opened.sequence.data_folder is not None:  # never write inside the sequence's own folder
            atomic.check_not_input(output, [opened.sequence.data_folder], source="--out")
    if fmt == "bvh":
        write_bvh(output, body, run.frames, run.poses, rate, units, y_up)
    else:
        writer = {"trc": write_trc, "c3d": write_c3d, "csv": write_csv}[fmt]
        writer(output, body.marker_names, run.frames, body.markers(run.poses), rate, units, y_up)
    return output
