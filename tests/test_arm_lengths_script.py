"""scripts/arm_lengths.py: the arms refined runs measured, against the ground truth's."""

from __future__ import annotations

import json

import pytest
from script_modules import load_script

from mmocap.datasets.recording import open_recording
from mmocap.keypoints import segment_lengths

arm_lengths = load_script("arm_lengths")


def _run(folder, recording, scale: float, template: dict[str, float]):
    (folder / "previous-pass").mkdir(parents=True)
    measured = {name: round(length * scale, 4) for name, length in template.items()}
    (folder / "previous-pass" / "arm_lengths.json").write_text(json.dumps(
        {"format": 3, "scale": scale, "measured": measured, "template_m": template}))
    (folder / "run.json").write_text(json.dumps({"status": "complete", "config": {"sequence": {"root": str(recording)}}}))


def test_a_measurement_is_scored_against_its_recordings_ground_truth(tiny_recording, tmp_path):
    truth = segment_lengths(open_recording(tiny_recording, keypoints=False).joints)
    template = {"upper_arm": truth["upper_arm"] - 0.05, "forearm": truth["forearm"] - 0.03}
    _run(tmp_path / "longer", tiny_recording, 1.15, template)
    out = tmp_path / "arms.md"
    assert arm_lengths.main([str(tmp_path / "longer"), "--out", str(out)]) == 0
    row = arm_lengths.run_row(tmp_path / "longer")
    assert row["upper_arm truth m"] == pytest.approx(truth["upper_arm"])
    expected = 1000 * (abs(template["upper_arm"] * 1.15 - truth["upper_arm"])
                       + abs(template["forearm"] * 1.15 - truth["forearm"])) / 2
    assert row["measured error mm"] == pytest.approx(expected, abs=0.2)  # the file's lengths are rounded
    assert row["template error mm"] == pytest.approx(40.0)
    lines = out.read_text().splitlines()
    assert lines[2].startswith("| longer | 1.150 |") and lines[-1].endswith(" | 40.0 |")


def test_a_run_that_measured_no_arm_is_named(tmp_path, capsys):
    (tmp_path / "plain").mkdir()
    assert arm_lengths.main([str(tmp_path / "plain")]) == 2
    assert "plain/previous-pass/arm_lengths.json: measured no arm" in capsys.readouterr().err
