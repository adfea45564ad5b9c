"""2-D keypoints: the files, robust triangulation, the subject among bystanders, swaps, segment lengths."""

from __future__ import annotations

import json

import numpy as np
import pytest

from mmocap import keypoints as kp
from mmocap.camera import CameraRig, humaneva_like_rig
from mmocap.errors import MmocapError

NAMES = kp.MODELS["BODY_25B"]


def _rig(n: int = 4) -> CameraRig:
    return CameraRig(tuple(humaneva_like_rig()[:n]))


def _skeleton(offset=(0.0, 0.0)) -> np.ndarray:
    """(25, 3) BODY_25B points of a standing person (metres), off every camera axis; NaN for the face."""
    points = np.full((len(NAMES), 3), np.nan)
    layout = {"LShoulder": (0.2, 0.02, 1.45), "RShoulder": (-0.2, -0.01, 1.44), "LElbow": (0.25, 0.05, 1.15),
              "RElbow": (-0.27, 0.0, 1.13), "LWrist": (0.28, 0.12, 0.9), "RWrist": (-0.3, 0.06, 0.88),
              "LHip": (0.11, 0.0, 0.95), "RHip": (-0.11, 0.01, 0.94), "LKnee": (0.13, 0.05, 0.52),
              "RKnee": (-0.12, -0.03, 0.5), "LAnkle": (0.14, 0.0, 0.08), "RAnkle": (-0.13, 0.02, 0.09),
              "Neck": (0.0, 0.0, 1.5), "Head": (0.01, 0.0, 1.75)}
    for name, xyz in layout.items():
        points[NAMES.index(name)] = np.add(xyz, (*offset, 0.0))
    return points


def _detections(points: np.ndarray, rig: CameraRig, noise: float = 0.0, seed: int = 0) -> np.ndarray:
    """(C, 25, 3) detections of ``points`` in every camera (confidence 0.9, NaN where none)."""
    rng = np.random.default_rng(seed)
    out = np.full((len(rig), len(NAMES), 3), np.nan)
    seen = np.isfinite(points[:, 0])
    for c, cam in enumerate(rig):
        out[c, seen, :2] = cam.project(points[seen]) + rng.normal(scale=noise, size=(int(seen.sum()), 2))
        out[c, seen, 2] = 0.9
    return out


def test_exact_detections_triangulate_to_the_points():
    rig, points = _rig(), _skeleton()
    found, used = kp.robust_triangulate(_detections(points, rig), list(rig), max_error=5.0)
    seen = np.isfinite(points[:, 0])
    np.testing.assert_allclose(found[seen], points[seen], atol=1e-6)  # through the lenses and back
    assert used[:, seen].all() and np.isnan(found[~seen]).all()


def test_a_camera_whose_keypoint_is_far_off_is_dropped_for_that_keypoint():
    rig, points = _rig(), _skeleton()
    observed = _detections(points, rig, noise=0.5)
    knee = NAMES.index("LKnee")
    observed[2, knee, :2] += [60.0, -40.0]  # a wrong detection in one camera
    found, used = kp.robust_triangulate(observed, list(rig), max_error=10.0)
    assert not used[2, knee] and used[[0, 1, 3], knee].all()
    assert np.linalg.norm(found[knee] - points[knee]) < 0.01
    two = observed[[0, 2]]  # two cameras that disagree: no point rather than a wrong one
    found, used = kp.robust_triangulate(two, [rig[0], rig[2]], max_error=10.0)
    assert np.isnan(found[knee]).all() and not used[:, knee].any()


def test_the_subject_is_found_among_bystanders_and_followed(tmp_path):
    rig, subject, bystander = _rig(), _skeleton(), _skeleton(offset=(1.8, -1.2))
    frames = []
    for f in range(3):
        moved = subject + [0.02 * f, 0.0, 0.0]
        a, b = _detections(moved, rig, 0.5, seed=f), _detections(bystander, rig, 0.5, seed=10 + f)
        people = [np.stack([b[c], a[c]]) if c in (0, 2) else a[c][None] for c in range(len(rig))]  # bystander first
        frames.append(people)
    keypoints = kp.Keypoints("BODY_25B", frames, ())
    points, observed, _ = kp.triangulate_subject(keypoints, rig)
    for f in range(3):
        hips = [NAMES.index("LHip"), NAMES.index("RHip")]
        np.testing.assert_allclose(points[f, hips], (subject + [0.02 * f, 0.0, 0.0])[hips], atol=0.01)
    assert np.allclose(observed[1, 0, NAMES.index("LHip"), :2], frames[1][0][1][NAMES.index("LHip"), :2])


