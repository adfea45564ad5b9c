"""scripts/plate_priors.py: the plate-free person priors scored against the true silhouettes."""

from __future__ import annotations

import numpy as np
import pytest
from script_modules import load_script

from mmocap.config import load_track_config
from mmocap.track import run_track

plate_priors = load_script("plate_priors")


@pytest.mark.slow
def test_the_priors_of_a_refined_run_are_scored_against_the_truth(tiny_recording, tmp_path):
    overrides = ["sequence.source=recording", "sequence.keypoints=false", "background.refine_passes=1",
                 "body.vertices=1000", "tracker.evaluations=80", "tracker.population=8", "background.background_frames=8",
                 "sequence.last_frame=8", f"output.folder={tmp_path / 'run'}"]
    run_track(load_track_config(None, overrides, {"sequence.root": (tiny_recording, "test")}), progress=False)
    scores = plate_priors.sequence_scores(tmp_path / "run", step=3)
    assert list(scores) == list(plate_priors.PRIORS)
    assert all(0.0 <= value <= 1.0 for triple in scores.values() for value in triple)
    iou = {prior: triple[0] for prior, triple in scores.items()}
    # A person who hardly moves is the background of a model that leaves nothing out.
    assert iou["none"] < iou["cylinder"] and iou["none"] < iou["tracked + certain"]
    table = plate_priors.markdown({"tiny": scores})
    assert table.splitlines()[-1].startswith("| **mean** | ")


def test_a_run_without_a_previous_pass_is_one_clear_error(tmp_path, monkeypatch):
    monkeypatch.setattr("sys.argv", ["plate_priors.py", str(tmp_path)])
    with pytest.raises(SystemExit) as exit_info:
        plate_priors.main()
    assert str(exit_info.value) == f"error: {tmp_path / 'previous-pass'}: no previous pass; is this a refined run?"


def test_grabcut_finds_the_part_of_the_person_the_background_model_missed():
    # A green person on a grey textured room; the model found only their upper half, inside a
    # region whose background was never seen (a guess), so its labels there are only probable.
    rng = np.random.default_rng(0)
    image = np.clip(100 + rng.normal(0, 6, (60, 40, 3)), 0, 255).astype(np.uint8)
    person = np.zeros((60, 40), bool)
    person[10:50, 15:25] = True
    image[person] = (40, 160, 60)
    found = person.copy()
    found[30:] = False
    region = np.zeros_like(person)
    region[5:55, 10:30] = True
    cut = plate_priors.grabcut(image, found, region, seen=np.zeros_like(person))
    assert (cut & person).sum() / (cut | person).sum() > 0.9
    assert not cut[~region].any()  # nothing outside the region


def test_grabcut_keeps_the_labels_where_the_background_was_seen():
    # A walker uncovers their background: there the model's mask stands, even where its colours
    # would make GrabCut think otherwise.
    image = np.full((40, 40, 3), 100, np.uint8)
    image[:, 20:] = (40, 160, 60)  # half the room is the person's colour
    found = np.zeros((40, 40), bool)
    found[10:30, 5:12] = True
    region = np.ones_like(found)
    region[:, :2] = False
    cut = plate_priors.grabcut(image, found, region, seen=np.ones_like(found))
    np.testing.assert_array_equal(cut, found)
