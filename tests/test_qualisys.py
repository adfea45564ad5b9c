"""Qualisys .qca.txt calibrations: sub-pixel units, the camera-axis convention, Pose2Sim's conversion."""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np
import pytest

from mmocap import calib
from mmocap.errors import MmocapError
from mmocap.qualisys import read_qualisys

DEMO = Path(__file__).parent / "data" / "pose2sim_demo.qca.txt"

# Pose2Sim's TOML conversion of the same file (its S00_Demo_BatchSession/S00_Calibration/Calib.toml),
# cam_01 and cam_04 as printed there.
POSE2SIM = {
    "cam01": {"matrix": [[1681.244873046875, 0.0, 532.97369384375], [0.0, 1681.075439453125, 948.137390140625]],
              "distortions": [-0.000721609375, 0.002187234375, 9.5e-06, 1.078125e-05],
              "rotation": [1.6882754799999993, 1.0483220499999997, -0.41955852000000016],
              "translation": [0.32110488999999953, 0.9563320600000009, 2.8907130499999996]},
    "cam04": {"matrix": [[1675.234985359375, 0.0, 540.106201171875], [0.0, 1675.204223640625, 964.0302734375]],
              "distortions": [-0.000744265625, 0.002104171875, 4.328125e-06, 3.109375e-06],
              "rotation": [1.4045571699999995, -1.3887412699999993, 0.42535743000000026],
              "translation": [0.5030217200000007, 0.04894934000000088, 4.406564460000001]},
}


def _qca(path: Path, cameras: str) -> Path:
    path.write_text(f"<?xml version='1.0'?>\n<calibration><cameras>{cameras}</cameras></calibration>\n")
    return path


def _camera_xml(serial="cam1", model="none", left=10, top=20, right=649, bottom=499, focal=64000.0, cu=64 * 330.0,
                cv=64 * 260.0, k1=0.0, rows="1 0 0 0 1 0 0 0 1", position=(0.0, 0.0, 5000.0)) -> str:
    r = rows.split()
    transform = " ".join(f'r{i // 3 + 1}{i % 3 + 1}="{value}"' for i, value in enumerate(r))
    return (f'<camera serial="{serial}" model="{model}"><fov_video left="{left}" top="{top}" right="{right}" '
            f'bottom="{bottom}"/><transform {transform} x="{position[0]}" y="{position[1]}" z="{position[2]}"/>'
            f'<intrinsic focalLengthU="{focal}" focalLengthV="{focal}" centerPointU="{cu}" centerPointV="{cv}" '
            f'radialDistortion1="{k1}" radialDistortion2="0" radialDistortion3="0" tangentalDistortion1="0" '
            f'tangentalDistortion2="0"/></camera>')


def test_the_demo_calibration_gives_pose2sims_cameras_to_the_printed_digit():
    cameras = {cam.name: cam for cam in read_qualisys(DEMO)}
    assert list(cameras) == ["cam01", "cam02", "cam03", "cam04"]
    for name, expected in POSE2SIM.items():
        cam = cameras[name]
        assert (cam.width, cam.height) == (1088, 1920)  # portrait, fov_video 0..1087 x 0..1919
        np.testing.assert_allclose(cam.K[:2], expected["matrix"], rtol=1e-13)
        np.testing.assert_allclose(cam.dist, expected["distortions"] + [0.0], rtol=1e-12, atol=1e-18)
        np.testing.assert_allclose(cv2.Rodrigues(cam.R)[0].ravel(), expected["rotation"], rtol=1e-12)
        np.testing.assert_allclose(cam.t, expected["translation"], rtol=1e-12)


def test_sub_pixel_units_the_video_window_and_the_flipped_camera_axes(tmp_path):
    # A camera 5 m above the origin, its Qualisys axes the world's: it looks down (its -z).
    (cam,) = read_qualisys(_qca(tmp_path / "a.qca.txt", _camera_xml()))
    assert (cam.width, cam.height) == (640, 480)  # right - left + 1, bottom - top + 1
    np.testing.assert_allclose(cam.K, [[1000.0, 0, 320.0], [0, 1000.0, 240.0], [0, 0, 1]])  # 64 sub-pixels; minus left/top
    np.testing.assert_allclose(cam.center, [0.0, 0.0, 5.0])  # millimetres
    np.testing.assert_allclose(cam.R, np.diag([1.0, -1.0, -1.0]), atol=1e-15)
    # World +x (the camera's +x) goes right in the image, world +y up the image (OpenCV's -v).
    uv = cam.project(np.array([[0.0, 0.0, 0.0], [0.5, 0.0, 0.0], [0.0, 0.5, 0.0]]), distort=False)
    np.testing.assert_allclose(uv, [[320.0, 240.0], [420.0, 240.0], [320.0, 140.0]])


def test_marker_cameras_are_left_out_and_names_sort_naturally(tmp_path):
    xml = (_camera_xml("cam10") + _camera_xml("marker", model="Oqus 700+") + _camera_xml("cam2", model="Miqus Video"))
    assert [c.name for c in read_qualisys(_qca(tmp_path / "b.qca.txt", xml))] == ["cam2", "cam10"]


@pytest.mark.parametrize("xml, message", [
    (_camera_xml(focal="abc"), "camera cam1 intrinsic.focalLengthU is not a number: 'abc'"),
    (_camera_xml(rows="1 0 0 0 2 0 0 0 1"), "camera cam1 transform r11..r33 is not a rotation"),
    (_camera_xml(focal="-64000"), "bad.qca.txt: camera cam1: focal lengths must be positive"),
    (_camera_xml(right=5, left=10), "camera cam1 fov_video gives a -4x480 image"),
    (_camera_xml() + _camera_xml(), "camera serials must be distinct; cam1 appear more than once"),
    (_camera_xml().replace(' centerPointV="16640.0"', ""), "camera cam1 intrinsic has no attribute 'centerPointV'"),
])
def test_bad_files_name_the_file_and_the_camera(tmp_path, xml, message):
    path = _qca(tmp_path / "bad.qca.txt", xml)
    with pytest.raises(MmocapError, match="bad.qca.txt") as error:
        read_qualisys(path)
    assert message in str(error.value)


def test_not_xml_and_no_cameras(tmp_path):
    (tmp_path / "x.qca.txt").write_text("[cam_01]\nname = 1\n")
    with pytest.raises(MmocapError, match="not a Qualisys calibration"):
        read_qualisys(tmp_path / "x.qca.txt")
    with pytest.raises(MmocapError, match="no <calibration><cameras><camera> elements"):
        read_qualisys(_qca(tmp_path / "y.qca.txt", ""))


def test_calib_convert_reads_qualisys_and_refuses_to_write_it(tmp_path):
    assert calib.infer_format(DEMO) == "qualisys"
    cameras, written = calib.convert(DEMO, tmp_path / "demo.toml")
    back = {cam.name: cam for cam in calib.read_cameras(written[0])}
    for cam in cameras:
        np.testing.assert_allclose(back[cam.name].K, cam.K)
        np.testing.assert_allclose(back[cam.name].t, cam.t)
    with pytest.raises(MmocapError, match="qualisys calibrations are read, not written"):
        calib.write_cameras(cameras, tmp_path / "out.qca.txt")
