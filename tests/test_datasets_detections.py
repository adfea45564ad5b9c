"""2-D detections as anipose (DeepLabCut .h5) and FreeMoCap (MediaPipe .npy) write them."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from mmocap.datasets import detections
from mmocap.errors import MmocapError
from mmocap.keypoints import MODELS

NAMES = MODELS["BODY_25B"]


@pytest.mark.parametrize(("part", "keypoint"), [
    ("left_shoulder", "LShoulder"), ("shoulder_left", "LShoulder"), ("LShoulder", "LShoulder"), ("l_shoulder", "LShoulder"),
    ("leftShoulder", "LShoulder"), ("kneeR", "RKnee"), ("rknee", "RKnee"), ("right_foot_index", "RBigToe"),
    ("ankle1", "RAnkle"), ("wrist2", "LWrist"),  # DeepLabCut's full_human: 1 right, 2 left
    ("nose", "Nose"), ("neck", "Neck"), ("forehead", "Head"), ("chin", None), ("hip", None), ("tail_base", None)])
def test_a_body_part_is_named_by_its_side_and_joint_in_the_usual_spellings(part, keypoint):
    assert detections.body_part(part) == keypoint


def _dlc(path, parts, values, individuals=None):
    levels = [["scorer"]] + ([individuals] if individuals else []) + [parts, ["x", "y", "likelihood"]]
    names = ["scorer"] + (["individuals"] if individuals else []) + ["bodyparts", "coords"]
    table = pd.DataFrame(np.asarray(values, float).reshape(len(values), -1),
                         columns=pd.MultiIndex.from_product(levels, names=names))
    table.to_hdf(path, key="df_with_missing", format="table", mode="w")
    return path


def test_deeplabcut_individuals_are_people_and_unsure_parts_are_not_found(tmp_path):
    # Two frames, two individuals, parts left_knee / chin / right_wrist; the second person is unsure in frame 2.
    values = [[[[10, 20, 0.9], [0, 0, 0.9], [30, 40, 0.8]], [[50, 60, 0.7], [0, 0, 0.7], [70, 80, 0.6]]],
              [[[11, 21, 0.9], [0, 0, 0.9], [np.nan, np.nan, np.nan]], [[51, 61, 0.1], [0, 0, 0.1], [71, 81, 0.2]]]]
    path = _dlc(tmp_path / "take-camA.h5", ["left_knee", "chin", "right_wrist"], values, individuals=["ind1", "ind2"])
    frames = detections.DeepLabCutFile(path).read(n_frames=3)
    assert [f.shape for f in frames] == [(2, 25, 3), (1, 25, 3), (0, 25, 3)]  # the third frame has no row
    np.testing.assert_array_equal(frames[0][1, NAMES.index("LKnee")], [50, 60, 0.7])
    np.testing.assert_array_equal(frames[0][0, NAMES.index("RWrist")], [30, 40, 0.8])
    np.testing.assert_array_equal(frames[1][0, NAMES.index("RWrist")], [0, 0, 0])  # NaN: not found
    assert (frames[0][:, NAMES.index("Nose")] == 0).all()  # no part named it; chin is left out


def test_bad_deeplabcut_files_are_refused_naming_the_file(tmp_path):
    garbage = tmp_path / "garbage.h5"
    garbage.write_bytes(b"not hdf5")
    with pytest.raises(MmocapError, match="unreadable DeepLabCut") as error:
        detections.DeepLabCutFile(garbage).read(5)
    assert "garbage.h5" in str(error.value)
    tails = _dlc(tmp_path / "tails.h5", ["tail_base", "snout"], [[[1, 2, 0.9], [3, 4, 0.9]]])
    with pytest.raises(MmocapError, match="no body part names a limb joint.*tail_base, snout"):
        detections.DeepLabCutFile(tails).read(5)
    twice = _dlc(tmp_path / "twice.h5", ["left_knee", "LKnee"], [[[1, 2, 0.9], [3, 4, 0.9]]])
    with pytest.raises(MmocapError, match="'left_knee' and 'LKnee' are both LKnee"):
        detections.DeepLabCutFile(twice).read(5)
    long = _dlc(tmp_path / "long.h5", ["left_knee"], [[[1, 2, 0.9]]] * 4)
    with pytest.raises(MmocapError, match="4 rows for a video of 3 frames"):
        detections.DeepLabCutFile(long).read(3)


def test_mediapipe_body_landmarks_become_keypoints_and_nan_is_not_found(tmp_path):
    array = np.full((2, 3, 553, 3), np.nan)
    array[1, 0, 25, :2] = (100.0, 200.0)  # MediaPipe's left_knee
    array[1, 0, 12, :2] = (300.0, 50.0)  # right_shoulder
    array[1, 0, 11, :2] = (200.0, 60.0)  # left_shoulder
    array[1, 0, 40, :2] = (1.0, 1.0)  # a hand point: left out
    path = tmp_path / "mediapipe.npy"
    np.save(path, array)
    frames = detections.MediaPipeCamera(path, 1).read(n_frames=4)
    assert [f.shape for f in frames] == [(1, 25, 3), (0, 25, 3), (0, 25, 3), (0, 25, 3)]
    np.testing.assert_array_equal(frames[0][0, NAMES.index("LKnee")], [100, 200, 1])
    np.testing.assert_array_equal(frames[0][0, NAMES.index("RShoulder")], [300, 50, 1])
    np.testing.assert_array_equal(frames[0][0, NAMES.index("Neck")], [250, 55, 1])  # OpenPose's, between the shoulders
    assert (frames[0][0, :, 2] > 0).sum() == 4
    np.save(tmp_path / "flat.npy", np.zeros((2, 3, 20, 3)))
    with pytest.raises(MmocapError, match=r"shape \(2, 3, 20, 3\)"):
        detections.MediaPipeCamera(tmp_path / "flat.npy", 0).read(3)
    with pytest.raises(MmocapError, match="3 frames for a video of 2"):
        detections.MediaPipeCamera(path, 0).read(2)


@pytest.mark.slow
def test_a_folder_missing_a_camera_s_detections_or_with_another_camera_count_is_refused(tiny_recording, tmp_path):
    from mmocap.datasets import humaneva
    from mmocap.datasets.recording import open_recording
    from mmocap.datasets.synthetic_recording import write_recording

    sequence = humaneva.open_sequence(tiny_recording.parent, "S1", "Walking", 1)
    anipose = write_recording(sequence, tmp_path / "anipose", seed=3, layout="anipose")
    (anipose / "pose-2d" / f"{sequence.name}-camB.h5").unlink()
    with pytest.raises(MmocapError, match=r"no detections for camera\(s\) B") as error:
        open_recording(anipose)
    assert "pose-2d" in str(error.value)
    assert open_recording(anipose, keypoints=False).keypoints is None  # sequence.keypoints: false reads none
    freemocap = write_recording(sequence, tmp_path / "freemocap", seed=3, layout="freemocap")
    path = freemocap / detections.FREEMOCAP_FILES[0]
    np.save(path, np.load(path)[:3])
    with pytest.raises(MmocapError, match="has 3 cameras for the 4 videos of synchronized_videos/"):
        open_recording(freemocap)


@pytest.mark.slow
def test_tracking_a_session_with_an_unreadable_detection_file_is_one_line_and_nothing_written(tiny_recording, tmp_path):
    import subprocess
    import sys

    from mmocap.datasets import humaneva
    from mmocap.datasets.synthetic_recording import write_recording

    sequence = humaneva.open_sequence(tiny_recording.parent, "S1", "Walking", 1)
    session = write_recording(sequence, tmp_path / "session", seed=3, layout="anipose")
    broken = session / "pose-2d" / f"{sequence.name}-camC.h5"
    broken.write_bytes(broken.read_bytes()[:300])  # cut short, as by a full disk
    run = subprocess.run([sys.executable, "-m", "mmocap", "track", "--recording", str(session), "--out",
                          str(tmp_path / "run")], capture_output=True, text=True, timeout=120)
    assert run.returncode == 2, run.stderr
    lines = run.stderr.strip().splitlines()
    assert len(lines) == 1 and "unreadable DeepLabCut detections" in lines[0] and str(broken) in lines[0], run.stderr
    assert not (tmp_path / "run").exists()
