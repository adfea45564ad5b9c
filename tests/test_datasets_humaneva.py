"""The HumanEva-I reader on small hand-made files in the real formats (.cal, .ofs, .mat, .c3d, .avi)."""

from __future__ import annotations

from pathlib import Path

import c3d
import cv2
import numpy as np
import pytest
import scipy.io

from mmocap.body import MARKER_NAMES
from mmocap.calib import write_humaneva_cal
from mmocap.camera import humaneva_like_rig
from mmocap.datasets import humaneva, mocap
from mmocap.errors import MmocapError

W, H = 32, 24


def write_avi(path: Path, n_frames: int, color: bool, size=(W, H), seed: int = 0) -> list[np.ndarray]:
    """A tiny lossless AVI of random frames; returns the frames."""
    path.parent.mkdir(parents=True, exist_ok=True)
    rng = np.random.default_rng(seed)
    frames = [rng.integers(0, 256, (size[1], size[0], 3) if color else (size[1], size[0]), dtype=np.uint8)
              for _ in range(n_frames)]
    writer = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"MPNG"), 60.0, size, color)
    for frame in frames:
        writer.write(frame)
    writer.release()
    return frames


def write_mat(path: Path, markers: np.ndarray, labels: list[str], rate: float = 120.0) -> None:
    """Markers in the toolkit's .mat structure (readc3d's ParameterGroup with POINT:LABELS)."""
    parameter = np.zeros((1, 1), dtype=[("name", object), ("data", object)])
    parameter[0, 0] = (np.array(["LABELS"], dtype=object), np.array([labels], dtype=object))
    group = np.zeros((1, 2), dtype=[("name", object), ("Parameter", object)])
    other = np.zeros((1, 1), dtype=[("name", object), ("data", object)])
    other[0, 0] = (np.array(["USED"], dtype=object), np.array([[len(labels)]]))
    group[0, 0] = (np.array(["TRIAL"], dtype=object), other)
    group[0, 1] = (np.array(["POINT"], dtype=object), parameter)
    path.parent.mkdir(parents=True, exist_ok=True)
    scipy.io.savemat(path, {"Markers": markers, "ParameterGroup": group, "VideoFrameRate": rate})


def joint_track(n_samples: int) -> np.ndarray:
    """(M, 15, 3) mm: distinct non-zero joints moving linearly with the sample index."""
    base = np.arange(1, 46, dtype=float).reshape(15, 3) * 10.0
    return base[None] + np.arange(n_samples)[:, None, None] * np.array([1.0, 2.0, 0.5])


def make_sequence(root: Path, cameras=("C1", "BW1"), n_frames: int = 12, ofs=(1, 3, 2.0), n_mocap: int = 40,
                  background_frames: int = 12, markers: np.ndarray | None = None) -> Path:
    """A tiny S1 Walking_1 in the HumanEva-I layout with directly stored joints."""
    subject = root / "S1"
    rig = {cam.name: cam for cam in humaneva_like_rig(width=W, height=H)}
    for name in cameras:
        color = not name.startswith("BW")
        write_avi(subject / "Image_Data" / f"Walking_1_({name}).avi", n_frames, color)
        write_avi(subject / "Background" / f"Background_1_({name}).avi", background_frames, color, seed=1)
        write_humaneva_cal(rig[name], subject / "Calibration_Data" / f"{name}.cal")
        (subject / "Sync_Data").mkdir(parents=True, exist_ok=True)
        (subject / "Sync_Data" / f"Walking_1_({name}).ofs").write_text("\n".join(map(str, ofs)) + "\n")
    write_mat(subject / "Mocap_Data" / "Walking_1.mat", joint_track(n_mocap) if markers is None else markers, list(MARKER_NAMES))
    return root


