"""Recording folders: cameras matched by name, resized videos, working resolution, sync, ground truth, bad input."""

from __future__ import annotations

import json
import shutil

import cv2
import numpy as np
import pytest
from helpers.recordings import CAMERAS, FRAMES, editable_copy

from mmocap.body import MARKER_NAMES
from mmocap.datasets.recording import open_recording, read_trc
from mmocap.errors import MmocapError
from mmocap.export import write_trc

pytestmark = pytest.mark.slow  # the tiny recording is rendered once per session (~10 s)


def _rewrite_video(path, frames=None, size=None):
    """Re-encode a video (lossless), keeping ``frames`` of them, resized to ``size``."""
    capture = cv2.VideoCapture(str(path))
    images = []
    while True:
        ok, image = capture.read()
        if not ok:
            break
        images.append(image)
    capture.release()
    images = images[:frames] if frames is not None else images
    if size is not None:
        images = [cv2.resize(image, size, interpolation=cv2.INTER_AREA) for image in images]
    target = path.with_suffix(".avi")
    path.unlink()
    writer = cv2.VideoWriter(str(target), cv2.VideoWriter_fourcc(*"MPNG"), 60.0, images[0].shape[1::-1])
    for image in images:
        writer.write(image)
    writer.release()


def test_a_recording_opens_with_its_cameras_frames_ground_truth_and_keypoints(tiny_recording):
    recording = open_recording(tiny_recording)
    assert recording.rig.names == CAMERAS
    np.testing.assert_array_equal(recording.frames, np.arange(1, FRAMES + 1))  # from 1, none dropped
    assert recording.valid.all() and recording.joints.shape == (FRAMES, 15, 3)
    assert [(cam.width, cam.height) for cam in recording.rig] == [(160, 120)] * 4  # 480 px is more than it has
    assert recording.subject["height"] == 1.78  # Config.toml's participant_height
    assert 0.3 < recording.subject["thigh"] < 0.6  # measured on the triangulated keypoints
    assert recording.keypoints.model == "BODY_25B" and not recording.has_plate(0)
    number, images = next(recording.iter_images(3, 3))
    assert number == 3 and images[0].shape == (120, 160, 3) and images[3].shape == (120, 160)  # BW1 is grey


def test_the_ground_truth_is_the_generators_joints(tiny_recording):
    frames, names, points = read_trc(tiny_recording / "ground_truth" / "joints.trc")
    assert names == list(MARKER_NAMES)
    recording = open_recording(tiny_recording)
    np.testing.assert_allclose(recording.joints, points[np.argsort(frames)], atol=1e-6)  # the TRC prints micrometres


def test_cameras_match_by_name_ignoring_case_and_punctuation(tiny_recording, tmp_path):
    folder = editable_copy(tiny_recording, tmp_path / "r")
    (folder / "videos" / "C1.avi").rename(folder / "videos" / "c_1.avi")
    (folder / "pose" / "C2_json").rename(folder / "pose" / "c-2_json")
    assert open_recording(folder).rig.names == CAMERAS


def test_a_video_resized_from_its_calibrated_image_is_read_at_the_calibrated_size(tiny_recording, tmp_path):
    folder = editable_copy(tiny_recording, tmp_path / "r")
    _rewrite_video(folder / "videos" / "C2.avi", size=(158, 120))  # as a 1080-wide video of a 1088 sensor image
    recording = open_recording(folder)
    assert (recording.rig[1].width, recording.rig[1].height) == (160, 120)
    assert next(recording.iter_images(1, 1))[1][1].shape == (120, 160, 3)
    _rewrite_video(folder / "videos" / "C2.avi", size=(120, 120))  # another shape: another camera's calibration
    with pytest.raises(MmocapError, match=r"C2.avi: is 120x120, but its calibration .* is for 160x120 images, another shape"):
        open_recording(folder)


def test_the_working_resolution_scales_cameras_images_and_keypoints(tiny_recording):
    full, half = open_recording(tiny_recording), open_recording(tiny_recording, image_scale=0.5)
    assert [(cam.width, cam.height) for cam in half.rig] == [(80, 60)] * 4
    assert next(half.iter_images(1, 1))[1][0].shape == (60, 80, 3)
    a, b = full.keypoints.people[4][0][0], half.keypoints.people[4][0][0]
    seen = np.isfinite(a[:, 0])
    np.testing.assert_allclose(b[seen, :2], (a[seen, :2] + 0.5) / 2 - 0.5)  # pixel centres keep their meaning
    point = full.joints[4, 3]
    np.testing.assert_allclose(half.rig[0].project(point[None]), (full.rig[0].project(point[None]) + 0.5) / 2 - 0.5)


