"""Overlays: the silhouette is the tracker's, distorted onto the raw image; videos and PNGs are whole."""

from __future__ import annotations

import dataclasses

import cv2
import numpy as np
import pytest
from test_export import FIRST_FRAME, fake_sequence, write_run_folder

from mmocap import overlay
from mmocap.errors import MmocapError


@pytest.fixture
def run(tmp_path):
    folder = tmp_path / "run"
    body, frames, poses = write_run_folder(folder)
    return folder, body, frames, poses, fake_sequence(body, poses)


def _colour_pixels(image, colour, tol=40) -> int:
    return int(np.count_nonzero(np.all(np.abs(image.astype(int) - colour) <= tol, axis=-1)))


def test_pngs_of_chosen_frames(run, tmp_path):
    folder, body, frames, _, sequence = run
    out = tmp_path / "pngs"
    with_truth, without_truth = int(frames[1]), int(frames[2])  # fake_sequence drops the truth of frame index 2
    written = overlay.render_run(folder, out, frames=[without_truth, with_truth], sequence=sequence, body=body)
    names = [f"frame_{f:06d}_{cam.name}.png" for f in (with_truth, without_truth) for cam in sequence.cameras]
    assert [path.name for path in written] == names
    assert not list(out.glob("*.mp4")) and not [p for p in out.iterdir() if p.name.startswith(".")]
    for f in (with_truth, without_truth):
        image = cv2.imread(str(out / f"frame_{f:06d}_C1.png"))
        assert image.shape == (240, 320, 3)
        assert _colour_pixels(image, overlay._OUTLINE) > 100
        assert _colour_pixels(image, overlay._LEFT) > 20 and _colour_pixels(image, overlay._RIGHT) > 20
        truth_pixels = _colour_pixels(image, overlay._TRUTH)
        assert (truth_pixels > 20) if f == with_truth else (truth_pixels == 0)
        assert _colour_pixels(image[:30, :150], (255, 255, 255), tol=10) > 20  # the caption


def test_videos_per_camera_and_mosaic(run, tmp_path):
    folder, body, frames, _, sequence = run
    written = overlay.render_run(folder, tmp_path / "v", cameras=["C1", "C2"], container="avi", sequence=sequence, body=body)
    assert [path.name for path in written] == ["C1.avi", "C2.avi"]
    for path in written:
        capture = cv2.VideoCapture(str(path))
        assert int(capture.get(cv2.CAP_PROP_FRAME_COUNT)) == len(frames)
        ok, image = capture.read()
        assert ok and image.shape == (240, 320, 3)
        capture.release()
    written = overlay.render_run(
        folder, tmp_path / "m", mosaic=True, video=True, frames=[FIRST_FRAME], sequence=sequence, body=body
    )
    assert [path.name for path in written] == ["mosaic.mp4", f"frame_{FIRST_FRAME:06d}_mosaic.png"]
    mosaic = cv2.imread(str(written[1]))
    assert mosaic.shape == (240, 320, 3)  # 4 cameras at half size in 2 x 2
    capture = cv2.VideoCapture(str(written[0]))
    assert int(capture.get(cv2.CAP_PROP_FRAME_COUNT)) == len(frames)
    capture.release()


def test_bad_requests(run, tmp_path):
    folder, body, _, _, sequence = run
    with pytest.raises(MmocapError, match=r"--frames: frame\(s\) 99 not tracked; the run has frames 6\.\.13"):
        overlay.render_run(folder, frames=[99], sequence=sequence, body=body)
    with pytest.raises(MmocapError, match="--cameras: no camera 'C9'; the cameras are C1, C2, C3, BW1"):
        overlay.render_run(folder, cameras=["C9"], sequence=sequence, body=body)
    with pytest.raises(MmocapError, match="unknown video format 'gif'"):
        overlay.render_run(folder, container="gif", sequence=sequence, body=body)
    short = dataclasses.replace(sequence, frames=sequence.frames[:3])
    with pytest.raises(MmocapError, match=r"no images for frame\(s\) 12"):
        overlay.render_run(folder, tmp_path / "x", frames=[12], sequence=short, body=body)
    assert not (tmp_path / "x").exists() or not list((tmp_path / "x").iterdir())


def test_render_command(run, tmp_path, monkeypatch):
    from test_export import _cli_app
    from typer.testing import CliRunner

    folder, _, _, _, sequence = run
    monkeypatch.setattr("mmocap.inputs.open_sequence", lambda config, **options: sequence)
    result = CliRunner().invoke(_cli_app(), ["render", str(folder), "--frames", "7,9", "--mosaic", "-q"])
    assert result.exit_code == 0, result.output
    assert sorted(p.name for p in (folder / "render").iterdir()) == ["frame_000007_mosaic.png", "frame_000009_mosaic.png"]
    result = CliRunner().invoke(_cli_app(), ["render", str(folder), "--frames", "7,x"])
    assert isinstance(result.exception, MmocapError) and "comma-separated frame numbers" in str(result.exception)


