"""scripts/fit_doubt.py: which keypoint-free runs the doubtful-fit caution flags, against their error."""

from __future__ import annotations

import json

import pandas as pd
from script_modules import load_script

fit_doubt = load_script("fit_doubt")


def _run(folder, iou: float, error_mm: float, keypoints: bool = False, refine: int = 0, first_iou: float | None = None):
    folder.mkdir(parents=True)
    if first_iou is not None:  # a refined run's first pass
        _run(folder / "previous-pass", first_iou, error_mm)
    pd.DataFrame({"frame": [1, 2], "iou": [iou, iou], "precision": 0.8, "recall": 0.8,
                  "keypoint_px": [5.0, 6.0] if keypoints else [None, None], "lost": [iou < 0.4] * 2}).to_csv(
        folder / "quality.csv", index=False)
    pd.DataFrame({"frame": [1, 2], "error_mm": [error_mm, error_mm]}).to_csv(folder / "errors.csv", index=False)
    (folder / "run.json").write_text(json.dumps({"config": {"background": {"refine_passes": refine}}}))
    return folder


def test_the_table_flags_the_poor_fits_and_leaves_out_runs_with_keypoints(tmp_path, capsys):
    runs = [_run(tmp_path / "walk", 0.82, 20.0), _run(tmp_path / "gesture", 0.45, 300.0),
            _run(tmp_path / "lost", 0.35, 400.0), _run(tmp_path / "refined", 0.8, 350.0, refine=1),
            _run(tmp_path / "refined-gesture", 0.85, 140.0, refine=1, first_iou=0.4),
            _run(tmp_path / "with-keypoints", 0.5, 12.0, keypoints=True)]
    fit_doubt.main([str(r) for r in runs] + ["--out", str(tmp_path / "table.md")])
    lines = (tmp_path / "table.md").read_text().splitlines()
    assert lines[2:] == ["| lost | 0.350 |  | lost | 400.0 |", "| gesture | 0.450 |  | doubtful | 300.0 |",
                         "| refined (refined) | 0.800 |  |  | 350.0 |", "| walk | 0.820 |  |  | 20.0 |",
                         "| refined-gesture (refined) | 0.850 | 0.400 | doubtful | 140.0 |"]
    assert capsys.readouterr().out.splitlines() == lines