def test_reads_a_sequence_with_directly_stored_joints(tmp_path):
    make_sequence(tmp_path)
    seq = humaneva.open_sequence(tmp_path, "S1", "Walking", 1)
    assert seq.name == "S1_Walking_1"
    assert [c.name for c in seq.cameras] == ["C1", "BW1"] and seq.cameras[1].is_color is False
    np.testing.assert_array_equal(seq.frames, np.arange(6, 13))
    assert seq.joints.shape == (7, 15, 3) and seq.valid.all()
    # .ofs (1, 3, 2.0): frame k <-> mocap sample 3 + 2 (k - 1) (1-based).
    np.testing.assert_allclose(seq.joints[0], joint_track(40)[3 + 2 * 5 - 1] / 1000.0)
    images = dict(seq.iter_images(7, 8))
    assert list(images) == [7, 8]
    assert images[7][0].shape == (H, W, 3) and images[7][1].shape == (H, W)
    frames = write_avi(tmp_path / "check.avi", 12, True)
    np.testing.assert_array_equal(images[8][0], frames[7])  # lossless, frame 8 = 8th video frame
    assert seq.background_images("BW1").shape == (12, H, W)
    assert seq.subject is None and seq.poses is None and seq.true_masks("C1") is None


def test_fractional_mocap_positions_interpolate_linearly(tmp_path):
    make_sequence(tmp_path, ofs=(1, 2, 1.5))
    seq = humaneva.open_sequence(tmp_path, "S1", "Walking", 1, cameras=["C1"])
    position = 2 + 1.5 * (seq.frames - 1)  # 1-based, fractional
    expected = joint_track(40)[0][None] + (position - 1)[:, None, None] * np.array([1.0, 2.0, 0.5])
    np.testing.assert_allclose(seq.joints * 1000.0, expected)


def test_missing_markers_make_frames_invalid_and_nan(tmp_path):
    markers = joint_track(40)
    markers[13, 4] = 0.0  # sample 14 (1-based): frame 6 (3 + 2*5 = 13) uses 13 only; 6.5 would touch 14
    make_sequence(tmp_path, ofs=(1, 3, 1.5), markers=markers)
    seq = humaneva.open_sequence(tmp_path, "S1", "Walking", 1)
    position = 3 + 1.5 * (seq.frames - 1)
    touched = (np.floor(position) == 14) | (np.ceil(position) == 14)
    np.testing.assert_array_equal(~seq.valid, touched)
    assert np.isnan(seq.joints[~seq.valid]).all() and np.isfinite(seq.joints[seq.valid]).all()


def test_frames_past_the_end_of_the_mocap_are_invalid(tmp_path):
    make_sequence(tmp_path, n_mocap=20)  # frame k needs sample 3 + 2 (k - 1) <= 20: k <= 9
    seq = humaneva.open_sequence(tmp_path, "S1", "Walking", 1)
    np.testing.assert_array_equal(seq.valid, seq.frames <= 9)


def test_synchronise_follows_the_toolkit():
    start, mocap_start, scale = mocap.synchronise([(1, 3, 2.0)])
    assert start.tolist() == [1] and mocap_start == 3 and scale == 2
    # The second camera shows mocap sample 3 at its image 3: synchronised frame 1 is its image 3.
    start, mocap_start, scale = mocap.synchronise([(1, 3, 2.0), (3, 3, 2.0)])
    assert start.tolist() == [1, 3] and mocap_start == 3 and scale == 2
    # The first camera starting later instead shifts the common mocap start back.
    start, mocap_start, scale = mocap.synchronise([(3, 3, 2.0), (1, 3, 2.0)])
    assert start.tolist() == [3, 1] and mocap_start == 3 and scale == 2
    # A mocap start before sample 1 moves the images instead.
    start, mocap_start, _ = mocap.synchronise([(5, 1, 2.0)])
    assert start.tolist() == [5] and mocap_start == 1


