"""Camera model, projection against OpenCV, mask undistortion, .cal / YAML files, the synthetic rig."""

from __future__ import annotations

import dataclasses
import pickle

import cv2
import numpy as np
import pytest
from scipy.ndimage import map_coordinates

from mmocap import calib
from mmocap import camera as cm
from mmocap.errors import MmocapError

NAMES = ["C1", "C2", "C3", "BW1", "BW2", "BW3", "BW4"]


@pytest.fixture(scope="module")
def rig():
    return cm.humaneva_like_rig()


def random_points(camera, n=500, seed=0):
    """World points in front of ``camera`` spread over (and a bit beyond) its image."""
    rng = np.random.default_rng(seed)
    uv = rng.uniform([-20, -20], [camera.width + 20, camera.height + 20], size=(n, 2))
    depth = rng.uniform(2.0, 8.0, size=n)
    rays = np.linalg.solve(camera.K, np.vstack([uv.T, np.ones(n)])).T
    xc = rays * depth[:, None]
    return (xc - camera.t) @ camera.R  # R.T @ (xc - t)


def assert_same_camera(a, b, atol=1e-9):
    assert a.name == b.name and (a.width, a.height, a.is_color) == (b.width, b.height, b.is_color)
    for field in ("K", "dist", "R", "t"):
        np.testing.assert_allclose(getattr(a, field), getattr(b, field), rtol=0, atol=atol, err_msg=field)


# --- the Camera type --------------------------------------------------------------------------


def test_camera_fields_are_read_only_float64_copies(rig):
    cam = rig[0]
    K = np.array(cam.K)
    other = cm.Camera("X", K, [0, 0, 0, 0, 0], np.eye(3), [0, 0, 5], 640, 480)
    K[0, 0] = 1.0
    assert other.K[0, 0] == cam.K[0, 0] and other.K.dtype == np.float64
    with pytest.raises(ValueError):
        other.t[0] = 1.0
    with pytest.raises(dataclasses.FrozenInstanceError):
        other.width = 10
    assert other.is_color and other.dist.shape == (5,)


@pytest.mark.parametrize(
    "change, words",
    [
        (dict(R=np.diag([1.0, 1.0, 0.0])), "singular/non-rotation R"),
        (dict(R=np.diag([1.0, 1.0, -1.0])), "singular/non-rotation R"),
        (dict(R=np.eye(3) * 1.001), "singular/non-rotation R"),
        (dict(K=np.eye(2)), "K must have shape"),
        (dict(K=np.array([[800, 0, 320], [1, 800, 240], [0, 0, 1.0]])), "K must be"),
        (dict(K=np.diag([-800.0, 800, 1])), "focal lengths"),
        (dict(dist=np.zeros(4)), "dist must have shape (5,)"),
        (dict(t=[0, np.nan, 1]), "t has non-finite"),
        (dict(width=0), "width must be a positive integer"),
        (dict(height=480.0), "height must be a positive integer"),
        (dict(name=""), "name must be"),
    ],
)
def test_camera_rejects_bad_fields(rig, change, words):
    with pytest.raises(MmocapError, match=None) as info:
        dataclasses.replace(rig[0], **change)
    assert words in str(info.value)


def test_center_and_projection_matrix(rig):
    for cam in rig:
        np.testing.assert_allclose(cam.R @ cam.center + cam.t, 0.0, atol=1e-12)
        points = random_points(cam)
        homogeneous = np.hstack([points, np.ones((len(points), 1))]) @ cam.projection_matrix.T
        pinhole = homogeneous[:, :2] / homogeneous[:, 2:]
        np.testing.assert_allclose(cam.project(points, distort=False), pinhole, atol=1e-9)
        np.testing.assert_allclose(cam.to_camera(points)[:, 2], homogeneous[:, 2], atol=1e-9)
        assert cam.focal == pytest.approx((cam.K[0, 0] + cam.K[1, 1]) / 2)


