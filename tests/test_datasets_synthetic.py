"""Synthetic sequences: generated, read back through the HumanEva-I reader, deterministic, cached."""

from __future__ import annotations

import json
from pathlib import Path

import cv2
import numpy as np
import pytest

from mmocap.body import SKIN_MARKERS, load_skinned_mesh
from mmocap.datasets import humaneva, motion, synthetic
from mmocap.errors import MmocapError
from mmocap.skeleton import JOINTS, forward_kinematics

CAMERAS = ["C1", "C3", "BW2"]


@pytest.fixture(scope="module")
def small_root(tmp_path_factory) -> Path:
    """S2 Walking, 16 frames, three cameras at 320 x 240."""
    root = tmp_path_factory.mktemp("synthetic")
    synthetic.generate_sequence(root, "S2", "Walking", 1, n_frames=16, seed=3, cameras=CAMERAS, image_scale=0.5)
    return root


def test_small_sequence_reads_back(small_root):
    seq = humaneva.open_sequence(small_root, "S2", "Walking", 1)
    assert [c.name for c in seq.cameras] == CAMERAS
    assert [c.is_color for c in seq.cameras] == [True, True, False]
    assert (seq.cameras[0].width, seq.cameras[0].height) == (320, 240)
    np.testing.assert_array_equal(seq.frames, np.arange(6, 17))
    assert seq.joints.shape == (11, 15, 3) and seq.valid.all()
    assert seq.subject == synthetic.SUBJECTS["S2"]["measurements"]
    assert seq.poses.shape == (11, 51) and set(seq.skin_markers) == set(SKIN_MARKERS)
    shapes = [image.shape for image in next(seq.iter_images())[1]]
    assert shapes == [(240, 320, 3), (240, 320, 3), (240, 320)]
    assert seq.background_images("C1").shape == (synthetic.BACKGROUND_FRAMES, 240, 320, 3)
    # The ground truth is the body model's own markers of the true poses (metres).
    mesh = load_skinned_mesh(synthetic.SUBJECTS["S2"]["measurements"])
    np.testing.assert_allclose(mesh.markers(seq.poses), seq.joints, atol=1e-9)


def test_ground_truth_projects_onto_the_rendered_person(small_root):
    seq = humaneva.open_sequence(small_root, "S2", "Walking", 1)
    for camera in seq.cameras:
        masks = seq.true_masks(camera.name)
        assert masks.shape == (11, camera.height, camera.width)
        uv = camera.project(seq.joints.reshape(-1, 3)).reshape(11, 15, 2)
        rows, cols = np.floor(uv[..., 1] + 0.5).astype(int), np.floor(uv[..., 0] + 0.5).astype(int)
        inside = (rows >= 0) & (rows < camera.height) & (cols >= 0) & (cols < camera.width)
        assert inside.all()
        hit = masks[np.arange(11)[:, None], rows.clip(0, camera.height - 1), cols.clip(0, camera.width - 1)]
        assert hit.mean() > 0.9, (camera.name, hit.mean())


def test_person_shows_in_the_images(small_root):
    seq = humaneva.open_sequence(small_root, "S2", "Walking", 1)
    background = seq.background_images("C1").astype(float).mean(axis=0)
    masks = seq.true_masks("C1")
    _, images = next(seq.iter_images())
    difference = np.abs(images[0].astype(float) - background).sum(axis=2)
    assert difference[masks[0]].mean() > 4 * difference[~masks[0]].mean()


def _tiny(root: Path, seed: int) -> Path:
    synthetic.generate_sequence(root, "S1", "Gestures", 2, n_frames=10, seed=seed, cameras=["C2", "BW4"], image_scale=0.25)
    return root / "S1"


def _file_bytes(folder: Path) -> dict[str, bytes]:
    return {str(p.relative_to(folder)): p.read_bytes() for p in sorted(folder.rglob("*"))
            if p.is_file() and not p.name.endswith(".complete.json")}


