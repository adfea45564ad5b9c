"""Calibration converters: files -> cameras -> files -> cameras keep every projection.

The oracle is ``cv2.projectPoints`` on the numbers written in the fixture files, so the tests
check the readers' interpretation (Rodrigues rotation, world -> camera, units, distortion order),
not only that a writer and its reader agree.
"""

from __future__ import annotations

import dataclasses
import re
import textwrap

import cv2
import numpy as np
import pytest

from mmocap import calib
from mmocap.camera import humaneva_like_rig
from mmocap.errors import MmocapError

# Two cameras in anipose's layout, translations in mm (anipose: board units), 5 coefficients.
ANIPOSE_TOML = textwrap.dedent(
    """
    [cam_0]
    name = "A"
    size = [ 640, 480,]
    matrix = [ [ 780.5, 0.0, 321.2,], [ 0.0, 782.0, 240.7,], [ 0.0, 0.0, 1.0,],]
    distortions = [ -0.21, 0.03, 0.0007, -0.0004, 0.001,]
    rotation = [ 1.60, -0.30, 0.25,]
    translation = [ 120.0, 700.0, 4800.0,]

    [cam_1]
    name = "B"
    size = [ 640, 480,]
    matrix = [ [ 770.0, 0.0, 318.0,], [ 0.0, 771.0, 236.0,], [ 0.0, 0.0, 1.0,],]
    distortions = [ -0.25, 0.05, 0.0, 0.0, 0.0,]
    rotation = [ 1.2, 1.1, -0.9,]
    translation = [ -300.0, 650.0, 5100.0,]

    [metadata]
    adjusted = true
    error = 0.41
    """
)

# Pose2Sim's layout: sections named after the cameras, 4 coefficients, float sizes, metres.
POSE2SIM_TOML = textwrap.dedent(
    """
    [int_cam01_img]
    name = "int_cam01_img"
    size = [ 1088.0, 1920.0]
    matrix = [ [ 1677.0, 0.0, 542.5], [ 0.0, 1679.0, 963.0], [ 0.0, 0.0, 1.0]]
    distortions = [ -0.047, 0.31, -0.0012, 0.0003]
    rotation = [ 1.66, 1.01, -0.63]
    translation = [ 0.41, 1.06, 3.32]
    fisheye = false

    [metadata]
    adjusted = false
    error = 0.0
    """
)

EASYMOCAP_INTRI = textwrap.dedent(
    """\
    %YAML:1.0
    ---
    names:
      - "01"
      - "02"
    K_01: !!opencv-matrix
      rows: 3
      cols: 3
      dt: d
      data: [780.000000, 0.000000, 320.000000, 0.000000, 781.000000, 240.000000, 0.000000, 0.000000, 1.000000]
    dist_01: !!opencv-matrix
      rows: 1
      cols: 5
      dt: d
      data: [-0.200000, 0.040000, 0.001000, -0.000500, 0.000000]
    H_01: 480
    W_01: 640
    K_02: !!opencv-matrix
      rows: 3
      cols: 3
      dt: d
      data: [760.000000, 0.000000, 330.000000, 0.000000, 761.000000, 250.000000, 0.000000, 0.000000, 1.000000]
    dist_02: !!opencv-matrix
      rows: 1
      cols: 5
      dt: d
      data: [-0.100000, 0.000000, 0.000000, 0.000000, 0.000000]
    H_02: 480
    W_02: 640
    """
)


def _easymocap_extri(rvecs, tvecs, with_rot=True) -> str:
    lines = ["%YAML:1.0", "---", "names:", '  - "01"', '  - "02"']
    for name, rvec, tvec in zip(("01", "02"), rvecs, tvecs):
        blocks = [(f"R_{name}", 3, 1, rvec), (f"T_{name}", 3, 1, tvec)]
        if with_rot:
            blocks.insert(1, (f"Rot_{name}", 3, 3, cv2.Rodrigues(np.array(rvec))[0].ravel()))
        for key, rows, cols, values in blocks:
            data = ", ".join(f"{v:.6f}" for v in values)
            lines += [f"{key}: !!opencv-matrix", f"  rows: {rows}", f"  cols: {cols}", "  dt: d", f"  data: [{data}]"]
    return "\n".join(lines) + "\n"


