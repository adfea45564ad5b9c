"""A synthetic sequence written as a recording: the simulated detector, the layout, the marker."""

from __future__ import annotations

import json

import numpy as np
import pytest
from helpers.recordings import CAMERAS, FRAMES

from mmocap.camera import humaneva_like_rig
from mmocap.datasets.synthetic_recording import MARKER, simulated_keypoints
from mmocap.keypoints import MODELS

NAMES = MODELS["BODY_25B"]


def _joints(n: int = 400) -> np.ndarray:
    rng = np.random.default_rng(1)
    return np.array([0.0, 0.0, 1.0]) + rng.normal(scale=0.3, size=(n, 15, 3))


def test_the_simulated_detector_has_the_noise_misses_and_swaps_it_is_given():
    cameras = humaneva_like_rig()[:2]
    joints = _joints()
    exact = simulated_keypoints(joints, cameras, noise_px=0.0, miss_rate=0.0, swap_rate=0.0, seed=0)
    knee = NAMES.index("LKnee")
    np.testing.assert_allclose(exact[:, 0, knee, :2], cameras[0].project(joints[:, 10]))  # lknee, through the lens
    noisy = simulated_keypoints(joints, cameras, noise_px=2.0, miss_rate=0.1, swap_rate=0.0, seed=0)
    found = noisy[..., 2] > 0
    assert 0.07 < 1 - found[:, :, knee].mean() < 0.13
    both = found[:, 0, knee]
    assert np.std(noisy[both, 0, knee, 0] - exact[both, 0, knee, 0]) == pytest.approx(2.0, rel=0.15)
    assert (noisy[..., 2][found] >= 0.6).all() and not found[:, :, NAMES.index("Nose")].any()
    swapped = simulated_keypoints(joints, cameras, noise_px=0.0, miss_rate=0.0, swap_rate=0.5, seed=0)
    flipped = np.all(swapped[:, 0, knee] == exact[:, 0, NAMES.index("RKnee")], axis=1)
    assert 0.4 < flipped.mean() < 0.6
    again = simulated_keypoints(joints, cameras, noise_px=2.0, miss_rate=0.1, swap_rate=0.0, seed=0)
    np.testing.assert_array_equal(noisy, again)  # seeded


@pytest.mark.slow
def test_the_recording_holds_what_a_tracker_needs_and_the_truth_aside(tiny_recording):
    assert sorted(p.name for p in (tiny_recording / "videos").iterdir()) == sorted(f"{c}.avi" for c in CAMERAS)
    assert not (tiny_recording / "background").exists()  # no plate
    assert len(list((tiny_recording / "pose" / "C1_json").glob("*.json"))) == FRAMES
    settings = json.loads((tiny_recording / MARKER).read_text())
    assert settings["keypoints"] and settings["noise_px"] == 2.0 and settings["frames"] == FRAMES
    assert (tiny_recording / "ground_truth" / "joints.trc").is_file()
    assert (tiny_recording / "ground_truth" / "silhouettes" / "C1.npz").is_file()


@pytest.mark.slow
@pytest.mark.parametrize("layout", ["anipose", "freemocap"])
def test_every_layout_opens_to_the_same_cameras_frames_and_measurements(tiny_recording, tmp_path, layout):
    from mmocap.datasets import humaneva
    from mmocap.datasets.recording import open_recording
    from mmocap.datasets.synthetic_recording import write_recording

    sequence = humaneva.open_sequence(tiny_recording.parent, "S1", "Walking", 1)
    folder = write_recording(sequence, tmp_path / layout, seed=3, layout=layout)
    pose2sim, other = open_recording(tiny_recording), open_recording(folder)
    assert len(other.rig) == len(CAMERAS) and other.rig.names == (tuple("ABCD") if layout == "anipose" else CAMERAS)
    for first, second in zip(pose2sim.rig, other.rig):
        np.testing.assert_allclose(second.K, first.K, atol=1e-9)
        np.testing.assert_allclose(second.t, first.t, atol=1e-6)  # FreeMoCap's file is in millimetres
    np.testing.assert_array_equal(other.frames, pose2sim.frames)
    # Grey cameras are grey by their videos, not their names (anipose's are A, B, C, D).
    assert [cam.is_color for cam in other.rig] == [cam.is_color for cam in pose2sim.rig] == [True, True, True, False]
    # The keypoints in the tool's own format (DeepLabCut .h5, MediaPipe .npy), full floats where the
    # JSON rounds to 3 decimals: the same measurements to a tenth of a millimetre; MediaPipe's have
    # no confidence to weigh the cameras by in the triangulation, so to a centimetre.
    assert not (folder / "pose").exists()
    assert {type(source).__name__ for source in other.keypoint_sources} == {
        "anipose": {"DeepLabCutFile"}, "freemocap": {"MediaPipeCamera"}}[layout]
    assert other.subject == pytest.approx(pose2sim.subject, abs=1e-4 if layout == "anipose" else 1e-2)
    for camera in range(len(CAMERAS)):
        ours, theirs = pose2sim.keypoints.people[1][camera], other.keypoints.people[1][camera]
        limbs = [pose2sim.keypoints.index(name) for name in ("LKnee", "RWrist", "LShoulder")]
        np.testing.assert_allclose(theirs[:, limbs, :2], ours[:, limbs, :2], atol=1e-3, equal_nan=True)
    assert next(other.iter_images(2, 2))[1][0].tobytes() == next(pose2sim.iter_images(2, 2))[1][0].tobytes()
