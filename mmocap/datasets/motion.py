"""Motions for the synthetic sequences: a walk around a circle, standing gestures, or a BVH file.

Every motion is a function of time sampled at the mocap rate into ``(M, 51) float64`` pose
vectors (the layout of :mod:`mmocap.skeleton`), smooth and inside the joint limits
(:func:`mmocap.skeleton.load_joint_limits`), then put on the floor by :func:`place_on_floor`.

Angles that are natural in the world (an arm hanging down, an arm pointing forward) are built as
parent-relative rotation matrices in the rest (world-aligned) frame and turned into a joint's
local ``Rx, Ry, Rz`` by :func:`local_angles`, so the bone-aligned arm frames of the body model do
not leak into the motion code. Sign conventions used here (those of ``joint_limits.yaml``): hip
``Rx < 0`` swings the thigh forward, knee ``Rx > 0`` flexes, ankle ``Rx > 0`` points the toes
down, spine ``Rx > 0`` leans forward, elbow ``Rz > 0`` flexes (the rest pose has ~47 degrees).
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from mmocap.body import SkinnedMesh
from mmocap.errors import MmocapError
from mmocap.skeleton import (
    JOINTS,
    N_PARAMS,
    PARAM_NAMES,
    PARENTS,
    forward_kinematics,
    load_joint_limits,
)

#: Mocap sampling rate of the synthetic sequences (HumanEva's Vicon runs at 120 Hz).
MOCAP_RATE = 120.0

_J = {name: i for i, name in enumerate(JOINTS)}


def _slot(joint: str, axis: str) -> int:
    """Index of ``<joint>_<axis>`` in the pose vector."""
    return 3 + 3 * _J[joint] + "xyz".index(axis[-1].lower())


def axis_rotation(axis, angle) -> np.ndarray:
    """Rotation matrices about a unit ``axis`` (3,) by ``angle`` (N,) radians: ``(N, 3, 3)``."""
    axis = np.asarray(axis, dtype=np.float64)
    angle = np.atleast_1d(np.asarray(angle, dtype=np.float64))
    x, y, z = axis
    k = np.array([[0.0, -z, y], [z, 0.0, -x], [-y, x, 0.0]])
    s, c = np.sin(angle)[:, None, None], np.cos(angle)[:, None, None]
    return np.eye(3) + s * k + (1.0 - c) * (k @ k)


def local_angles(rotations: np.ndarray, frame: np.ndarray) -> np.ndarray:
    """Local ``(rx, ry, rz)`` of parent-relative rotations, given the joint's rest frame.

    Parameters
    ----------
    rotations : (N, 3, 3) float64
        ``R_j`` in the rest, world-aligned coordinates (``G_j = G_parent @ Trans @ R_j``).
    frame : (3, 3) float64
        The joint's rest frame ``F_j``.

    Returns
    -------
    (N, 3) float64
        Angles with ``F_j.T @ R_j @ F_j = Rz(rz) @ Ry(ry) @ Rx(rx)``.
    """
    m = np.einsum("ba,nbc,cd->nad", frame, rotations, frame)
    ry = np.arcsin(np.clip(-m[:, 2, 0], -1.0, 1.0))
    rx = np.arctan2(m[:, 2, 1], m[:, 2, 2])
    rz = np.arctan2(m[:, 1, 0], m[:, 0, 0])
    return np.stack([rx, ry, rz], axis=1)


def _minimal_rotation(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """The smallest rotation (3, 3) taking unit vector ``a`` onto unit vector ``b``."""
    axis = np.cross(a, b)
    s = np.linalg.norm(axis)
    if s < 1e-12:
        return np.eye(3)
    return axis_rotation(axis / s, np.arctan2(s, float(a @ b)))[0]


def _bone(mesh: SkinnedMesh, joint: str, child: str) -> np.ndarray:
    """Unit rest direction from ``joint``'s pivot to ``child``'s."""
    d = mesh.rest_pivots[_J[child]] - mesh.rest_pivots[_J[joint]]
    return d / np.linalg.norm(d)


def _smooth(x):
    """Smoothstep on [0, 1] (clipped): 0 and 1 with zero slope at both ends."""
    x = np.clip(x, 0.0, 1.0)
    return x * x * (3.0 - 2.0 * x)


def _bump(phase, centre, width):
    """A periodic Gaussian bump on the unit circle of phases (peak 1 at ``centre``)."""
    d = (phase - centre + 0.5) % 1.0 - 0.5
    return np.exp(-0.5 * (d / width) ** 2)


def _arm_angles(mesh: SkinnedMesh, side: str, upper_dir, forearm_hint, flexion: float) -> np.ndarray:
    """Shoulder angles (3,) and elbow Rz for an arm pose given in world-like terms.

    The upper arm points along ``upper_dir`` (torso frame, unit (3,)); the twist about it is chosen
    so that the forearm, at elbow flexion ``flexion`` (radians, 0 = straight), points as close to
    ``forearm_hint`` as it can. Returns ``(4,)``: shoulder rx, ry, rz, elbow rz.
    """
    shoulder, elbow, wrist = f"{side}Shoulder", f"{side}Elbow", f"{side}Wrist"
    upper_dir = np.asarray(upper_dir, float) / np.linalg.norm(upper_dir)
    hint = np.asarray(forearm_hint, float) / np.linalg.norm(forearm_hint)
    base = _minimal_rotation(_bone(mesh, shoulder, elbow), upper_dir)
    rest_flexion = np.arccos(np.clip(_bone(mesh, shoulder, elbow) @ _bone(mesh, elbow, wrist), -1.0, 1.0))
    elbow_rz = flexion - rest_flexion
    f_e = mesh.frames[_J[elbow]]
    elbow_rot = f_e @ axis_rotation([0.0, 0.0, 1.0], [elbow_rz])[0] @ f_e.T
    twists = np.linspace(-np.pi, np.pi, 181)
    candidates = axis_rotation(upper_dir, twists) @ base
    forearms = candidates @ elbow_rot @ _bone(mesh, elbow, wrist)
    best = candidates[int(np.argmax(forearms @ hint))]
    shoulder_angles = local_angles(best[None], mesh.frames[_J[shoulder]])[0]
    return np.append(shoulder_angles, elbow_rz)


def _hanging_arm(mesh: SkinnedMesh, side: str, outward: float, swing) -> np.ndarray:
    """Shoulder angles ``(N, 3)`` of an arm hanging ``outward`` radians from vertical, swung about X.

    ``swing`` (N,) radians: positive swings the arm forward. The twist keeps the elbow hinge
    bending the forearm forward, as in a relaxed walk.
    """
    sign = 1.0 if side == "L" else -1.0
    hanging = np.array([sign * np.sin(outward), 0.0, -np.cos(outward)])
    angles = _arm_angles(mesh, side, hanging, [0.0, -1.0, -0.2], np.radians(45.0))
    shoulder = f"{side}Shoulder"
    f_s = mesh.frames[_J[shoulder]]
    rest = f_s @ _euler_matrix(angles[:3]) @ f_s.T
    # Forward swing of a downward arm is a negative rotation about +X (see module docstring).
    swung = axis_rotation([1.0, 0.0, 0.0], -np.asarray(swing)) @ rest
    return local_angles(swung, f_s)


def _euler_matrix(angles) -> np.ndarray:
    """``Rz(rz) @ Ry(ry) @ Rx(rx)`` (3, 3) for ``angles`` = (rx, ry, rz)."""
    rx, ry, rz = angles
    return (axis_rotation([0, 0, 1.0], [rz]) @ axis_rotation([0, 1.0, 0], [ry]) @ axis_rotation([1.0, 0, 0], [rx]))[0]


def _leg_adduction(mesh: SkinnedMesh, side: str, half_step_width: float) -> float:
    """Hip Ry (radians) that brings the ankle to ``half_step_width`` from the body's mid-plane."""
    hip, ankle = mesh.rest_pivots[_J[f"{side}Hip"]], mesh.rest_pivots[_J[f"{side}Ankle"]]
    length = np.linalg.norm(ankle - hip)
    sign = 1.0 if side == "L" else -1.0
    # Rotating about +Y moves a downward leg towards -X: the left leg adducts with Ry > 0.
    return sign * (np.arcsin(np.clip((abs(ankle[0]) - half_step_width) / length, -1.0, 1.0)))


