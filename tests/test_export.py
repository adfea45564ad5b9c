"""Exports of a run folder: TRC, BVH, C3D and CSV read back give the body's joints and rotations.

The run folders here are built from real library pieces: a small ``load_body(2000)``, poses that
move every joint (the arm chain included, whose rest frames are not the identity) written as
``poses.csv`` rows in the track module's format, and a ``run.json`` holding a resolved config.
``write_run_folder`` and ``FakeSequence`` are shared with the overlay and plot tests.
"""

from __future__ import annotations

import csv
import dataclasses
import json
import warnings
from pathlib import Path

import numpy as np
import pytest

from mmocap import export, run_folder
from mmocap.body import load_body
from mmocap.camera import humaneva_like_rig
from mmocap.config import TrackConfig, config_to_dict
from mmocap.errors import MmocapError
from mmocap.run_folder import POSE_COLUMNS
from mmocap.skeleton import JOINTS, PARENTS, forward_kinematics, rest_pose

N_VERTICES = 2000
FIRST_FRAME = 6


def demo_poses(body, n_frames: int = 8) -> np.ndarray:
    """``(n_frames, 51)``: the rest pose, then every rotation swinging, the root turning and walking."""
    rng = np.random.default_rng(7)
    phases = np.linspace(0.0, 1.5, n_frames)
    amplitude = rng.uniform(-0.6, 0.6, size=48)
    poses = np.tile(rest_pose(body.rest_pivots[0]), (n_frames, 1))
    poses[:, 3:] = np.sin(phases)[:, None] * amplitude
    poses[:, 0] += 0.4 * phases  # walk along +X
    poses[:, 5] += 2.5 * phases  # the root turns through ~215 degrees about Z
    poses[0, 3:] = 0.0
    return poses


def write_run_folder(folder, body=None, poses=None, errors=True, with_config=True):
    """A run folder in ``mmocap track``'s layout; returns ``(body, frames, poses)``."""
    body = load_body(N_VERTICES) if body is None else body
    poses = demo_poses(body) if poses is None else poses
    frames = np.arange(FIRST_FRAME, FIRST_FRAME + len(poses))
    folder.mkdir(parents=True, exist_ok=True)
    rows = [
        [str(f), repr(0.2 + 0.01 * i), "300", repr(4.0), repr(9.0)] + [repr(float(v)) for v in pose]
        for i, (f, pose) in enumerate(zip(frames, poses))
    ]
    (folder / "poses.csv").write_text(",".join(POSE_COLUMNS) + "\n" + "".join(",".join(r) + "\n" for r in rows))
    if errors:
        names = body.marker_names
        lines = [",".join(["frame", "error_mm"] + [f"{n}_mm" for n in names])]
        for i, f in enumerate(frames):
            if i == 2:  # a frame without ground truth
                lines.append(",".join([str(f)] + [""] * (len(names) + 1)))
            else:
                per_joint = 30.0 + 5.0 * np.sin(np.arange(len(names)) + i)
                lines.append(",".join([str(f), repr(float(per_joint.mean()))] + [repr(float(v)) for v in per_joint]))
        (folder / "errors.csv").write_text("\n".join(lines) + "\n")
    if with_config:
        config = TrackConfig.model_validate(
            {"body": {"vertices": N_VERTICES}, "sequence": {"short": True}, "output": {"folder": str(folder)}}
        )
        (folder / "run.json").write_text(json.dumps({"format": 1, "status": "complete", "config": config_to_dict(config)}))
    return body, frames, poses


@dataclasses.dataclass
class FakeSequence:
    """The dataset contract (``docs/architecture.md``) on a small rig with flat grey images."""

    cameras: list
    frames: np.ndarray
    joints: np.ndarray
    valid: np.ndarray
    subject: dict | None = None
    name: str = "fake"
    subject_dir: Path | None = None  # a sequence in memory has no files to protect

    @property
    def data_folder(self):
        return self.subject_dir

    @property
    def rig(self):
        from mmocap.camera import CameraRig

        return CameraRig(tuple(self.cameras))

    def iter_images(self, start=None, stop=None):
        for frame in self.frames:
            if (start is None or frame >= start) and (stop is None or frame <= stop):
                yield (
                    int(frame),
                    [
                        np.full((cam.height, cam.width, 3), 90, np.uint8)
                        if cam.is_color
                        else np.full((cam.height, cam.width), 120, np.uint8)
                        for cam in self.cameras
                    ],
                )