EXTRI_RVECS = [(1.55, -0.2, 0.3), (1.3, 1.0, -0.8)]
EXTRI_TVECS = [(0.1, 0.7, 4.9), (-0.2, 0.6, 5.2)]


def _points_in_view(cameras, n=200, seed=0) -> np.ndarray:
    """Random world points in front of every camera (a box around the origin, metres)."""
    rng = np.random.default_rng(seed)
    points = rng.uniform([-1.0, -1.0, 0.0], [1.0, 1.0, 2.0], size=(n, 3))
    for cam in cameras:
        assert np.all(cam.to_camera(points)[:, 2] > 0.5)
    return points


def _cv2_projection(points, K, dist, rvec, tvec_m) -> np.ndarray:
    dist = np.concatenate([np.asarray(dist, dtype=float), np.zeros(5 - len(dist))])
    uv, _ = cv2.projectPoints(points, np.array(rvec, dtype=float), np.array(tvec_m, dtype=float), np.array(K, dtype=float), dist)
    return uv.reshape(-1, 2)


def _same_projections(first, second, points, tol=1e-6):
    assert [cam.name for cam in first] == [cam.name for cam in second]
    for a, b in zip(first, second):
        assert (a.width, a.height) == (b.width, b.height)
        np.testing.assert_allclose(a.project(points), b.project(points), rtol=0, atol=tol)


def test_anipose_toml_matches_cv2_and_survives_every_format(tmp_path):
    source = tmp_path / "calibration.toml"
    source.write_text(ANIPOSE_TOML)
    cameras = calib.read_cameras(source)  # units auto: cameras ~5000 units away -> mm
    assert [cam.name for cam in cameras] == ["A", "B"]
    points = _points_in_view(cameras)
    fixture = [
        (
            [[780.5, 0, 321.2], [0, 782.0, 240.7], [0, 0, 1]],
            [-0.21, 0.03, 0.0007, -0.0004, 0.001],
            [1.60, -0.30, 0.25],
            [0.12, 0.7, 4.8],
        ),
        ([[770.0, 0, 318.0], [0, 771.0, 236.0], [0, 0, 1]], [-0.25, 0.05, 0, 0, 0], [1.2, 1.1, -0.9], [-0.3, 0.65, 5.1]),
    ]
    for cam, (K, dist, rvec, tvec) in zip(cameras, fixture):
        np.testing.assert_allclose(cam.project(points), _cv2_projection(points, K, dist, rvec, tvec), rtol=0, atol=1e-6)
    np.testing.assert_array_equal(cameras[0].t, calib.read_cameras(source, units="mm")[0].t)

    targets = {
        "anipose": tmp_path / "out.toml",
        "easymocap": tmp_path / "easymocap",
        "humaneva": tmp_path / "humaneva",
        "opencv": tmp_path / "cameras.yml",
    }
    for fmt, target in targets.items():
        written = calib.write_cameras(cameras, target, fmt)
        assert all(path.exists() for path in written)
        back = calib.read_cameras(target, fmt, size=(640, 480))
        _same_projections(cameras, back, points)
    # Formats inferred from names, and translations written in mm round-trip too.
    mm_file = tmp_path / "mm.toml"
    calib.write_cameras(cameras, mm_file, units="mm")
    _same_projections(cameras, calib.read_cameras(mm_file, units="mm"), points)
    assert calib.infer_format(targets["easymocap"]) == "easymocap"
    assert calib.infer_format(targets["humaneva"]) == "humaneva"
    assert calib.infer_format(targets["easymocap"] / "extri.yml") == "easymocap"


def test_pose2sim_toml_in_metres(tmp_path):
    source = tmp_path / "Calib_scene.toml"
    source.write_text(POSE2SIM_TOML)
    (camera,) = calib.read_cameras(source)
    assert (camera.width, camera.height) == (1088, 1920)
    np.testing.assert_allclose(camera.t, [0.41, 1.06, 3.32])
    np.testing.assert_array_equal(camera.dist, [-0.047, 0.31, -0.0012, 0.0003, 0.0])
    points = np.random.default_rng(1).uniform([-0.5, -0.5, 0.0], [0.5, 0.5, 1.5], size=(100, 3))
    expected = _cv2_projection(points, [[1677.0, 0, 542.5], [0, 1679.0, 963.0], [0, 0, 1]],
                               [-0.047, 0.31, -0.0012, 0.0003], [1.66, 1.01, -0.63], [0.41, 1.06, 3.32])
    np.testing.assert_allclose(camera.project(points), expected, rtol=0, atol=1e-6)