def _standing_virtual_markers() -> tuple[list[str], np.ndarray, dict[str, np.ndarray]]:
    """Plug-in-Gait virtual markers of a standing body with every segment's axes = world axes (mm).

    Each segment ``XXX`` has ``XXXO`` (origin), then ``XXXP`` (z axis point: proximal), ``XXXA`` (x),
    ``XXXL`` (y), in that label order (the toolkit takes the three labels after the origin as the z,
    x and y axis points). The femur's proximal point is the hip centre (the toolkit's ``LFEP``).
    Returns labels, (N, 3) positions and the expected 15 joints.
    """
    origins = {
        "PEL": (0, 0, 1000), "TRX": (0, 0, 1500), "HED": (0, 0, 1650),
        "LFE": (100, 0, 550), "LTI": (100, 0, 100), "RFE": (-100, 0, 550), "RTI": (-100, 0, 100),
        "LCL": (200, 0, 1450), "LHU": (200, 0, 1150), "LRA": (200, 0, 900),
        "RCL": (-200, 0, 1450), "RHU": (-200, 0, 1150), "RRA": (-200, 0, 900),
    }
    labels, points = [], []
    for segment, o in origins.items():
        o = np.array(o, float)
        up = (0, 0, 400) if segment in ("LFE", "RFE") else (0, 0, 80)
        for suffix, axis in (("O", (0, 0, 0)), ("P", up), ("A", (80, 0, 0)), ("L", (0, 80, 0))):
            labels.append(segment + suffix)
            points.append(o + axis)
    extra = {"LSHO": (170, 0, 1480), "RSHO": (-170, 0, 1480)}
    for name, p in extra.items():
        labels.append(name)
        points.append(np.array(p, float))
    for name in mocap.REQUIRED_MARKERS:  # the other real markers, anywhere non-zero
        if mocap.label_index(labels, name) is None:
            labels.append(name.split("|")[0])
            points.append(np.array([1.0, 2.0, 3.0]))
    o = {k: np.array(v, float) for k, v in origins.items()}
    expected = {
        "pelvis": o["PEL"] + [-50, 0, 0], "head": o["TRX"] + [0, 0, mocap.HEAD_LENGTH_MM],
        "lshoulder": o["LCL"], "lelbow": o["LHU"], "lwrist": o["LRA"],
        "rshoulder": o["RCL"], "relbow": o["RHU"], "rwrist": o["RRA"],
        "lhip": o["LFE"] + [0, 0, 400], "lknee": o["LFE"], "lankle": o["LTI"],
        "rhip": o["RFE"] + [0, 0, 400], "rknee": o["RFE"], "rankle": o["RTI"],
    }
    return labels, np.array(points), expected


def _virtual_sequence(tmp_path: Path, fmt: str) -> humaneva.Sequence:
    labels, points, _ = _standing_virtual_markers()
    n = 40
    markers = np.repeat(points[None], n, axis=0) + np.arange(n)[:, None, None] * np.array([2.0, 0.0, 0.0])
    make_sequence(tmp_path, cameras=("C1",))
    mocap = tmp_path / "S1" / "Mocap_Data"
    (mocap / "Walking_1.mat").unlink()
    if fmt == "mat":
        write_mat(mocap / "Walking_1.mat", markers, labels)
    else:
        writer = c3d.Writer(point_rate=120.0)
        writer.set_point_labels(labels)
        writer.add_frames([(np.hstack([m, np.zeros((len(labels), 2))]).astype(np.float32), np.zeros((0, 0))) for m in markers])
        with open(mocap / "Walking_1.c3d", "wb") as handle:
            writer.write(handle)
    (mocap / "S1.mp").write_text("$Bodymass = 70\n$LShoulderOffset = 0\n$RShoulderOffset = 0\n$Height = 1780\n")
    return humaneva.open_sequence(tmp_path, "S1", "Walking", 1)


@pytest.mark.parametrize("fmt", ["mat", "c3d"])
def test_joints_from_virtual_markers_follow_the_toolkit(tmp_path, fmt):
    _, _, expected = _standing_virtual_markers()
    seq = _virtual_sequence(tmp_path, fmt)
    assert seq.valid.all()
    sample = 3 + 2 * (seq.frames[0] - 1)  # 1-based mocap sample of the first usable frame
    shift = np.array([2.0 * (sample - 1), 0, 0])
    got = dict(zip(MARKER_NAMES, seq.joints[0] * 1000.0))
    for name in MARKER_NAMES:
        if name != "thorax":
            np.testing.assert_allclose(got[name], expected[name] + shift, atol=0.05, err_msg=name)
    # Thorax: mean of the torso's top and the head's base (TRXO); the torso is tilted by
    # atan2(r / 2, torso length), r = |LSHO - RSHO| / 2 - 7 mm = 163 mm (cur_frame.m, ComputeLimbParameters.m).
    assert got["thorax"][2] == pytest.approx(1000 + 0.5 * (500 * np.cos(np.arctan2(163.0 / 2, 500.0)) + 500), abs=0.1)