def fake_sequence(body, poses, width=320, height=240, n_cameras=4) -> FakeSequence:
    """Cameras like HumanEva's scaled to ``width x height``; truth = the poses' markers + 2 cm noise."""
    cameras = []
    for cam in humaneva_like_rig()[:n_cameras]:
        scale = np.diag([width / cam.width, height / cam.height, 1.0])
        cameras.append(dataclasses.replace(cam, K=scale @ cam.K, width=width, height=height))
    frames = np.arange(FIRST_FRAME, FIRST_FRAME + len(poses) + 3)
    joints = np.full((len(frames), 15, 3), np.nan)
    joints[: len(poses)] = body.markers(poses) + np.random.default_rng(3).normal(scale=0.02, size=(len(poses), 15, 3))
    valid = np.isfinite(joints[:, 0, 0])
    valid[2] = False
    joints[2] = np.nan
    return FakeSequence(cameras, frames, joints, valid)


@pytest.fixture
def run(tmp_path, monkeypatch):
    """A run folder whose config reopens a fake sequence (no dataset needed)."""
    folder = tmp_path / "run"
    body, frames, poses = write_run_folder(folder)
    sequence = fake_sequence(body, poses)
    monkeypatch.setattr("mmocap.inputs.open_sequence", lambda config, **options: sequence)
    return folder, body, frames, poses


def _rot(axis: str, angle: float) -> np.ndarray:
    c, s = np.cos(angle), np.sin(angle)
    return {
        "x": np.array([[1, 0, 0], [0, c, -s], [0, s, c]]),
        "y": np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]]),
        "z": np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]]),
    }[axis]


def _read_trc(path):
    lines = path.read_text().split("\n")
    keys, values = lines[1].split("\t"), lines[2].split("\t")
    header = dict(zip(keys, values))
    names = [name for name in lines[3].split("\t")[2:] if name]
    rows = [list(map(float, line.split("\t"))) for line in lines[6:] if line.strip()]
    data = np.array(rows)
    return header, names, data[:, 0], data[:, 1], data[:, 2:].reshape(len(rows), -1, 3), lines


def test_trc_round_trip_mm_and_y_up(run):
    folder, body, frames, poses = run
    path = export.export_run(folder, "trc")
    assert path == folder / "motion.trc"
    header, names, frame_col, time_col, coords, lines = _read_trc(path)
    assert lines[0] == "PathFileType\t4\t(X/Y/Z)\tmotion.trc"
    assert header["DataRate"] == header["CameraRate"] == header["OrigDataRate"] == "60.00"
    assert (header["NumFrames"], header["NumMarkers"], header["Units"]) == (str(len(poses)), "15", "mm")
    assert header["OrigDataStartFrame"] == str(FIRST_FRAME)
    assert names == list(body.marker_names)
    assert lines[4].split("\t")[2:5] == ["X1", "Y1", "Z1"] and lines[5] == ""
    np.testing.assert_array_equal(frame_col, frames)
    np.testing.assert_allclose(time_col, (frames - 1) / 60.0, atol=1e-6)
    np.testing.assert_allclose(coords, body.markers(poses) * 1000.0, rtol=0, atol=1e-5)

    path = export.export_run(folder, "trc", folder / "yup.trc", units="m", y_up=True)
    header, _, _, _, coords, _ = _read_trc(path)
    assert header["Units"] == "m"
    world = body.markers(poses)
    np.testing.assert_allclose(coords, np.stack([-world[..., 1], world[..., 2], -world[..., 0]], axis=-1), atol=1e-6)
    head, pelvis, lshoulder = (body.marker_names.index(n) for n in ("head", "pelvis", "lshoulder"))
    assert coords[0, head, 1] > coords[0, pelvis, 1] + 0.4  # up is +Y
    assert coords[0, lshoulder, 2] < coords[0, pelvis, 2]  # the left side is -Z (right is +Z)