def test_same_seed_gives_the_same_bytes(tmp_path):
    a, b, c = _tiny(tmp_path / "a", 5), _tiny(tmp_path / "b", 5), _tiny(tmp_path / "c", 6)
    files_a, files_b, files_c = _file_bytes(a), _file_bytes(b), _file_bytes(c)
    assert files_a.keys() == files_b.keys() and len(files_a) >= 12
    assert files_a == files_b
    video = "Image_Data/Gestures_2_(C2).avi"
    assert files_a[video] != files_c[video]
    marker = json.loads((a / "Gestures_2.complete.json").read_text())
    assert marker["frames"] == 10 and marker["seed"] == 5


#: SHA-256 of the decoded frames of ``_tiny(root, 5)`` (both videos, both backgrounds, in file
#: order, each frame's bytes prefixed by its file name) and of its true silhouettes
#: (``_decoded_digest``), computed once with the renderer as it was before the cameras rendered on
#: threads (commit 71f6b81, PNG-in-AVI videos; this test's code run on that checkout): the faster
#: renderer and its HuffYUV/FFV1 videos must give the very same images.
TINY_DECODED_SHA256 = "1e0aa1d5548808c733a375894bd2e349c92d825eab4a060a7831658e5a93ea58"


def _decoded_digest(folder: Path) -> str:
    import hashlib

    import cv2

    digest = hashlib.sha256()
    for video in sorted(folder.rglob("*.avi")):
        capture = cv2.VideoCapture(str(video))
        while True:
            ok, frame = capture.read()
            if not ok:
                break
            digest.update(video.name.encode() + frame.tobytes())
        capture.release()
    for npz in sorted(folder.rglob("*.npz")):
        frames, masks = synthetic.read_true_masks(npz)
        digest.update(npz.name.encode() + frames.tobytes() + np.packbits(masks).tobytes())
    return digest.hexdigest()


def test_frames_are_the_images_the_reference_renderer_made(tmp_path):
    folder = _tiny(tmp_path, 5)
    assert _decoded_digest(folder) == TINY_DECODED_SHA256


def test_a_line_says_what_is_rendered_where_how_long_and_how_big(tmp_path, monkeypatch, capsys):
    seen = []

    def fake_generate(root, subject, action, trial, n_frames, progress=None, **kwargs):
        progress(0)  # as generate_sequence does once its checks have passed, before rendering
        seen.append(capsys.readouterr().err)  # what was printed before rendering started
        return Path(root)

    monkeypatch.setattr(synthetic, "generate_sequence", fake_generate)
    synthetic.ensure_sequence("S2_Walking", tmp_path, progress=True)
    lines = [line for line in seen[0].splitlines() if line.strip() and not line.startswith("synth ")]  # not the bar
    assert len(lines) == 1
    line = lines[0]
    assert "S2_Walking" in line and str(tmp_path / "S2") in line and "300 frames" in line and "7 cameras" in line
    assert " MB" in line and ("min" in line or " s " in line)


def test_the_generator_reports_its_start_before_the_first_frame(tmp_path):
    # ensure_sequence prints its announcement at the first progress call, so that call must come
    # before any rendering (the backgrounds included), not with the first frame.
    calls = []

    def progress(frames):
        calls.append((frames, sorted(p.name for p in tmp_path.rglob("*.avi"))))

    synthetic.generate_sequence(tmp_path, "S1", "Walking", 1, n_frames=10, seed=0, cameras=["BW4"], image_scale=0.25,
                                progress=progress)
    assert calls[0] == (0, [])  # announced before any video was written
    assert sum(frames for frames, _ in calls) == 10


def test_another_seed_into_the_same_subject_folder_is_refused(tmp_path):
    _tiny(tmp_path, 5)
    with pytest.raises(MmocapError, match="seed 5"):
        _tiny(tmp_path, 6)