def test_project_matches_opencv(rig):
    for cam in rig:
        points = random_points(cam, seed=1)
        expected, _ = cv2.projectPoints(points, cam.rvec, cam.t, cam.K, cam.dist)
        np.testing.assert_allclose(cam.project(points), expected.reshape(-1, 2), rtol=0, atol=1e-6)
    strong = dataclasses.replace(rig[0], dist=np.array([-0.3, 0.12, 0.002, -0.003, -0.02]))
    points = random_points(strong, seed=2)
    expected, _ = cv2.projectPoints(points, strong.rvec, strong.t, strong.K, strong.dist)
    np.testing.assert_allclose(strong.project(points), expected.reshape(-1, 2), rtol=0, atol=1e-6)


def test_project_with_skew_follows_bouguet(rig):
    cam = rig[0]
    K = np.array(cam.K)
    K[0, 1] = 0.01 * K[0, 0]
    skewed = dataclasses.replace(cam, K=K)
    points = random_points(cam, seed=3)
    xc = cam.to_camera(points)
    xd, yd = cm.distort_normalized(xc[:, 0] / xc[:, 2], xc[:, 1] / xc[:, 2], cam.dist)
    expected = np.stack([K[0, 0] * (xd + 0.01 * yd) + K[0, 2], K[1, 1] * yd + K[1, 2]], axis=1)
    np.testing.assert_allclose(skewed.project(points), expected, atol=1e-9)


def test_project_marks_points_behind_the_camera(rig):
    cam = rig[0]
    behind = cam.center - 1.0 * cam.R[2]  # one metre behind, on the optical axis
    uv = cam.project(np.stack([behind, cam.center + 3.0 * cam.R[2]]))
    assert np.isnan(uv[0]).all() and np.isfinite(uv[1]).all()
    with pytest.raises(MmocapError, match="points"):
        cam.project(np.zeros(3))


# --- undistortion -----------------------------------------------------------------------------


def test_undistort_maps_opencv_and_own_model_agree(rig):
    for cam in rig[:4]:
        map_x, map_y = cam.undistort_maps()
        assert map_x.dtype == np.float32 and map_x.shape == (cam.height, cam.width)
        own_x, own_y = cm._pinhole_to_distorted_grid(cam.K, cam.dist, cam.width, cam.height)
        np.testing.assert_allclose(map_x, own_x, atol=2e-3)
        np.testing.assert_allclose(map_y, own_y, atol=2e-3)


def test_undistort_maps_send_pinhole_pixels_to_distorted_ones(rig):
    cam = rig[1]
    K = np.array(cam.K)
    K[0, 1] = 0.02 * K[0, 0]
    for camera in (cam, dataclasses.replace(cam, K=K)):
        points = random_points(camera, seed=4)
        ideal = camera.project(points, distort=False)
        inside = np.all((ideal > 1) & (ideal < [camera.width - 2, camera.height - 2]), axis=1)
        map_x, map_y = camera.undistort_maps()
        at = ideal[inside, ::-1].T  # (row, col) for map_coordinates
        sample = np.stack([map_coordinates(m.astype(np.float64), at, order=1) for m in (map_x, map_y)], axis=1)
        np.testing.assert_allclose(sample, camera.project(points)[inside], atol=0.01)


def test_undistorted_disc_lands_where_the_pinhole_puts_it(rig):
    """A disc drawn in the ideal image, distorted as a lens would, comes back within 1 px."""
    cam = dataclasses.replace(rig[0], dist=np.array([-0.28, 0.08, 0.001, -0.001, 0.0]))
    centre, radius = np.array([520.0, 90.0]), 45.0  # near a corner, where distortion is largest
    rows, cols = np.mgrid[0 : cam.height, 0 : cam.width]
    pixels = np.stack([cols.ravel(), rows.ravel()], axis=1).astype(np.float64)
    # Each raw pixel shows what the ideal image has at its undistorted position.
    criteria = (cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 100, 1e-10)
    ideal_of_raw = cv2.undistortPoints(pixels[:, None, :], cam.K, cam.dist, None, None, cam.K, criteria).reshape(-1, 2)
    raw = (np.linalg.norm(ideal_of_raw - centre, axis=1) <= radius).reshape(cam.height, cam.width)
    moved = raw.sum() - (np.linalg.norm(pixels - centre, axis=1) <= radius).sum()
    assert abs(moved) > 200  # the lens really changes the disc
    back = cam.undistort_mask(raw)
    assert back.dtype == np.bool_
    truth = (np.hypot(cols - centre[0], rows - centre[1]) <= radius)
    wrong = back ^ truth
    distance_to_edge = np.abs(np.hypot(cols - centre[0], rows - centre[1]) - radius)
    assert distance_to_edge[wrong].max() <= 1.0
    found = np.argwhere(back)[:, ::-1].mean(axis=0)
    np.testing.assert_allclose(found, centre, atol=0.5)
    assert cam.undistort_mask(raw.astype(np.uint8)).dtype == np.uint8