def _bvh_forward_kinematics(parsed, scale):
    """Joint positions per frame from a parsed BVH: ``G_j = G_parent Trans(offset_j) Rz Ry Rx``."""
    names = parsed.get_joints_names()
    positions = np.empty((parsed.nframes, len(names), 3))
    rotations = np.empty((parsed.nframes, len(names), 3, 3))
    for f in range(parsed.nframes):
        world = {}
        for j, name in enumerate(names):
            channels = parsed.joint_channels(name)
            values = dict(zip(channels, parsed.frame_joint_channels(f, name, channels)))
            assert [c for c in channels if c.endswith("rotation")] == ["Zrotation", "Yrotation", "Xrotation"]
            local = (
                _rot("z", np.radians(values["Zrotation"]))
                @ _rot("y", np.radians(values["Yrotation"]))
                @ _rot("x", np.radians(values["Xrotation"]))
            )
            offset = np.array(parsed.joint_offset(name)) / scale
            parent = parsed.joint_parent(name)
            if parent is None:
                origin = offset + np.array([values["Xposition"], values["Yposition"], values["Zposition"]]) / scale
                world[name] = (local, origin)
            else:
                p_rot, p_origin = world[parent.name]
                world[name] = (p_rot @ local, p_origin + p_rot @ offset)
            rotations[f, j] = local
            positions[f, j] = world[name][1]
    return names, positions, rotations


@pytest.mark.parametrize(("units", "y_up"), [("cm", False), ("m", True)])
def test_bvh_round_trip_rebuilds_pivots_and_rotations(run, units, y_up):
    import bvh

    folder, body, _, poses = run
    path = export.export_run(folder, "bvh", folder / f"motion_{units}.bvh", units=units, y_up=y_up)
    parsed = bvh.Bvh(path.read_text())
    assert parsed.get_joints_names() == list(JOINTS)
    assert parsed.nframes == len(poses)
    assert parsed.frame_time == pytest.approx(1 / 60.0, abs=1e-8)
    for j, name in enumerate(JOINTS):
        parent = parsed.joint_parent(name)
        assert (parent.name if parent is not None else None) == (JOINTS[PARENTS[j]] if PARENTS[j] >= 0 else None)
    assert len(parsed.search("End", "Site")) == 5

    scale = export.UNITS[units]
    _, positions, rotations = _bvh_forward_kinematics(parsed, scale)
    axes = export.Y_UP if y_up else np.eye(3)
    pivots = forward_kinematics(poses, body.offsets, body.frames)[:, :, :3, 3] @ axes.T
    np.testing.assert_allclose(positions, pivots, rtol=0, atol=1e-6)
    # The Euler channels are our R_j = F_j Rz Ry Rx F_j^T (in the file's axes), joint by joint.
    for f, pose in enumerate(poses):
        for j in range(len(JOINTS)):
            rx, ry, rz = pose[3 + 3 * j : 6 + 3 * j]
            ours = body.frames[j] @ _rot("z", rz) @ _rot("y", ry) @ _rot("x", rx) @ body.frames[j].T
            np.testing.assert_allclose(rotations[f, j], axes @ ours @ axes.T, rtol=0, atol=1e-7)
    assert not np.allclose(body.frames[JOINTS.index("LElbow")], np.eye(3))  # the conversion mattered


def test_euler_zyx_inverts_and_handles_gimbal_lock():
    rng = np.random.default_rng(0)
    angles = rng.uniform([-np.pi, -np.pi / 2 + 1e-3, -np.pi], [np.pi, np.pi / 2 - 1e-3, np.pi], size=(200, 3))
    matrices = np.stack([_rot("z", z) @ _rot("y", y) @ _rot("x", x) for z, y, x in angles])
    np.testing.assert_allclose(export.euler_zyx(matrices), angles, atol=1e-9)
    locked = _rot("z", 0.3) @ _rot("y", np.pi / 2) @ _rot("x", 0.5)
    z, y, x = export.euler_zyx(locked)
    np.testing.assert_allclose(_rot("z", z) @ _rot("y", y) @ _rot("x", x), locked, atol=1e-9)