def test_a_camera_whose_only_detection_is_a_bystander_is_left_out_of_that_frame():
    # A detector that follows one person (MediaPipe) followed a bystander in camera 2, frame 2 only.
    rig, subject, bystander = _rig(), _skeleton(), _skeleton(offset=(1.8, -1.2))
    frames = [[d[None] for d in _detections(subject, rig, 0.5, seed=f)] for f in range(3)]
    frames[1][2] = _detections(bystander, rig, 0.5, seed=9)[2][None]
    points, observed, _ = kp.triangulate_subject(kp.Keypoints("BODY_25B", frames, ()), rig)
    assert np.isnan(observed[1, 2]).all()  # no subject in that camera then
    assert np.isfinite(observed[[0, 2], 2, NAMES.index("LHip")]).all()  # the frames it followed the subject
    seen = np.isfinite(subject[:, 0])
    assert np.abs(points[1, seen] - subject[seen]).max() < 0.01  # from the other three cameras


def test_a_camera_that_swapped_left_and_right_is_swapped_back():
    rig, points = _rig(), _skeleton()
    detections = _detections(points, rig, 0.5)
    swap = kp.swap_table(NAMES)
    assert NAMES[swap[NAMES.index("LKnee")]] == "RKnee" and NAMES[swap[NAMES.index("Neck")]] == "Neck"
    swapped = detections.copy()
    swapped[1] = detections[1, swap]
    keypoints = kp.Keypoints("BODY_25B", [[d[None] for d in swapped]], ())
    found, observed, _ = kp.triangulate_subject(keypoints, rig)
    np.testing.assert_allclose(observed[0, 1], detections[1])  # undone
    seen = np.isfinite(points[:, 0])
    assert np.abs(found[0, seen] - points[seen]).max() < 0.01


def test_segment_lengths_are_the_median_distances_between_joints():
    joints = np.zeros((3, 15, 3))
    index = {name: i for i, name in enumerate(kp.MARKER_NAMES)}
    for f, thigh in enumerate((0.40, 0.44, 0.42)):
        joints[f, index["lknee"]] = [0.0, 0.0, -thigh]
        joints[f, index["rhip"]] = [0.3, 0.0, 0.0]
        joints[f, index["rknee"]] = [0.3, 0.0, -0.43]
    joints[1, index["rknee"]] = np.nan
    lengths = kp.segment_lengths(joints)
    assert lengths["thigh"] == pytest.approx(np.median([0.40, 0.44, 0.42, 0.43, 0.43]))
    assert lengths["hip_width"] == pytest.approx(0.3)


def _write_frame(folder, name, people):
    folder.mkdir(parents=True, exist_ok=True)
    (folder / name).write_text(json.dumps({"people": [{"pose_keypoints_2d": list(map(float, p))} for p in people]}))


def test_frame_files_are_those_named_alike_in_the_order_of_their_numbers(tmp_path):
    folder = tmp_path / "cam01_json"
    for number in (10, 2, 1):
        _write_frame(folder, f"cam01.{number:04d}.json", [[number, 0.0, 0.9] * 25])
    _write_frame(folder, "del_000000_0.json", [])  # left by an editing tool
    frames, others = kp.frame_files(folder)
    assert [p.name for p in frames] == ["cam01.0001.json", "cam01.0002.json", "cam01.0010.json"]
    assert [p.name for p in others] == ["del_000000_0.json"]
    read = kp.read_openpose_folder(folder, n_frames=5)
    assert [len(f) for f in read] == [1, 1, 1, 0, 0] and read[2][0, 0, 0] == 10.0
    with pytest.raises(MmocapError, match="cam01_json: 3 keypoint files for a video of 2 frames"):
        kp.read_openpose_folder(folder, n_frames=2)


def test_the_layout_follows_the_keypoint_count_or_the_config(tmp_path):
    rig = _rig(2)
    folders = []
    for cam in rig:
        folders.append(tmp_path / f"{cam.name}_json")
        _write_frame(folders[-1], f"{cam.name}.0000.json", [[320.0, 240.0, 0.9] * 17])
    assert kp.load_keypoints(folders, [(640, 480)] * 2, rig, 1).model == "COCO_17"
    with pytest.raises(MmocapError, match="BODY_25B has 25 keypoints, the files 17"):
        kp.load_keypoints(folders, [(640, 480)] * 2, rig, 1, model="BODY_25B")
    low = kp.load_keypoints(folders, [(1280, 960)] * 2, rig, 1)  # the videos twice the working size
    np.testing.assert_allclose(low.people[0][0][0, 0, :2], [159.75, 119.75])