def test_pickle_leaves_the_cached_maps_behind(rig):
    cam = dataclasses.replace(rig[0])
    cam.undistort_maps()
    copy = pickle.loads(pickle.dumps(cam))
    assert len(pickle.dumps(cam)) < 10_000
    assert_same_camera(copy, cam, atol=0)
    np.testing.assert_array_equal(copy.undistort_maps()[0], cam.undistort_maps()[0])


def test_undistort_mask_checks_its_input(rig):
    with pytest.raises(MmocapError, match="mask"):
        rig[0].undistort_mask(np.zeros((10, 10), bool))
    with pytest.raises(MmocapError, match="mask"):
        rig[0].undistort_mask(np.zeros((480, 640), np.float32))


# --- HumanEva .cal ----------------------------------------------------------------------------


def test_cal_round_trip(tmp_path, rig):
    for cam in rig:
        K = np.array(cam.K)
        K[0, 1] = 0.003 * K[0, 0]
        original = dataclasses.replace(cam, K=K)
        path = tmp_path / f"{cam.name}.cal"
        calib.write_humaneva_cal(original, path)
        lines = path.read_text().splitlines()
        assert len(lines) == 22
        assert float(lines[4]) == pytest.approx(0.003)  # skew as a coefficient
        assert float(lines[19]) == pytest.approx(cam.t[0] * 1000.0)  # T in mm
        back = calib.read_humaneva_cal(path)
        assert_same_camera(back, original, atol=1e-9)
    assert not list(tmp_path.glob(".*"))  # no temporary left behind


def test_cal_reads_toolkit_precision(tmp_path, rig):
    """The toolkit writes ``%f``: R is orthonormal to ~1e-6 only; it is snapped to a rotation."""
    cam = rig[2]
    K, d = cam.K, cam.dist
    values = [K[0, 0], K[1, 1], K[0, 2], K[1, 2], 0.0, *d, *cam.R.ravel(), *(cam.t * 1000)]
    path = tmp_path / "BW2.cal"
    path.write_text("".join(f"{v:f} \n" for v in values))
    back = calib.read_humaneva_cal(path, width=640, height=480)
    assert back.name == "BW2" and not back.is_color
    np.testing.assert_allclose(back.R, cam.R, atol=2e-6)
    np.testing.assert_allclose(back.t, cam.t, atol=1e-6)
    assert calib.read_humaneva_cal(path, name="C9").is_color


@pytest.mark.parametrize(
    "edit, words",
    [
        (lambda lines: lines[:-1], "expected 22 numbers"),
        (lambda lines: lines + ["1.0"], "expected 22 numbers"),
        (lambda lines: lines[:3] + ["abc"] + lines[4:], "cy (number 4) is not a number"),
        (lambda lines: lines[:10] + ["0"] * 9 + lines[19:], "singular/non-rotation R"),
        (lambda lines: lines[:10] + "1 0 0 0 1 0 0 0 -1".split() + lines[19:], "singular/non-rotation R"),
        (lambda lines: ["-5"] + lines[1:], "focal lengths"),
    ],
)
def test_cal_errors_name_the_file(tmp_path, rig, edit, words):
    good = tmp_path / "good.cal"
    calib.write_humaneva_cal(rig[0], good)
    bad = tmp_path / "C1.cal"
    bad.write_text("\n".join(edit(good.read_text().splitlines())) + "\n")
    with pytest.raises(MmocapError) as info:
        calib.read_humaneva_cal(bad)
    assert str(bad) in str(info.value) and words in str(info.value)
    assert info.value.source == str(bad)


def test_cal_missing_file(tmp_path):
    with pytest.raises(MmocapError, match="cannot read calibration") as info:
        calib.read_humaneva_cal(tmp_path / "nope.cal")
    assert "nope.cal" in str(info.value)


# --- OpenCV YAML ------------------------------------------------------------------------------


