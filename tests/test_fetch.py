"""mmocap data fetch: wheels unpacked into a recording folder, checked, whole or not at all (no download)."""

from __future__ import annotations

import json
import zipfile

import pytest

from mmocap import fetch
from mmocap.errors import MmocapError


def _wheels(folder, videos_differ: bool = False):
    """Two small wheels holding what the demo's wheels hold where they hold it."""
    folder.mkdir(parents=True, exist_ok=True)
    contents = {
        "0.10.49": {"Pose2Sim/Demo_SinglePerson/videos/cam01.mp4": b"video 1", "Pose2Sim/Demo_SinglePerson/videos/cam02.mp4":
                    b"video 2", "Pose2Sim/Demo_SinglePerson/calibration/Calib.qca.txt": b"<calibration/>",
                    "pose2sim-0.10.49.dist-info/licenses/LICENSE": b"BSD 3-Clause", "Pose2Sim/other.py": b"not copied"},
        "0.8.4": {"Pose2Sim/S01_Demo_SingleTrial/pose/cam01_json/cam01.0000.json": b"{}",
                  "Pose2Sim/S01_Demo_SingleTrial/Config.toml": b"[pose]\npose_model = 'BODY_25B'\n",
                  "Pose2Sim/S00_Demo_BatchSession/S00_P00_SingleParticipant/S00_P00_T00_StaticTrial/pose/cam01_json/a.json":
                      b"{}",
                  "Pose2Sim/S00_Demo_BatchSession/S00_P00_SingleParticipant/S00_P00_T00_StaticTrial/videos/cam01.mp4": b"s",
                  "Pose2Sim/S00_Demo_BatchSession/S00_P00_SingleParticipant/S00_P00_T01_BalancingTrial/videos/cam01.mp4":
                      b"video 1",
                  "Pose2Sim/S00_Demo_BatchSession/S00_P00_SingleParticipant/S00_P00_T01_BalancingTrial/videos/cam02.mp4":
                      b"video 2!" if videos_differ else b"video 2"},
    }
    for version, files in contents.items():
        with zipfile.ZipFile(folder / f"pose2sim-{version}-py3-none-any.whl", "w") as wheel:
            for name, data in files.items():
                wheel.writestr(name, data)
    return folder


def test_the_demo_is_laid_out_as_a_recording_and_recorded(tmp_path):
    folder, record = fetch.fetch("pose2sim-demo", tmp_path / "recordings", wheels=_wheels(tmp_path / "wheels"))
    assert folder == tmp_path / "recordings" / "pose2sim-demo"
    names = sorted(str(p.relative_to(folder)) for p in folder.rglob("*") if p.is_file())
    assert names == ["Config.toml", "LICENSE", "calibration/Calib.qca.txt", "fetch.json", "pose/cam01_json/cam01.0000.json",
                     "static/pose/cam01_json/a.json", "static/videos/cam01.mp4", "videos/cam01.mp4", "videos/cam02.mp4"]
    assert (folder / "videos" / "cam02.mp4").read_bytes() == b"video 2"
    assert json.loads((folder / "fetch.json").read_text()) == record
    assert record["files"]["videos/cam01.mp4"]["size"] == 7 and set(record["wheels"]) == {"0.10.49", "0.8.4"}
    again, _ = fetch.fetch("pose2sim-demo", tmp_path / "recordings", wheels=tmp_path / "nowhere")  # whole: nothing to do
    assert again == folder


def test_keypoints_of_other_videos_and_missing_wheels_are_refused_leaving_nothing(tmp_path):
    with pytest.raises(MmocapError, match="cam02.mp4 differs between the two wheels"):
        fetch.fetch("pose2sim-demo", tmp_path / "r", wheels=_wheels(tmp_path / "bad", videos_differ=True))
    assert not (tmp_path / "r" / "pose2sim-demo").exists() and list((tmp_path / "r").iterdir()) == []
    (tmp_path / "empty").mkdir()
    with pytest.raises(MmocapError, match=r"empty: no pose2sim-0.10.49-\*.whl here"):
        fetch.fetch("pose2sim-demo", tmp_path / "r", wheels=tmp_path / "empty")
    with pytest.raises(MmocapError, match="unknown recording 'demo'; known: pose2sim-demo"):
        fetch.fetch("demo", tmp_path / "r")


def test_a_download_that_fails_says_what_to_do(tmp_path, monkeypatch):
    monkeypatch.setenv("PIP_NO_INDEX", "1")  # pip then finds nothing, at once and offline
    monkeypatch.setenv("PIP_FIND_LINKS", str(tmp_path))
    with pytest.raises(MmocapError, match="pip could not download pose2sim==0.10.49 .*pass its folder with --wheels"):
        fetch.download_wheel("0.10.49", tmp_path)