def test_read_mp_and_ofs(tmp_path):
    (tmp_path / "S1.mp").write_text("$Bodymass = 70.5\n$LShoulderOffset = 45\n$RKneeWidth = 105.0\n")
    assert mocap.read_mp(tmp_path / "S1.mp") == {"Bodymass": 70.5, "LShoulderOffset": 45.0, "RKneeWidth": 105.0}
    (tmp_path / "a.ofs").write_text("5\n  1.0\n2.0000\n")
    assert mocap.read_ofs(tmp_path / "a.ofs") == (5.0, 1.0, 2.0)


# -- bad input: one MmocapError naming the file -------------------------------------------------


def _expect_error(root: Path, fragment: str, **kwargs):
    with pytest.raises(MmocapError) as info:
        humaneva.open_sequence(root, "S1", "Walking", 1, **kwargs)
    message = str(info.value)
    assert fragment in message and "\n" not in message, message
    return message


def test_missing_camera_video(tmp_path):
    make_sequence(tmp_path)
    _expect_error(tmp_path, "Walking_1_(C2).avi", cameras=["C1", "C2"])


def test_videos_of_different_lengths(tmp_path):
    make_sequence(tmp_path)
    write_avi(tmp_path / "S1" / "Image_Data" / "Walking_1_(BW1).avi", 14, False)
    assert "different lengths" in _expect_error(tmp_path, "Walking_1_(BW1).avi")


def test_videos_of_different_sizes(tmp_path):
    make_sequence(tmp_path)
    write_avi(tmp_path / "S1" / "Image_Data" / "Walking_1_(BW1).avi", 12, False, size=(40, 30))
    assert "different sizes" in _expect_error(tmp_path, "Walking_1_(BW1).avi")


def test_ofs_with_the_wrong_count_of_numbers(tmp_path):
    make_sequence(tmp_path)
    (tmp_path / "S1" / "Sync_Data" / "Walking_1_(BW1).ofs").write_text("1 3\n")
    assert "expected 3 numbers" in _expect_error(tmp_path, "Walking_1_(BW1).ofs")


def test_cal_with_the_wrong_count_of_numbers(tmp_path):
    make_sequence(tmp_path)
    cal = tmp_path / "S1" / "Calibration_Data" / "C1.cal"
    cal.write_text("\n".join(cal.read_text().split()[:21]) + "\n")
    _expect_error(tmp_path, "C1.cal")


def test_unreadable_avi(tmp_path):
    make_sequence(tmp_path)
    (tmp_path / "S1" / "Image_Data" / "Walking_1_(C1).avi").write_bytes(b"not a video" * 50)
    _expect_error(tmp_path, "Walking_1_(C1).avi")