def test_yaml_round_trip(tmp_path, rig):
    path = tmp_path / "rig.yaml"
    calib.write_opencv_yaml(rig, path)
    back = calib.read_opencv_yaml(path)
    assert [c.name for c in back] == NAMES
    for a, b in zip(rig, back):
        assert_same_camera(a, b, atol=1e-12)
    assert not list(tmp_path.glob(".*"))


def test_yaml_accepts_rvec_lists_and_four_coefficients(tmp_path, rig):
    cam = rig[4]
    text = f"""%YAML:1.0
---
cameras:
   - name: side
     width: 640
     height: 480
     K: {np.array(cam.K).ravel().tolist()}
     dist: {np.array(cam.dist[:4]).tolist()}
     rvec: {cam.rvec.tolist()}
     t: {np.array(cam.t).tolist()}
"""
    path = tmp_path / "calib.yml"
    path.write_text(text)
    (back,) = calib.read_opencv_yaml(path)
    assert back.name == "side" and back.is_color and back.dist[4] == 0.0
    np.testing.assert_allclose(back.R, cam.R, atol=1e-9)
    np.testing.assert_allclose(back.dist[:4], cam.dist[:4], atol=0)


@pytest.mark.parametrize("field", ["K", "dist", "R", "t", "width", "height", "name"])
def test_yaml_missing_field_names_file_and_field(tmp_path, rig, field):
    path = tmp_path / "rig.yaml"
    calib.write_opencv_yaml(rig[:2], path)
    text = path.read_text()
    # Drop the field from the second camera (matrices span several lines).
    head, second = text.split("   -\n")[0:2], text.split("   -\n")[2]
    kept, skipping = [], False
    for line in second.splitlines(keepends=True):
        if line.startswith(f"      {field}:"):
            skipping = True
            continue
        if skipping and line.startswith("         "):
            continue
        skipping = False
        kept.append(line)
    path.write_text("   -\n".join(head + ["".join(kept)]))
    with pytest.raises(MmocapError) as info:
        calib.read_opencv_yaml(path)
    message = str(info.value)
    assert str(path) in message and "missing field" in message
    assert f".{field}" in message and "cameras[1]" in message


def test_yaml_bad_files(tmp_path):
    with pytest.raises(MmocapError, match="no such calibration file"):
        calib.read_opencv_yaml(tmp_path / "none.yaml")
    path = tmp_path / "empty.yaml"
    path.write_text("%YAML:1.0\n---\nfoo: 1\n")
    with pytest.raises(MmocapError, match="missing field 'cameras'"):
        calib.read_opencv_yaml(path)
    path.write_text("%YAML:1.0\n---\ncameras: [ {name: a, K: [1, 2]} ]\n")
    with pytest.raises(MmocapError, match=r"K' must have 9 numbers"):
        calib.read_opencv_yaml(path)
    path.write_text("this: [is: not yaml\n")
    with pytest.raises(MmocapError, match="empty.yaml"):
        calib.read_opencv_yaml(path)


# --- the synthetic HumanEva-like rig ----------------------------------------------------------


def test_rig_layout(rig):
    assert [c.name for c in rig] == NAMES
    assert [c.is_color for c in rig] == [True] * 3 + [False] * 4
    for cam in rig:
        assert (cam.width, cam.height) == (640, 480)
        assert 760 <= cam.K[0, 0] <= 800 and 760 <= cam.K[1, 1] <= 800 and cam.K[0, 1] == 0
        assert abs(cam.K[0, 2] - 319.5) < 5 and abs(cam.K[1, 2] - 239.5) < 5
        k1 = cam.dist[0]
        assert (-0.3 <= k1 <= -0.2) if cam.is_color else (-0.1 <= k1 <= -0.05)
        assert 1.4 < cam.center[2] < 1.6
        # Looking at the volume: its centre projects near the principal point.
        u, v = cam.project(np.array([[0.0, 0.0, 0.6]]))[0]
        assert abs(u - cam.K[0, 2]) < 1 and abs(v - cam.K[1, 2]) < 1
    azimuths = np.degrees(np.arctan2([c.center[1] for c in rig], [c.center[0] for c in rig])) % 360
    assert np.all(np.abs(azimuths - [0, 100, 200, 45, 135, 225, 315]) % 360 < 4)