@pytest.mark.parametrize("with_rot", [True, False])
def test_easymocap_matches_cv2_and_round_trips(tmp_path, with_rot):
    folder = tmp_path / "calib"
    folder.mkdir()
    (folder / "intri.yml").write_text(EASYMOCAP_INTRI)
    (folder / "extri.yml").write_text(_easymocap_extri(EXTRI_RVECS, EXTRI_TVECS, with_rot))
    cameras = calib.read_cameras(folder)
    assert [cam.name for cam in cameras] == ["01", "02"]
    points = _points_in_view(cameras)
    intrinsics = [
        ([[780, 0, 320], [0, 781, 240], [0, 0, 1]], [-0.2, 0.04, 0.001, -0.0005]),
        ([[760, 0, 330], [0, 761, 250], [0, 0, 1]], [-0.1]),
    ]
    for cam, (K, dist), rvec, tvec in zip(cameras, intrinsics, EXTRI_RVECS, EXTRI_TVECS):
        # Rot_ printed with 6 decimals and snapped to a rotation: within ~1e-3 px of the exact camera.
        tol = 5e-3 if with_rot else 1e-6
        np.testing.assert_allclose(cam.project(points), _cv2_projection(points, K, dist, rvec, tvec), rtol=0, atol=tol)
    out = tmp_path / "again"
    calib.write_cameras(cameras, out, "easymocap")
    _same_projections(cameras, calib.read_cameras(out / "intri.yml"), points)
    toml_path = tmp_path / "calibration.toml"
    calib.convert(folder, toml_path)
    _same_projections(cameras, calib.read_cameras(toml_path), points)


def test_humaneva_and_opencv_rig_round_trip(tmp_path):
    rig = humaneva_like_rig()
    points = _points_in_view(rig)
    calib.write_cameras(rig, tmp_path / "rig.yml")
    calib.convert(tmp_path / "rig.yml", tmp_path / "cal", to_fmt="humaneva")
    back = calib.read_cameras(tmp_path / "cal")
    assert sorted(cam.name for cam in back) == sorted(cam.name for cam in rig)
    by_name = {cam.name: cam for cam in back}
    _same_projections(rig, [by_name[cam.name] for cam in rig], points)
    assert all(cam.is_color == cam.name.startswith("C") for cam in back)


def test_missing_field_names_file_and_field(tmp_path):
    broken = tmp_path / "calibration.toml"
    broken.write_text(ANIPOSE_TOML.replace("matrix = [ [ 770.0", "matrix_ = [ [ 770.0"))
    with pytest.raises(MmocapError, match=r"calibration\.toml: missing field 'cam_1\.matrix'"):
        calib.read_cameras(broken)
    no_cameras = tmp_path / "empty.toml"
    no_cameras.write_text("[metadata]\nadjusted = false\n")
    with pytest.raises(MmocapError, match=r"empty\.toml: no camera sections"):
        calib.read_cameras(no_cameras)
    bad_size = tmp_path / "size.toml"
    bad_size.write_text(ANIPOSE_TOML.replace("size = [ 640, 480,]", "size = [ 640,]", 1))
    with pytest.raises(MmocapError, match=r"size\.toml: field 'cam_0\.size' must have 2 numbers"):
        calib.read_cameras(bad_size)