def test_truncated_avi(tmp_path):
    make_sequence(tmp_path)
    path = tmp_path / "S1" / "Image_Data" / "Walking_1_(C1).avi"
    data = path.read_bytes()
    path.write_bytes(data[: len(data) * 2 // 3])
    message = _expect_error(tmp_path, "Walking_1_(C1).avi")
    capture, readable = cv2.VideoCapture(str(path)), 0
    while capture.read()[0]:
        readable += 1
    assert 0 < readable < 12 and f"truncated: {readable} of its 12 frames decode" in message


@pytest.mark.parametrize("factor", [2.0, 0.5])
def test_calibration_for_another_image_size(tmp_path, factor):
    make_sequence(tmp_path)
    other = humaneva_like_rig(width=round(W * factor), height=round(H * factor))[3]
    write_humaneva_cal(other, tmp_path / "S1" / "Calibration_Data" / "BW1.cal")
    message = _expect_error(tmp_path, "BW1.cal")
    assert f"{W}x{H} video Walking_1_(BW1).avi: the calibration was made for another image size" in message


def test_background_video_too_short(tmp_path):
    make_sequence(tmp_path, background_frames=5)
    assert "background" in _expect_error(tmp_path, "Background_1_(C1).avi")


def test_nan_in_the_mocap(tmp_path):
    markers = joint_track(40)
    markers[7, 2, 1] = np.nan
    make_sequence(tmp_path, markers=markers)
    assert "mocap frame 8" in _expect_error(tmp_path, "Walking_1.mat")


def test_missing_ground_truth_and_bad_mat(tmp_path):
    make_sequence(tmp_path)
    mat = tmp_path / "S1" / "Mocap_Data" / "Walking_1.mat"
    mat.unlink()
    _expect_error(tmp_path, "Mocap_Data")
    scipy.io.savemat(mat, {"Markers": joint_track(40)})
    assert "ParameterGroup" in _expect_error(tmp_path, "Walking_1.mat")


def test_virtual_markers_without_the_subject_file(tmp_path):
    _virtual_sequence(tmp_path, "mat")
    (tmp_path / "S1" / "Mocap_Data" / "S1.mp").unlink()
    _expect_error(tmp_path, "S1.mp")


def test_data_list_shows_a_truncated_video(tmp_path):
    import typer
    from typer.testing import CliRunner

    from mmocap.cli.data import data_list

    make_sequence(tmp_path, cameras=("BW1", "C1"))
    path = tmp_path / "S1" / "Image_Data" / "Walking_1_(C1).avi"
    path.write_bytes(path.read_bytes()[: path.stat().st_size // 2])
    capture, readable = cv2.VideoCapture(str(path)), 0
    while capture.read()[0]:
        readable += 1
    app = typer.Typer()
    app.command()(data_list)
    result = CliRunner().invoke(app, [str(tmp_path)])
    assert result.exit_code == 0, result.output
    assert "2 cameras (C1 BW1)" in result.output  # HumanEva's camera order, not the alphabet's
    assert f"12 frames (SHORT: C1 {readable} frames)" in result.output  # the camera whose video is short, named
    assert f"TRUNCATED (C1 {readable} of 12 frames decode)" in result.output
# -- a moving, non-trivial pose ---------------------------------------------------------------
#
# Every segment's axes are rotated off the world axes (the body faces 30 degrees off -Y and leans),
# the knees and elbows are bent, the hips, knees, shoulders, elbows and neck swing from one mocap
# sample to the next, and the shoulders have offsets in the .mp file. Expected joints follow the
# toolkit's definitions (cur_frame.m, MarkerCoord2Xform.m, error.m), written out below in terms of
# the segments' rotations rather than the markers.

TOOLKIT_HEAD_MM = 316.103  # cur_frame.m: lengths(18)
SHOULDER_OFFSET_MM = {"L": 60.0, "R": 40.0}


def _rx(a):
    return np.array([[1.0, 0.0, 0.0], [0.0, np.cos(a), -np.sin(a)], [0.0, np.sin(a), np.cos(a)]])


def _ry(a):
    return np.array([[np.cos(a), 0.0, np.sin(a)], [0.0, 1.0, 0.0], [-np.sin(a), 0.0, np.cos(a)]])


def _rz(a):
    return np.array([[np.cos(a), -np.sin(a), 0.0], [np.sin(a), np.cos(a), 0.0], [0.0, 0.0, 1.0]])


def _toolkit_y_rotation(theta):
    """yRotation.m (right-handed), 3x3: [[c, 0, -s], [0, 1, 0], [s, 0, c]]."""
    return np.array([[np.cos(theta), 0.0, -np.sin(theta)], [0.0, 1.0, 0.0], [np.sin(theta), 0.0, np.cos(theta)]])


BODY = _rz(np.radians(30)) @ _rx(0.12)  # the pelvis' axes: turned about Z, leaning
# Per segment: R(k) = BODY @ Rx(a0 + w k) @ C, with k the (1-based, possibly fractional) mocap
# sample. A rotation about one fixed axis is what the toolkit's slerp between two samples
# follows, so at a fractional sample the segment's rotation is R(k) itself.
SWING = {  # a0, w (radians, radians per sample), C
    "HED": (0.1, 0.02, _ry(0.2)),
    "LFE": (0.3, 0.25, _ry(0.15)), "RFE": (-0.2, -0.2, _ry(-0.1)),
    "LTI": (-0.5, 0.22, _ry(0.1)), "RTI": (-0.9, -0.2, _ry(-0.05)),
    "LHU": (0.4, -0.15, _ry(-0.35)), "RHU": (-0.3, 0.12, _ry(0.3)),
    "LRA": (1.2, -0.1, _ry(-0.2)), "RRA": (1.4, 0.08, _ry(0.25)),
}
LENGTH = {"FE": 430.0, "TI": 410.0, "HU": 290.0, "RA": 250.0}
CLAVICLE_OFF_AXIS = 15.0  # LCLO sits 15 mm off the humerus' axis (along its y)


def _rotation(segment, k):
    if segment in ("PEL", "TRX"):
        return BODY
    a0, w, constant = SWING[segment]
    return BODY @ _rx(a0 + w * k) @ constant


def _origins(k):
    """Segment origins, hip centres (``?FEP``), shoulder markers at 1-based sample ``k`` (mm)."""
    pel = np.array([50.0, 20.0, 950.0]) + k * np.array([4.0, -7.0, 0.5])
    o = {"PEL": pel, "TRX": pel + BODY @ [10.0, -20.0, 480.0]}
    o["HED"] = o["TRX"] + _rotation("HED", k) @ [0.0, 0.0, 150.0]
    for s, sign in (("L", 1.0), ("R", -1.0)):
        hip = pel + BODY @ [sign * 90.0, 5.0, -80.0]
        o[s + "FEP"] = hip
        o[s + "FE"] = hip - LENGTH["FE"] * _rotation(s + "FE", k)[:, 2]  # the knee: z points to the hip
        o[s + "TI"] = o[s + "FE"] - LENGTH["TI"] * _rotation(s + "TI", k)[:, 2]  # the ankle
        clavicle = o["TRX"] + BODY @ [sign * 180.0, 0.0, -40.0]
        hu = _rotation(s + "HU", k)
        o[s + "CL"] = clavicle
        o[s + "HU"] = clavicle - LENGTH["HU"] * hu[:, 2] - CLAVICLE_OFF_AXIS * hu[:, 1]  # the elbow
        o[s + "RA"] = o[s + "HU"] - LENGTH["RA"] * _rotation(s + "RA", k)[:, 2]  # the wrist
        o[s + "SHO"] = o["TRX"] + BODY @ [sign * 170.0, 0.0, -20.0]
    return o


def _moving_markers(n_samples):
    """Labels and (n_samples, N, 3) markers: for each segment O, then P (z), A (x), L (y) points."""
    labels = []
    for segment in ("PEL", "TRX", "HED", "LFE", "LTI", "RFE", "RTI", "LCL", "LHU", "LRA", "RCL", "RHU", "RRA"):
        labels += [segment + suffix for suffix in "OPAL"]
    labels += ["LSHO", "RSHO"]
    labels += [n.split("|")[0] for n in mocap.REQUIRED_MARKERS if mocap.label_index(labels, n) is None]
    markers = np.zeros((n_samples, len(labels), 3))
    for k in range(1, n_samples + 1):
        o = _origins(k)
        points = {}
        for segment in ("PEL", "TRX", "HED", "LFE", "LTI", "RFE", "RTI", "LCL", "LHU", "LRA", "RCL", "RHU", "RRA"):
            rotation = BODY if segment.endswith("CL") else _rotation(segment, k)
            origin = o[segment]
            z_point = o[segment + "P"] if segment + "P" in o else origin + 80.0 * rotation[:, 2]
            points[segment + "O"], points[segment + "P"] = origin, z_point
            points[segment + "A"], points[segment + "L"] = origin + 80.0 * rotation[:, 0], origin + 80.0 * rotation[:, 1]
        points["LSHO"], points["RSHO"] = o["LSHO"], o["RSHO"]
        markers[k - 1] = [points.get(label, (1.0, 2.0, 3.0)) for label in labels]
    return labels, markers


def _toolkit_joints(position):
    """The 15 joints (mm) at a fractional 1-based mocap position, from the toolkit's definitions."""
    low = int(np.floor(position))
    alpha = position - low
    a, b = _origins(low), _origins(low + 1)
    o = {key: (1 - alpha) * a[key] + alpha * b[key] for key in a}  # origins: linear interpolation
    rot = {segment: _rotation(segment, position) for segment in SWING}  # axes: slerp
    torso = np.linalg.norm(a["TRX"] - a["PEL"])  # rigid: both samples agree
    radius = np.linalg.norm(a["LSHO"] - a["RSHO"]) / 2.0 - 7.0  # ComputeLimbParameters: params(1, 1)
    tilt = np.arctan2(radius / 2.0, torso)  # cur_frame.m: atan2(Params(1,1) / 2, lengths(1))
    pelvis_rotation = BODY @ _toolkit_y_rotation(tilt)
    pelvis_origin = o["PEL"] + BODY @ [-50.0, 0.0, 0.0]
    joints = {
        "pelvis": pelvis_origin,  # torsoDistal
        "thorax": 0.5 * (pelvis_origin + pelvis_rotation @ [0.0, 0.0, torso] + o["TRX"]),  # torsoProximal, headProximal
        "head": o["TRX"] + TOOLKIT_HEAD_MM * rot["HED"][:, 2],  # headDistal
    }
    for s in "LR":
        side = s.lower()
        upper = np.linalg.norm(a[s + "CL"] - a[s + "HU"])
        lower = np.linalg.norm(a[s + "HU"] - a[s + "RA"])
        thigh = np.linalg.norm(a[s + "FEP"] - a[s + "FE"])
        shank = np.linalg.norm(a[s + "FE"] - a[s + "TI"])
        offset = np.arctan2(SHOULDER_OFFSET_MM[s] / 2.0, upper)
        upper_end_straight = o[s + "CL"] + rot[s + "HU"] @ [0.0, 0.0, -upper]
        diff = o[s + "HU"] - upper_end_straight
        upper_end = o[s + "CL"] + rot[s + "HU"] @ _toolkit_y_rotation(-offset) @ [0.0, 0.0, -upper]
        elbow_origin = upper_end + diff
        joints[side + "shoulder"] = o[s + "CL"]  # upperLArmProximal
        joints[side + "elbow"] = 0.5 * (upper_end + elbow_origin)  # upperLArmDistal, lowerLArmProximal
        joints[side + "wrist"] = elbow_origin + rot[s + "RA"] @ _toolkit_y_rotation(offset) @ [0.0, 0.0, -lower]
        joints[side + "hip"] = o[s + "FEP"]  # upperLLegProximal
        # yRotation(pi) turns the femur's and tibia's z around: their ends lie along -z.
        joints[side + "knee"] = 0.5 * ((o[s + "FEP"] - thigh * rot[s + "FE"][:, 2]) + o[s + "FE"])
        joints[side + "ankle"] = o[s + "FE"] - shank * rot[s + "TI"][:, 2]
    return np.array([joints[name] for name in MARKER_NAMES])


def test_joints_of_a_moving_bent_pose_follow_the_toolkit(tmp_path):
    labels, markers = _moving_markers(40)
    # ofs (1, 3, 1.5): frame k is mocap sample 3 + 1.5 (k - 1), every other one half-way between two.
    make_sequence(tmp_path, cameras=("C1",), ofs=(1, 3, 1.5))
    mocap = tmp_path / "S1" / "Mocap_Data"
    write_mat(mocap / "Walking_1.mat", markers, labels)
    (mocap / "S1.mp").write_text(
        f"$Bodymass = 70\n$LShoulderOffset = {SHOULDER_OFFSET_MM['L']}\n$RShoulderOffset = {SHOULDER_OFFSET_MM['R']}\n"
    )
    seq = humaneva.open_sequence(tmp_path, "S1", "Walking", 1)
    assert seq.valid.all()
    positions = 3 + 1.5 * (seq.frames - 1)
    assert set(positions % 1) == {0.0, 0.5}
    for frame_joints, position in zip(seq.joints, positions):
        expected = _toolkit_joints(position)
        for name, got, want in zip(MARKER_NAMES, frame_joints * 1000.0, expected):
            np.testing.assert_allclose(got, want, atol=0.01, err_msg=f"{name} at mocap position {position}")
    # The pose is not trivial: knees and elbows bent by 20 degrees or more in every frame.
    j = {name: seq.joints[:, i] for i, name in enumerate(MARKER_NAMES)}
    limbs = [(s + "hip", s + "knee", s + "ankle") for s in "lr"] + [(s + "shoulder", s + "elbow", s + "wrist") for s in "lr"]
    for hip, knee, ankle in limbs:
        u, v = j[hip] - j[knee], j[ankle] - j[knee]
        cos = np.sum(u * v, axis=1) / np.linalg.norm(u, axis=1) / np.linalg.norm(v, axis=1)
        assert np.all(np.degrees(np.arccos(cos)) < 160), (hip, knee, ankle)