def test_rig_is_deterministic_per_seed():
    a, b, c = cm.humaneva_like_rig(seed=3), cm.humaneva_like_rig(seed=3), cm.humaneva_like_rig(seed=4)
    for x, y in zip(a, b):
        assert_same_camera(x, y, atol=0)
    assert not np.allclose(a[0].K, c[0].K)
    moved = cm.humaneva_like_rig(center=(1.0, -2.0, 0.0))
    np.testing.assert_allclose(moved[0].project(np.array([[1.0, -2.0, 0.6]]))[0], moved[0].K[:2, 2], atol=1)


@pytest.mark.parametrize("seed", [0, 1, 2, 3])
def test_person_anywhere_in_the_volume_is_in_every_image(seed):
    """A 1.7 m person (a 0.25 m-radius column) within 1.5 m of the centre is fully seen."""
    angles = np.linspace(0, 2 * np.pi, 48, endpoint=False)
    feet = np.concatenate([[[0.0, 0.0]], 0.75 * np.stack([np.cos(angles), np.sin(angles)], 1),
                           1.5 * np.stack([np.cos(angles), np.sin(angles)], 1)])
    ring = 0.25 * np.stack([np.cos(angles[::4]), np.sin(angles[::4])], 1)
    heights = np.linspace(0.0, 1.7, 9)
    body = np.array([[fx + rx, fy + ry, z] for fx, fy in feet for rx, ry in ring for z in heights])
    for cam in cm.humaneva_like_rig(seed=seed):
        for distort in (True, False):
            uv = cam.project(body, distort=distort)
            assert np.all(uv >= -0.5) and np.all(uv[:, 0] < cam.width - 0.5) and np.all(uv[:, 1] < cam.height - 0.5), (
                cam.name,
                distort,
            )


# --- the camera rig ---------------------------------------------------------------------------------


def test_a_resized_camera_projects_where_the_resized_image_shows_the_point():
    camera = cm.humaneva_like_rig()[0]
    points = np.array([[0.3, -0.2, 1.1], [-0.5, 0.4, 0.2], [0.0, 0.0, 1.7]])
    half = cm.resized_camera(camera, 320, 240)
    # A 2x2 block of the full image becomes one pixel: centres (0.5, 0.5) -> 0, (2.5, 2.5) -> 1, ...
    np.testing.assert_allclose(half.project(points), (camera.project(points) + 0.5) / 2 - 0.5, atol=1e-9)
    stretched = cm.resized_camera(camera, 1088 // 2, 480)  # non-uniform: only the columns change
    full = camera.project(points)
    expected = np.stack([(full[:, 0] + 0.5) * 544 / 640 - 0.5, full[:, 1]], axis=1)
    np.testing.assert_allclose(stretched.project(points), expected, atol=1e-9)
    assert cm.resized_camera(camera, 640, 480) is camera


def test_the_rig_selects_cameras_by_name_and_refuses_unknown_or_repeated_names():
    rig = cm.CameraRig(cm.humaneva_like_rig())
    assert rig.select(["BW2", "C1"]).names == ("BW2", "C1")
    assert rig.select(None) is rig
    with pytest.raises(MmocapError, match="no camera 'C9'; the cameras are C1, C2, C3, BW1"):
        rig.select(["C9"])
    with pytest.raises(MmocapError, match="distinct"):
        rig.select(["C1", "C1"])
    with pytest.raises(MmocapError, match="C1 appear more than once"):
        cm.CameraRig((rig[0], rig[0]))


def test_the_canvas_holds_the_largest_camera_and_keeps_each_cameras_projection():
    cameras = cm.humaneva_like_rig()
    portrait = cm.resized_camera(cameras[1], 240, 500)
    rig = cm.CameraRig((cameras[0], portrait))
    assert rig.canvas == (500, 640)
    placed = rig.on_canvas()
    assert [(cam.width, cam.height) for cam in placed] == [(640, 500), (640, 500)]
    point = np.array([[0.1, 0.2, 1.0]])
    np.testing.assert_array_equal(placed[1].project(point), portrait.project(point))
    scaled = rig.scaled(0.5)
    assert [(cam.width, cam.height) for cam in scaled] == [(320, 240), (120, 250)]
    assert np.all(rig.pinhole()[0].dist == 0) and np.any(rig[0].dist != 0)