def test_c3d_round_trip(run):
    import c3d

    folder, body, frames, poses = run
    path = export.export_run(folder, "c3d", rate=50.0)
    with open(path, "rb") as handle, warnings.catch_warnings():
        warnings.simplefilter("ignore")  # "No analog data found in file."
        reader = c3d.Reader(handle)
        assert [label.strip() for label in reader.point_labels] == list(body.marker_names)
        assert reader.point_rate == 50.0 and reader.first_frame == FIRST_FRAME
        assert reader.get("POINT:UNITS").string_value.strip() == "mm"
        assert reader.get("POINT:Y_SCREEN").string_value.strip() == "+Z"
        read = list(reader.read_frames())
    assert [frame for frame, _, _ in read] == list(frames)
    points = np.stack([p[:, :3] for _, p, _ in read])
    assert all(np.all(p[:, 3] >= 0) for _, p, _ in read)
    np.testing.assert_allclose(points, body.markers(poses) * 1000.0, rtol=0, atol=1e-3)  # float32 in the file


def test_csv_wide_format(run):
    folder, body, frames, poses = run
    path = export.export_run(folder, "csv", units="m")
    with open(path, newline="") as handle:
        rows = list(csv.reader(handle))
    assert rows[0][:5] == ["frame", "time_s", "pelvis_x_m", "pelvis_y_m", "pelvis_z_m"]
    assert len(rows[0]) == 2 + 3 * 15 and len(rows) == 1 + len(poses)
    data = np.array(rows[1:], dtype=float)
    np.testing.assert_array_equal(data[:, 0], frames)
    np.testing.assert_allclose(data[:, 2:].reshape(len(poses), 15, 3), body.markers(poses), atol=1e-6)


def _no_leftovers(folder):
    return [p.name for p in folder.iterdir() if p.name.startswith(".")]


def test_bad_run_folders_and_options(tmp_path, run):
    folder, body, _, _ = run
    with pytest.raises(MmocapError, match="unknown export format 'fbx'; choose one of trc, bvh, c3d, csv"):
        export.export_run(folder, "fbx")
    with pytest.raises(MmocapError, match="unknown units 'inch'"):
        export.export_run(folder, "trc", units="inch")
    header_only = tmp_path / "header_only"
    header_only.mkdir()
    (header_only / "poses.csv").write_text(",".join(POSE_COLUMNS) + "\n")
    with pytest.raises(MmocapError, match=r"header_only/poses\.csv: no tracked frames"):
        export.export_run(header_only, "trc", body=body)
    empty = tmp_path / "empty"
    empty.mkdir()
    with pytest.raises(MmocapError, match=r"empty/poses\.csv: no poses\.csv"):
        export.export_run(empty, "bvh", body=body)
    no_config = tmp_path / "no_config"
    write_run_folder(no_config, body=body, with_config=False)
    with pytest.raises(MmocapError, match=r"no_config/run\.json: no run\.json"):
        export.export_run(no_config, "trc")
    for path in (header_only, empty, no_config):
        assert not list(path.glob("motion.*")) and not _no_leftovers(path)


def test_partial_last_row_is_ignored(tmp_path):
    body, frames, poses = write_run_folder(tmp_path / "run")
    path = tmp_path / "run" / "poses.csv"
    path.write_text(path.read_text() + "99,0.5,300,4.0")  # a killed run's half-written row
    read = run_folder.read_poses(tmp_path / "run")
    np.testing.assert_array_equal(read.frames, frames)
    np.testing.assert_array_equal(read.poses, poses)
    errors = run_folder.read_errors(tmp_path / "run")
    assert errors.joint_names == body.marker_names and np.isnan(errors.error_mm[2])


def _cli_app():
    import typer

    from mmocap.cli.results import calib_app, export, render

    app = typer.Typer()
    app.command("export")(export)
    app.command("render")(render)
    app.add_typer(calib_app, name="calib")
    return app


def test_export_command(run):
    from typer.testing import CliRunner

    folder = run[0]
    runner = CliRunner()
    result = runner.invoke(_cli_app(), ["export", str(folder), "--format", "bvh", "--units", "m", "--y-up"])
    assert result.exit_code == 0, result.output
    assert result.output.strip() == str(folder / "motion.bvh")
    result = runner.invoke(_cli_app(), ["export", str(folder), "--format", "obj"])
    assert isinstance(result.exception, MmocapError) and "unknown export format 'obj'" in str(result.exception)
    assert not (folder / "motion.obj").exists()


