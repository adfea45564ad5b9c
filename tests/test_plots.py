"""``track_figures``: PNGs of error and fitness per frame beside a run's CSVs."""

from __future__ import annotations

import numpy as np
import pytest
from test_export import write_run_folder

from mmocap.errors import MmocapError
from mmocap.plots import ERROR_FIGURE, FITNESS_FIGURE, track_figures
from mmocap.track import POSE_COLUMNS


def _is_png(path) -> bool:
    return path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_figures_are_written_beside_the_csvs(tmp_path):
    folder = tmp_path / "run"
    write_run_folder(folder)
    written = track_figures(folder)
    assert written == [folder / ERROR_FIGURE, folder / FITNESS_FIGURE]
    assert all(_is_png(path) and path.stat().st_size > 5000 for path in written)
    import matplotlib.image

    image = matplotlib.image.imread(folder / ERROR_FIGURE)
    assert image.shape[:2] == (432, 960)  # 8 x 3.6 inches at 120 dpi
    assert np.std(image[..., :3]) > 0.05  # something is drawn
    assert not [p for p in folder.iterdir() if p.name.startswith(".")]  # no temporary files left


def test_no_ground_truth_skips_the_error_figure(tmp_path):
    folder = tmp_path / "run"
    write_run_folder(folder, errors=False)
    assert track_figures(folder) == [folder / FITNESS_FIGURE]


def test_header_only_poses_is_an_error(tmp_path):
    (tmp_path / "poses.csv").write_text(",".join(POSE_COLUMNS) + "\n")
    with pytest.raises(MmocapError, match=r"poses\.csv: no tracked frames"):
        track_figures(tmp_path)
    assert not list(tmp_path.glob("*.png"))