def test_bad_arguments(tmp_path):
    with pytest.raises(MmocapError, match="subject"):
        synthetic.generate_sequence(tmp_path, "S7")
    with pytest.raises(MmocapError, match="action"):
        synthetic.generate_sequence(tmp_path, "S1", "Jogging")
    with pytest.raises(MmocapError, match="n_frames"):
        synthetic.generate_sequence(tmp_path, "S1", n_frames=3)
    with pytest.raises(MmocapError, match="BW9"):
        synthetic.generate_sequence(tmp_path, "S1", n_frames=10, cameras=["C1", "BW9"])
    with pytest.raises(MmocapError, match="built-ins"):
        synthetic.ensure_sequence("S1_Jogging", tmp_path)


def test_ensure_sequence_regenerates_only_incomplete_sequences(tmp_path, monkeypatch):
    calls = []

    def fake_generate(root, subject, action, trial, n_frames, seed=0, motion_bvh=None, force=False, realism=None,
                      progress=None):
        calls.append((subject, action, n_frames))
        marker = synthetic.complete_marker(Path(root) / subject, action, trial)
        marker.parent.mkdir(parents=True, exist_ok=True)
        marker.write_text(json.dumps({"frames": n_frames, "seed": seed, "bvh": None}))
        return Path(root)

    monkeypatch.setattr(synthetic, "generate_sequence", fake_generate)
    assert synthetic.ensure_sequence("S3_Gestures", tmp_path, short=True) == tmp_path / "short"
    assert synthetic.ensure_sequence("S3_Gestures", tmp_path, short=True) == tmp_path / "short"
    assert calls == [("S3", "Gestures", synthetic.SHORT_FRAMES)]
    synthetic.complete_marker(tmp_path / "short" / "S3", "Gestures", 1).unlink()  # interrupted
    synthetic.ensure_sequence("S3_Gestures", tmp_path, short=True)
    synthetic.ensure_sequence("S3_Gestures", tmp_path, short=True, frames=40)  # other settings
    synthetic.ensure_sequence("S3_Gestures", tmp_path)  # the full one lives elsewhere
    assert len(calls) == 4 and calls[-1] == ("S3", "Gestures", synthetic.FULL_FRAMES)


def test_one_generator_per_root(tmp_path, monkeypatch):
    from mmocap.locks import folder_lock

    monkeypatch.setattr(synthetic, "generate_sequence", lambda *args, **kwargs: pytest.fail("generated under a held lock"))
    with folder_lock(tmp_path / "short", "--root"):  # another synth writing into the root
        with pytest.raises(MmocapError, match="is being written by process"):
            synthetic.ensure_sequence("S3_Gestures", tmp_path, short=True)


def test_a_sequence_whose_generation_did_not_finish_is_not_read(small_root, tmp_path):
    import shutil

    copy = tmp_path / "copy"
    shutil.copytree(small_root, copy)
    synthetic.complete_marker(copy / "S2", "Walking", 1).unlink()  # killed before its last file
    with pytest.raises(MmocapError, match=r"S2: Walking_1 was being generated by mmocap synth and is not whole"):
        humaneva.open_sequence(copy, "S2", "Walking", 1)