def test_results_commands_import_nothing_heavy():
    import subprocess
    import sys

    code = "import sys, mmocap.cli.results; print(sorted(m for m in ('numba', 'cma', 'cv2', 'matplotlib') if m in sys.modules))"
    assert subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout.strip() == "[]"


@pytest.mark.parametrize("fmt", ["trc", "bvh", "c3d", "csv"])
def test_export_on_a_full_disk_is_one_error_and_writes_nothing(run, fmt):
    from test_atomic import file_size_limit
    from typer.testing import CliRunner

    folder = run[0]
    export.export_run(folder, fmt, folder.parent / f"warm.{fmt}")  # numba's caches written before the limit
    with file_size_limit(2000):
        result = CliRunner().invoke(_cli_app(), ["export", str(folder), "--format", fmt])
    assert isinstance(result.exception, MmocapError)
    assert str(result.exception) == f"{folder / f'motion.{fmt}'}: cannot write: File too large"
    assert not (folder / f"motion.{fmt}").exists() and not _no_leftovers(folder)


def test_export_out_below_a_regular_file(run, tmp_path):
    from typer.testing import CliRunner

    (tmp_path / "notes").write_text("mine")
    result = CliRunner().invoke(_cli_app(), ["export", str(run[0]), "--out", str(tmp_path / "notes" / "motion.trc")])
    assert isinstance(result.exception, MmocapError) and "notes is a file, not a folder" in str(result.exception)
    assert (tmp_path / "notes").read_text() == "mine"


def test_bvh_frame_time_reads_back_as_the_rate(tmp_path, run):
    folder, body, frames, poses = run
    export.write_bvh(tmp_path / "a.bvh", body, frames, poses, rate=60.0)
    line = next(line for line in (tmp_path / "a.bvh").read_text().splitlines() if line.startswith("Frame Time:"))
    assert 1.0 / float(line.split(":")[1]) == 60.0  # 8 digits (0.01666667) would give 59.99998
    with pytest.raises(MmocapError, match="frames are not consecutive"):
        export.write_bvh(tmp_path / "gap.bvh", body, np.delete(frames, 1), np.delete(poses, 1, axis=0))
    assert not (tmp_path / "gap.bvh").exists()
def test_a_run_whose_synthetic_sequence_is_gone_says_how_to_make_it(tmp_path):
    folder = tmp_path / "run"
    write_run_folder(folder, with_config=False)
    config = TrackConfig.model_validate(
        {"sequence": {"short": True, "root": str(tmp_path / "gone")}, "body": {"vertices": N_VERTICES},
         "output": {"folder": str(folder)}}
    )
    (folder / "run.json").write_text(json.dumps({"format": 1, "status": "complete", "config": config_to_dict(config)}))
    with pytest.raises(MmocapError, match=rf"mmocap synth S1_Walking --root {tmp_path / 'gone'} --short"):
        export.export_run(folder, "trc")
    # nothing is rendered behind the user's back, and nothing is exported
    assert not (tmp_path / "gone").exists() and not list(folder.glob("motion.*"))


def test_a_damaged_row_in_the_middle_is_named_not_skipped(tmp_path):
    write_run_folder(tmp_path / "run")
    path = tmp_path / "run" / "poses.csv"
    lines = path.read_text().split("\n")
    lines[3] = "8,0.21,300"
    path.write_text("\n".join(lines))
    with pytest.raises(MmocapError, match=r"poses\.csv: line 4 has 3 fields, the header 56"):
        run_folder.read_poses(tmp_path / "run")



# -- outputs never replace inputs, rates that are rates ------------------------------------------------


@pytest.mark.parametrize("name", ["poses.csv", "run.json", "errors.csv", "./poses.csv"])
def test_export_never_writes_over_the_runs_own_files(run, name):
    from typer.testing import CliRunner

    folder = run[0]
    before = {path.name: path.read_bytes() for path in folder.iterdir()}
    for fmt in ("trc", "csv"):
        result = CliRunner().invoke(_cli_app(), ["export", str(folder), "--format", fmt, "--out", str(folder / name)])
        assert isinstance(result.exception, MmocapError), result.output
        expected = f"--out: is {folder / name.removeprefix('./')}, which this command reads; write the output elsewhere"
        assert str(result.exception) == expected
    assert {path.name: path.read_bytes() for path in folder.iterdir()} == before


