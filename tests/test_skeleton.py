import numpy as np
import pytest

from mmocap import skeleton
from mmocap.errors import MmocapError


def _chain_offsets():
    """A toy skeleton: every joint 0.1 m along +X from its parent (Root at the origin)."""
    offsets = np.zeros((skeleton.N_JOINTS, 3))
    offsets[1:, 0] = 0.1
    return offsets


def _pivots(transforms):
    return transforms[..., :3, 3]


def test_pose_vector_layout_matches_the_design():
    assert skeleton.N_PARAMS == 51
    assert skeleton.PARAM_NAMES[:4] == ("Tx", "Ty", "Tz", "Root_Rx")
    assert skeleton.PARAM_NAMES[-1] == "RAnkle_Rz"
    assert skeleton.DEFAULT_DOF_MASK.sum() == 39
    names = np.array(skeleton.PARAM_NAMES)
    assert set(names[skeleton.DEFAULT_DOF_MASK & np.char.startswith(names, "LKnee")]) == {"LKnee_Rx"}
    assert set(names[skeleton.DEFAULT_DOF_MASK & np.char.startswith(names, "RWrist")]) == {"RWrist_Ry", "RWrist_Rz"}


def test_parents_come_before_children():
    for j, parent in enumerate(skeleton.PARENTS):
        assert parent < j
    assert skeleton.PARENTS[skeleton.joint_index("LWrist")] == skeleton.joint_index("LElbow")


def test_zero_rotations_reproduce_the_rest_pivots():
    offsets = _chain_offsets()
    pose = skeleton.rest_pose([1.0, 2.0, 0.9])
    g = skeleton.forward_kinematics(pose, offsets)[0]
    for j in range(skeleton.N_JOINTS):
        np.testing.assert_allclose(g[j, :3, :3], np.eye(3), atol=1e-12)
    elbow = skeleton.joint_index("LElbow")
    # LElbow <- LShoulder <- UpperSpine <- BottomSpine <- Root: four 0.1 m hops.
    np.testing.assert_allclose(g[elbow, :3, 3], [1.4, 2.0, 0.9], atol=1e-12)


def test_known_rotation_gives_known_positions():
    offsets = _chain_offsets()
    pose = skeleton.rest_pose([0.0, 0.0, 0.0])
    pose[3 + 2] = np.pi / 2  # Root_Rz: +X turns into +Y
    g = skeleton.forward_kinematics(pose, offsets)[0]
    np.testing.assert_allclose(_pivots(g)[skeleton.joint_index("BottomSpine")], [0.0, 0.1, 0.0], atol=1e-12)
    # The knee hinge: Rx > 0 swings a point below the knee towards +Y (backwards, subjects face -Y).
    knee = skeleton.joint_index("LKnee")
    pose = skeleton.rest_pose([0.0, 0.0, 0.0])
    pose[3 + 3 * knee] = np.radians(90)
    g = skeleton.forward_kinematics(pose, offsets)[0]
    np.testing.assert_allclose(g[knee, :3, :3] @ [0.0, 0.0, -0.4], [0.0, 0.4, 0.0], atol=1e-12)


def test_rotation_order_is_x_then_y_then_z():
    offsets = _chain_offsets()
    pose = skeleton.rest_pose([0.0, 0.0, 0.0])
    pose[3:6] = [0.3, -0.7, 1.1]
    rot = skeleton.forward_kinematics(pose, offsets)[0, 0, :3, :3]
    rx, ry, rz = pose[3:6]
    x = np.array([[1, 0, 0], [0, np.cos(rx), -np.sin(rx)], [0, np.sin(rx), np.cos(rx)]])
    y = np.array([[np.cos(ry), 0, np.sin(ry)], [0, 1, 0], [-np.sin(ry), 0, np.cos(ry)]])
    z = np.array([[np.cos(rz), -np.sin(rz), 0], [np.sin(rz), np.cos(rz), 0], [0, 0, 1]])
    np.testing.assert_allclose(rot, z @ y @ x, atol=1e-12)


def test_joint_frames_rotate_about_local_axes():
    offsets = _chain_offsets()
    frames = np.broadcast_to(np.eye(3), (skeleton.N_JOINTS, 3, 3)).copy()
    elbow = skeleton.joint_index("LElbow")
    # Local Z of the elbow is world -Y: a local Rz is then a rotation about -Y.
    frames[elbow] = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, -1.0], [0.0, 1.0, 0.0]])
    pose = skeleton.rest_pose([0.0, 0.0, 0.0])
    pose[3 + 3 * elbow + 2] = np.pi / 2
    rot = skeleton.forward_kinematics(pose, offsets, frames)[0, elbow, :3, :3]
    np.testing.assert_allclose(rot @ [1.0, 0.0, 0.0], [0.0, 0.0, 1.0], atol=1e-12)


