"""Body models: resampling, grouping, normals, rest pose, sign conventions, subjects, asset errors."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial import cKDTree

from mmocap import body as body_module
from mmocap.body import MAX_VERTICES, VERTEX_PRESETS, Subject, load_body, load_skinned_mesh, load_subject_yaml
from mmocap.config import load_track_config
from mmocap.errors import MmocapError
from mmocap.skeleton import JOINTS, N_PARAMS, PARENTS, rest_pose

SMALL = 2000


def skin_area(mesh) -> float:
    """Total triangle area of a mesh (m^2) by Heron's formula: not the module's cross products."""
    corners = mesh.rest_vertices[mesh.faces]
    a, b, c = (np.linalg.norm(corners[:, k] - corners[:, (k + 1) % 3], axis=1) for k in range(3))
    s = (a + b + c) / 2
    return float(np.sqrt(np.maximum(s * (s - a) * (s - b) * (s - c), 0.0)).sum())


def joint_of_vertex(body) -> np.ndarray:
    return np.repeat(np.arange(len(JOINTS)), np.diff(body.joint_start))


def rest_world(body) -> np.ndarray:
    """Rest positions straight from the stored fields, without forward kinematics."""
    local = np.stack([body.vx, body.vy, body.vz], axis=1).astype(np.float64)
    return local + body.rest_pivots[joint_of_vertex(body)]


def pose_with(body, **angles_deg) -> np.ndarray:
    """Rest pose at the rest root position with e.g. ``LElbow_Rz=30`` set (degrees)."""
    pose = rest_pose(body.rest_pivots[0])
    for name, degrees in angles_deg.items():
        joint, axis = name.split("_")
        pose[3 + 3 * JOINTS.index(joint) + "xyz".index(axis[1])] = np.radians(degrees)
    return pose


def marker(body, pose, name) -> np.ndarray:
    return body.markers(pose)[body.marker_names.index(name)]


@pytest.fixture(scope="module")
def small():
    return load_body(SMALL)


@pytest.fixture(scope="module")
def mesh():
    return load_skinned_mesh()


@pytest.mark.parametrize("vertices", ["13k", 2000, 517])
def test_exact_vertex_count(vertices):
    body = load_body(vertices)
    expected = VERTEX_PRESETS.get(vertices, vertices)
    assert body.n_vertices == expected
    for name in ("vx", "vy", "vz", "nx", "ny", "nz", "ndotv"):
        array = getattr(body, name)
        assert array.shape == (expected,) and array.dtype == np.float32
    assert body.joint_start[0] == 0 and body.joint_start[-1] == expected


def test_presets_are_the_papers():
    assert VERTEX_PRESETS == {"27k": 27393, "20k": 20544, "13k": 13695}
    assert load_body("27k").n_vertices == 27393


def test_fields_match_the_architecture(small):
    assert small.joint_start.shape == (17,) and small.joint_start.dtype == np.int64
    assert small.rest_pivots.shape == small.offsets.shape == (16, 3)
    assert small.frames.shape == (16, 3, 3) and small.patch_side.shape == (16,)
    assert small.marker_names == body_module.MARKER_NAMES and len(small.marker_names) == 15
    assert small.marker_joint.shape == (15,) and small.marker_local.shape == (15, 3)
    np.testing.assert_allclose(small.offsets[1:], small.rest_pivots[1:] - small.rest_pivots[PARENTS[1:]])
    np.testing.assert_allclose(small.offsets[0], small.rest_pivots[0])


def test_every_joint_has_a_contiguous_block(small):
    assert np.all(np.diff(small.joint_start) > 0)
    assert np.all(np.diff(load_body(500).joint_start) > 0)


def test_vertices_lie_on_the_skin_near_their_joint(small, mesh):
    points = rest_world(small)
    distance, nearest = cKDTree(mesh.rest_vertices).query(points)
    edges = mesh.rest_vertices[mesh.faces] - mesh.rest_vertices[np.roll(mesh.faces, 1, axis=1)]
    assert distance.max() <= np.linalg.norm(edges, axis=2).max()
    # The nearest skin vertex mostly follows the sample's joint.
    assert np.mean(mesh.weight_joint[nearest, 0] == joint_of_vertex(small)) > 0.85


def test_vertices_are_spread_evenly(small, mesh):
    spacing, _ = cKDTree(rest_world(small)).query(rest_world(small), k=2)
    spacing = spacing[:, 1]
    area = skin_area(mesh)
    hexagonal = np.sqrt(2 * area / (np.sqrt(3) * SMALL))  # neighbour distance of a perfect packing
    assert np.percentile(spacing, 5) > 0.5 * hexagonal
    assert np.percentile(spacing, 95) < 1.2 * hexagonal


def winding_number(points, vertices, faces) -> np.ndarray:
    """Generalised winding number of a closed mesh at ``points``: 1 inside, 0 outside."""
    total = np.zeros(len(points))
    for i, point in enumerate(points):
        a, b, c = (vertices[faces[:, k]] - point for k in range(3))
        la, lb, lc = (np.linalg.norm(x, axis=1) for x in (a, b, c))
        numerator = np.einsum("ij,ij->i", a, np.cross(b, c))
        denominator = la * lb * lc + np.einsum("ij,ij->i", a, b) * lc + np.einsum("ij,ij->i", b, c) * la
        denominator += np.einsum("ij,ij->i", c, a) * lb
        total[i] = np.arctan2(numerator, denominator).sum() / (2 * np.pi)
    return total


def test_normals_are_unit_and_point_outward(small, mesh):
    normals = np.stack([small.nx, small.ny, small.nz], axis=1).astype(np.float64)
    np.testing.assert_allclose(np.linalg.norm(normals, axis=1), 1.0, atol=1e-6)
    local = np.stack([small.vx, small.vy, small.vz], axis=1).astype(np.float64)
    np.testing.assert_allclose(small.ndotv, np.einsum("nd,nd->n", normals, local), atol=1e-6)
    assert np.mean(small.ndotv > 0) > 0.8  # mostly facing away from the joint's pivot
    # A step of 2 mm along the normal leaves the body, a step against it enters.
    some = slice(None, None, 20)
    points, normals = rest_world(small)[some], normals[some]
    outside = winding_number(points + 0.002 * normals, mesh.rest_vertices, mesh.faces)
    inside = winding_number(points - 0.002 * normals, mesh.rest_vertices, mesh.faces)
    assert np.mean(outside < 0.5) > 0.97 and np.mean(inside > 0.5) > 0.97


def test_rest_pose_reproduces_the_rest_vertices(small, mesh):
    np.testing.assert_allclose(small.vertices_world(rest_pose(small.rest_pivots[0])), rest_world(small), atol=1e-9)
    np.testing.assert_allclose(mesh.pose(rest_pose(mesh.rest_pivots[0])), mesh.rest_vertices, atol=1e-12)


def test_feet_on_the_floor_and_plausible_height(small, mesh):
    assert mesh.rest_vertices[:, 2].min() == pytest.approx(0.0, abs=1e-9)
    assert 1.6 < mesh.rest_vertices[:, 2].max() < 1.75
    assert rest_world(small)[:, 2].min() == pytest.approx(0.0, abs=5e-3)
    assert small.rest_pivots[0, 2] == pytest.approx(0.889, abs=0.01)


def test_markers_at_rest_are_the_pivots(small):
    markers = small.markers(rest_pose(small.rest_pivots[0]))
    assert markers.shape == (15, 3)
    assert small.markers(np.tile(rest_pose(small.rest_pivots[0]), (3, 1))).shape == (3, 15, 3)
    for name, joint in (("pelvis", "Root"), ("thorax", "Neck"), ("lwrist", "LWrist"), ("rankle", "RAnkle")):
        np.testing.assert_allclose(markers[small.marker_names.index(name)], small.rest_pivots[JOINTS.index(joint)], atol=1e-12)
    assert small.marker_joint[small.marker_names.index("thorax")] == JOINTS.index("UpperSpine")
    head = markers[small.marker_names.index("head")]
    assert 1.5 < head[2] < 1.65 and small.marker_joint[small.marker_names.index("head")] == JOINTS.index("Neck")


def test_frames_are_rotations_aligned_with_the_arm(small):
    for frame in small.frames:
        np.testing.assert_allclose(frame @ frame.T, np.eye(3), atol=1e-12)
        assert np.linalg.det(frame) == pytest.approx(1.0)
    pivots = dict(zip(JOINTS, small.rest_pivots))
    for side in "LR":
        upper = pivots[f"{side}Elbow"] - pivots[f"{side}Shoulder"]
        fore = pivots[f"{side}Wrist"] - pivots[f"{side}Elbow"]
        np.testing.assert_allclose(small.frames[JOINTS.index(f"{side}Shoulder")][:, 0], upper / np.linalg.norm(upper))
        np.testing.assert_allclose(small.frames[JOINTS.index(f"{side}Elbow")][:, 0], fore / np.linalg.norm(fore))
    for joint in ("Root", "UpperSpine", "LHip", "RKnee", "LAnkle"):
        np.testing.assert_array_equal(small.frames[JOINTS.index(joint)], np.eye(3))


@pytest.mark.parametrize("side", "LR")
def test_positive_elbow_rz_flexes_the_elbow(small, side):
    shoulder = marker(small, pose_with(small), f"{side.lower()}shoulder")
    rest_wrist = marker(small, pose_with(small), f"{side.lower()}wrist")
    bent_wrist = marker(small, pose_with(small, **{f"{side}Elbow_Rz": 40}), f"{side.lower()}wrist")
    straight_wrist = marker(small, pose_with(small, **{f"{side}Elbow_Rz": -40}), f"{side.lower()}wrist")
    reach = [np.linalg.norm(wrist - shoulder) for wrist in (bent_wrist, rest_wrist, straight_wrist)]
    assert reach[0] < reach[1] < reach[2]
    assert bent_wrist[1] < rest_wrist[1]  # forward is -Y


@pytest.mark.parametrize("side", "LR")
def test_positive_knee_rx_flexes_the_knee(small, side):
    rest_ankle = marker(small, pose_with(small), f"{side.lower()}ankle")
    bent_ankle = marker(small, pose_with(small, **{f"{side}Knee_Rx": 60}), f"{side.lower()}ankle")
    assert bent_ankle[1] > rest_ankle[1] + 0.2 and bent_ankle[2] > rest_ankle[2] + 0.1  # back (+Y) and up
    forward_knee = marker(small, pose_with(small, **{f"{side}Hip_Rx": -45}), f"{side.lower()}knee")
    assert forward_knee[1] < marker(small, pose_with(small), f"{side.lower()}knee")[1] - 0.2


def test_an_elbow_rotation_moves_only_forearm_and_hand(small, mesh):
    pose = pose_with(small, LElbow_Rz=50)
    moved = np.linalg.norm(small.vertices_world(pose) - rest_world(small), axis=1) > 1e-9
    forearm = np.isin(joint_of_vertex(small), [JOINTS.index("LElbow"), JOINTS.index("LWrist")])
    np.testing.assert_array_equal(moved, forearm)

    moved = np.linalg.norm(mesh.pose(pose) - mesh.rest_vertices, axis=1) > 1e-9
    follows = np.isin(mesh.weight_joint, [JOINTS.index("LElbow"), JOINTS.index("LWrist")]) & (mesh.weight_value > 0)
    np.testing.assert_array_equal(moved, follows.any(axis=1))


def test_skinned_mesh_and_body_markers_agree(small, mesh):
    pose = pose_with(small, Root_Rz=30, LShoulder_Ry=20, RKnee_Rx=45, Neck_Rx=10)
    np.testing.assert_allclose(mesh.markers(pose), small.markers(pose), atol=1e-12)
    assert mesh.faces.dtype == np.int32 and mesh.weight_joint.dtype == np.int64
    np.testing.assert_allclose(mesh.weight_value.sum(axis=1), 1.0, atol=1e-6)


def test_same_seed_same_body_other_seed_other_samples():
    first = body_module._build_body.__wrapped__(SMALL, Subject(), 3, body_module._asset_key(None))
    again = body_module._build_body.__wrapped__(SMALL, Subject(), 3, body_module._asset_key(None))
    for name in ("vx", "vy", "vz", "nx", "ny", "nz", "ndotv", "joint_start", "patch_side"):
        np.testing.assert_array_equal(getattr(first, name), getattr(again, name))
    assert not np.array_equal(load_body(SMALL, seed=4).vx[:100], first.vx[:100])
    assert load_body(SMALL, seed=3) is load_body(SMALL, seed=3)


def test_patch_side_follows_eq_4(small, mesh):
    # Eq. 4: l_r = sqrt(l_t^2 / 2), l_t the side of near-equilateral triangles when N vertices
    # share the skin's area a (2N triangles): a / (2N) = sqrt(3) / 4 l_t^2.
    area = skin_area(mesh)
    assert 1.4 < area < 1.9  # m^2: an adult of 1.67 m (Du Bois: about 1.7 m^2 at 60 kg)
    mean_side = np.sqrt(4 * area / (2 * SMALL) / np.sqrt(3))
    np.testing.assert_allclose(small.patch_side, mean_side / np.sqrt(2), rtol=1e-9)
    assert 0.02 < small.patch_side[0] < 0.03  # metres: about 2.3 cm at 2,000 vertices
    np.testing.assert_allclose(load_body("13k").patch_side / small.patch_side, np.sqrt(SMALL / 13695), rtol=1e-9)


def test_height_scaling():
    body = load_body(SMALL, subject={"height": 1.80})
    mesh = load_skinned_mesh(subject=Subject(height=1.80))
    heights = mesh.rest_vertices[:, 2]
    assert heights.min() == pytest.approx(0.0, abs=1e-12) and heights.max() == pytest.approx(1.80, abs=1e-9)
    ratio = 1.80 / load_skinned_mesh().rest_vertices[:, 2].max()
    np.testing.assert_allclose(body.rest_pivots, ratio * load_body(SMALL).rest_pivots, atol=1e-9)
    np.testing.assert_allclose(body.patch_side, ratio * load_body(SMALL).patch_side, rtol=1e-6)


def test_limb_lengths_and_widths_with_height():
    subject = Subject(height=1.78, thigh=0.45, shank=0.43, upper_arm=0.30, forearm=0.26, shoulder_width=0.36, hip_width=0.20)
    mesh = load_skinned_mesh(subject)
    body = load_body(SMALL, subject)
    pivots = dict(zip(JOINTS, body.rest_pivots))
    np.testing.assert_allclose(mesh.rest_pivots, body.rest_pivots)
    assert mesh.rest_vertices[:, 2].max() == pytest.approx(1.78, abs=1e-6)
    for side in "LR":
        assert np.linalg.norm(pivots[f"{side}Knee"] - pivots[f"{side}Hip"]) == pytest.approx(0.45)
        assert np.linalg.norm(pivots[f"{side}Ankle"] - pivots[f"{side}Knee"]) == pytest.approx(0.43)
        assert np.linalg.norm(pivots[f"{side}Elbow"] - pivots[f"{side}Shoulder"]) == pytest.approx(0.30)
        assert np.linalg.norm(pivots[f"{side}Wrist"] - pivots[f"{side}Elbow"]) == pytest.approx(0.26)
    assert np.linalg.norm(pivots["LShoulder"] - pivots["RShoulder"]) == pytest.approx(0.36)
    assert np.linalg.norm(pivots["LHip"] - pivots["RHip"]) == pytest.approx(0.20)
    # The body's vertices follow their segments: the left forearm block spans about the new length.
    forearm = joint_of_vertex(body) == JOINTS.index("LElbow")
    along = rest_world(body)[forearm] @ body.frames[JOINTS.index("LElbow")][:, 0]
    assert 0.2 < np.ptp(along) < 0.3


def test_subject_yaml_and_bad_subjects(tmp_path):
    path = tmp_path / "subject.yaml"
    path.write_text("{height: 1.78, thigh: 0.45}\n")
    assert load_subject_yaml(path) == Subject(height=1.78, thigh=0.45)
    path.write_text("{height: 1.78, wingspan: 1.8}\n")
    with pytest.raises(MmocapError, match="wingspan") as error:
        load_subject_yaml(path)
    assert str(path) in str(error.value)
    with pytest.raises(MmocapError, match="height"):
        Subject(height=178)
    path.write_text("{height: 1.78, thigh: 4}\n")
    with pytest.raises(MmocapError, match=r"subject.yaml: thigh: must be a length in metres within 0.03..1.5, got 4"):
        load_subject_yaml(path)
    with pytest.raises(MmocapError, match="unknown"):
        load_body(SMALL, subject={"arm": 0.3})


@pytest.mark.parametrize("vertices", [499, 2.5, True, "30k", 200_001])
def test_bad_vertex_counts(vertices):
    with pytest.raises(MmocapError, match="vertices"):
        load_body(vertices)


def test_a_config_takes_the_same_vertex_bound_and_presets_as_the_body():
    assert load_track_config(None, [f"body.vertices={MAX_VERTICES}"]).body.vertices == 200_000
    with pytest.raises(MmocapError, match="body.vertices"):
        load_track_config(None, [f"body.vertices={MAX_VERTICES + 1}"])
    assert load_track_config(None, ["body.vertices=20k"]).body.vertices == 20544


@pytest.mark.parametrize(("value", "hint"), [("4.0", "1.5"), ("true", "number"), ("-0.4", "0.03")])
def test_bad_config_measurements_name_the_key(value, hint):
    with pytest.raises(MmocapError) as error:
        load_track_config(None, [f"body.measurements.thigh={value}"])
    assert "body.measurements.thigh: " in str(error.value) and hint in str(error.value)
    with pytest.raises(MmocapError, match="body.measurements.wingspan: unknown key"):
        load_track_config(None, ["body.measurements.wingspan=1.8"])
    config = load_track_config(None, ["body.measurements={height: 1.7, thigh: 0.4}"])
    assert Subject.from_mapping(config.body.measurements) == Subject(height=1.7, thigh=0.4)


def test_bad_pose_shapes(small, mesh):
    with pytest.raises(MmocapError, match="pose"):
        small.vertices_world(np.zeros((2, N_PARAMS)))
    with pytest.raises(MmocapError, match="pose"):
        mesh.pose(np.zeros(50))
    with pytest.raises(MmocapError, match="poses"):
        small.markers(np.zeros((4, 3)))


def test_missing_or_corrupt_asset_names_the_file(tmp_path):
    garbage = tmp_path / "garbage.npz"
    garbage.write_bytes(b"this is not an npz file" * 10)
    with pytest.raises(MmocapError, match="garbage.npz"):
        load_body(SMALL, path=garbage)
    truncated = tmp_path / "truncated.npz"
    truncated.write_bytes(body_module.DEFAULT_ASSET.read_bytes()[:5000])
    with pytest.raises(MmocapError, match="truncated.npz"):
        load_skinned_mesh(path=truncated)
    incomplete = tmp_path / "incomplete.npz"
    np.savez(incomplete, vertices=np.zeros((10, 3)))
    with pytest.raises(MmocapError, match="incomplete.npz"):
        load_body(SMALL, path=incomplete)
    with pytest.raises(MmocapError, match="missing.npz"):
        load_body(SMALL, path=tmp_path / "missing.npz")


def _rodrigues(axis, angle):
    axis = np.asarray(axis, float) / np.linalg.norm(axis)
    k = np.array([[0.0, -axis[2], axis[1]], [axis[2], 0.0, -axis[0]], [-axis[1], axis[0], 0.0]])
    return np.eye(3) + np.sin(angle) * k + (1 - np.cos(angle)) * k @ k


def test_posed_markers_by_hand(small):
    rest = {name: small.rest_pivots[small.marker_joint[i]] + small.marker_local[i] for i, name in enumerate(small.marker_names)}
    root = small.rest_pivots[0]
    # The whole body turned 90 degrees about the vertical through the Root pivot and moved 1 m along +X.
    pose = pose_with(small, Root_Rz=90)
    pose[0] += 1.0
    turned = np.array([[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]])
    for name in small.marker_names:
        np.testing.assert_allclose(marker(small, pose, name), root + [1.0, 0.0, 0.0] + turned @ (rest[name] - root), atol=1e-12)
    # An elbow bent by 70 degrees about its hinge (the local Z axis, the third column of its rest
    # frame): the wrist turns about the elbow's pivot, the shoulder stays.
    hinge = small.frames[JOINTS.index("LElbow")][:, 2]
    bent = pose_with(small, LElbow_Rz=70)
    elbow = small.rest_pivots[JOINTS.index("LElbow")]
    expected = elbow + _rodrigues(hinge, np.radians(70)) @ (rest["lwrist"] - elbow)
    np.testing.assert_allclose(marker(small, bent, "lwrist"), expected, atol=1e-12)
    np.testing.assert_allclose(marker(small, bent, "lshoulder"), rest["lshoulder"], atol=1e-12)