def test_sync_offsets_skip_a_cameras_first_frames(tiny_recording, tmp_path):
    folder = editable_copy(tiny_recording, tmp_path / "r")
    for camera in CAMERAS[1:]:
        _rewrite_video(folder / "videos" / f"{camera}.avi", frames=FRAMES - 2)
        for last in (FRAMES - 2, FRAMES - 1):  # their detections go with their frames
            (folder / "pose" / f"{camera}_json" / f"{camera}.{last:04d}.json").unlink()
    with pytest.raises(MmocapError, match=r"videos have different lengths \(C1: 12, C2: 10, C3: 10, BW1: 10\); trim them or give "
                                          "sync.toml offsets"):
        open_recording(folder)
    (folder / "sync.toml").write_text("[offsets]\nC1 = 2\n")
    recording = open_recording(folder)
    assert len(recording.frames) == FRAMES - 2 and recording.video_index(0, 1) == 2 and recording.video_index(1, 1) == 0
    original = open_recording(tiny_recording)
    # C1's detections follow its video: frame 1 is its third file.
    np.testing.assert_array_equal(recording.keypoints.people[0][0], original.keypoints.people[2][0])
    np.testing.assert_array_equal(recording.keypoints.people[0][1], original.keypoints.people[0][1])


@pytest.mark.parametrize("damage, message", [
    (lambda f: shutil.rmtree(f / "videos"), r"r: no videos: expected videos/<camera>.<ext> \(Pose2Sim\)"),
    (lambda f: [p.unlink() for p in (f / "videos").iterdir()], r"videos: no videos \(videos/<camera>.<ext>\)"),
    (lambda f: (f / "videos" / "BW1.avi").unlink(), r"calibration.toml: calibrated camera\(s\) bw1 have no video in videos/"),
    (lambda f: shutil.copy(f / "videos" / "C1.avi", f / "videos" / "C9.avi"), r"calibration.toml: no camera of the "
     r"calibration for C9.avi; it has C1, C2, C3, BW1"),
    (lambda f: (f / "pose" / "C2_json" / "C2.0003.json").write_text("{not json"), r"C2.0003.json: unreadable keypoints"),
    (lambda f: (f / "pose" / "C2_json" / "C2.0003.json").write_text(json.dumps(
        {"people": [{"pose_keypoints_2d": [1.0, 2.0, 0.9] * 17}]})),
     r"C2.0003.json: person 0 has 17 keypoints, the other files 25"),
    (lambda f: (f / "pose" / "C2_json" / "C2.0003.json").write_text(json.dumps({"people": [{"pose_keypoints_2d": [1.0, 2.0]}]})),
     r"C2.0003.json: person 0: pose_keypoints_2d must be finite numbers u, v, c per keypoint"),
    (lambda f: shutil.rmtree(f / "pose" / "BW1_json"), r"pose: no keypoints for camera\(s\) BW1"),
    (lambda f: shutil.copy(f / "calibration" / "calibration.toml", f / "calibration" / "other.toml"),
     r"several calibrations \(calibration.toml, other.toml\); choose one with sequence.calibration"),
    (lambda f: (f / "Config.toml").write_text("[project]\nparticipant_height = 17.2\n"),
     r"Config.toml: \[project\] participant_height must be one height in metres"),
    (lambda f: (f / "sync.toml").write_text("[offsets]\nC1 = -1\n"), r"sync.toml: \[offsets\] C1 must be a whole number"),
])
def test_bad_recordings_get_one_line_naming_the_file(tiny_recording, tmp_path, damage, message):
    folder = editable_copy(tiny_recording, tmp_path / "r")
    damage(folder)
    with pytest.raises(MmocapError, match=message):
        open_recording(folder)


def test_chosen_cameras_need_no_video_for_the_others(tiny_recording, tmp_path):
    folder = editable_copy(tiny_recording, tmp_path / "r")
    (folder / "videos" / "BW1.avi").unlink()
    assert open_recording(folder, cameras=["C2", "C1"]).rig.names == ("C2", "C1")
    with pytest.raises(MmocapError, match=r"no video for camera\(s\) BW1"):
        open_recording(folder, cameras=["C1", "BW1"])


def test_a_trc_reads_back_in_metres_whatever_its_units(tmp_path):
    points = np.random.default_rng(0).normal(size=(4, 2, 3))
    for units in ("mm", "cm", "m"):
        write_trc(tmp_path / f"{units}.trc", ["a", "b"], np.arange(3, 7), points, units=units)
        frames, names, read = read_trc(tmp_path / f"{units}.trc")
        np.testing.assert_array_equal(frames, [3, 4, 5, 6])
        assert names == ["a", "b"]
        np.testing.assert_allclose(read, points, atol=1e-6 if units == "m" else 1e-8 * 1e3)
    (tmp_path / "bad.trc").write_text("not a trc\n")
    with pytest.raises(MmocapError, match="bad.trc: not a TRC file"):
        read_trc(tmp_path / "bad.trc")