@pytest.mark.parametrize("video", [True, False])
def test_a_full_disk_is_one_error_naming_the_file_and_leaves_nothing(run, tmp_path, video):
    from test_atomic import file_size_limit

    folder, body, _, _, sequence = run
    frames = None if video else [FIRST_FRAME]
    # A run that succeeds first: numba's caches are written before the file-size limit below.
    overlay.render_run(folder, tmp_path / "ok", cameras=["C1"], container="avi", frames=frames, sequence=sequence, body=body)
    out = tmp_path / "full"
    with file_size_limit(2000), pytest.raises(MmocapError) as info:
        overlay.render_run(folder, out, cameras=["C1"], container="avi", frames=frames, sequence=sequence, body=body)
    name = "C1.avi" if video else f"frame_{FIRST_FRAME:06d}_C1.png"
    assert str(info.value).startswith(f"{out / name}: cannot write")
    assert list(out.iterdir()) == []


@pytest.mark.parametrize("fps", [float("inf"), float("nan"), 0.0, -30.0, 0.01, 1e6])
def test_a_frame_rate_outside_its_range_is_refused_before_any_file(run, tmp_path, fps):
    folder, body, _, _, sequence = run
    out = tmp_path / "v"
    with pytest.raises(MmocapError, match=rf"^--fps: must be a frame rate within 0.1..1000 Hz, got {fps!r}$"):
        overlay.render_run(folder, out, fps=fps, sequence=sequence, body=body)
    assert not out.exists()  # no 0-byte temporary video either


def test_the_slowest_and_fastest_frame_rates_read_back(run, tmp_path):
    folder, body, frames, _, sequence = run
    for fps in overlay.FPS_RANGE:
        for container in overlay.CONTAINERS:
            (path,) = overlay.render_run(folder, tmp_path / f"{fps}", cameras=["C1"], container=container, fps=fps,
                                         sequence=sequence, body=body)
            capture = cv2.VideoCapture(str(path))
            assert capture.get(cv2.CAP_PROP_FPS) == pytest.approx(fps, rel=1e-3)
            assert int(capture.get(cv2.CAP_PROP_FRAME_COUNT)) == len(frames)
            capture.release()


def test_a_render_never_writes_into_the_sequence_or_over_the_runs_files(run, tmp_path):
    folder, body, _, _, sequence = run
    subject = tmp_path / "sequences" / "S1"
    subject.mkdir(parents=True)
    on_disk = dataclasses.replace(sequence, subject_dir=subject)
    with pytest.raises(MmocapError, match=rf"^--out: lies in {subject}, which this command reads"):
        overlay.render_run(folder, subject / "Image_Data", frames=[FIRST_FRAME], sequence=on_disk, body=body)
    assert list(subject.iterdir()) == []
    # the run folder itself is a fine place: its own files keep their names
    before = {p.name: p.read_bytes() for p in folder.iterdir()}
    written = overlay.render_run(folder, folder, frames=[FIRST_FRAME], cameras=["C1"], sequence=on_disk, body=body)
    assert [p.name for p in written] == [f"frame_{FIRST_FRAME:06d}_C1.png"]
    assert {p.name: p.read_bytes() for p in folder.iterdir() if p.name in before} == before


@pytest.mark.parametrize("name", ["../C1", "C1/x", "..", "C\n1"])
def test_a_camera_name_from_the_data_that_would_leave_the_folder_is_refused(run, tmp_path, name):
    folder, body, _, _, sequence = run
    cameras = [dataclasses.replace(sequence.cameras[0], name=name), *sequence.cameras[1:]]
    out = tmp_path / "render" / "inner"
    with pytest.raises(MmocapError, match=r"becomes part of a path, .*; its files cannot be named after it"):
        overlay.render_run(folder, out, sequence=dataclasses.replace(sequence, cameras=cameras), body=body)
    assert not (tmp_path / "render").exists()


@pytest.mark.parametrize("out", ["", "a\nb", "/dev/full"])
def test_the_render_command_refuses_an_unusable_out(run, tmp_path, monkeypatch, out):
    from test_export import _cli_app
    from typer.testing import CliRunner

    folder, _, _, _, sequence = run
    monkeypatch.setattr("mmocap.inputs.open_sequence", lambda config, **options: sequence)
    monkeypatch.chdir(tmp_path)
    result = CliRunner().invoke(_cli_app(), ["render", str(folder), "--frames", "7", "--out", out, "-q"])
    assert isinstance(result.exception, MmocapError), result.output
    assert str(result.exception).startswith("--out: ") and "\n" not in str(result.exception)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["run"] and not (folder / "render").exists()