@pytest.mark.parametrize("subject", ["S1", "S2", "S3"])
@pytest.mark.parametrize("action", ["Walking", "Gestures"])
def test_motions_are_smooth_within_limits_and_on_the_floor(subject, action):
    mesh = load_skinned_mesh(synthetic.SUBJECTS[subject]["measurements"])
    make = motion.walking if action == "Walking" else motion.gestures
    poses = motion.place_on_floor(mesh, make(mesh, 3.5, seed=1))
    motion.check_limits(poses)
    steps = np.abs(np.diff(poses[:, 3:], axis=0))
    assert steps.max() < np.radians(3.0)  # per 1/120 s: no jumps
    lowest = motion.skin_points(mesh, poses, np.arange(0, mesh.rest_vertices.shape[0], 13))[:, :, 2].min(axis=1)
    assert np.abs(lowest).max() < 0.01
    root = poses[:, :2]
    if action == "Walking":
        radius = np.linalg.norm(root, axis=1)
        assert 1.4 < radius.min() and radius.max() < 1.6
        turned = np.unwrap(np.arctan2(root[:, 1], root[:, 0]))
        assert turned[-1] - turned[0] > 1.5  # goes around the circle (~0.8 rad/s)
        knee = np.degrees(poses[:, 3 + 3 * JOINTS.index("LKnee")])
        assert knee.max() > 50 and knee.min() < 10  # swing-phase flexion, near-straight stance
    else:
        assert np.ptp(root, axis=0).max() < 0.1  # standing
        wrist = forward_kinematics(poses, mesh.offsets, mesh.frames)[:, JOINTS.index("RWrist"), 2, 3]
        assert wrist.max() > mesh.rest_pivots[JOINTS.index("Neck"), 2]  # waving above the head


BVH = """HIERARCHY
ROOT Hips
{
  OFFSET 0 0 0
  CHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation Yrotation
  JOINT LeftUpLeg
  {
    OFFSET 10 -5 0
    CHANNELS 3 Zrotation Xrotation Yrotation
    JOINT LeftLeg
    {
      OFFSET 0 -42 0
      CHANNELS 3 Zrotation Xrotation Yrotation
      JOINT LeftFoot
      {
        OFFSET 0 -40 0
        CHANNELS 3 Zrotation Xrotation Yrotation
        End Site
        {
          OFFSET 0 -3 12
        }
      }
    }
  }
  JOINT RightUpLeg
  {
    OFFSET -10 -5 0
    CHANNELS 3 Zrotation Xrotation Yrotation
    JOINT RightLeg
    {
      OFFSET 0 -42 0
      CHANNELS 3 Zrotation Xrotation Yrotation
    }
  }
  JOINT LeftArm
  {
    OFFSET 18 45 0
    CHANNELS 3 Zrotation Xrotation Yrotation
    JOINT LeftForeArm
    {
      OFFSET 28 0 0
      CHANNELS 3 Zrotation Xrotation Yrotation
      End Site
      {
        OFFSET 25 0 0
      }
    }
  }
}
MOTION
"""


def _write_bvh(path: Path, n: int = 31, frame_time: float = 1 / 30) -> np.ndarray:
    s = np.linspace(0.0, 1.0, n)[:, None]
    motion_rows = np.zeros((n, 6 + 3 * 7))
    motion_rows[:, 0:3] = s * [30.0, 0.0, 50.0] + [0, 90, 0]
    motion_rows[:, 7] = -30 * s[:, 0]  # LeftUpLeg Xrotation: thigh forward
    motion_rows[:, 10] = 40 * s[:, 0]  # LeftLeg Xrotation: knee flexion
    motion_rows[:, 21] = -70 + 20 * s[:, 0]  # LeftArm Zrotation: down from the T-pose
    motion = "\n".join(" ".join(f"{v:.4f}" for v in row) for row in motion_rows)
    text = BVH + f"Frames: {n}\nFrame Time: {frame_time:.6f}\n" + motion
    path.write_text(text + "\n")
    return motion_rows


def test_bvh_parsing_matches_the_bvh_package(tmp_path):
    bvh_package = pytest.importorskip("bvh")
    rows = _write_bvh(tmp_path / "walk.bvh")
    ours = motion.read_bvh(tmp_path / "walk.bvh")
    reference = bvh_package.Bvh((tmp_path / "walk.bvh").read_text())
    assert list(ours.names) == reference.get_joints_names()
    for j, name in enumerate(ours.names):
        assert tuple(reference.joint_offset(name)) == tuple(ours.offsets[j])
        assert list(ours.channels[j]) == reference.joint_channels(name)
    np.testing.assert_allclose(ours.motion, rows, atol=1e-4)
    assert ours.frame_time == pytest.approx(reference.frame_time)


