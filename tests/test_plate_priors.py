"""scripts/plate_priors.py: the plate-free person priors scored against the true silhouettes."""

from __future__ import annotations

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
