"""Recording layouts: Pose2Sim, anipose and FreeMoCap folders give the same cameras and videos; bad ones one line."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from scenes import small_rig

from mmocap.calib import write_anipose_toml
from mmocap.datasets.layouts import find_layout
from mmocap.errors import MmocapError


def _touch(path):
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_bytes(b"")
    return path


def _named(names):
    return [dataclasses.replace(cam, name=name) for cam, name in zip(small_rig(n_cameras=len(names)), names)]


def test_a_pose2sim_folder_matches_videos_to_calibrated_cameras_by_name(tmp_path):
    for name in ("cam_01.mp4", "CAM02.mp4"):
        _touch(tmp_path / "videos" / name)
    write_anipose_toml(_named(["cam01", "cam02"]), tmp_path / "calibration" / "Calib.toml")
    _touch(tmp_path / "calibration" / "Calib.qca.txt")  # the file Pose2Sim converted it from
    layout = find_layout(tmp_path)
    assert layout.kind == "pose2sim" and layout.calibration.name == "Calib.toml"
    assert sorted(layout.videos) == ["cam01", "cam02"] and sorted(layout.calibrated_cameras()) == ["cam01", "cam02"]


def test_an_anipose_session_finds_cameras_by_its_cam_regex_and_picks_a_take(tmp_path):
    for take in ("walk", "run"):
        for cam in "AB":
            _touch(tmp_path / "videos-raw" / f"{take}-cam{cam}.avi")
    write_anipose_toml(_named(["A", "B"]), tmp_path / "calibration" / "calibration.toml")
    _touch(tmp_path / "calibration" / "calib-charuco-camA.avi")  # anipose keeps its calibration videos there too
    with pytest.raises(MmocapError, match=r"holds 2 takes \(run, walk\); choose one with sequence.take"):
        find_layout(tmp_path)
    layout = find_layout(tmp_path, take="walk")
    assert layout.kind == "anipose" and layout.take == "walk"
    assert {key: path.name for key, path in layout.videos.items()} == {"a": "walk-camA.avi", "b": "walk-camB.avi"}
    assert sorted(layout.calibrated_cameras()) == ["a", "b"]
    with pytest.raises(MmocapError, match="no take 'jump'; it holds run, walk"):
        find_layout(tmp_path, take="jump")


def test_an_anipose_config_above_the_session_sets_the_cam_regex(tmp_path):
    session = tmp_path / "experiment" / "day1"
    for cam in ("left", "right"):
        _touch(session / "videos-raw" / f"trial_{cam}.mp4")
    write_anipose_toml(_named(["left", "right"]), session / "calibration" / "calibration.toml")
    with pytest.raises(MmocapError, match=r"trial_left.mp4: is not named <take>-cam<X> \(anipose's default cam_regex"):
        find_layout(session)
    (tmp_path / "experiment" / "config.toml").write_text("[triangulation]\ncam_regex = '_([a-z]+)$'\n")
    layout = find_layout(session)
    assert layout.take == "trial" and sorted(layout.videos) == ["left", "right"]


def test_freemocap_cameras_named_after_another_recording_pair_with_the_videos_in_order(tmp_path):
    for c in range(3):
        _touch(tmp_path / "synchronized_videos" / f"Camera_00{c}_synchronized.mp4")
    cameras = _named([f"sesh_calibration_Cam{c}" for c in range(3)])
    write_anipose_toml(cameras, tmp_path / "sesh_calibration_camera_calibration.toml", units="mm")
    layout = find_layout(tmp_path)
    assert layout.kind == "freemocap"
    paired = layout.calibrated_cameras()
    assert [cam.name for cam in paired.values()] == [f"Camera_00{c}_synchronized" for c in range(3)]
    for cam, original in zip(paired.values(), cameras):
        np.testing.assert_allclose(cam.t, original.t, atol=1e-9)  # millimetres read back as metres
    _touch(tmp_path / "synchronized_videos" / "Camera_003_synchronized.mp4")
    with pytest.raises(MmocapError, match="3 cameras for 4 videos in synchronized_videos/: cannot pair them in order"):
        find_layout(tmp_path).calibrated_cameras()


@pytest.mark.parametrize(("files", "kwargs", "message"), [
    ([], {}, "no videos: expected videos/<camera>.<ext> (Pose2Sim), videos-raw/"),
    (["videos/cam1.mp4"], {}, "no calibration (*.toml or *.qca.txt)"),
    (["videos/cam1.mp4", "calibration/a.toml", "calibration/b.toml"], {}, "several calibrations (a.toml, b.toml)"),
    (["synchronized_videos/cam1.mp4"], {}, "no calibration (<recording>_camera_calibration.toml)"),
    (["videos/cam1.mp4", "calibration/a.toml"], {"take": "walk"}, "sequence.take is for anipose sessions"),
    (["videos-raw/walk-camA.avi", "videos-raw/walk-camA.mp4", "calibration/c.toml"], {},
     "two videos of take 'walk' for camera A"),
])
def test_bad_layouts_get_one_line_naming_the_folder(tmp_path, files, kwargs, message):
    for name in files:
        _touch(tmp_path / name)
    with pytest.raises(MmocapError) as error:
        find_layout(tmp_path, **kwargs)
    assert message in str(error.value) and "\n" not in str(error.value)