def test_missing_easymocap_camera_or_field(tmp_path):
    folder = tmp_path / "calib"
    folder.mkdir()
    (folder / "intri.yml").write_text(EASYMOCAP_INTRI)
    extri = _easymocap_extri(EXTRI_RVECS, EXTRI_TVECS).replace('  - "02"\n', "", 1)
    (folder / "extri.yml").write_text(extri)
    with pytest.raises(MmocapError, match=r"extri\.yml: missing camera '02'"):
        calib.read_cameras(folder)
    (folder / "extri.yml").write_text(_easymocap_extri(EXTRI_RVECS, EXTRI_TVECS).replace("T_02:", "X_02:"))
    with pytest.raises(MmocapError, match=r"extri\.yml: missing field 'T_02'"):
        calib.read_cameras(folder)
    (folder / "extri.yml").write_text(_easymocap_extri(EXTRI_RVECS, EXTRI_TVECS))
    (folder / "intri.yml").write_text(EASYMOCAP_INTRI.replace("H_02: 480\n", ""))
    with pytest.raises(MmocapError, match=r"intri\.yml: missing field 'H_02'/'W_02'"):
        calib.read_cameras(folder)
    assert [cam.height for cam in calib.read_cameras(folder, size=(640, 480))] == [480, 480]
    (folder / "intri.yml").unlink()
    with pytest.raises(MmocapError, match=r"intri\.yml: no such calibration file"):
        calib.read_cameras(folder, "easymocap")


def test_bad_format_units_and_inference(tmp_path):
    with pytest.raises(MmocapError, match="unknown calibration format 'vicon'"):
        calib.read_cameras(tmp_path / "x.toml", "vicon")
    with pytest.raises(MmocapError, match="cannot tell the calibration format"):
        calib.infer_format(tmp_path / "new_folder")
    source = tmp_path / "calibration.toml"
    source.write_text(POSE2SIM_TOML)
    with pytest.raises(MmocapError, match="unknown units 'inch'"):
        calib.read_cameras(source, units="inch")
    with pytest.raises(MmocapError, match="WIDTHxHEIGHT"):
        calib.parse_size("640by480")
    assert calib.parse_size("640x480") == (640, 480)


def test_failed_write_leaves_nothing(tmp_path):
    cameras = humaneva_like_rig()[:2]
    target = tmp_path / "out"
    with pytest.raises(MmocapError):
        calib.write_cameras(cameras, target / "calibration.toml", units="furlong")
    assert not target.exists() or not any(target.iterdir())


def test_convert_command(tmp_path):
    from test_export import _cli_app
    from typer.testing import CliRunner

    source = tmp_path / "calibration.toml"
    source.write_text(ANIPOSE_TOML)
    result = CliRunner().invoke(_cli_app(), ["calib", "convert", str(source), str(tmp_path / "em"), "--to", "easymocap"])
    assert result.exit_code == 0, result.output
    assert "2 camera(s) (A, B)" in result.output
    assert (tmp_path / "em" / "intri.yml").exists() and (tmp_path / "em" / "extri.yml").exists()
    points = _points_in_view(calib.read_cameras(source))
    _same_projections(calib.read_cameras(source), calib.read_cameras(tmp_path / "em"), points)
    result = CliRunner().invoke(_cli_app(), ["calib", "convert", str(source), str(tmp_path / "out")])
    assert isinstance(result.exception, MmocapError) and "cannot tell the calibration format" in str(result.exception)


# -- names from data and absurd numbers ---------------------------------------------------------------


def _one_camera_toml(**fields) -> str:
    """ANIPOSE_TOML's first camera (metres), with the given fields' text replaced."""
    values = {"name": '"A"', "size": "[ 640, 480,]",
              "matrix": "[ [ 780.5, 0.0, 321.2,], [ 0.0, 782.0, 240.7,], [ 0.0, 0.0, 1.0,],]",
              "distortions": "[ -0.21, 0.03, 0.0007, -0.0004, 0.001,]", "rotation": "[ 1.60, -0.30, 0.25,]",
              "translation": "[ 0.12, 0.7, 4.8,]"}
    values.update(fields)
    return "[cam_0]\n" + "".join(f"{key} = {value}\n" for key, value in values.items())


@pytest.mark.parametrize("name", ["../../evil", "a/b", "..", ".", "C\\1"])
def test_a_camera_name_from_a_file_cannot_lead_out_of_the_target_folder(tmp_path, name):
    from test_export import _cli_app
    from typer.testing import CliRunner

    source = tmp_path / "calibration.toml"
    source.write_text(_one_camera_toml(name=f'"{name}"'.replace("\\", "\\\\")))
    target = tmp_path / "deep" / "er" / "cal"
    result = CliRunner().invoke(_cli_app(), ["calib", "convert", str(source), str(target), "--to", "humaneva", "--units", "m"])
    assert isinstance(result.exception, MmocapError), result.output
    assert str(result.exception).startswith(f"{source}: camera cam_0 ") and "becomes part of a path" in str(result.exception)
    assert sorted(p.name for p in tmp_path.rglob("*")) == ["calibration.toml"]


