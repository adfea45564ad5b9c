"""Quality without ground truth: silhouette agreement, lost frames, the calibration check."""

from __future__ import annotations

import json

import numpy as np
import pytest
from helpers.recordings import editable_copy

from mmocap import quality
from mmocap.datasets.recording import open_recording
from mmocap.errors import MmocapError
from mmocap.keypoints import LIMB_JOINTS, max_error_px, robust_triangulate
from mmocap.run_folder import quality_columns, quality_row


def test_a_quality_row_holds_iou_precision_and_recall_worked_out_by_hand():
    # Camera 1: |M| = 10, |M∩F| = 5, |F| = 40 -> IoU 5/45, precision 1/2, recall 1/8; camera 2 empty model.
    row = quality_row(7, np.array([10, 0]), np.array([5, 0]), np.array([40, 20]), 3.5, False)
    assert row[0] == "7" and row[4] == "3.5" and row[5] == "0"
    iou, precision, recall = (float(v) for v in row[1:4])
    assert iou == pytest.approx((5 / 45 + 0.0) / 2)
    assert precision == pytest.approx((0.5 + 0.0) / 2) and recall == pytest.approx((1 / 8 + 0.0) / 2)
    assert [float(v) for v in row[6:]] == pytest.approx([5 / 45, 0.0])
    assert quality_columns(["C1", "C2"])[6:] == ("iou_C1", "iou_C2")
    assert quality_row(8, np.array([4]), np.array([4]), np.array([4]), None, True)[4:6] == ["", "1"]


def test_a_frame_is_lost_by_its_silhouettes_or_its_keypoints():
    assert quality.is_lost(0.39, float("nan"), float("nan"))
    assert not quality.is_lost(0.41, float("nan"), float("nan"))
    assert quality.is_lost(0.8, 16.0, 100.0) and not quality.is_lost(0.8, 14.0, 100.0)  # 15 % of its height


def test_a_run_is_cautioned_when_most_of_it_is_lost_or_its_fit_unchecked_and_poor():
    assert "most frames are lost" in quality.cautions(10, 6, 0.35, float("nan"))[0]
    doubtful = quality.cautions(10, 0, 0.45, float("nan"))
    assert len(doubtful) == 1 and "doubtful" in doubtful[0] and "0.45" in doubtful[0]
    assert quality.cautions(10, 0, 0.45, 12.0) == []  # keypoints check the fit: its distance says more
    assert quality.cautions(10, 0, 0.82, float("nan")) == []  # a walk's masks, explained
    assert quality.cautions(0, 0, float("nan"), float("nan")) == []
    # A refined run's masks are fitted around its first pass's body: that pass's IoU is what tells.
    refined = quality.cautions(10, 0, 0.85, float("nan"), first_pass_iou=0.42)
    assert len(refined) == 1 and "first pass" in refined[0] and "0.42" in refined[0]
    assert quality.cautions(10, 0, 0.85, float("nan"), first_pass_iou=0.8) == []


def test_the_summary_of_a_run():
    rows = [quality_row(f, np.array([10]), np.array([v]), np.array([10]), kp, lost)
            for f, v, kp, lost in ((1, 8, 2.0, False), (2, 2, None, True), (3, 9, 4.0, False))]
    summary = quality.summarise(rows)
    assert summary["iou_mean"] == pytest.approx(np.mean([8 / 12, 2 / 18, 9 / 11]))
    assert summary["iou_min"] == pytest.approx(2 / 18)
    assert summary["keypoint_px_mean"] == pytest.approx(3.0) and summary["lost_frames"] == 1
    with pytest.raises(MmocapError, match="no quality rows"):
        quality.summarise([])


@pytest.mark.slow
def test_the_keypoint_distance_leaves_out_a_detection_the_other_cameras_disagree_with(tiny_recording):
    recording = open_recording(tiny_recording)
    points, observed, used = recording.triangulated()
    limbs = points[0][[recording.keypoints.names.index(name) for name in LIMB_JOINTS.values()]]
    scales = np.ones(len(recording.rig))
    clean, height = quality.keypoint_distance(limbs, recording.cameras, observed[0], recording.keypoints.model, scales)
    assert clean < 5 and height > 10  # the triangulated joints themselves: the detections' noise of 2 px
    # One camera's left wrist 300 px off (a bystander's hand): the triangulation leaves it out,
    # and so does the distance given what it used; counted, it would move the frame's distance.
    stray = observed[0].copy()
    wrist = recording.keypoints.names.index("LWrist")
    camera = int(np.flatnonzero(np.isfinite(stray[:, wrist, 0]))[0])
    stray[camera, wrist, 0] += 300.0
    _, stray_used = robust_triangulate(stray, recording.cameras, max_error_px(recording.rig))
    assert not stray_used[camera, wrist] and used[0][camera, wrist]
    everything, _ = quality.keypoint_distance(limbs, recording.cameras, stray, recording.keypoints.model, scales)
    agreed, _ = quality.keypoint_distance(limbs, recording.cameras, stray, recording.keypoints.model, scales, stray_used)
    assert everything > 3 * clean  # one of 48 detections
    assert agreed == pytest.approx(clean, abs=1.0)


@pytest.mark.slow
def test_the_calibration_check_finds_the_camera_whose_keypoints_are_off(tiny_recording, tmp_path):
    clean = quality.calibration_check(open_recording(tiny_recording))
    assert set(clean) == {"C1", "C2", "C3", "BW1"} and max(clean.values()) < 6  # simulated noise of 2 px
    folder = editable_copy(tiny_recording, tmp_path / "r")
    for path in (folder / "pose" / "C2_json").glob("*.json"):  # C2 as if it had moved 12 px to the right
        data = json.loads(path.read_text())
        values = np.array(data["people"][0]["pose_keypoints_2d"]).reshape(-1, 3)
        values[values[:, 2] > 0, 0] += 12.0
        data["people"][0]["pose_keypoints_2d"] = values.ravel().tolist()
        path.write_text(json.dumps(data))
    recording = open_recording(folder)
    shifted = quality.calibration_check(recording)
    assert max(shifted, key=shifted.get) == "C2" and shifted["C2"] > 2 * clean["C2"]
    assert quality.calibration_check(open_recording(folder, cameras=["C1", "C2", "C3"])) is None  # three cannot tell
    warnings = quality.calibration_warnings({"C2": 40.0, "C1": 1.0, "BW1": 1.0}, recording)
    assert len(warnings) == 1 and "camera C2's keypoints are 40 px from where the other cameras put them" in warnings[0]
