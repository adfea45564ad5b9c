"""Realism knobs of the synthetic generator: another subject than the tracker's template, a calibration with error."""

from __future__ import annotations

import json

import numpy as np
import pytest
import yaml

from mmocap.body import SKIN_MARKERS, Subject, load_skinned_mesh, skin_marker_vertices
from mmocap.calib import read_humaneva_cal
from mmocap.camera import humaneva_like_rig
from mmocap.config import TrackConfig
from mmocap.datasets import humaneva, motion, realism, synthetic
from mmocap.errors import MmocapError
from mmocap.run_folder import config_digest

CAMERAS = ["C1", "BW2"]
KNOBS = realism.Realism(subject_mismatch=1.0, calibration_error_px=1.5)


@pytest.fixture(scope="module")
def realistic_root(tmp_path_factory):
    """S1 Walking, 12 frames, two cameras at 160 x 120, both knobs on."""
    root = tmp_path_factory.mktemp("realistic")
    synthetic.generate_sequence(root, "S1", "Walking", 1, n_frames=12, seed=2, cameras=CAMERAS, image_scale=0.25,
                                realism=KNOBS)
    return root


@pytest.mark.parametrize("rms", [0.5, 2.0])
def test_the_told_calibration_is_off_by_the_asked_reprojection_error(rms):
    rig = humaneva_like_rig(seed=4)
    told, reached = realism.perturbed_cameras(rig, rms, np.random.default_rng(0))
    np.testing.assert_allclose(reached, rms, rtol=0.02)
    for true, cam in zip(rig, told):
        angle = np.degrees(np.arccos(np.clip((np.trace(true.R.T @ cam.R) - 1) / 2, -1, 1)))
        # A real calibration's size of error: tenths of a degree, millimetres to a few centimetres.
        assert 0 < angle < 0.6 * rms and 0 < np.linalg.norm(true.center - cam.center) < 0.05 * rms
        assert (cam.width, cam.height, cam.name) == (true.width, true.height, true.name)


def test_a_mismatched_subject_is_wider_than_its_skin_and_told_only_what_a_tape_gives():
    listed = synthetic.SUBJECTS["S1"]["measurements"]
    rendered, skin, told = realism.mismatched_subject(listed, False, 1.0, np.random.default_rng(1))
    template = load_skinned_mesh(Subject.from_mapping(listed))
    assert set(told) == set(listed)  # nothing the user would not have measured
    assert abs(told["height"] - listed["height"]) <= 0.011
    stand_off = np.linalg.norm(rendered.rest_vertices - skin.rest_vertices, axis=1)
    regions = realism.body_regions(skin, False)
    assert np.median(stand_off[regions["trousers"]]) == pytest.approx(realism.TROUSERS_OFFSET, rel=0.05)
    assert np.median(stand_off[regions["skin"]]) == 0.0
    # The skin itself is not the template's: other girth and other segment lengths.
    assert np.median(np.linalg.norm(skin.rest_vertices - template.rest_vertices, axis=1)) > 0.004
    assert not np.allclose(skin.offsets, template.offsets, atol=1e-3)


def test_no_mismatch_is_the_template():
    listed = synthetic.SUBJECTS["S2"]["measurements"]
    rendered, skin, _ = realism.mismatched_subject(listed, True, 0.0, np.random.default_rng(1))
    template = load_skinned_mesh(Subject.from_mapping(listed))
    np.testing.assert_allclose(rendered.rest_vertices, template.rest_vertices, atol=1e-9)


def test_a_realistic_sequence_records_its_knobs_and_keeps_the_true_cameras(realistic_root):
    subject_dir = realistic_root / "S1"
    assert yaml.safe_load((subject_dir / "synthetic.yaml").read_text())["calibration_error_px"] == 1.5
    summary = json.loads(synthetic.complete_marker(subject_dir, "Walking", 1).read_text())
    np.testing.assert_allclose(summary["realism"]["calibration_rms_px"], 1.5, rtol=0.02)
    seq = humaneva.open_sequence(realistic_root, "S1", "Walking", 1)
    for cam in seq.cameras:
        true = read_humaneva_cal(subject_dir / "Calibration_Data" / "true" / f"{cam.name}.cal", cam.name, cam.width, cam.height)
        offset = np.linalg.norm(cam.project(seq.joints[0]) - true.project(seq.joints[0]), axis=1)
        assert 0.05 < np.sqrt(np.mean(offset ** 2)) < 5.0  # the tracker reads the moved camera
    # The ground truth's joints are the subject's own, its markers on its skin (under the clothes).
    assert seq.subject == summary["realism"]["subject_told"] != synthetic.SUBJECTS["S1"]["measurements"]
    listed = synthetic.SUBJECTS["S1"]["measurements"]
    _, skin, _ = realism.mismatched_subject(listed, False, 1.0, np.random.default_rng([2, 1, 31337]))
    np.testing.assert_allclose(skin.markers(seq.poses), seq.joints, atol=1e-9)
    markers = motion.skin_points(skin, seq.poses, skin_marker_vertices(skin))
    np.testing.assert_allclose(markers[:, 0], seq.skin_markers[next(iter(SKIN_MARKERS))], atol=1e-6)


def test_knobs_cannot_mix_in_one_subject_folder(realistic_root):
    with pytest.raises(MmocapError, match="calibration_error_px"):
        synthetic.generate_sequence(realistic_root, "S1", "Gestures", 1, n_frames=10, seed=2, cameras=CAMERAS,
                                    image_scale=0.25, realism=realism.Realism(subject_mismatch=1.0))


def test_knobbed_sequences_live_apart_and_default_ones_where_they_always_did(tmp_path):
    assert synthetic.sequence_root(tmp_path) == tmp_path
    assert synthetic.sequence_root(tmp_path, short=True, realism=KNOBS) == tmp_path / "short" / "realism-mismatch1-calib1.5px"


@pytest.mark.parametrize("bad", [-0.1, 2.5, True, "1"])
def test_bad_knobs_are_named(bad):
    with pytest.raises(MmocapError, match="subject_mismatch"):
        realism.Realism(subject_mismatch=bad)


def test_the_knobs_leave_published_digests_alone_and_belong_to_synthetic_sequences():
    base = TrackConfig()
    assert config_digest(base) == config_digest(TrackConfig.model_validate({"sequence": {"subject_mismatch": 0.0}}))
    assert config_digest(base) != config_digest(TrackConfig.model_validate({"sequence": {"subject_mismatch": 1.0}}))
    with pytest.raises(ValueError, match="calibration_error_px: a knob of the synthetic sequences"):
        TrackConfig.model_validate({"sequence": {"source": "recording", "root": "x", "calibration_error_px": 1.0}})