def test_a_control_character_in_a_camera_name_is_refused(tmp_path):
    source = tmp_path / "calibration.toml"
    source.write_text(_one_camera_toml(name='"C1\\nfx 1"'))
    with pytest.raises(MmocapError, match=r"calibration.toml: camera cam_0 \(C1\\nfx 1\): name: .*becomes part of") as info:
        calib.read_cameras(source, units="m")
    assert "\n" not in str(info.value)


def test_two_cameras_with_one_name_are_refused_not_merged(tmp_path):
    source = tmp_path / "calibration.toml"
    source.write_text(ANIPOSE_TOML.replace('name = "B"', 'name = "A"'))
    with pytest.raises(MmocapError, match=r"calibration.toml: cameras 1 and 2 are both named 'A'; each camera needs a name"):
        calib.read_cameras(source)
    rig = humaneva_like_rig()
    twins = [rig[0], dataclasses.replace(rig[1], name=rig[0].name)]
    for fmt, target in (("humaneva", tmp_path / "cal"), ("anipose", tmp_path / "x.toml"), ("easymocap", tmp_path / "em")):
        with pytest.raises(MmocapError, match="cameras 1 and 2 are both named 'C1'"):
            calib.write_cameras(twins, target, fmt)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["calibration.toml"]


def test_writers_refuse_names_their_format_cannot_hold(tmp_path):
    rig = humaneva_like_rig()
    with pytest.raises(MmocapError, match=r"camera: '../x' becomes part of a path.*; its file <name>.cal would not lie in"):
        calib.write_humaneva_folder([dataclasses.replace(rig[0], name="../x")], tmp_path / "cal")
    with pytest.raises(MmocapError, match=r"intri.yml: camera 'cam.1': EasyMocap's keys"):
        calib.write_easymocap([dataclasses.replace(rig[0], name="cam.1")], tmp_path / "em")
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize(
    ("fields", "message"),
    [
        ({"rotation": "[ 1e300, -0.30, 0.25,]"}, r"field 'cam_0.rotation' is a rotation of 1e\+300 radians, more than a turn"),
        ({"rotation": "[ 90.0, 0.0, 0.0,]"}, r"field 'cam_0.rotation' is a rotation of 90 radians, more than a turn .*degrees"),
        ({"matrix": "[ [ 1e-300, 0.0, 321.2,], [ 0.0, 782.0, 240.7,], [ 0.0, 0.0, 1.0,],]"},
         r"camera cam_0 \(A\): focal lengths must lie within 0.1..100 times the image's larger side \(64..64000 px\), got fx"),
        ({"matrix": "[ [ 1e300, 0.0, 321.2,], [ 0.0, 782.0, 240.7,], [ 0.0, 0.0, 1.0,],]"}, r"got fx = 1e\+300"),
        ({"matrix": "[ [ 780.5, 0.0, 321.2,], [ 0.0, 20.0, 240.7,], [ 0.0, 0.0, 1.0,],]"}, r"got fy = 20"),
        ({"matrix": "[ [ 780.5, 900.0, 321.2,], [ 0.0, 782.0, 240.7,], [ 0.0, 0.0, 1.0,],]"}, r"skew 900 px is more than 1 x fx"),
        ({"matrix": "[ [ 780.5, 0.0, 5000.0,], [ 0.0, 782.0, 240.7,], [ 0.0, 0.0, 1.0,],]"},
         r"principal point cx = 5000 px lies more than an image size \(640 px\) outside the image"),
        ({"distortions": "[ 1e6, 0.03, 0.0007, -0.0004, 0.001,]"}, r"distortion k1 = 1e\+06 is beyond \+-10"),
        ({"distortions": "[ -0.2, 0.03, 5.0, -0.0004, 0.001,]"}, r"distortion p1 = 5 is beyond \+-1"),
        ({"translation": "[ 0.12, 0.7, 1000.0,]"},
         r"the camera centre lies 100\d(.\d*)? m from the world origin, more than 100 m \(are the translations in millim"),
        ({"size": "[ 64000, 480,]"}, r"width 64000 px is outside 1..20000"),
    ],
)
def test_absurd_calibrations_are_refused_naming_the_file_camera_and_field(tmp_path, fields, message):
    source = tmp_path / "calibration.toml"
    source.write_text(_one_camera_toml(**fields))
    with pytest.raises(MmocapError, match=rf"^{re.escape(str(source))}: .*{message}"):
        calib.read_cameras(source, units="m")