def walking(mesh: SkinnedMesh, duration: float, rate: float = MOCAP_RATE, seed: int = 0,
            radius: float = 1.5) -> np.ndarray:
    """A natural walk counter-clockwise around a circle centred on the world origin.

    Gait curves (degrees, gait phase 0 = heel strike of that leg) follow textbook sagittal
    kinematics: hip flexion +30 at heel strike to -10 at push-off, knee flexion peaks of ~15 in
    loading response and ~60 in swing, ankle plantar-flexion ~15 at toe-off; plus pelvic rotation
    and obliquity, trunk counter-rotation, arm swing opposite to the legs and lateral sway. Stride
    length scales with leg length.

    Parameters
    ----------
    mesh : SkinnedMesh
        The subject's body (its proportions set stride length and the arm twist).
    duration : float
        Seconds of motion; ``round(duration * rate) + 1`` samples.
    rate : float
        Samples per second.
    seed : int
        Varies cadence, amplitudes and the starting point on the circle slightly.
    radius : float
        Circle radius, metres.

    Returns
    -------
    (M, 51) float64
        Poses with ``Tz`` still to be set by :func:`place_on_floor`.
    """
    rng = np.random.default_rng(seed)
    t = np.arange(round(duration * rate) + 1) / rate
    leg = mesh.rest_pivots[_J["LHip"], 2]
    cycle = 1.12 * rng.uniform(0.96, 1.04) * np.sqrt(leg / 0.865)  # seconds per stride
    stride = 1.55 * leg * rng.uniform(0.97, 1.03)
    speed = stride / cycle
    amp = rng.uniform(0.92, 1.08)
    phase = (t / cycle + rng.uniform()) % 1.0
    poses = np.zeros((t.size, N_PARAMS))

    angle = rng.uniform(-np.pi, np.pi) + speed * t / radius
    sway = 0.02 * np.sin(2.0 * np.pi * phase)
    poses[:, 0] = (radius + sway) * np.cos(angle)
    poses[:, 1] = (radius + sway) * np.sin(angle)
    # Facing (sin a, -cos a) rotated from -Y: heading = angle + pi makes the walk follow the tangent;
    # starting within [-pi, pi) keeps ~10 s of walking inside the +-720 degree limit of Root Rz.
    heading = angle - angle[0] + (angle[0] + 2.0 * np.pi) % (2.0 * np.pi) - np.pi
    poses[:, _slot("Root", "Rz")] = heading + np.radians(4.0 * amp) * np.cos(2.0 * np.pi * phase)
    poses[:, _slot("Root", "Ry")] = np.radians(3.0 * amp) * np.sin(2.0 * np.pi * phase)
    poses[:, _slot("Root", "Rx")] = np.radians(2.0) + np.radians(1.5) * np.cos(4.0 * np.pi * phase)
    poses[:, _slot("UpperSpine", "Rz")] = -np.radians(5.0 * amp) * np.cos(2.0 * np.pi * phase)
    poses[:, _slot("UpperSpine", "Rx")] = np.radians(3.0)
    poses[:, _slot("Neck", "Rz")] = np.radians(1.0 * amp) * np.cos(2.0 * np.pi * phase)
    poses[:, _slot("Neck", "Rx")] = -np.radians(4.0)

    for side, offset in (("R", 0.0), ("L", 0.5)):
        p = (phase - offset) % 1.0
        hip_flex = 10.0 + 20.0 * np.cos(2.0 * np.pi * (p - 0.03)) + 2.0 * np.cos(4.0 * np.pi * p)
        knee_flex = 4.0 + 14.0 * _bump(p, 0.14, 0.06) + 56.0 * _bump(p, 0.72, 0.1)
        dorsi = 8.0 * _bump(p, 0.42, 0.12) - 16.0 * _bump(p, 0.63, 0.05) - 4.0 * _bump(p, 0.05, 0.03)
        poses[:, _slot(f"{side}Hip", "Rx")] = -np.radians(amp * hip_flex)
        poses[:, _slot(f"{side}Knee", "Rx")] = np.radians(amp * knee_flex)
        poses[:, _slot(f"{side}Ankle", "Rx")] = -np.radians(amp * dorsi)
        adduction = _leg_adduction(mesh, side, 0.06)
        poses[:, _slot(f"{side}Hip", "Ry")] = adduction
        poses[:, _slot(f"{side}Ankle", "Ry")] = -adduction
        # Arms swing against the same-side leg: forward when that leg pushes off.
        swing = np.radians(16.0 * amp) * -np.cos(2.0 * np.pi * (p - 0.05))
        shoulder = _hanging_arm(mesh, side, np.radians(8.0), swing)
        for k, axis in enumerate(("Rx", "Ry", "Rz")):
            poses[:, _slot(f"{side}Shoulder", axis)] = shoulder[:, k]
        poses[:, _slot(f"{side}Elbow", "Rz")] = np.radians(2.0) + np.radians(10.0) * np.clip(swing / np.radians(16.0), 0, 1)
    return poses