def test_export_never_writes_over_its_inputs_through_a_link_or_into_the_sequence(run, tmp_path, monkeypatch):
    folder, body, frames, poses = run
    (tmp_path / "alias.csv").symlink_to(folder / "poses.csv")
    with pytest.raises(MmocapError, match=rf"^--out: is {folder / 'poses.csv'}, which this command reads"):
        export.export_run(folder, "csv", tmp_path / "alias.csv")
    subject = tmp_path / "sequences" / "S1"
    subject.mkdir(parents=True)
    sequence = dataclasses.replace(fake_sequence(body, poses), subject_dir=subject)
    monkeypatch.setattr("mmocap.inputs.open_sequence", lambda config, **options: sequence)
    with pytest.raises(MmocapError, match=rf"^--out: lies in {subject}, which this command reads"):
        export.export_run(folder, "trc", subject / "Calibration_Data" / "C1.cal")
    assert not (subject / "Calibration_Data").exists()
    assert export.export_run(folder, "trc", tmp_path / "elsewhere.trc").is_file()


@pytest.mark.parametrize("out", ["", " ", "motion\n.trc", "mo\ttion.trc"])
def test_an_empty_or_control_character_out_is_refused_and_writes_nothing(run, tmp_path, monkeypatch, out):
    from typer.testing import CliRunner

    monkeypatch.chdir(tmp_path)
    result = CliRunner().invoke(_cli_app(), ["export", str(run[0]), "--out", out])
    assert isinstance(result.exception, MmocapError), result.output
    message = str(result.exception)
    assert message.startswith("--out: ") and "\n" not in message and ("is empty" in message or "control character" in message)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["run"] and not list(run[0].glob("motion.*"))


@pytest.mark.parametrize("rate", ["inf", "-inf", "nan", "0", "-60", "1e-320", "0.05", "1e5", "1e308"])
def test_a_rate_outside_its_range_is_refused_before_anything_is_written(run, rate):
    from typer.testing import CliRunner

    folder = run[0]
    result = CliRunner().invoke(_cli_app(), ["export", str(folder), "--rate", rate])
    assert isinstance(result.exception, MmocapError), result.output
    assert str(result.exception) == f"--rate: must be a frame rate within 0.1..10000 Hz, got {float(rate)!r}"
    assert not list(folder.glob("motion.*")) and not _no_leftovers(folder)


def test_the_rates_at_the_ends_of_the_range_are_written_as_given(run, tmp_path):
    folder, body, frames, _ = run
    for rate in export.RATE_RANGE:
        header, _, _, seconds, _, _ = _read_trc(export.export_run(folder, "trc", tmp_path / f"{rate}.trc", rate=rate))
        assert float(header["DataRate"]) == pytest.approx(rate, rel=1e-3)
        np.testing.assert_allclose(seconds, (frames - 1) / rate, rtol=1e-6)
    with pytest.raises(MmocapError, match=r"^rate: must be a frame rate within"):
        export.write_csv(tmp_path / "x.csv", body.marker_names, frames, body.markers(run[3]), rate=float("inf"))
    assert not (tmp_path / "x.csv").exists()


@pytest.mark.skipif(not Path("/dev/null").exists(), reason="no /dev/null here")
def test_a_device_as_out_is_named_and_said_for_what_it_is(run):
    from typer.testing import CliRunner

    result = CliRunner().invoke(_cli_app(), ["export", str(run[0]), "--out", "/dev/null"])
    assert isinstance(result.exception, MmocapError), result.output
    assert str(result.exception) == "--out: /dev/null is not a regular file (a device); give a file path"


def test_a_run_still_being_tracked_is_not_exported_half_written(run, tmp_path):
    from mmocap.locks import folder_lock

    folder = run[0]
    with folder_lock(folder, "output.folder"):  # as run_track holds it while it tracks
        with pytest.raises(MmocapError, match=r"run: is being written by process \d+; export it when that has finished"):
            export.export_run(folder, "trc", tmp_path / "partial.trc")
    assert not (tmp_path / "partial.trc").exists()
    assert export.export_run(folder, "trc", tmp_path / "whole.trc").is_file()  # the lock gone with its holder