def test_bvh_bones_are_retargeted_onto_the_body(tmp_path):
    _write_bvh(tmp_path / "walk.bvh")
    mesh = load_skinned_mesh()
    poses = motion.bvh_motion(tmp_path / "walk.bvh", mesh, duration=1.0)
    assert poses.shape == (121, 51)
    bvh = motion.read_bvh(tmp_path / "walk.bvh")
    _, positions = motion.bvh_world(bvh)
    names = list(bvh.names)
    transforms = forward_kinematics(poses, mesh.offsets, mesh.frames)
    for ours, theirs in (("LHip", "LeftUpLeg"), ("LKnee", "LeftLeg"), ("LShoulder", "LeftArm")):
        child = {"LHip": "LKnee", "LKnee": "LAnkle", "LShoulder": "LElbow"}[ours]
        their_child = {"LeftUpLeg": "LeftLeg", "LeftLeg": "LeftFoot", "LeftArm": "LeftForeArm"}[theirs]
        for sample, frame in ((0, 0), (60, 15), (120, 30)):
            bone = transforms[sample, JOINTS.index(child), :3, 3] - transforms[sample, JOINTS.index(ours), :3, 3]
            target = motion._BVH_TO_WORLD @ (positions[frame, names.index(their_child)] - positions[frame, names.index(theirs)])
            cosine = bone @ target / np.linalg.norm(bone) / np.linalg.norm(target)
            assert cosine > 0.99, (ours, sample, cosine)
    with pytest.raises(MmocapError, match="needs 5.00 s"):
        motion.bvh_motion(tmp_path / "walk.bvh", mesh, duration=5.0)
    (tmp_path / "bad.bvh").write_text("HIERARCHY\nROOT Hips\n{\nOFFSET 0 0\n")
    with pytest.raises(MmocapError, match="bad.bvh"):
        motion.read_bvh(tmp_path / "bad.bvh")


@pytest.mark.slow
def test_short_builtin_sequence(short_sequence_root):
    seq = humaneva.open_sequence(short_sequence_root, "S1", "Walking", 1)
    assert [c.name for c in seq.cameras] == list(humaneva.CAMERAS)
    assert len(seq.frames) == synthetic.SHORT_FRAMES - 5 and seq.valid.all()
    assert (seq.cameras[0].width, seq.cameras[0].height) == (640, 480)


def _cli():
    import typer

    from mmocap.cli import data as cli_data

    app = typer.Typer()
    app.command("synth")(cli_data.synth)
    app.command("list")(cli_data.data_list)
    app.command("masks")(cli_data.masks)
    return app


@pytest.mark.slow
def test_cli_lists_sequences_and_writes_masks(small_root, tmp_path):
    from typer.testing import CliRunner

    runner = CliRunner()
    listed = runner.invoke(_cli(), ["list", str(small_root)])
    assert listed.exit_code == 0, listed.output
    assert "S2" in listed.output and "Walking_1" in listed.output and "3 cameras (C1 C3 BW2)  16 frames" in listed.output
    out = tmp_path / "masks"
    arguments = ["masks", str(small_root), "S2", "Walking", "1", "--out", str(out), "--frames", "6,8", "--cameras", "C1"]
    result = runner.invoke(_cli(), arguments)
    assert result.exit_code == 0, result.output
    assert sorted(p.name for p in out.iterdir()) == ["Walking_1_(C1)_00006.png", "Walking_1_(C1)_00008.png"]
    bad = runner.invoke(_cli(), ["masks", str(small_root), "S2", "Walking", "1", "--frames", "2-4"])
    assert isinstance(bad.exception, MmocapError) and "--frames" in str(bad.exception)
    unknown = runner.invoke(_cli(), ["synth", "S4_Walking", "--root", str(tmp_path)])
    assert isinstance(unknown.exception, MmocapError) and "S4_Walking" in str(unknown.exception)