def gestures(mesh: SkinnedMesh, duration: float, rate: float = MOCAP_RATE, seed: int = 0) -> np.ndarray:
    """Standing gestures: waving with the right arm, pointing with the left, idle sway between.

    The timeline (about 5.5 s, repeated with seeded variations for longer durations): rest, raise
    the right arm to a wave (upper arm sideways and up, forearm up), wave, lower; raise the left
    arm to point forward, sweep the pointing direction, lower. Keyframes are blended with
    smoothstep; waving and sweeping are sinusoids with smooth envelopes. The subject stands near
    the volume centre and shifts weight slowly.

    Returns
    -------
    (M, 51) float64
        Poses with ``Tz`` still to be set by :func:`place_on_floor`.
    """
    rng = np.random.default_rng(seed)
    t = np.arange(round(duration * rate) + 1) / rate
    poses = np.zeros((t.size, N_PARAMS))
    heading = rng.uniform(0.0, 2.0 * np.pi)
    poses[:, 0] = 0.2 * np.cos(heading) + 0.03 * np.sin(2.0 * np.pi * t / 4.0)
    poses[:, 1] = 0.2 * np.sin(heading)
    poses[:, _slot("Root", "Rz")] = heading + np.radians(5.0) * np.sin(2.0 * np.pi * t / 7.0)
    poses[:, _slot("Root", "Ry")] = np.radians(2.0) * np.sin(2.0 * np.pi * t / 4.0)
    for side in ("L", "R"):
        adduction = _leg_adduction(mesh, side, 0.12)
        poses[:, _slot(f"{side}Hip", "Ry")] = adduction
        poses[:, _slot(f"{side}Ankle", "Ry")] = -adduction
        poses[:, _slot(f"{side}Knee", "Rx")] = np.radians(4.0)
        poses[:, _slot(f"{side}Hip", "Rx")] = -np.radians(2.0)

    rest = {side: _arm_angles(mesh, side, [(1 if side == "L" else -1) * 0.14, 0.0, -1.0], [0, -1.0, -0.3], np.radians(40))
            for side in ("L", "R")}
    wave = _arm_angles(mesh, "R", [-0.8, -0.25, 0.35], [-0.1, -0.2, 1.0], np.radians(95.0))
    point = _arm_angles(mesh, "L", [0.25, -1.0, 0.05], [0.2, -1.0, 0.15], np.radians(38.0))
    period = 5.6
    local = t % period
    repeat = (t // period).astype(int)
    jitter = np.random.default_rng(seed + 1).uniform(-0.15, 0.15, size=(int(repeat.max()) + 1, 2))
    raise_r = _smooth((local - 0.3) / 0.6) - _smooth((local - 2.6) / 0.6)
    raise_l = _smooth((local - 3.0) / 0.6) - _smooth((local - 4.9) / 0.6)
    waving = np.sin(2.0 * np.pi * 1.7 * (local - 0.9)) * _smooth((local - 0.9) / 0.3) * (1.0 - _smooth((local - 2.3) / 0.3))
    window = _smooth((local - 3.6) / 0.3) * (1.0 - _smooth((local - 4.6) / 0.3))
    sweep = np.sin(2.0 * np.pi * 0.6 * (local - 3.6) + jitter[repeat, 0]) * window
    for side, target, weight in (("R", wave, raise_r), ("L", point, raise_l)):
        angles = rest[side][None, :] + weight[:, None] * (target - rest[side])[None, :]
        for k, axis in enumerate(("Rx", "Ry", "Rz")):
            poses[:, _slot(f"{side}Shoulder", axis)] = angles[:, k]
        poses[:, _slot(f"{side}Elbow", "Rz")] = angles[:, 3]
    poses[:, _slot("RElbow", "Rz")] += np.radians(20.0) * waving
    poses[:, _slot("RShoulder", "Rx")] += np.radians(12.0) * waving
    poses[:, _slot("LShoulder", "Rz")] += np.radians(14.0) * sweep
    poses[:, _slot("Neck", "Rz")] = np.radians(20.0) * (raise_l - 0.6 * raise_r) + np.radians(8) * sweep * raise_l
    poses[:, _slot("UpperSpine", "Rz")] = np.radians(6.0) * (raise_l - raise_r) + jitter[repeat, 1] * 0.1
    return poses


def place_on_floor(mesh: SkinnedMesh, poses: np.ndarray, per_frame: bool = True) -> np.ndarray:
    """Set ``Tz`` so that the lowest foot vertex touches the floor (z = 0).

    Parameters
    ----------
    mesh : SkinnedMesh
    poses : (M, 51) float64
        ``Tz`` is overwritten.
    per_frame : bool
        True: each sample stands on the floor (walking, standing: the vertical bob of the body
        follows from the legs). False: one constant shift, the 5th percentile of the lowest
        point, for motions that may leave the floor (a BVH file with jumps).

    Returns
    -------
    (M, 51) float64
    """
    poses = np.array(poses, dtype=np.float64)
    poses[:, 2] = mesh.rest_pivots[0, 2]
    dominant = mesh.weight_joint[np.arange(mesh.weight_joint.shape[0]), np.argmax(mesh.weight_value, axis=1)]
    feet = np.flatnonzero(np.isin(dominant, [_J["LAnkle"], _J["RAnkle"], _J["LKnee"], _J["RKnee"]]))
    z = skin_points(mesh, poses, feet)[:, :, 2]
    lowest = z.min(axis=1)
    poses[:, 2] -= lowest if per_frame else np.percentile(lowest, 5.0)
    return poses


def skin_points(mesh: SkinnedMesh, poses: np.ndarray, vertices: np.ndarray) -> np.ndarray:
    """World positions of a few skin vertices for many poses (the linear blend skinning of
    :meth:`SkinnedMesh.pose`, restricted to ``vertices``).

    Parameters
    ----------
    mesh : SkinnedMesh
    poses : (M, 51) float64
    vertices : (n,) int
        Vertex indices.

    Returns
    -------
    (M, n, 3) float64
    """
    transforms = forward_kinematics(poses, mesh.offsets, mesh.frames)
    skin = transforms[:, :, :3, :].copy()
    skin[..., 3] -= np.einsum("pjab,jb->pja", transforms[:, :, :3, :3], mesh.rest_pivots)
    weights, joints = mesh.weight_value[vertices], mesh.weight_joint[vertices]
    blended = np.einsum("vk,pvkab->pvab", weights, skin[:, joints])
    return np.einsum("pvab,vb->pva", blended[..., :3], mesh.rest_vertices[vertices]) + blended[..., 3]


def check_limits(poses: np.ndarray, source: str = "motion") -> None:
    """Raise MmocapError naming the first rotation of ``poses`` (M, 51) outside the joint limits."""
    limits = load_joint_limits()
    check = np.asarray(poses, dtype=np.float64)
    tol = 1e-9
    bad = (check < limits.lower - tol) | (check > limits.upper + tol)
    bad[:, :3] = False
    if np.any(bad):
        frame, param = np.argwhere(bad)[0]
        raise MmocapError(
            f"{PARAM_NAMES[param]} = {np.degrees(check[frame, param]):.1f} deg at sample {frame} is outside "
            f"[{np.degrees(limits.lower[param]):.1f}, {np.degrees(limits.upper[param]):.1f}]",
            source=source,
        )


@dataclass(frozen=True)
class Bvh:
    """A parsed BVH file.

    Attributes
    ----------
    names : tuple of str
        Joint names (end sites excluded), parents before children.
    parents : (J,) int64
        Parent index, -1 for the root.
    offsets : (J, 3) float64
        Rest offset of each joint from its parent, BVH units.
    channels : tuple of tuple of str
        Channel names per joint (``Xposition``, ``Zrotation``...), in file order.
    motion : (T, sum of channels) float64
        One row per frame; rotations in degrees.
    frame_time : float
        Seconds per frame.
    """

    names: tuple[str, ...]
    parents: np.ndarray
    offsets: np.ndarray
    channels: tuple[tuple[str, ...], ...]
    motion: np.ndarray
    frame_time: float


def read_bvh(path: str | Path) -> Bvh:
    """Parse a BVH file (HIERARCHY with ROOT/JOINT/End Site blocks, then MOTION)."""
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8", errors="replace")
    except OSError as error:
        raise MmocapError(f"cannot read BVH: {error.__class__.__name__}", source=path) from None
    head, sep, tail = text.partition("MOTION")
    if not sep or "HIERARCHY" not in head:
        raise MmocapError("not a BVH file (needs HIERARCHY and MOTION sections)", source=path)
    tokens = head.split()
    names, parents, offsets, channels, stack = [], [], [], [], []
    i, end_site = tokens.index("HIERARCHY") + 1, False
    try:
        while i < len(tokens):
            token = tokens[i]
            if token in ("ROOT", "JOINT"):
                names.append(tokens[i + 1])
                parents.append(stack[-1] if stack else -1)
                i += 2
            elif token == "End":
                end_site, i = True, i + 2
            elif token == "{":
                stack.append(-2 if end_site else len(names) - 1)
                end_site, i = False, i + 1
            elif token == "}":
                stack.pop()
                i += 1
            elif token == "OFFSET":
                if stack[-1] != -2:
                    offsets.append([float(t) for t in tokens[i + 1 : i + 4]])
                i += 4
            elif token == "CHANNELS":
                count = int(tokens[i + 1])
                channels.append(tuple(tokens[i + 2 : i + 2 + count]))
                i += 2 + count
            else:
                raise ValueError(f"unexpected token {token!r}")
        lines = [line.split() for line in tail.strip().splitlines() if line.strip()]
        n_frames = int(lines[0][-1])
        frame_time = float(lines[1][-1])
        motion = np.array([[float(v) for v in line] for line in lines[2 : 2 + n_frames]])
    except (ValueError, IndexError) as error:
        raise MmocapError(f"malformed BVH: {error}", source=path) from None
    if len(offsets) != len(names) or len(channels) != len(names) or not names:
        raise MmocapError("malformed BVH: every joint needs one OFFSET and one CHANNELS line", source=path)
    n_channels = sum(len(c) for c in channels)
    if motion.shape != (n_frames, n_channels) or n_frames < 2 or not frame_time > 0:
        raise MmocapError(f"MOTION must have {n_frames} frames of {n_channels} numbers and a positive Frame Time", source=path)
    return Bvh(tuple(names), np.array(parents), np.array(offsets, float), tuple(channels), motion, frame_time)


def bvh_world(bvh: Bvh) -> tuple[np.ndarray, np.ndarray]:
    """World rotations ``(T, J, 3, 3)`` and positions ``(T, J, 3)`` of every BVH joint (BVH frame and units).

    A joint's rotation channels compose in file order (``Zrotation Xrotation Yrotation`` gives
    ``Rz @ Rx @ Ry``), the usual BVH convention.
    """
    n_frames, n_joints = bvh.motion.shape[0], len(bvh.names)
    rotations = np.empty((n_frames, n_joints, 3, 3))
    positions = np.empty((n_frames, n_joints, 3))
    column = 0
    unit = {"X": [1.0, 0, 0], "Y": [0, 1.0, 0], "Z": [0, 0, 1.0]}
    for j in range(n_joints):
        local = np.broadcast_to(np.eye(3), (n_frames, 3, 3)).copy()
        translation = np.broadcast_to(bvh.offsets[j], (n_frames, 3)).copy()
        for name in bvh.channels[j]:
            values = bvh.motion[:, column]
            column += 1
            if name.endswith("rotation"):
                local = local @ axis_rotation(unit[name[0].upper()], np.radians(values))
            elif name.endswith("position"):
                translation[:, "XYZ".index(name[0].upper())] = values
        parent = bvh.parents[j]
        if parent < 0:
            rotations[:, j], positions[:, j] = local, translation
        else:
            rotations[:, j] = rotations[:, parent] @ local
            positions[:, j] = positions[:, parent] + np.einsum("tab,tb->ta", rotations[:, parent], translation)
    return rotations, positions


# Our joint -> the BVH joint whose world rotation drives the same bone, and the BVH joint at that
# bone's far end (None: no rest-pose correction). Names as in the CMU and MakeHuman CMU-MB rigs.
BVH_JOINT_MAP = {
    "Root": ("Hips", None), "BottomSpine": ("LowerBack", None), "UpperSpine": ("Spine1", None), "Neck": ("Head", None),
    "LShoulder": ("LeftArm", "LeftForeArm"), "LElbow": ("LeftForeArm", "LeftHand"), "LWrist": ("LeftHand", None),
    "RShoulder": ("RightArm", "RightForeArm"), "RElbow": ("RightForeArm", "RightHand"), "RWrist": ("RightHand", None),
    "LHip": ("LeftUpLeg", "LeftLeg"), "LKnee": ("LeftLeg", "LeftFoot"), "LAnkle": ("LeftFoot", None),
    "RHip": ("RightUpLeg", "RightLeg"), "RKnee": ("RightLeg", "RightFoot"), "RAnkle": ("RightFoot", None),
}
_OUR_CHILD = {"LShoulder": "LElbow", "LElbow": "LWrist", "RShoulder": "RElbow", "RElbow": "RWrist",
              "LHip": "LKnee", "LKnee": "LAnkle", "RHip": "RKnee", "RKnee": "RAnkle"}
# BVH (Y up, subject facing +Z) -> project frame (Z up, facing -Y): (x, y, z) -> (x, -z, y).
_BVH_TO_WORLD = np.array([[1.0, 0, 0], [0, 0, -1.0], [0, 1.0, 0]])


def bvh_motion(path: str | Path, mesh: SkinnedMesh, duration: float, rate: float = MOCAP_RATE) -> np.ndarray:
    """Retarget a BVH file onto the 16-joint body: ``(M, 51)`` poses at ``rate`` for ``duration`` s.

    Joints are matched by name (:data:`BVH_JOINT_MAP`; a ``prefix:`` such as Mixamo's is ignored).
    Each of our joints takes the *world* rotation of its BVH joint relative to the BVH rest pose
    (so intermediate BVH joints such as LHipJoint, Spine or Neck1 fold into the next matched one),
    corrected for the different rest poses (the BVH's T-pose vs the mesh's A-pose) by the smallest
    rotation between the two rest bone directions; unmatched joints follow their parent. The root
    path is scaled by the ratio of hip heights, its mean horizontal position moved to the volume
    centre, and the whole motion lowered onto the floor; angles are clipped to the joint limits.
    """
    bvh = read_bvh(path)
    available = bvh.frame_time * (bvh.motion.shape[0] - 1)
    if available + 0.5 * bvh.frame_time < duration:  # the last half frame is held
        raise MmocapError(
            f"has {available:.2f} s of motion, the sequence needs {duration:.2f} s (ask for fewer frames)", source=path
        )
    names = [name.split(":")[-1] for name in bvh.names]
    missing = [b for b in ("Hips", "LeftUpLeg", "RightUpLeg") if b not in names]
    if missing:
        raise MmocapError(f"has no joint(s) {', '.join(missing)}; BVH joints are matched by CMU names", source=path)
    rot_bvh, pos_bvh = bvh_world(bvh)
    rest_bvh = bvh_world(dataclasses.replace(bvh, motion=np.zeros((1, bvh.motion.shape[1]))))[1][0]
    conj = _BVH_TO_WORLD
    world_rot = np.einsum("ab,tjbc,dc->tjad", conj, rot_bvh, conj)
    n_frames = bvh.motion.shape[0]
    ours = np.broadcast_to(np.eye(3), (n_frames, len(JOINTS), 3, 3)).copy()
    parents = [int(p) for p in PARENTS]
    poses = np.zeros((n_frames, N_PARAMS))
    for j, joint in enumerate(JOINTS):
        source, far = BVH_JOINT_MAP[joint]
        if source not in names:
            ours[:, j] = ours[:, parents[j]] if parents[j] >= 0 else np.eye(3)
            continue
        world = world_rot[:, names.index(source)]
        if far is not None and far in names and joint in _OUR_CHILD:
            bvh_bone = conj @ (rest_bvh[names.index(far)] - rest_bvh[names.index(source)])
            world = world @ _minimal_rotation(_bone(mesh, joint, _OUR_CHILD[joint]), bvh_bone / np.linalg.norm(bvh_bone))
        ours[:, j] = world
        parent_world = ours[:, parents[j]] if parents[j] >= 0 else np.eye(3)
        relative = np.einsum("tba,tbc->tac", np.broadcast_to(parent_world, world.shape), world)
        poses[:, 3 + 3 * j : 6 + 3 * j] = local_angles(relative, mesh.frames[j])
    hips = names.index("Hips")
    foot = min(rest_bvh[:, 1])
    scale = mesh.rest_pivots[0, 2] / max(rest_bvh[hips, 1] - foot, 1e-9)
    root = (pos_bvh[:, hips] @ conj.T) * scale
    root[:, :2] -= root[:, :2].mean(axis=0)
    poses[:, :3] = root
    poses[:, 3:] = np.unwrap(poses[:, 3:], axis=0)
    t_bvh = np.arange(n_frames) * bvh.frame_time
    t = np.arange(round(duration * rate) + 1) / rate
    resampled = np.stack([np.interp(t, t_bvh, poses[:, k]) for k in range(N_PARAMS)], axis=1)
    limits = load_joint_limits()
    resampled[:, 3:] = np.clip(resampled[:, 3:], limits.lower[3:], limits.upper[3:])
    return place_on_floor(mesh, resampled, per_frame=False)