def test_a_parameter_moves_only_its_joint_subtree():
    rng = np.random.default_rng(0)
    offsets = rng.normal(size=(skeleton.N_JOINTS, 3))
    base = skeleton.rest_pose([0.1, 0.2, 1.0])
    base[3:] = rng.normal(scale=0.3, size=48)
    moved = base.copy()
    knee = skeleton.joint_index("RKnee")
    moved[3 + 3 * knee] += 0.5
    g0, g1 = skeleton.forward_kinematics(np.stack([base, moved]), offsets)
    changed = ~np.all(np.isclose(g0, g1, atol=1e-12), axis=(1, 2))
    assert set(np.flatnonzero(changed)) == {knee, skeleton.joint_index("RAnkle")}


def test_joint_limits_free_exactly_the_default_dofs():
    limits = skeleton.load_joint_limits()
    free = limits.upper > limits.lower
    np.testing.assert_array_equal(free, skeleton.DEFAULT_DOF_MASK)
    assert limits.clip(np.full((1, 51), 1e6))[0, 2] == limits.upper[2]


@pytest.mark.parametrize("bad", [np.zeros((2, 50)), np.zeros((2, 3, 51)), np.array([["a"] * 51])])
def test_bad_pose_arrays_are_rejected_by_name(bad):
    with pytest.raises(MmocapError, match="poses"):
        skeleton.validate_poses(bad)


def test_nan_poses_are_rejected():
    pose = np.zeros(51)
    pose[7] = np.nan
    with pytest.raises(MmocapError, match="NaN"):
        skeleton.forward_kinematics(pose, _chain_offsets())


def _axis_angle(axis, angle):
    """Rodrigues' rotation matrix about the unit vector ``axis`` by ``angle`` radians."""
    axis = np.asarray(axis, float) / np.linalg.norm(axis)
    k = np.array([[0.0, -axis[2], axis[1]], [axis[2], 0.0, -axis[0]], [-axis[1], axis[0], 0.0]])
    return np.eye(3) + np.sin(angle) * k + (1 - np.cos(angle)) * k @ k


def test_a_local_rotation_turns_about_the_frames_axis_for_a_probe_off_every_axis():
    # A rest frame that is not symmetric under transposition (not a 180-degree turn, not about a
    # world axis): its local Z axis is its third column. A local Rz by theta must turn any
    # vector about that column by theta (Rodrigues), whatever the vector.
    frame = _axis_angle([0.3, -0.5, 0.8], 0.9)
    frames = np.broadcast_to(np.eye(3), (skeleton.N_JOINTS, 3, 3)).copy()
    elbow = skeleton.joint_index("LElbow")
    frames[elbow] = frame
    probe = np.array([0.6, -0.25, 0.45])  # no zero component, not along any frame axis
    for axis_index, theta in ((0, 0.7), (1, -0.4), (2, 1.1)):
        pose = skeleton.rest_pose([0.0, 0.0, 0.0])
        pose[3 + 3 * elbow + axis_index] = theta
        g = skeleton.forward_kinematics(pose, _chain_offsets(), frames)[0]
        # The parent is unrotated, so the elbow's world rotation is its own R_j.
        expected = _axis_angle(frame[:, axis_index], theta) @ probe
        np.testing.assert_allclose(g[elbow, :3, :3] @ probe, expected, atol=1e-12)
        # Vectors along the local axis stay put: the hinge axis of the elbow.
        np.testing.assert_allclose(g[elbow, :3, :3] @ frame[:, axis_index], frame[:, axis_index], atol=1e-12)


def test_joint_limits_are_the_yaml_degrees_in_radians():
    # joint_limits.yaml: LKnee Rx [-5, 150] degrees, RHip Rx [-120, 45], translations in metres.
    limits = skeleton.load_joint_limits()
    knee = 3 + 3 * skeleton.joint_index("LKnee")
    hip = 3 + 3 * skeleton.joint_index("RHip")
    assert (limits.lower[knee], limits.upper[knee]) == pytest.approx((-5 * np.pi / 180, 150 * np.pi / 180))
    assert (limits.lower[hip], limits.upper[hip]) == pytest.approx((-120 * np.pi / 180, 45 * np.pi / 180))
    assert (limits.lower[2], limits.upper[2]) == (0.3, 2.5)
    # Every joint but the Root (which may turn round and round about Z) stays within half a turn.
    assert np.all(np.abs(limits.lower[6:]) <= np.pi) and np.all(np.abs(limits.upper[6:]) <= np.pi)
