"""``track_figures``: PNGs of error and fitness per frame beside a run's CSVs."""

from __future__ import annotations

import numpy as np
import pytest
from test_export import write_run_folder

from mmocap.errors import MmocapError
from mmocap.plots import ERROR_FIGURE, FITNESS_FIGURE, track_figures
from mmocap.run_folder import POSE_COLUMNS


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


@pytest.fixture
def drawn(monkeypatch):
    """The figures ``track_figures`` draws, by file name, still as matplotlib objects (and saved)."""
    from mmocap import plots

    figures = {}
    save = plots._save

    def keep(figure, path):
        figures[path.name] = figure
        return save(figure, path)

    monkeypatch.setattr(plots, "_save", keep)
    return figures


def _line(axes, label_start):
    (line,) = [line for line in axes.get_lines() if line.get_label().startswith(label_start)]
    return line


def test_error_figure_shows_eq_8_per_frame_the_joint_band_and_the_run_mean(tmp_path, drawn):
    folder = tmp_path / "run"
    _, frames, _ = write_run_folder(folder)
    track_figures(folder)
    axes = drawn[ERROR_FIGURE].axes[0]
    # write_run_folder's errors.csv: joint j of row i is 30 + 5 sin(j + i); row 2 has no ground truth.
    per_joint = np.array([30.0 + 5.0 * np.sin(np.arange(15) + i) for i in range(len(frames))])
    per_joint[2] = np.nan
    mean = per_joint.mean(axis=1)
    series = _line(axes, "mean over joints")
    np.testing.assert_array_equal(series.get_xdata(), frames)
    np.testing.assert_allclose(series.get_ydata(), mean, rtol=1e-12)  # NaN (a gap) where frame 2 has none
    run_mean = _line(axes, "run mean")
    np.testing.assert_allclose(run_mean.get_ydata(), np.nanmean(mean), rtol=1e-12)
    assert run_mean.get_label() == f"run mean {np.nanmean(mean):.1f} mm"
    # The band spans the best to the worst joint of each frame.
    (band,) = axes.collections
    vertices = np.concatenate([path.vertices for path in band.get_paths()])
    for i, frame in enumerate(frames):
        at = vertices[np.isclose(vertices[:, 0], frame), 1]
        if i == 2:
            assert at.size == 0
        else:
            assert at.min() == pytest.approx(np.min(per_joint[i])) and at.max() == pytest.approx(np.max(per_joint[i]))
    assert axes.get_xlabel() == "video frame" and axes.get_ylabel() == "joint error (mm)"
    assert axes.get_ylim()[0] == 0.0
    assert axes.get_title() == f"run: error per frame ({len(frames) - 1} frames with ground truth)"


def test_fitness_figure_shows_the_best_fitness_of_each_frame_in_order(tmp_path, drawn):
    folder = tmp_path / "run"
    _, frames, _ = write_run_folder(folder)
    track_figures(folder)
    axes = drawn[FITNESS_FIGURE].axes[0]
    fitness = 0.2 + 0.01 * np.arange(len(frames))  # write_run_folder's poses.csv
    series = _line(axes, "best fitness")
    np.testing.assert_array_equal(series.get_xdata(), frames)
    np.testing.assert_allclose(series.get_ydata(), fitness, rtol=1e-12)
    np.testing.assert_allclose(_line(axes, "run mean").get_ydata(), fitness.mean(), rtol=1e-12)
    assert axes.get_xlabel() == "video frame" and axes.get_ylabel() == "fitness (Eq. 7)"
    assert axes.get_ylim()[0] == 0.0
    assert axes.get_title() == "run: fitness per frame (300 evaluations per frame)"