def test_a_second_sequence_reuses_the_subject_backgrounds(tmp_path):
    folder = _tiny(tmp_path, 5)
    background = folder / "Background" / "Background_1_(C2).avi"
    before = background.stat().st_mtime_ns, background.read_bytes()
    synthetic.generate_sequence(tmp_path, "S1", "Walking", 1, n_frames=10, seed=5, cameras=["C2", "BW4"], image_scale=0.25)
    assert (background.stat().st_mtime_ns, background.read_bytes()) == before
    assert humaneva.open_sequence(tmp_path, "S1", "Walking", 1).background_images("C2").shape[0] == synthetic.BACKGROUND_FRAMES
    with pytest.raises(MmocapError, match="image_scale"):
        synthetic.generate_sequence(tmp_path, "S1", "Walking", 1, n_frames=10, seed=5, cameras=["C2"], image_scale=0.5)


@pytest.mark.slow
def test_a_full_disk_stops_the_render_leaving_nothing_and_old_leftovers_go(tmp_path):
    from test_atomic import dead_pid, file_size_limit

    _tiny(tmp_path / "warm", 5)  # numba's caches written first: the limit below is for the render's own files
    root = tmp_path / "full"
    stale = root / f".S1_Gestures_2.{dead_pid()}.abcd1234"  # a killed render's hidden folder
    (stale / "S1" / "Image_Data").mkdir(parents=True)
    with file_size_limit(20_000), pytest.raises(MmocapError) as info:
        _tiny(root, 5)
    message = str(info.value)
    assert message.startswith(str(root / "S1" / "Background" / "Background_1_(C2).avi"))
    assert "cannot write the video" in message
    assert sorted(p.name for p in root.iterdir()) == []  # no subject folder, no hidden render folder


def test_masks_write_errors_are_one_error_naming_the_file(small_root, tmp_path):
    from test_atomic import file_size_limit
    from typer.testing import CliRunner

    (tmp_path / "notes").write_text("mine")
    args = ["masks", str(small_root), "S2", "Walking", "1", "--frames", "6", "--cameras", "C1"]
    # First a run that succeeds (it also writes numba's caches before the file-size limit below).
    video = CliRunner().invoke(_cli(), [*args, "--out", str(tmp_path / "ok"), "--video"])
    assert video.exit_code == 0, video.output
    assert cv2.VideoCapture(str(tmp_path / "ok" / "Walking_1_(C1)_mask.avi")).get(cv2.CAP_PROP_FRAME_COUNT) == 1
    below = CliRunner().invoke(_cli(), [*args, "--out", str(tmp_path / "notes" / "masks")])
    assert isinstance(below.exception, MmocapError) and "--out" in str(below.exception)
    assert "notes is a file, not a folder" in str(below.exception)
    for kind in ("--png", "--video"):
        out = tmp_path / kind.strip("-")
        with file_size_limit(100):
            result = CliRunner().invoke(_cli(), [*args, "--out", str(out), kind])
        assert isinstance(result.exception, MmocapError), result.output
        name = "Walking_1_(C1)_00006.png" if kind == "--png" else "Walking_1_(C1)_mask.avi"
        assert str(result.exception).startswith(f"{out / name}: cannot write")
        assert list(out.iterdir()) == []


def test_force_wipes_a_folder_that_holds_only_what_the_generator_makes(tmp_path):
    subject = tmp_path / "S1"
    (subject / "Image_Data").mkdir(parents=True)
    (subject / "Image_Data" / "Walking_1_(C1).avi").write_bytes(b"old render")
    (subject / "Walking_1.complete.json").write_text("{}")
    (subject / "synthetic.yaml").write_text("seed: 99\nimage_scale: 1.0\nformat_version: 1\n")
    settings = {"seed": 0, "image_scale": 1.0, "format_version": synthetic.FORMAT_VERSION}
    with pytest.raises(MmocapError, match="was generated with seed 99"):
        synthetic._subject_setup(subject, settings, force=False)
    assert synthetic._subject_setup(subject, settings, force=True) is False
    assert not subject.exists()