def test_absurd_rotation_matrices_and_focal_lengths_are_refused_in_every_format(tmp_path):
    rig = humaneva_like_rig()[:1]
    cal = tmp_path / "C1.cal"
    calib.write_humaneva_cal(rig[0], cal)
    lines = cal.read_text().splitlines()
    cal.write_text("\n".join(lines[:10] + ["1e300"] + lines[11:]) + "\n")
    with pytest.raises(MmocapError, match=r"C1.cal: camera C1: singular/non-rotation R \(an entry is 1e\+300"):
        calib.read_humaneva_cal(cal)
    cal.write_text("\n".join(["1e-300"] + lines[1:]) + "\n")
    with pytest.raises(MmocapError, match=r"C1.cal: camera C1: focal lengths must lie within"):
        calib.read_humaneva_cal(cal)
    yml = tmp_path / "rig.yml"
    calib.write_opencv_yaml([dataclasses.replace(rig[0], t=np.array([0.0, 0.0, 5000.0]))], yml)  # a camera 5 km out
    with pytest.raises(MmocapError, match=r"rig.yml: camera cameras\[0\] \(C1\): the camera centre lies 5000 m from"):
        calib.read_opencv_yaml(yml)


def test_the_bounds_take_every_real_rig():
    from mmocap.calib_checks import bounds_problem

    for cam in humaneva_like_rig():
        assert bounds_problem(cam.K, cam.dist, cam.R, cam.t, cam.width, cam.height) is None
    wide = humaneva_like_rig()[0]  # a GoPro-like wide lens on a 4K image, 10 m out
    K = np.array([[1800.0, 0.0, 1920.0], [0.0, 1800.0, 1080.0], [0.0, 0.0, 1.0]])
    assert bounds_problem(K, np.array([-0.3, 0.1, 0.001, 0.001, -0.02]), wide.R, np.array([0.0, 1.0, 10.0]), 3840, 2160) is None


def test_convert_never_writes_over_what_it_reads(tmp_path):
    from test_export import _cli_app
    from typer.testing import CliRunner

    rig = humaneva_like_rig()[:2]
    yml, cal = tmp_path / "rig.yml", tmp_path / "cal"
    calib.write_cameras(rig, yml)
    calib.write_cameras(rig, cal, "humaneva")
    before = {p: p.read_bytes() for p in tmp_path.rglob("*") if p.is_file()}
    for source, target, extra in ((yml, yml, []), (cal, cal, []), (cal, cal / "C1.cal", ["--from", "humaneva"])):
        result = CliRunner().invoke(_cli_app(), ["calib", "convert", str(source), str(target), *extra])
        assert isinstance(result.exception, MmocapError), result.output
        assert "which this command reads; write the output elsewhere" in str(result.exception)
    result = CliRunner().invoke(_cli_app(), ["calib", "convert", str(yml), ""])
    assert isinstance(result.exception, MmocapError) and str(result.exception).startswith("TARGET: is empty")
    assert {p: p.read_bytes() for p in tmp_path.rglob("*") if p.is_file()} == before
    # another file in the same folder is fine
    result = CliRunner().invoke(_cli_app(), ["calib", "convert", str(cal), str(cal / "calibration.toml")])
    assert result.exit_code == 0, result.output


def test_output_paths_are_the_files_written(tmp_path):
    rig = humaneva_like_rig()[:3]
    for fmt, target in (("humaneva", tmp_path / "cal"), ("easymocap", tmp_path / "em"), ("anipose", tmp_path / "c.toml"),
                        ("opencv", tmp_path / "c.yml"), ("humaneva", tmp_path / "one.cal")):
        cameras = rig[:1] if target.suffix == ".cal" else rig
        assert calib.output_paths(cameras, target, fmt) == calib.write_cameras(cameras, target, fmt)
